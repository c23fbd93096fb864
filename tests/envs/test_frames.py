"""Palette PNG encoding and planned-action overlays."""

from __future__ import annotations

import io
import zlib

import numpy as np
import pytest
from PIL import Image

from envs import ENVS, make_env
from envs.frames import (
    BAND_ROWS,
    FAINT_COLOR,
    LIT_COLOR,
    Bands,
    FrameEncoder,
    adler32_combine,
    draw_overlay,
    encode_indexed_png,
    encode_png,
    frame_with_overlay,
    rgb_from_indexed,
)
from envs.mountain_car import MountainCar
from envs.palette import Palette, color_keys, frame_buffer
from envs.study import Overlay

PALETTE = bytes([255, 255, 255, 0, 0, 0, 200, 30, 40])


def decode(png: bytes) -> Image.Image:
    image = Image.open(io.BytesIO(png))
    image.load()
    return image


def test_encode_indexed_png_round_trips_indices_and_palette():
    index = np.zeros((7, 11), dtype=np.uint8)
    index[2:5, 3:9] = 1
    index[6, 10] = 2
    image = decode(encode_indexed_png(index, PALETTE))
    assert image.mode == "P"
    assert image.size == (11, 7)
    np.testing.assert_array_equal(np.asarray(image), index)
    rgb = np.asarray(image.convert("RGB"))
    assert tuple(rgb[6, 10]) == (200, 30, 40)
    assert tuple(rgb[3, 4]) == (0, 0, 0)
    assert tuple(rgb[0, 0]) == (255, 255, 255)


def test_encode_indexed_png_rejects_bad_input():
    with pytest.raises(ValueError, match="2-D uint8"):
        encode_indexed_png(np.zeros((4, 4), dtype=np.int64), PALETTE)
    with pytest.raises(ValueError, match="RGB triples"):
        encode_indexed_png(np.zeros((4, 4), dtype=np.uint8), PALETTE[:-1])


def test_rgb_from_indexed_looks_up_the_palette():
    index = np.array([[0, 2], [1, 0]], dtype=np.uint8)
    rgb = rgb_from_indexed(index, PALETTE)
    assert rgb.shape == (2, 2, 3) and rgb.dtype == np.uint8
    assert tuple(rgb[0, 1]) == (200, 30, 40)
    assert tuple(rgb[1, 0]) == (0, 0, 0)


def test_encode_png_of_an_env_decodes_to_its_render():
    env = MountainCar(render_mode="rgb_array")
    env.reset(seed=3)
    for _ in range(20):
        env.step(2)
    png = encode_png(env)
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
    np.testing.assert_array_equal(np.asarray(decode(png).convert("RGB")), env.render())


def white(h: int = 100, w: int = 200) -> np.ndarray:
    return np.full((h, w, 3), 255, dtype=np.uint8)


def test_segments_light_only_the_planned_slot():
    frame = white()
    # Box 60 px wide centred at x=100: segments span 70-89, 90-109, 110-129.
    overlay = Overlay("segments", x=100, y=50, size=60, slots=("left", "none", "right"), lit=2)
    drawn = draw_overlay(frame, overlay)
    assert tuple(drawn[50, 120]) == LIT_COLOR
    assert tuple(drawn[50, 100]) == (255, 255, 255)
    assert tuple(drawn[50, 80]) == (255, 255, 255)
    # The unlit segments are outlined faintly; the input frame is untouched.
    assert tuple(drawn[50, 70]) == FAINT_COLOR
    assert (frame == 255).all()

    left = draw_overlay(frame, Overlay("segments", 100, 50, 60, ("left", "none", "right"), 0))
    assert tuple(left[50, 80]) == LIT_COLOR
    assert tuple(left[50, 120]) == (255, 255, 255)


def test_segments_with_nothing_planned_light_nothing():
    drawn = draw_overlay(white(), Overlay("segments", 100, 50, 60, ("a", "b", "c"), None))
    assert not (drawn == LIT_COLOR).all(axis=2).any()
    assert (drawn == FAINT_COLOR).all(axis=2).any()


