"""Studies as readable TOML files: templates, import with messages naming the field, export."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from server.db.models import Study
from server.studies.spec import StudySpec

TEMPLATES = Path(__file__).resolve().parents[1] / "studies" / "templates"
UNLIMITED = "unlimited"
"""How a TOML file says ``interaction_limit = None`` (TOML has no null)."""


class SpecError(ValueError):
    """A study file that does not validate; ``messages`` name the field of each problem."""

    def __init__(self, messages: list[str]) -> None:
        super().__init__("; ".join(messages))
        self.messages = messages


def templates() -> dict[str, str]:
    """The shipped study templates (the thesis's five user studies): slug → TOML text."""
    return {p.stem: p.read_text(encoding="utf-8") for p in sorted(TEMPLATES.glob("*.toml"))}


def field_path(loc: tuple[Any, ...]) -> str:
    """A pydantic location as a reader writes it: ``conditions[1].env``."""
    path = ""
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
        elif not re.fullmatch(r"[a-z_]+", str(part)) and path:
            continue  # pydantic's union branch names, e.g. ``int`` or ``literal['env']``
        else:
            path += f".{part}" if path else str(part)
    return path


def error_messages(err: ValidationError) -> list[str]:
    """One message per problem, each starting with the field it is about."""
    messages = []
    for e in err.errors():
        where = field_path(tuple(e["loc"]))
        text = str(e["msg"]).removeprefix("Value error, ")
        if e["type"] == "value_error" and ":" in text:
            # The spec's own checks already name the field inside the condition.
            text = f"{where}.{text}" if where else text
        elif where:
            text = f"{where}: {text}"
        messages.append(text)
    return list(dict.fromkeys(messages))


def spec_from_dict(data: dict[str, Any]) -> StudySpec:
    """A validated study from plain data; SpecError with field-named messages."""
    for condition in data.get("conditions", []) if isinstance(data.get("conditions"), list) else []:
        if isinstance(condition, dict) and condition.get("interaction_limit") == UNLIMITED:
            condition["interaction_limit"] = None
    try:
        return StudySpec.model_validate(data)
    except ValidationError as err:
        raise SpecError(error_messages(err)) from None


def spec_from_toml(text: str) -> StudySpec:
    """A validated study from a TOML file's text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SpecError([f"toml: {err}"]) from None
    return spec_from_dict(data)


def with_is_open(text: str, is_open: bool) -> str | None:
    """The study file ``text`` with its ``is_open`` set as the study now is, the rest as written
    (comments too); None when that cannot be done without changing anything else."""
    lines = text.splitlines(keepends=True)
    value = "true" if is_open else "false"
    top = next((i for i, line in enumerate(lines) if line.lstrip().startswith("[")), len(lines))
    for i, line in enumerate(lines[:top]):
        if re.match(r"\s*is_open\s*=", line):
            lines[i] = re.sub(r"=\s*(true|false)", f"= {value}", line, count=1)
            break
    else:
        lines.insert(top, f"is_open = {value}\n")
    changed = "".join(lines)
    try:
        before, after = spec_from_toml(text), spec_from_toml(changed)
    except SpecError:
        return None
    return changed if before.model_copy(update={"is_open": is_open}) == after else None


def spec_of_study(study: Study) -> StudySpec:
    """The spec a stored study was made from (the env defaults as they were filled in)."""
    return StudySpec(
        slug=study.slug,
        name=study.name,
        title=study.title,
        description=study.description_texts or study.description,
        languages=study.languages,
        condition_order=study.condition_order,
        is_open=study.is_open,
        participant_cap=study.participant_cap,
        consent=study.consent,
        questionnaires=study.questionnaires or {},
        completion_code=study.completion_code,
        redirect_url=study.redirect_url,
        url_parameters=study.url_parameters or [],
        screen_out_code=study.screen_out_code,
        screen_out_url=study.screen_out_url,
        fullscreen=study.fullscreen,
        pause_when_hidden=study.pause_when_hidden,
        check={"enabled": True, **study.pre_check} if study.pre_check else {},
        evaluation={"episodes": study.evaluation_episodes, "model": study.evaluation_model},
        conditions=[
            {
                "name": c.name,
                "env": c.env,
                "env_kwargs": c.env_kwargs or {},
                "env_study": c.env_study or {},
                "oracle": c.oracle,
                "oracle_actions": c.oracle_actions,
                "algorithm": c.algorithm,
                "hyperparameters": c.hyperparameters,
                **(
                    {"kinds": c.interaction.split("+")}
                    if "+" in c.interaction
                    else {"interaction": c.interaction}
                ),
                "veto": c.veto,
                "step_wait_ms": c.step_wait_ms,
                "interaction_limit": c.interaction_limit,
                "episodes_per_run": c.episodes_per_run,
                "runs": c.runs,
                "familiarization": c.familiarization,
                "resettable": c.resettable,
                "stoppable": c.stoppable,
                "countdown_s": c.countdown_s,
                "playout": c.playout,
                "playout_max_ms": c.playout_max_ms,
            }
            for c in study.conditions
        ],
    )


def toml_value(value: Any) -> str:
    """One value in TOML syntax (strings as JSON strings, which TOML reads the same)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML form for {value!r}")


def spec_to_toml(spec: StudySpec) -> str:
    """The study as a TOML file that ``spec_from_toml`` reads back to the same spec."""
    data = spec.model_dump(exclude_none=True, exclude={"conditions"})
    conditions = [c.model_dump() for c in spec.conditions]
    if not data.get("questionnaires"):
        data.pop("questionnaires", None)
    if not spec.check.enabled:
        data.pop("check", None)  # a study without the check reads as it did before it existed
    lines = [f"{k} = {toml_value(v)}" for k, v in data.items()]
    for condition in conditions:
        lines += ["", "[[conditions]]"]
        for key, value in condition.items():
            if key == "interaction_limit" and value is None:
                value = UNLIMITED
            empty = key in ("hyperparameters", "env_kwargs", "env_study") and not value
            if value is None or empty:
                continue
            lines.append(f"{key} = {toml_value(value)}")
    return "\n".join(lines) + "\n"
