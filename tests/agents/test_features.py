"""Feature representations: one-hot indices, RBF values and tile coding, computed by hand."""

import pickle

import numpy as np
import pytest
from gymnasium import spaces

from agents.features import (
    Concat,
    Identity,
    Normalised,
    OneHot,
    Product,
    RBFGrid,
    Select,
    TileCoding,
    features_from_config,
)


def test_onehot_flattens_multidiscrete_row_major():
    features = OneHot([3, 4])
    phi = features(np.array([2, 1]))
    assert features.n_features == 12
    assert phi.dtype == np.float64 and phi.shape == (12,)
    assert np.flatnonzero(phi).tolist() == [2 * 4 + 1]
    assert phi.sum() == 1.0


def test_onehot_of_a_discrete_state():
    features = OneHot(5)
    assert np.flatnonzero(features(3)).tolist() == [3]
    with pytest.raises(ValueError, match="outside"):
        features(5)


def test_rbf_at_a_centre_and_midway():
    # Centres x in 0, 1, 2, 3, 4 and y in 0, 1, 2: spacing and default width 1 in both.
    features = RBFGrid([0, 0], [4, 2], [5, 3])
    assert features.n_features == 15
    at_centre = features([1.0, 2.0]).reshape(5, 3)
    assert at_centre[1, 2] == pytest.approx(1.0)
    assert at_centre[2, 2] == pytest.approx(np.exp(-0.5))  # one width away
    assert at_centre[2, 1] == pytest.approx(np.exp(-1.0))  # one width in each dimension
    midway = features([1.5, 2.0]).reshape(5, 3)
    assert midway[1, 2] == pytest.approx(np.exp(-1 / 8))
    assert midway[2, 2] == pytest.approx(np.exp(-1 / 8))
    assert midway[1, 1] == pytest.approx(np.exp(-0.5 * (0.25 + 1.0)))


def test_rbf_width_and_normalise():
    features = RBFGrid([0], [2], [3], width=2.0, normalise=True)
    raw = np.exp(-0.5 * (np.array([0.0, 1.0, 2.0]) - 0.5) ** 2 / 4.0)
    assert features([0.5]) == pytest.approx(raw / raw.sum())
    assert features.constant_sum == 1.0


