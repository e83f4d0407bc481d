"""The torus' mathematical topology (MODEL.md §6.2, §12 A5) and the topology-map rule (§6.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fibertab.errors import ParameterError
from fibertab.topology import (
    SQRT3, TORUS_RADIUS_RATIO, climb, effective_height, height_from_compression, height_from_shading,
    torus_compression, torus_height,
)

V = np.linspace(0.0, np.pi, 20001)  # outer equator → inner equator


def test_outer_circumference_is_four_times_the_inner():
    R = TORUS_RADIUS_RATIO
    assert (R + 1.0) / (R - 1.0) == pytest.approx(4.0, rel=1e-15)
    assert torus_compression(0.0) == pytest.approx(1.0)
    assert torus_compression(np.pi) == pytest.approx(0.25)


def test_flat_on_the_outer_equator_and_symmetric_about_it():
    for mapping in ("geometric", "linear"):
        assert torus_height(0.0, mapping) == 0.0
        v = np.linspace(-np.pi, np.pi, 721)
        np.testing.assert_allclose(torus_height(v, mapping), torus_height(-v, mapping), atol=1e-12)


@pytest.mark.parametrize("mapping", ["geometric", "linear"])
def test_fibres_climb_twice_towards_the_inner_equator(mapping):
    H = torus_height(V, mapping)
    assert H.min() >= 0.0 and H.max() <= SQRT3 + 1e-12
    steps = np.diff(H)
    resets = np.flatnonzero(steps < -1.0)  # √3 → 0: a climb is complete, the next one starts
    assert resets.size == 1
    # between the resets the height only grows: two climbs, each from flat (0) to stacked (√3)
    assert np.all(steps[: resets[0]] >= -1e-12) and np.all(steps[resets[0] + 1:] >= -1e-12)
    assert H[resets[0]] == pytest.approx(SQRT3, abs=2e-2) and H[resets[0] + 1] < 0.1
    assert H[-1] == pytest.approx(SQRT3)
    # the first climb completes where half the outer width is left per fibre
    assert torus_compression(V[resets[0]]) == pytest.approx(0.5, abs=1e-3)


def test_geometric_rule_tracks_the_width_left_per_fibre():
    # cos β = 2^k c: the fibre width 2 cos β, doubled per climb, is the width 2c left per fibre
    c = torus_compression(V)
    k, s = climb(c)
    cos_beta = np.cos(np.arcsin(height_from_compression(c) / 2.0))
    np.testing.assert_allclose(cos_beta, np.exp2(k) * c, atol=1e-9)
    assert set(np.unique(k)) == {0, 1}
    assert s.min() == 0.0 and s.max() == pytest.approx(1.0)


def test_linear_and_geometric_agree_only_where_a_climb_starts_or_ends():
    c = np.array([1.0, 0.5 + 1e-12, 0.5, 0.25])  # flat, stacked, flat again, stacked
    np.testing.assert_allclose(height_from_shading(climb(c)[1]), height_from_compression(c), atol=1e-5)
    np.testing.assert_allclose(height_from_compression(c), [0.0, SQRT3, 0.0, SQRT3], atol=1e-5)
    geo, lin = torus_height(V), torus_height(V, "linear")
    s = climb(torus_compression(V))[1]
    middle = (s > 0.05) & (s < 0.95)
    assert np.all(np.abs(geo - lin)[middle] > 1e-3)
    # in the middle of a climb (s = ½): cos β = 2^−½ (β = 45°) against β = 30°
    half = np.argmin(np.abs(s[: V.size // 2] - 0.5))
    assert geo[half] == pytest.approx(2 * math.sin(math.radians(45)), abs=1e-3)
    assert lin[half] == pytest.approx(height_from_shading(0.5), abs=1e-3)


def test_topology_map_offsets_clamp_and_do_not_wrap():
    assert effective_height(0.0, 0.0) == 0.0  # 0 − 0.25 clamps to 0, not √3 − 0.25
    assert effective_height(SQRT3, 1.0) == pytest.approx(SQRT3)
    assert effective_height(1.0, 0.5) == pytest.approx(1.0)
    np.testing.assert_allclose(effective_height(1.0, np.array([0.0, 1.0])), [0.75, 1.25])


def test_bad_inputs_are_refused():
    with pytest.raises(ParameterError, match="geometric, linear"):
        torus_height(0.0, "cubic")
    with pytest.raises(ParameterError):
        climb(np.array([0.0]))
    with pytest.raises(ParameterError):
        torus_compression(0.0, ratio=1.0)
