"""Preference comparisons: clips, queries, answers, the reward model r̂ and the query source.

The teacher compares two short clips of the agent's recent behaviour; a Bradley–Terry reward
model r̂(s, a) learned from the answers (Christiano et al. 2017) feeds the Q learner
(``agents.preferences.learner``). ``clips`` holds the data, ``reward_model`` the ensemble,
``selection`` the choice of queries, ``settings`` the configuration and ``queries`` the
driver's interface (see docs/agents.md, "Preference comparisons").
"""

from agents.preferences.clips import Answer, Clip, Comparison, Query

__all__ = ["Answer", "Clip", "Comparison", "Query"]
