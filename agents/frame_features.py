"""Frames as features for a convolutional network (``agents.networks.ConvNet``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


class ImageFeatures:
    """A frame for a convolutional network: resized, optionally grey, scaled to [0, 1].

    The vector is the picture in (channel, row, column) order, flattened; ``shape`` gives the
    network the picture's shape back. Mnih et al. (2015) fed 84×84 grey frames.
    """

    def __init__(self, size: Sequence[int] = (84, 84), grey: bool = True) -> None:
        height, width = (int(v) for v in size)
        if height < 8 or width < 8:
            raise ValueError(f"image size must be at least 8×8 pixels, got {size}")
        self.height, self.width, self.grey = height, width, bool(grey)
        channels = 1 if self.grey else 3
        self.shape = (channels, height, width)
        self.n_features = channels * height * width
        self.constant_sum: float | None = None

    def __call__(self, state: Any) -> np.ndarray:
        from PIL import Image

        frame = np.asarray(state, dtype=np.uint8)
        if frame.ndim == 2:
            frame = frame[:, :, None]
        if frame.shape[2] == 1:
            frame = np.repeat(frame, 3, axis=2)
        image = Image.fromarray(np.ascontiguousarray(frame[:, :, :3]))
        image = image.convert("L" if self.grey else "RGB").resize(
            (self.width, self.height), Image.Resampling.BILINEAR
        )
        pixels = np.asarray(image, dtype=np.float64) / 255.0
        if self.grey:
            return pixels.reshape(-1)
        return pixels.transpose(2, 0, 1).reshape(-1)
