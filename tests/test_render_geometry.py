"""The renderer's geometry: the analytic torus, its fibre frame, the camera, and topology maps."""

from __future__ import annotations

import numpy as np
import pytest

from fibertab.figures.bumpmap import MapFileError, fibrous_map, load_map, sample_map
from fibertab.errors import ParameterError
from fibertab.figures.torus import Camera, Torus

# --- geometry ---------------------------------------------------------------------------------


def _torus_sdf(p: np.ndarray, torus: Torus) -> np.ndarray:
    q = np.stack([np.hypot(p[..., 0], p[..., 1]) - torus.R, p[..., 2]], axis=-1)
    return np.linalg.norm(q, axis=-1) - torus.r


def test_ray_hits_match_an_independent_sphere_tracer(rng):
    # the analytic quartic against marching the signed distance (which never oversteps a surface)
    torus = Torus()
    n = 4000
    target = rng.uniform(-3.0, 3.0, (n, 3)) * [1.0, 1.0, 0.5]
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = target - 8.0 * d
    t, hit = torus.intersect(o, d)
    march = np.zeros(n)
    for _ in range(400):
        march += np.maximum(_torus_sdf(o + march[:, None] * d, torus), 0.0)
    traced = _torus_sdf(o + march[:, None] * d, torus) < 1e-6
    clear = np.abs(_torus_sdf(o + np.minimum(march, 16.0)[:, None] * d, torus)) > 1e-3  # clear misses only
    assert hit.sum() > n // 5
    assert np.all(hit[traced])
    assert not np.any(hit[~traced & clear])
    both = hit & traced
    np.testing.assert_allclose(t[both], march[both], atol=1e-4)  # the tracer crawls along grazing rays
    assert np.abs(_torus_sdf(o[hit] + t[hit, None] * d[hit], torus)).max() < 1e-9


def test_fibres_are_wound_around_the_tube(rng):
    torus = Torus()
    u, v = rng.uniform(-np.pi, np.pi, (2, 500))
    N, T = torus.normal(u, v), torus.fibre_tangent(u, v)
    h = 1e-6
    dp_dv = (torus.point(u, v + h) - torus.point(u, v - h)) / (2 * h)
    np.testing.assert_allclose(T, dp_dv / np.linalg.norm(dp_dv, axis=-1, keepdims=True), atol=1e-8)
    np.testing.assert_allclose(np.sum(N * T, axis=-1), 0.0, atol=1e-12)
    # T lies in the plane through the torus' axis: no component around the ring
    around = np.stack([-np.sin(u), np.cos(u), np.zeros_like(u)], axis=-1)
    np.testing.assert_allclose(np.sum(T * around, axis=-1), 0.0, atol=1e-12)
    uu, vv = torus.angles(torus.point(u, v))
    np.testing.assert_allclose(np.cos(uu - u), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.cos(vv - v), 1.0, atol=1e-12)


def test_camera_frames_the_whole_torus():
    hits = Camera(96, 80, elevation=55.0, samples=1).cast(Torus())
    covered = hits.mask[..., 0]
    assert covered.mean() > 0.4
    assert not covered[0].any() and not covered[-1].any() and not covered[:, 0].any() and not covered[:, -1].any()
    assert covered[1:-1].any(axis=1).sum() > 0.8 * 78  # it fills the height, less the margin
    # the hole: the centre pixel sees through the torus
    assert not covered[40, 48]
    # the visible side faces the viewer
    assert np.all(hits.normal @ Camera(96, 80, 55.0, 1).view > -1e-6)


def test_camera_refuses_bad_sizes():
    with pytest.raises(ParameterError):
        Camera(4, 4)
    with pytest.raises(ParameterError):
        Camera(64, 64, elevation=0.0)


# --- the topology map -------------------------------------------------------------------------


def test_builtin_map_is_deterministic_tileable_and_fibrous():
    a, b, c = fibrous_map(7), fibrous_map(7), fibrous_map(8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).mean() > 0.05
    assert a.min() == 0.0 and a.max() == 1.0
    across = np.abs(np.diff(a, axis=1)).mean()  # between neighbouring columns: across the fibres
    along = np.abs(np.diff(a, axis=0)).mean()
    assert across > 3.0 * along
    # it tiles: the wrap-around seam is no rougher than the map's inside
    assert np.abs(a[:, 0] - a[:, -1]).mean() < 1.5 * across
    assert np.abs(a[0] - a[-1]).mean() < 1.5 * along


def test_sample_map_interpolates_and_wraps():
    tex = np.arange(12.0).reshape(3, 4) / 11.0
    s = (np.arange(4) + 0.5) / 4
    t = (np.arange(3) + 0.5) / 3
    S, T = np.meshgrid(s, t)
    np.testing.assert_allclose(sample_map(tex, S, T), tex)
    np.testing.assert_allclose(sample_map(tex, S + 3.0, T - 2.0), tex)
    # halfway between the last and the first column
    np.testing.assert_allclose(sample_map(tex, 1.0, t[0]), 0.5 * (tex[0, 0] + tex[0, -1]))


def test_load_map_reads_8_and_16_bit_and_colour_images(tmp_path):
    from PIL import Image

    grey = np.array([[0, 128], [255, 64]], dtype=np.uint8)
    Image.fromarray(grey, "L").save(tmp_path / "g8.png")
    np.testing.assert_allclose(load_map(tmp_path / "g8.png"), grey / 255.0)
    deep = np.array([[0, 65535], [32768, 1000]], dtype=np.uint16)
    Image.fromarray(deep).save(tmp_path / "g16.png")
    np.testing.assert_allclose(load_map(tmp_path / "g16.png"), deep / 65535.0)
    rgb = np.zeros((2, 2, 3), dtype=np.uint8)
    rgb[0, 0] = (255, 255, 255)
    Image.fromarray(rgb, "RGB").save(tmp_path / "c.png")
    m = load_map(tmp_path / "c.png")
    assert m[0, 0] == 1.0 and m[1, 1] == 0.0
    (tmp_path / "bad.png").write_text("not an image")
    with pytest.raises(MapFileError, match="not an image"):
        load_map(tmp_path / "bad.png")
    with pytest.raises(MapFileError, match="does not exist"):
        load_map(tmp_path / "missing.png")


def test_topology_texels_outside_the_unit_interval_are_refused(tmp_path):
    """FORMAT.md §9's one rule in the renderer: a floating-point map image with a texel outside
    [0, 1] or NaN is refused with the loaders' message (it was clipped), and so is such a map
    given to the scene as an array."""
    from PIL import Image

    from fibertab.errors import ParameterError
    from fibertab.figures import render as rd

    message = r"topology-map texels b must lie in \[0, 1\] \(MODEL.md §6.1\); got "
    for bad in (1.5, -0.25, np.nan):
        img = np.array([[0.0, 0.5], [bad, 1.0]], dtype=np.float32)
        Image.fromarray(img, "F").save(tmp_path / "f.tiff")
        with pytest.raises(MapFileError, match="the map image .*: " + message):
            load_map(tmp_path / "f.tiff")
        with pytest.raises(ParameterError, match=message):
            rd.Scene(rd.Settings(width=8, height=8, samples=1), topology_map=np.tile(img, (2, 2)))
    good = np.array([[0.0, 0.25], [0.75, 1.0]], dtype=np.float32)
    Image.fromarray(good, "F").save(tmp_path / "g.tiff")
    np.testing.assert_array_equal(load_map(tmp_path / "g.tiff"), good)
