"""Frames as a participant's browser and a recording receive them: PNGs and drawn overlays.

The thesis's four envs render a small palette index image (``render_indexed``). A palette PNG
of it is a few kilobytes and encodes in well under a millisecond: the rows go through zlib at
its fastest level with run-length matching and no PNG row filter, which suits index images
(long runs of one colour) -- as fast as zlib's default strategy and about half the bytes -- and
the chunks are written directly (``benchmarks/frames.py`` compares this with Pillow).

Any other gymnasium env gives its ``render()`` RGB array, and ``FrameEncoder.encode_rgb`` turns
that into a palette PNG while the env's frames have at most 256 colours (MiniGrid, Atari,
CartPole: the palette is learned from the frames, ``envs.palette``), else into an RGB PNG at
zlib's fastest level (default strategy: a row of RGB pixels repeats with a period of three
bytes, which run-length matching misses). Either way only the bands of rows that changed are
compressed again.

The live page draws the planned-action overlay itself from ``Overlay.to_json()``; ``draw_overlay``
draws the same picture into RGB frames for recordings and figures.
"""

from __future__ import annotations

import struct
import zlib
from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from envs.palette import Palette, color_keys, frame_buffer
from envs.study import Overlay

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

LIT_COLOR = (255, 196, 0)
"""Fill of the lit arrow or segment (amber, visible on the light and the dark frames)."""
FAINT_COLOR = (150, 150, 150)
"""Outline of the arrows and segments that are not lit."""
EDGE_COLOR = (40, 40, 40)
"""Outline of the lit arrow or segment."""


def _chunk(kind: bytes, data: bytes) -> bytes:
    """One PNG chunk: length, type, data, CRC over type and data."""
    crc = zlib.crc32(data, zlib.crc32(kind))
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def _deflate(data: bytes, level: int) -> bytes:
    """zlib stream of ``data`` with run-length matching only (Z_RLE)."""
    compressor = zlib.compressobj(level, zlib.DEFLATED, 15, 8, zlib.Z_RLE)
    return compressor.compress(data) + compressor.flush()


def _rows(index: np.ndarray, palette: bytes) -> np.ndarray:
    """The PNG rows of an index image (H×W uint8) with ``palette`` (3·k bytes, k ≤ 256)."""
    if index.ndim != 2 or index.dtype != np.uint8:
        raise ValueError(f"index image must be 2-D uint8, got {index.dtype} {index.shape}")
    n_colors = len(palette) // 3
    if len(palette) % 3 or not 1 <= n_colors <= 256:
        raise ValueError(f"palette must hold 1 to 256 RGB triples, got {len(palette)} bytes")
    # Filter type 0 (none) on every row: a zero byte in front of each row. Eight bits per index
    # even for small palettes: packing 2 or 4 bits per pixel costs more time than zlib saves.
    h, w = index.shape
    raw = np.zeros((h, w + 1), dtype=np.uint8)
    raw[:, 1:] = index
    return raw


def _palette_png(raw: np.ndarray, palette: bytes, idat: bytes) -> bytes:
    """A palette PNG of ``raw`` rows whose zlib stream is ``idat``."""
    h, w = raw.shape[0], raw.shape[1] - 1
    header = struct.pack(">IIBBBBB", w, h, 8, 3, 0, 0, 0)
    return b"".join(
        (
            PNG_SIGNATURE,
            _chunk(b"IHDR", header),
            _chunk(b"PLTE", bytes(palette)),
            _chunk(b"IDAT", idat),
            _chunk(b"IEND", b""),
        )
    )


def encode_indexed_png(index: np.ndarray, palette: bytes, level: int = 1) -> bytes:
    """A palette PNG of an index image (H×W uint8) with ``palette`` (3·k bytes, k ≤ 256)."""
    raw = _rows(index, palette)
    return _palette_png(raw, palette, _deflate(raw.tobytes(), level))


def encode_png(env: Any) -> bytes:
    """The env's current frame as a palette PNG, from ``env.render_indexed()``."""
    index, palette = env.render_indexed()
    return encode_indexed_png(index, palette)


