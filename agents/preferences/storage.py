"""Answered queries as plain data (numbers, strings, arrays), for checkpoints and exports."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.preferences.clips import Answer, Clip, Comparison, Query


def clip_to_data(clip: Clip) -> dict[str, Any]:
    """A clip as plain data."""
    return {
        "episode": clip.episode,
        "first": clip.first,
        "last": clip.last,
        "phis": clip.phis,
        "actions": clip.actions,
        "rewards": clip.rewards,
        "states": [np.asarray(s) for s in clip.states],
    }


def clip_from_data(data: dict[str, Any]) -> Clip:
    """The clip stored by :func:`clip_to_data`."""
    return Clip(
        int(data["episode"]),
        int(data["first"]),
        int(data["last"]),
        np.asarray(data["phis"], np.float64),
        np.asarray(data["actions"], np.int64),
        np.asarray(data["rewards"], np.float64),
        tuple(np.asarray(s) for s in data["states"]),
    )


def comparisons_to_data(comparisons: list[Comparison]) -> list[dict[str, Any]]:
    """Answered queries as plain data."""
    return [
        {
            "id": c.query.id,
            "left": clip_to_data(c.query.left),
            "right": clip_to_data(c.query.right),
            "answer": c.answer.value,
        }
        for c in comparisons
    ]


def comparisons_from_data(data: list[dict[str, Any]]) -> list[Comparison]:
    """The answered queries stored by :func:`comparisons_to_data`."""
    return [
        Comparison(
            Query(int(d["id"]), clip_from_data(d["left"]), clip_from_data(d["right"])),
            Answer.parse(d["answer"]),
        )
        for d in data
    ]
