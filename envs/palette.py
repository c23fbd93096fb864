"""The colours of an env's rendered frames as a PNG palette, and RGB pixels mapped to it exactly.

Most rendered frames (MiniGrid's tiles, an Atari screen, CartPole's cart and pole) use a few
dozen colours, far fewer than the 256 a palette PNG holds; a palette PNG of such a frame is a
third of the bytes to compress of an RGB one. ``Palette`` learns the colours from the frames
themselves, keeps each colour's index once given (so a compressed band of indices stays valid
when colours are added), and maps pixels with a perfect hash: a colour's 24 bits times an odd
multiplier, the top 16 bits of the product choosing a slot of a 65 536-entry table. Each slot
holds its colour's bits and index together, so one table look-up gives the index and the
proof that the pixel's colour is the slot's; a pixel of any other colour is reported, never
given a wrong index.
"""

from __future__ import annotations

import numpy as np

MAX_COLORS = 256
"""The most colours a PNG palette holds."""
SLOT_BITS = 16
_SHIFT = np.uint32(32 - SLOT_BITS)
_MULTIPLIERS = tuple(
    int(m) | 1 for m in np.random.default_rng(20261217).integers(1 << 31, 1 << 32, size=64)
)
"""Odd multipliers tried in turn until one gives every colour a slot of its own (with 256
colours in 65 536 slots, three in five do)."""


def color_keys(
    pixels: np.ndarray, width: int, rows: range, columns: range | None = None
) -> np.ndarray:
    """The colour of each pixel of ``rows`` × ``columns`` (default: all) as
    ``r << 8 | g << 16 | b << 24`` (uint32, one row of keys per row of pixels).

    ``pixels`` is a frame's RGB bytes, row after row, with one spare byte after the last pixel
    (``frame_buffer``): each key is read as the four bytes from its pixel's first on, the
    fourth (the next pixel's red, or the spare byte) shifted out.
    """
    columns = range(width) if columns is None else columns
    if pixels.size < (rows.stop * width) * 3 + 1:
        raise ValueError("color_keys needs one spare byte after the frame's last pixel")
    words = np.ndarray(
        (len(rows), len(columns)),
        dtype="<u4",
        buffer=pixels,
        offset=(rows.start * width + columns.start) * 3,
        strides=(width * 3, 3),
    )
    return words << np.uint32(8)


def frame_buffer(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Room for an H×W RGB frame with one spare byte after it: the flat bytes (for
    ``color_keys``) and the same bytes as an H×W×3 array."""
    pixels = np.zeros(h * w * 3 + 1, dtype=np.uint8)
    return pixels, pixels[:-1].reshape(h, w, 3)


class Palette:
    """Up to 256 colours with fixed indices, and the exact map from pixels to them."""

    def __init__(self) -> None:
        self.keys: list[int] = []
        """Each index's colour as ``color_keys`` gives it."""
        self._multiplier = np.uint32(_MULTIPLIERS[0])
        self._table = np.zeros(1 << SLOT_BITS, dtype=np.uint32)

    def __len__(self) -> int:
        return len(self.keys)

    def to_bytes(self) -> bytes:
        """The PNG palette: three bytes, R G B, per index."""
        return b"".join(
            bytes(((k >> 8) & 255, (k >> 16) & 255, (k >> 24) & 255)) for k in self.keys
        )

    def _slots(self, keys: np.ndarray, multiplier: np.uint32) -> np.ndarray:
        slots = keys * multiplier
        slots >>= _SHIFT
        return slots

    def add(self, keys: np.ndarray) -> bool:
        """Give the colours of ``keys`` not yet in the palette the next indices; False (and the
        palette unchanged) when they would make more than 256."""
        new = np.setdiff1d(np.unique(keys), np.asarray(self.keys, dtype=np.uint32))
        if len(self.keys) + len(new) > MAX_COLORS:
            return False
        self.keys.extend(int(k) for k in new)
        every = np.asarray(self.keys, dtype=np.uint32)
        for multiplier in (self._multiplier, *map(np.uint32, _MULTIPLIERS)):
            slots = self._slots(every, multiplier)
            if len(np.unique(slots)) == len(slots):
                break
        else:  # pragma: no cover - 65 multipliers all failing has a chance of about 1e-26
            raise RuntimeError("no multiplier gives the palette's colours a slot each")
        self._multiplier = multiplier
        # An empty slot holds the first colour with the low byte 255: no key that hashes there
        # (never the first colour, whose slot is elsewhere) comes within 256 of it.
        self._table.fill(np.uint32(self.keys[0] | 255))
        self._table[slots] = every | np.arange(len(every), dtype=np.uint32)
        return True

    def indices(self, keys: np.ndarray) -> np.ndarray | None:
        """The palette index of each key (uint8), or None when a key is not in the palette."""
        if not self.keys:
            return None
        found = self._table.take(self._slots(keys, self._multiplier))
        # A slot's entry minus the key is the index (< 256) exactly when the key is the slot's
        # colour; any other key differs in its top 24 bits, which leaves 256 or more.
        found -= keys
        if keys.size and int(found.max()) >= MAX_COLORS:
            return None
        return found.astype(np.uint8)