def test_arrows_light_the_planned_direction():
    slots = ("up", "right", "down", "left")
    drawn = draw_overlay(white(), Overlay("arrows", x=100, y=50, size=20, slots=slots, lit=1))
    # Arrow centres lie 20 px from the anchor in each direction.
    assert tuple(drawn[50, 120]) == LIT_COLOR
    for y, x in ((30, 100), (70, 100), (50, 80)):
        assert tuple(drawn[y, x]) == (255, 255, 255)
    lit_cols = np.nonzero((drawn == LIT_COLOR).all(axis=2))[1]
    assert lit_cols.min() > 100

    up = draw_overlay(white(), Overlay("arrows", 100, 50, 20, slots, lit=0))
    lit_rows = np.nonzero((up == LIT_COLOR).all(axis=2))[0]
    assert tuple(up[30, 100]) == LIT_COLOR and lit_rows.max() < 50


def test_arrows_reject_unknown_directions():
    with pytest.raises(ValueError, match="sideways"):
        draw_overlay(white(), Overlay("arrows", 100, 50, 20, ("sideways",), 0))


def test_frame_with_overlay_draws_the_env_overlay_on_its_render():
    env = MountainCar(render_mode="rgb_array")
    env.reset(seed=0)
    frame = frame_with_overlay(env, 0)
    expected = draw_overlay(env.render(), env.planned_overlay(0))
    np.testing.assert_array_equal(frame, expected)
    assert (frame == LIT_COLOR).all(axis=2).any()


