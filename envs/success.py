"""Success rules: when an episode of a gymnasium env counts as a success (``env_study.success``).

A rule is judged on the episode's last step:

- ``terminated`` / ``truncated``: the episode ended that way (CartPole's balance lasting the time
  limit is ``truncated``; reaching a goal is usually ``terminated``);
- ``reward>0`` (any of ``> >= < <= ==``): the last step's reward against a number (MiniGrid pays
  a positive reward only for reaching the goal);
- ``return>=200``: the episode's summed reward against a number;
- ``info.KEY``: the last step's ``info[KEY]`` is true, e.g. ``info.is_success``.
"""

from __future__ import annotations

import operator
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

_COMPARE = re.compile(r"^(reward|return)\s*(>=|<=|==|>|<)\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)$")
_OPERATORS: dict[str, Callable[[float, float], bool]] = {
    ">": operator.gt,
    ">=": operator.ge,
    "<": operator.lt,
    "<=": operator.le,
    "==": operator.eq,
}
RULES_HELP = '"terminated", "truncated", "reward>0", "return>=200" or "info.is_success"'


@dataclass(frozen=True)
class SuccessRule:
    """A parsed success rule; call it with the last step's outcome."""

    text: str

    def __call__(
        self, reward: float, ret: float, terminated: bool, truncated: bool, info: dict[str, Any]
    ) -> bool:
        """Whether an episode ending with this step succeeded."""
        rule = self.text.replace(" ", "")
        if rule == "terminated":
            return bool(terminated)
        if rule == "truncated":
            return bool(truncated) and not terminated
        if rule.startswith("info."):
            return bool(info.get(rule[5:], False))
        what, op, number = _COMPARE.match(rule).groups()  # type: ignore[union-attr]
        value = reward if what == "reward" else ret
        return _OPERATORS[op](float(value), float(number))


def success_rule(text: Any, field: str = "env_study.success") -> SuccessRule:
    """The rule ``text`` stands for; ValueError names ``field`` and the forms a rule takes."""
    if not isinstance(text, str):
        raise ValueError(f"{field}: expected a rule such as {RULES_HELP}, got {text!r}")
    rule = text.replace(" ", "")
    if rule in ("terminated", "truncated") or _COMPARE.match(rule):
        return SuccessRule(text)
    if rule.startswith("info.") and len(rule) > 5:
        return SuccessRule(text)
    raise ValueError(f"{field}: unknown rule {text!r}; expected {RULES_HELP}")
