"""View layouts: stated error bounds, kernels vs references, and the hard directions."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from engine import InvalidValueError
from engine.impostor.layout_reference import encode_latlong, encode_octahedral
from engine.impostor.layouts import (
    LatLongLayout,
    OctahedralLayout,
    angle_between,
    clamp_to_hemisphere,
    latlong_encode_one,
    layout_from_params,
)

LAYOUTS = [LatLongLayout(), LatLongLayout(16, 4), LatLongLayout(12, 2), OctahedralLayout(16), OctahedralLayout(7)]


def reference(layout, d, lod=None):
    if layout.kind == "latlong":
        return encode_latlong(layout, d, 1 if lod is None else layout.azimuth_step(lod))
    return encode_octahedral(layout, d)


def random_hemisphere(n, seed=0):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    d[:, 1] = np.abs(d[:, 1])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def hard_directions():
    phis = np.concatenate([np.linspace(0, 2 * np.pi, 257), [np.nextafter(2 * np.pi, 0), 1e-12, -1e-12]])
    horizon = np.stack([np.sin(phis), np.zeros_like(phis), np.cos(phis)], 1)
    near_pole = np.array([[0, 1, 0], [1e-9, 1, 0], [-1e-9, 1, 1e-9], [1e-9, 1, -1e-9], [0, 1, -1e-12]], float)
    diagonals = np.array([[1, 0.5, 1], [-1, 0.5, 1], [1, 0.5, -1], [-1, 0.5, -1], [1, 1, 0], [0, 1, 1], [0, 1, -1],
                          [-1, 1, 0], [1, 1e-12, 0], [0, 1e-12, -1]], float)
    return np.concatenate([horizon, near_pole, diagonals])


@pytest.mark.parametrize("layout", LAYOUTS, ids=repr)
def test_stated_error_bound_holds_on_dense_and_hard_directions(layout):
    bound = layout.max_error()
    d = np.concatenate([random_hemisphere(200_000), hard_directions()])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    err = angle_between(d, layout.decode(layout.encode(d)))
    assert err.max() <= bound
    assert err.max() > 0.8 * bound, "the stated bound should be tight, not just safe"


@pytest.mark.parametrize("layout", LAYOUTS, ids=repr)
def test_kernel_matches_numpy_reference(layout):
    d = np.concatenate([random_hemisphere(50_000, seed=3), hard_directions(),
                        [[0.3, -0.4, 0.2], [0, -1, 0], [0, 0, 0], [np.nan, 1, 0], [1e30, 1, 0]]])
    kernel, ref = layout.encode(d), reference(layout, d)
    differ = np.flatnonzero(kernel != ref)
    assert differ.size <= 2, "only ties on exact bin boundaries may differ"
    tie = clamp_to_hemisphere(d[differ])  # libm rounding on a boundary: both picks equally far
    np.testing.assert_allclose(angle_between(tie, layout.decode(kernel[differ])),
                               angle_between(tie, layout.decode(ref[differ])), atol=1e-9)


def test_latlong_lod_kernel_matches_reference_and_uses_only_its_group():
    layout = LatLongLayout()
    d = random_hemisphere(20_000, seed=5)
    groups = layout.groups()
    for lod in range(layout.lod_levels):
        idx = layout.encode(d, lod=lod)
        np.testing.assert_array_equal(idx, reference(layout, d, lod))
        assert groups[idx].max() <= lod
        assert np.unique(idx % layout.azimuths).size == 4 * 2**lod
    np.testing.assert_array_equal(layout.encode(d, lod=layout.lod_levels - 1), layout.encode(d))


def test_texture_groups_of_32_azimuths_follow_the_thesis():
    groups = LatLongLayout().groups()[:32]
    assert np.flatnonzero(groups == 0).tolist() == [0, 8, 16, 24]
    assert np.flatnonzero(groups == 1).tolist() == [4, 12, 20, 28]
    assert np.flatnonzero(groups == 2).tolist() == [2, 6, 10, 14, 18, 22, 26, 30]
    assert np.flatnonzero(groups == 3).tolist() == list(range(1, 32, 2))


@pytest.mark.parametrize("layout", LAYOUTS, ids=repr)
def test_decode_encode_round_trip_and_unit_directions(layout):
    idx = np.arange(layout.count)
    centres = layout.decode(idx)
    np.testing.assert_allclose(np.linalg.norm(centres, axis=1), 1.0)
    assert (centres[:, 1] >= 0).all()
    decoded = layout.encode(centres)
    if layout.kind == "latlong":  # the pole ring: all its samples are the same direction, azimuth 0 chosen
        pole = idx // layout.azimuths == layout.elevations - 1
        np.testing.assert_array_equal(decoded[~pole], idx[~pole])
        assert set(decoded[pole].tolist()) == {layout.count - layout.azimuths}
    else:
        np.testing.assert_array_equal(decoded, idx)


@pytest.mark.parametrize("layout", LAYOUTS, ids=repr)
def test_straight_down_is_stable_under_float_noise(layout):
    noise = np.random.default_rng(1).normal(scale=1e-9, size=(1000, 3))
    d = np.array([0.0, 1.0, 0.0]) + noise
    assert np.unique(layout.encode(d)).size == 1
    assert layout.encode([0.0, 1.0, 0.0])[0] == layout.encode(d)[0]


@pytest.mark.parametrize("layout", LAYOUTS, ids=repr)
def test_below_horizon_is_clamped_to_horizon(layout):
    below = random_hemisphere(5000, seed=9) * np.array([1.0, -1.0, 1.0])
    horizon = below * np.array([1.0, 0.0, 1.0])
    np.testing.assert_array_equal(layout.encode(below), layout.encode(horizon))
    front = layout.encode([0.0, 0.0, 1.0])[0]
    assert layout.encode([0.0, -1.0, 0.0])[0] == front


@pytest.mark.parametrize("layout", LAYOUTS, ids=repr)
def test_degenerate_directions_give_the_front_view(layout):
    front = layout.encode([0.0, 0.0, 1.0])[0]
    assert layout.encode([[0.0, 0.0, 0.0], [np.nan, 0.0, 1.0], [np.inf, 1.0, 0.0]]).tolist() == [front] * 3


def test_latlong_azimuth_wraps_at_zero_and_two_pi():
    layout = LatLongLayout()
    for phi in (0.0, 2 * np.pi, np.nextafter(2 * np.pi, 0), -1e-12, 1e-12):
        assert layout.encode([math.sin(phi), 0.0, math.cos(phi)])[0] == 0
    step = 2 * np.pi / layout.azimuths
    for k in range(layout.azimuths):  # exactly on the boundary between bins k and k+1
        phi = (k + 0.5) * step
        idx = layout.encode([math.sin(phi), 0.0, math.cos(phi)])[0]
        assert idx in (k, (k + 1) % layout.azimuths)


def test_octahedral_seams_and_horizon_stay_in_range_and_bound():
    layout = OctahedralLayout(8)
    t = np.linspace(-1, 1, 4001)
    seams = np.concatenate([
        np.stack([t, 1 - np.abs(t), np.zeros_like(t)], 1),  # z = 0 plane: the w = u seam
        np.stack([np.zeros_like(t), 1 - np.abs(t), t], 1),  # x = 0 plane: the w = -u seam
        np.stack([np.cos(np.pi * t), np.zeros_like(t), np.sin(np.pi * t)], 1),  # horizon: the square's edge
    ])
    seams /= np.linalg.norm(seams, axis=1, keepdims=True)
    idx = layout.encode(seams)
    assert ((idx >= 0) & (idx < layout.count)).all()
    assert angle_between(seams, layout.decode(idx)).max() <= layout.max_error()


def test_encode_is_callable_from_numba():
    @nb.njit
    def pick(d):
        return latlong_encode_one(d[0], d[1], d[2], 32, 8, 1)

    assert pick(np.array([0.0, 0.0, 1.0])) == 0
    assert pick(np.array([1.0, 0.0, 0.0])) == 8  # azimuth 90 degrees: +X


def test_params_round_trip_and_bad_layouts():
    for layout in LAYOUTS:
        assert layout_from_params(layout.params()) == layout
    with pytest.raises(InvalidValueError, match="azimuths"):
        LatLongLayout(0, 8)
    with pytest.raises(InvalidValueError, match="2 elevation"):
        LatLongLayout(32, 1)
    with pytest.raises(InvalidValueError, match="n must"):
        OctahedralLayout(-2)
    with pytest.raises(InvalidValueError, match="unknown view layout"):
        layout_from_params({"kind": "cube"})
    with pytest.raises(InvalidValueError, match="outside"):
        LatLongLayout().decode([256])
    with pytest.raises(InvalidValueError, match=r"shape \(n, 3\)"):
        LatLongLayout().encode(np.zeros((4, 2)))