def test_tile_coding_has_exactly_one_active_tile_per_tiling():
    features = TileCoding([0, 0], [1, 1], n_tilings=8, tiles_per_dim=[4, 4])
    assert features.n_features == 8 * 5 * 5
    rng = np.random.default_rng(0)
    for state in [*rng.uniform(-0.5, 1.5, size=(50, 2)), [0, 0], [1, 1]]:
        phi = features(state)
        assert phi.shape == (200,)
        assert phi.sum() == 8 and set(np.unique(phi)) <= {0.0, 1.0}
        assert np.array_equal(np.flatnonzero(phi), np.sort(features.active(state)))
        # One tile in each tiling's block of 25.
        assert sorted(features.active(state) // 25) == list(range(8))


def test_tile_coding_asymmetric_offsets():
    features = TileCoding([0, 0], [1, 1], n_tilings=8, tiles_per_dim=4)
    # Tiling j is displaced by j * (1, 3) / 8 tile widths, modulo one tile.
    expected = [[j / 8, (3 * j % 8) / 8] for j in range(8)]
    assert features.offsets == pytest.approx(np.array(expected))
    # x a 1/16 tile below the first boundary: only the undisplaced tiling 0 keeps it in tile 0;
    # y = 0 is in row 0 of every tiling. Tile (cx, cy) of tiling j has index j * 25 + 5 cx + cy.
    active = features.active([0.25 - 1 / 64, 0.0])
    assert active.tolist() == [0] + [j * 25 + 5 for j in range(1, 8)]


def test_tile_coding_uniform_offsets():
    features = TileCoding([0, 0], [1, 1], n_tilings=4, tiles_per_dim=2, offsets="uniform")
    assert features.offsets == pytest.approx(np.array([[j / 4, j / 4] for j in range(4)]))


def test_nearby_states_share_most_tiles():
    features = TileCoding([0, 0], [1, 1], n_tilings=8, tiles_per_dim=4)
    # x moves from 1.2 to 1.28 tile widths; only tiling 6 (displaced 0.75) has its boundary at 2
    # in between: 1.2 + 0.75 < 2 <= 1.28 + 0.75.
    a = features.active([0.30, 0.6])
    b = features.active([0.32, 0.6])
    assert np.flatnonzero(a != b).tolist() == [6]


def test_tile_coding_clamps_states_outside_the_box():
    features = TileCoding([0, 0], [1, 1], n_tilings=8, tiles_per_dim=4)
    assert np.array_equal(features.active([-3.0, 0.5]), features.active([0.0, 0.5]))
    assert np.array_equal(features.active([0.5, 9.0]), features.active([0.5, 1.0]))


def test_identity_normalised_select_product_concat():
    assert Identity(2)(np.array([3, -1])).tolist() == [3.0, -1.0]
    assert Normalised([0, -2], [4, 2])([0, 1]).tolist() == [-1.0, 0.5]
    onehot = Select([2], OneHot(2))
    rbf = Select([0, 1], RBFGrid([0, 0], [1, 1], [2, 2]))
    state = np.array([0, 1, 1])
    product = Product(rbf, onehot)
    assert product.n_features == 8
    assert product(state) == pytest.approx(np.outer(rbf(state), [0.0, 1.0]).ravel())
    both = Concat(rbf, onehot)
    assert both.n_features == 6
    assert both(state) == pytest.approx(np.concatenate([rbf(state), [0.0, 1.0]]))


def test_config_builds_taxi_product_over_multidiscrete():
    space = spaces.MultiDiscrete([5, 6, 2, 2, 2])
    cfg = {
        "kind": "product",
        "parts": [{"kind": "rbf", "dims": [0, 1]}, {"kind": "onehot", "dims": [2, 3, 4]}],
    }
    features = features_from_config(cfg, space)
    # One RBF per cell (bounds 0..nvec-1) times one indicator per passenger combination.
    assert features.n_features == 30 * 8
    phi = features(np.array([2, 3, 1, 0, 1])).reshape(30, 8)
    assert phi[2 * 6 + 3, 0b101] == pytest.approx(1.0)
    assert phi[:, [0, 1, 2, 3, 4, 6, 7]].max() == 0.0


def test_config_builds_mountain_car_tiles_from_box_bounds():
    space = spaces.Box(np.array([-1.2, -0.07]), np.array([0.6, 0.07]), dtype=np.float64)
    features = features_from_config({"kind": "tiles", "tilings": 8, "tiles": [8, 8]}, space)
    assert features.n_features == 8 * 9 * 9
    assert features.tile_width == pytest.approx([1.8 / 8, 0.14 / 8])
    assert features(np.array([-0.5, 0.0])).sum() == 8


def test_config_errors_name_the_key_and_the_choices():
    space = spaces.MultiDiscrete([5, 5])
    with pytest.raises(ValueError, match="'centers'.*allowed keys: centres"):
        features_from_config({"kind": "rbf", "centers": [5, 5]}, space)
    with pytest.raises(ValueError, match="'fourier'.*onehot, rbf, tiles"):
        features_from_config({"kind": "fourier"}, space)
    with pytest.raises(ValueError, match="needs the keys: tiles, tilings"):
        features_from_config({"kind": "tiles"}, space)
    box = spaces.Box(-1.0, 1.0, shape=(2,))
    with pytest.raises(ValueError, match="onehot"):
        features_from_config({"kind": "onehot"}, box)
    with pytest.raises(ValueError, match="centres"):
        features_from_config({"kind": "rbf"}, box)


def test_features_pickle():
    features = TileCoding([0, 0], [1, 1], 8, 4)
    again = pickle.loads(pickle.dumps(features))
    assert np.array_equal(again([0.3, 0.7]), features([0.3, 0.7]))