@pytest.mark.parametrize("name", list(ENVS))
def test_the_frame_encoder_compresses_only_changed_bands_and_decodes_to_each_frame(name):
    env, encoder = make_env(name), FrameEncoder()
    env.reset(seed=4)
    env.action_space.seed(4)
    bands = -(-env.render_indexed()[0].shape[0] // BAND_ROWS)
    frames = 60
    for k in range(frames):
        png = encoder(env)
        index, palette = env.render_indexed()
        image = decode(png)
        assert np.array_equal(np.asarray(image), index)
        assert image.getpalette()[: len(palette)] == list(palette)
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset(seed=k)
    # Most of a picture stays from one step to the next: most bands are reused.
    assert bands <= encoder.deflated < bands * frames / 2


def test_the_frame_encoder_starts_over_for_a_new_size_and_refuses_what_it_cannot_encode():
    encoder = FrameEncoder()
    small = np.arange(20 * 7, dtype=np.uint8).reshape(20, 7) % 3
    assert np.array_equal(np.asarray(decode(encoder.encode(small, PALETTE))), small)
    large = np.zeros((37, 9), dtype=np.uint8)
    large[36, 8] = 2  # the last, partial band
    assert np.array_equal(np.asarray(decode(encoder.encode(large, PALETTE))), large)
    large[0, 0] = 1
    assert np.array_equal(np.asarray(decode(encoder.encode(large, PALETTE))), large)
    with pytest.raises(ValueError, match="2-D uint8"):
        encoder.encode(large.astype(np.int16), PALETTE)
    with pytest.raises(ValueError, match="RGB triples"):
        encoder.encode(large, PALETTE[:-2])


def test_adler32_combine_equals_the_checksum_of_the_joined_bytes():
    rng = np.random.default_rng(0)
    for _ in range(50):
        a, b = rng.bytes(int(rng.integers(0, 3000))), rng.bytes(int(rng.integers(0, 90_000)))
        assert adler32_combine(zlib.adler32(a), zlib.adler32(b), len(b)) == zlib.adler32(a + b)


# -- the generic path: any env's render() ------------------------------------------------------


def gymnasium_env(env_id: str):
    """``gymnasium.make`` of ``"module:EnvId"`` (the module registers the env) rendering RGB."""
    import importlib

    import gymnasium as gym

    module, _, name = env_id.rpartition(":")
    if module:
        gym.register_envs(importlib.import_module(module))
    return gym.make(name, render_mode="rgb_array")


@pytest.mark.parametrize(
    ("env_id", "mode"),
    [
        ("minigrid:MiniGrid-DoorKey-5x5-v0", "P"),
        ("ale_py:ALE/Pong-v5", "P"),
        ("CartPole-v1", "P"),
        ("MountainCarContinuous-v0", None),  # 261 colours: RGB once they have all appeared
    ],
)
def test_the_generic_path_decodes_to_exactly_the_rendered_pixels(env_id, mode):
    env, encoder = gymnasium_env(env_id), FrameEncoder()
    seed = int(np.random.default_rng().integers(1000))
    print("seed", seed)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    modes = set()
    for _ in range(25):
        png = encoder(env)
        image = decode(png)
        modes.add(image.mode)
        np.testing.assert_array_equal(np.asarray(image.convert("RGB")), env.render())
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    if mode is not None:
        assert modes == {mode}
    env.close()


def test_the_generic_path_grows_its_palette_then_goes_over_to_rgb_when_colours_pass_256():
    encoder = FrameEncoder(band_rows=4)
    frame = np.zeros((12, 30, 3), dtype=np.uint8)
    frame[:, :, 2] = 200
    first = decode(encoder.encode_rgb(frame))
    assert first.mode == "P" and len(encoder.palette) == 1
    # A new colour in one band: the palette grows, and the bands kept from before still decode.
    frame[9, 3] = (0, 0, 0)  # black: the colour whose key is 0
    second = decode(encoder.encode_rgb(frame))
    assert second.mode == "P" and len(encoder.palette) == 2
    np.testing.assert_array_equal(np.asarray(second.convert("RGB")), frame)
    # 300 colours: an RGB PNG, from then on, however few colours the next frames have.
    rng = np.random.default_rng(7)
    many = rng.integers(0, 256, size=(12, 30, 3), dtype=np.uint8)
    third = decode(encoder.encode_rgb(many))
    assert third.mode == "RGB" and encoder.palette is None
    np.testing.assert_array_equal(np.asarray(third), many)
    fourth = decode(encoder.encode_rgb(frame))
    assert fourth.mode == "RGB"
    np.testing.assert_array_equal(np.asarray(fourth), frame)


def test_the_palette_never_gives_a_colour_it_does_not_hold_an_index():
    palette = Palette()
    pixels, frame = frame_buffer(64, 64)
    rng = np.random.default_rng(3)
    frame[:] = rng.integers(0, 256, size=(64, 64, 3), dtype=np.uint8)
    keys = color_keys(pixels, 64, range(0, 64)).ravel()
    held = keys[:200]
    assert palette.add(held)
    np.testing.assert_array_equal(
        np.asarray(palette.keys, dtype=np.uint32)[palette.indices(held)], held
    )
    for k in range(200, keys.size):  # every other colour, one at a time, is reported
        if keys[k] not in held:
            assert palette.indices(keys[k : k + 1]) is None
    assert not palette.add(keys)  # 4096 colours do not fit; the palette is left as it was
    assert len(palette) == len(np.unique(held))


def test_a_band_from_the_shared_compressor_equals_one_from_a_fresh_one():
    rng = np.random.default_rng()
    for strategy in (zlib.Z_RLE, zlib.Z_DEFAULT_STRATEGY):
        bands = Bands()
        raw = rng.integers(0, 4, size=(64, 200), dtype=np.uint8).repeat(3, axis=1)
        bands.idat(raw, range(4), strategy)
        for band in range(4):
            rows = raw[band * BAND_ROWS : (band + 1) * BAND_ROWS].tobytes()
            fresh = zlib.compressobj(1, zlib.DEFLATED, -15, 8, strategy)
            assert bands._blocks[band] == fresh.compress(rows) + fresh.flush(zlib.Z_FULL_FLUSH)


def test_the_generic_path_takes_strided_frames_and_refuses_what_is_not_rgb():
    encoder = FrameEncoder()
    frame = np.random.default_rng(1).integers(0, 4, size=(40, 30, 3), dtype=np.uint8) * 60
    transposed = frame.transpose(1, 0, 2)  # as pygame's surfaces come out
    np.testing.assert_array_equal(
        np.asarray(decode(encoder.encode_rgb(transposed)).convert("RGB")), transposed
    )
    with pytest.raises(ValueError, match="H×W×3 uint8"):
        encoder.encode_rgb(frame[..., :2])
    with pytest.raises(ValueError, match="H×W×3 uint8"):
        encoder.encode_rgb(frame.astype(np.float32))