BAND_ROWS = 16
"""Rows deflated together by ``FrameEncoder``: a band is compressed again only when it changed."""
BAND_BYTES = 8192
"""The least bytes of index rows in a band of an env's ``render()`` frames (``encode_rgb``)."""
_ZLIB_HEADER = b"\x78\x01"
"""A zlib stream's header: deflate, 32 kB window, fastest level, no dictionary."""
_FINAL_BLOCK = b"\x03\x00"
"""An empty final deflate block (fixed Huffman codes), closing the stream."""


_ADLER_BASE = 65521


def adler32_combine(first: int, second: int, second_length: int) -> int:
    """The Adler-32 of two byte strings joined, from each one's (zlib's ``adler32_combine``)."""
    rem = second_length % _ADLER_BASE
    low = first & 0xFFFF
    high = (rem * low) % _ADLER_BASE
    low = (low + (second & 0xFFFF) + _ADLER_BASE - 1) % _ADLER_BASE
    high = (high + (first >> 16) + (second >> 16) + _ADLER_BASE - rem) % _ADLER_BASE
    return low | (high << 16)


class Bands:
    """A PNG's IDAT as bands of rows, each deflated on its own and kept until its rows change.

    Each band is a deflate stream of its own, ended on a byte boundary by a full flush and so
    independent of the others (matches never reach back into another band); the IDAT is the
    zlib header, the bands' blocks, an empty final block and the Adler-32 of all the rows.
    Any PNG decoder reads the result; it is a few per cent larger than one stream over all
    rows (``benchmarks/frames.py`` measures both).
    """

    def __init__(self, level: int = 1, band_rows: int = BAND_ROWS) -> None:
        self.level = level
        self.band_rows = band_rows
        self._shape: tuple[int, ...] | None = None
        self._blocks: list[bytes] = []
        self._checks: list[tuple[int, int]] = []
        """Each band's Adler-32 and length, combined into the stream's checksum."""
        self._compressors: dict[int, Any] = {}
        self.deflated = 0
        """Bands compressed so far (the others were reused)."""

    def count(self, h: int) -> int:
        """Bands of an image ``h`` rows high."""
        return -(-h // self.band_rows)

    def changed(self, rows: np.ndarray) -> np.ndarray:
        """The bands (their numbers) holding a changed row of the bool mask ``rows``."""
        n = self.count(len(rows))
        padded = np.zeros(n * self.band_rows, dtype=bool)
        padded[: len(rows)] = rows
        return np.flatnonzero(padded.reshape(n, self.band_rows).any(axis=1))

    def _deflate(self, raw: np.ndarray, band: int, strategy: int) -> None:
        rows = raw[band * self.band_rows : (band + 1) * self.band_rows].tobytes()
        if strategy not in self._compressors:
            self._compressors[strategy] = zlib.compressobj(
                self.level, zlib.DEFLATED, -15, 8, strategy
            )
        # One compressor for every band: a full flush ends a band's blocks on a byte boundary
        # and resets the compressor's window, so the next band's blocks are exactly those a
        # fresh compressor makes (tests/envs/test_frames.py holds that), for a fraction of
        # the cost of making one (tens of microseconds a band).
        compressor = self._compressors[strategy]
        self._blocks[band] = compressor.compress(rows) + compressor.flush(zlib.Z_FULL_FLUSH)
        self._checks[band] = (zlib.adler32(rows), len(rows))
        self.deflated += 1

    def idat(self, raw: np.ndarray, changed: Any, strategy: int = zlib.Z_RLE) -> bytes:
        """The zlib stream of the PNG rows ``raw``, deflating again only the bands numbered in
        ``changed`` (all of them when ``raw``'s shape or ``strategy`` is new)."""
        n = self.count(raw.shape[0])
        if self._shape != (*raw.shape, strategy):
            self._shape = (*raw.shape, strategy)
            self._blocks, self._checks = [b""] * n, [(1, 0)] * n
            changed = range(n)
        for band in changed:
            self._deflate(raw, int(band), strategy)
        check = 1  # the Adler-32 of nothing
        for band_check, length in self._checks:
            check = adler32_combine(check, band_check, length)
        return b"".join((_ZLIB_HEADER, *self._blocks, _FINAL_BLOCK, struct.pack(">I", check)))


def _words_differ(previous: np.ndarray, current: np.ndarray) -> tuple[np.ndarray, int]:
    """Which words of each row of two C-contiguous images of one shape differ (H × words,
    compared in the widest words a row divides into), and the bytes of a word."""
    row = previous.reshape(previous.shape[0], -1)
    width = next(k for k in (8, 4, 2, 1) if row.shape[1] % k == 0)
    word = np.dtype(f"<u{width}")
    return row.view(word) != current.reshape(row.shape).view(word), width


def _runs(bands: Any) -> list[tuple[int, int]]:
    """Runs of consecutive band numbers as (first, last) pairs."""
    runs: list[tuple[int, int]] = []
    for band in map(int, bands):
        if runs and runs[-1][1] == band - 1:
            runs[-1] = (runs[-1][0], band)
        else:
            runs.append((band, band))
    return runs


def _rgb_png(raw: np.ndarray, idat: bytes) -> bytes:
    """An RGB PNG of ``raw`` rows (H×(1+3W)) whose zlib stream is ``idat``."""
    h, w = raw.shape[0], (raw.shape[1] - 1) // 3
    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return b"".join(
        (PNG_SIGNATURE, _chunk(b"IHDR", header), _chunk(b"IDAT", idat), _chunk(b"IEND", b""))
    )


class FrameEncoder:
    """PNGs of one env's successive frames, compressing only what changed.

    Between two frames of a live episode most of the picture stays (Mountain Car's hill and
    flag; the grids' walls; CartPole's track): only the car, the taxi or the lander moves. The
    rows go to the PNG in bands (``Bands``), and a band whose rows equal the previous frame's
    keeps its compressed bytes.

    An env with ``render_indexed`` (the thesis's four) gives its palette itself. Any other
    env's ``render()`` is taken as it is (``encode_rgb``): while its frames have at most 256
    colours they are sent as palette PNGs, with a palette learned from the frames once and
    grown when a colour appears (``envs.palette``), each pixel mapped exactly; an env whose
    frames have more colours gets RGB PNGs from then on. Both are lossless.
    """

    def __init__(self, level: int = 1, band_rows: int = BAND_ROWS, reuse: bool = True) -> None:
        self.level = level
        self.band_rows = band_rows
        self.reuse = reuse
        """False: every band is compressed anew each frame (the whole-frame figure of
        ``benchmarks/frames.py``)."""
        self.bands = Bands(level, band_rows)
        self._raw: np.ndarray | None = None
        # What encode_rgb keeps: the last two frames (the newest first), the palette learned
        # (None once the frames have had too many colours), its PLTE bytes.
        self._frames: list[tuple[np.ndarray, np.ndarray]] = []
        self.palette: Palette | None = None
        self._plte = b""

    @property
    def deflated(self) -> int:
        """Bands compressed so far (the others were reused)."""
        return self.bands.deflated

    def __call__(self, env: Any) -> bytes:
        """The env's current frame as a PNG: ``env.render_indexed()`` where the env has it,
        else ``env.render()``."""
        render_indexed = getattr(env, "render_indexed", None)
        if render_indexed is not None:
            return self.encode(*render_indexed())
        return self.encode_rgb(env.render())

    def encode(self, index: np.ndarray, palette: bytes) -> bytes:
        """A palette PNG of an index image (H×W uint8) with ``palette``, as
        ``encode_indexed_png`` makes it but for the bands' boundaries."""
        raw = _rows(index, palette)
        previous = self._raw
        if previous is None or previous.shape != raw.shape or not self.reuse:
            changed: Any = range(self.bands.count(raw.shape[0]))
        else:
            changed = self.bands.changed((previous != raw).any(axis=1))
        self._raw = raw
        return _palette_png(raw, palette, self.bands.idat(raw, changed))

    def encode_rgb(self, rgb: np.ndarray) -> bytes:
        """A lossless PNG of an RGB frame (H×W×3 uint8), e.g. an env's ``render()``."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"an RGB frame must be H×W×3 uint8, got {rgb.dtype} {rgb.shape}")
        h, w, _ = rgb.shape
        if not self._frames or self._frames[0][1].shape != rgb.shape:
            # Bands of at least BAND_BYTES of index rows: each band costs a Huffman table and
            # a flush (some 15 µs), which a narrow frame's 16 rows do not repay.
            rows = max(self.band_rows, -(-BAND_BYTES // (w + 1)))
            self.bands = Bands(self.level, rows)
            self._frames = [frame_buffer(h, w), frame_buffer(h, w)]
            self.palette, self._plte = Palette(), b""
            self._raw = np.zeros((h, w + 1), dtype=np.uint8)
            np.copyto(self._frames[0][1], rgb)
            changed: Any = range(self.bands.count(h))
            differ = None
        else:
            self._frames.reverse()  # the older buffer takes the new frame
            np.copyto(self._frames[0][1], rgb)
            differ = _words_differ(self._frames[1][1], self._frames[0][1]) if self.reuse else None
            changed = (
                range(self.bands.count(h))
                if differ is None
                else self.bands.changed(differ[0].any(axis=1))
            )
        pixels, frame = self._frames[0]
        if self.palette is not None and not self._map(pixels, w, changed, differ):
            self.palette = None  # too many colours: RGB from now on
            self._raw = np.zeros((h, 3 * w + 1), dtype=np.uint8)
            changed = range(self.bands.count(h))
        if self.palette is None:
            band_rows = self.bands.band_rows
            for first, last in _runs(changed):
                rows = slice(first * band_rows, (last + 1) * band_rows)
                self._raw[rows, 1:] = frame[rows].reshape(-1, 3 * w)
            return _rgb_png(self._raw, self.bands.idat(self._raw, changed, zlib.Z_DEFAULT_STRATEGY))
        if len(self._plte) != 3 * len(self.palette):
            self._plte = self.palette.to_bytes()
        return _palette_png(self._raw, self._plte, self.bands.idat(self._raw, changed))

    def _map(
        self, pixels: np.ndarray, w: int, changed: Any, differ: tuple[np.ndarray, int] | None
    ) -> bool:
        """Put the palette indices of the ``changed`` bands' pixels into the rows (of each run
        of bands only the columns where a pixel changed, by ``differ``; all without it); False
        when the colours no longer fit a palette."""
        assert self.palette is not None and self._raw is not None
        h, band_rows = self._raw.shape[0], self.bands.band_rows
        for first, last in _runs(changed):  # one look-up per run of neighbouring bands
            rows = range(first * band_rows, min(h, (last + 1) * band_rows))
            columns = range(w)
            if differ is not None:  # the pixels the changed words cover (a word is 1-8 bytes)
                words, size = differ
                changed_words = np.flatnonzero(words[rows.start : rows.stop].any(axis=0))
                left = int(changed_words[0]) * size // 3
                right = min(w, -(-(int(changed_words[-1]) + 1) * size // 3))
                columns = range(left, right)
            keys = color_keys(pixels, w, rows, columns)
            index = self.palette.indices(keys)
            if index is None:
                if not self.palette.add(keys):
                    return False
                index = self.palette.indices(keys)
                assert index is not None
            self._raw[rows.start : rows.stop, 1 + columns.start : 1 + columns.stop] = index
        return True


def _segments(draw: ImageDraw.ImageDraw, overlay: Overlay) -> None:
    """A box of width ``size`` centred at the anchor, one segment per slot, the lit one filled."""
    n = len(overlay.slots)
    height = max(6, overlay.size // 4)
    left = overlay.x - overlay.size // 2
    top = overlay.y - height // 2
    seg_w = overlay.size / n
    for i in range(n):
        x0 = round(left + i * seg_w)
        x1 = round(left + (i + 1) * seg_w) - 1
        box = (x0, top, x1, top + height - 1)
        if i == overlay.lit:
            draw.rectangle(box, fill=LIT_COLOR, outline=EDGE_COLOR)
        else:
            draw.rectangle(box, outline=FAINT_COLOR)


_DIRECTIONS = {"up": (0, -1), "right": (1, 0), "down": (0, 1), "left": (-1, 0)}


def _arrow(centre: tuple[float, float], direction: tuple[int, int], half: float) -> list[tuple]:
    """A triangle centred at ``centre`` pointing along ``direction`` (a unit grid vector)."""
    cx, cy = centre
    dx, dy = direction
    tip = (cx + dx * half, cy + dy * half)
    # The base is perpendicular to the direction, behind the centre.
    bx, by = cx - dx * half, cy - dy * half
    return [tip, (bx - dy * half, by + dx * half), (bx + dy * half, by - dx * half)]


def _arrows(draw: ImageDraw.ImageDraw, overlay: Overlay) -> None:
    """One arrow per slot at distance ``size`` from the anchor, pointing outward, lit one filled."""
    half = max(3.0, overlay.size / 3)
    for i, slot in enumerate(overlay.slots):
        if slot not in _DIRECTIONS:
            raise ValueError(f"arrow slot {slot!r} is not one of {tuple(_DIRECTIONS)}")
        dx, dy = _DIRECTIONS[slot]
        centre = (overlay.x + dx * overlay.size, overlay.y + dy * overlay.size)
        points = _arrow(centre, (dx, dy), half)
        if i == overlay.lit:
            draw.polygon(points, fill=LIT_COLOR, outline=EDGE_COLOR)
        else:
            draw.polygon(points, outline=FAINT_COLOR)


def draw_overlay(rgb: np.ndarray, overlay: Overlay) -> np.ndarray:
    """A copy of the RGB frame ``rgb`` with the planned-action overlay drawn into it."""
    image = Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8))
    draw = ImageDraw.Draw(image)
    if overlay.kind == "segments":
        _segments(draw, overlay)
    elif overlay.kind == "arrows":
        _arrows(draw, overlay)
    else:
        raise ValueError(f"unknown overlay kind {overlay.kind!r}")
    return np.asarray(image).copy()


def planned_overlay(env: Any, action: int | None) -> Overlay | None:
    """The env's own overlay of planned ``action``; None for an env without one (any
    gymnasium env but the thesis's four), whose page names the planned action instead."""
    overlay = getattr(env, "planned_overlay", None)
    return None if overlay is None else overlay(action)


