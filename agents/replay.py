"""A fixed-size replay memory of numpy arrays, shared by the deep learners (thesis 3.2).

Each entry is a record of named fields (e.g. ``phi``, ``action``, ``reward``); once the memory is
full the oldest entry is overwritten. Sampling takes the random generator as an argument, so the
learner that owns the memory also owns (and pickles) the randomness of its replay.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.base import restored_array

FieldSpec = tuple[tuple[int, ...], np.dtype | type]


class ReplayMemory:
    """Ring buffer of ``capacity`` records with fields of fixed shape and dtype."""

    def __init__(self, capacity: int, fields: Mapping[str, FieldSpec]) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self.capacity = capacity
        self.fields = {
            name: (tuple(shape), np.dtype(dtype)) for name, (shape, dtype) in fields.items()
        }
        self._data = {
            name: np.zeros((capacity, *shape), dtype=dtype)
            for name, (shape, dtype) in self.fields.items()
        }
        self._next = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def push(self, **record: np.ndarray | float | int) -> None:
        """Store one record, overwriting the oldest once the memory is full."""
        if record.keys() != self._data.keys():
            raise KeyError(f"a record needs the fields {sorted(self._data)}, got {sorted(record)}")
        for name, value in record.items():
            self._data[name][self._next] = value
        self._next = (self._next + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """``n`` distinct records drawn uniformly at random (fresh arrays, one per field)."""
        if n > self._size:
            raise ValueError(f"cannot sample {n} records from a memory holding {self._size}")
        index = rng.choice(self._size, size=n, replace=False)
        return {name: column[index] for name, column in self._data.items()}

    def state_dict(self) -> dict[str, Any]:
        """The filled part of every field and the ring's position (an early memory stays small)."""
        return {
            "next": self._next,
            "size": self._size,
            "data": {name: column[: self._size] for name, column in self._data.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the records of a saved memory with the same fields and capacity."""
        size, position = state["size"], state["next"]
        for name, value in (("size", size), ("next", position)):
            if not isinstance(value, int) or not 0 <= value <= self.capacity:
                raise ValueError(f"memory {name} must be in 0..{self.capacity}, got {value!r}")
        if set(state["data"]) != set(self.fields):
            raise ValueError(
                f"memory fields are {sorted(state['data'])}, expected {sorted(self.fields)}"
            )
        for name, (shape, dtype) in self.fields.items():
            filled = restored_array(
                f"memory field {name}", state["data"][name], (size, *shape), dtype
            )
            self._data[name][:size] = filled
            self._data[name][size:] = 0
        self._size, self._next = size, position

    def __getstate__(self) -> dict:
        # Copies (frozen agents) and format 0 checkpoints hold only the filled part.
        state = self.__dict__.copy()
        state["_data"] = {name: column[: self._size].copy() for name, column in self._data.items()}
        return state

    def __setstate__(self, state: dict) -> None:
        filled = state["_data"]
        self.__dict__.update(state)
        self._data = {}
        for name, (shape, dtype) in self.fields.items():
            column = np.zeros((self.capacity, *shape), dtype=dtype)
            column[: self._size] = filled[name]
            self._data[name] = column