def frame_with_overlay(env: Any, action: int | None) -> np.ndarray:
    """The env's RGB frame with the overlay of planned ``action`` drawn into it (the frame as
    it is where the env has no overlay)."""
    overlay = planned_overlay(env, action)
    rgb = env.render()
    return rgb if overlay is None else draw_overlay(rgb, overlay)


def rgb_from_indexed(index: np.ndarray, palette: bytes) -> np.ndarray:
    """The RGB image (H×W×3 uint8) an index image and its palette stand for."""
    # Pillow's palette conversion is several times faster than numpy's fancy indexing.
    image = Image.fromarray(np.ascontiguousarray(index, dtype=np.uint8))
    image.putpalette(palette)
    return np.array(image.convert("RGB"))


def paste_opaque(index: np.ndarray, box: tuple[slice, slice], pixels: np.ndarray) -> None:
    """Paste an index sprite into ``index`` at ``box``; 255 marks its transparent pixels."""
    np.copyto(index[box], pixels, where=pixels != 255)


class Painting(ABC):
    """An env drawn as a palette image: the still scene (``draw_background``, which also places
    the flag sprite in ``_flag_box``/``_flag_pixels``) is drawn once per episode and kept, the
    moving parts (``draw_moving``) on a copy of it every frame, the flag pasted last, on top."""

    palette: bytes
    """The palette of the env's index images."""

    def _forget_background(self) -> None:
        """Drop the kept scene (a new episode has new terrain, a new flag)."""
        self._background: Image.Image | None = None
        self._flag_box: tuple[slice, slice] = (slice(0, 0), slice(0, 0))
        self._flag_pixels = np.zeros((0, 0), dtype=np.uint8)

    @abstractmethod
    def draw_background(self) -> Image.Image:
        """The still scene as a palette image; sets the flag sprite."""

    @abstractmethod
    def draw_moving(self, draw: ImageDraw.ImageDraw) -> None:
        """Draw what moves onto a copy of the background."""

    @property
    @abstractmethod
    def can_render(self) -> bool:
        """False before the first reset."""

    def render_indexed(self) -> tuple[np.ndarray, bytes]:
        """The current frame as (index image H×W uint8, palette bytes)."""
        if not self.can_render:
            raise RuntimeError("call reset() before rendering")
        if getattr(self, "_background", None) is None:
            self._background = self.draw_background()
        image = self._background.copy()
        self.draw_moving(ImageDraw.Draw(image))
        index = np.array(image)
        paste_opaque(index, self._flag_box, self._flag_pixels)
        return index, self.palette

    def render(self) -> np.ndarray:
        """The current frame as an RGB array (H, W, 3)."""
        return rgb_from_indexed(*self.render_indexed())

    def close(self) -> None:
        """Release the kept scene (no window is ever opened)."""
        self._forget_background()
        super().close()
