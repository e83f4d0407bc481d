"""The torus renderer: what the four rows and two columns show, table against direct shading, files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fibertab import get_model
from fibertab.figures import figure as fig
from fibertab.figures import render as rd
from fibertab.io import image
from fibertab.topology import TORUS_RADIUS_RATIO
from fibertab.errors import FibertabError, ParameterError
from fibertab.frame import angles, direction
from fibertab.loaders.table import from_tabulated
from fibertab.topology import SQRT3

# --- renders ----------------------------------------------------------------------------------

RESOLUTION = 16


@pytest.fixture(scope="module")
def tables(runtime):
    tabs = rd.export_tables(20.0, resolution=RESOLUTION, heights=9, runtime=runtime)
    return {m: from_tabulated(t) for m, t in tabs.items()}


@pytest.fixture(scope="module")
def scene():
    return rd.Scene(rd.Settings(width=128, height=104, samples=1))


@pytest.fixture(scope="module")
def result(scene, tables):
    return rd.render(scene, {m: rd.TableShader(t) for m, t in tables.items()})


def _pixels(scene, values):
    """Per-hit values as an image (samples = 1)."""
    return scene.hits.scatter(values, np.nan)[..., 0]


def _interior(mask, steps=2):
    m = mask.copy()
    for _ in range(steps):
        m[1:-1, 1:-1] &= m[:-2, 1:-1] & m[2:, 1:-1] & m[1:-1, :-2] & m[1:-1, 2:]
        m[0], m[-1], m[:, 0], m[:, -1] = False, False, False, False
    return m


def _box3(img):
    p = np.pad(img, ((1, 1), (1, 1), (0, 0)), mode="edge")
    return sum(p[i:i + img.shape[0], k:k + img.shape[1]] for i in range(3) for k in range(3)) / 9.0


def test_the_grid_has_four_rows_and_a_column_per_light(result):
    assert [r.key for r in result.rows] == ["banks1994", "poulin1990", "hast2006", "hast2006+map"]
    assert result.image.shape == (4, 2, 104, 128, 3)
    assert np.all(np.isfinite(result.image)) and result.image.min() >= 0.0
    for i in range(4):  # every panel shows a lit torus
        for j in range(2):
            assert result.image[i, j].max() > 3 * result.image[i, j].mean() > 0.0


def test_poulin_fournier_and_varying_topology_agree_on_the_outer_equator(scene, result):
    covered = scene.hits.mask[..., 0]
    v = np.abs(_pixels(scene, scene.hits.v))
    H = _pixels(scene, scene.height_math)
    outer = covered & (v < np.radians(4.0))
    inner = covered & (v > np.radians(125.0)) & (H > 0.5)  # climbing, away from the flat restart
    assert outer.sum() > 50 and inner.sum() > 50
    for j in range(2):
        diff = np.abs(result.panel("hast2006", j) - result.panel("poulin1990", j)).max(axis=-1)
        peak = result.panel("poulin1990", j).max()
        assert diff[outer].max() < 0.02 * peak
        assert diff[inner].mean() > 20.0 * diff[outer].mean()
        assert diff[inner].max() > 0.1 * peak


def test_topology_map_adds_texture_not_a_shift(scene, result):
    inside = _interior(scene.hits.mask[..., 0])
    for j in range(2):
        plain, mapped = result.panel("hast2006", j), result.panel("hast2006+map", j)
        texture = lambda img: np.abs(img - _box3(img)).mean(axis=-1)[inside].mean()  # noqa: E731
        assert texture(mapped) > 1.4 * texture(plain)
        delta = (mapped - plain).mean(axis=-1)[inside]
        assert np.abs(delta).mean() > 0.01 * plain.mean(axis=-1)[inside].mean()  # the map shows
        assert abs(delta.mean()) < 0.1 * np.abs(delta).mean()  # ... with both signs: no shift
    # on its own H: the map's offsets are ±0.25 at most, clamped to [0, √3]
    dH = scene.height_map - scene.height_math
    assert np.abs(dH).max() <= 0.25 + 1e-12 and scene.height_map.min() >= 0.0 and scene.height_map.max() <= SQRT3
    assert dH.min() < -0.2 and dH.max() > 0.2


def test_the_two_lights_give_different_pictures(result):
    for i in range(4):
        a, b = result.image[i, 0], result.image[i, 1]
        assert np.abs(a - b).mean() > 0.2 * 0.5 * (a.mean() + b.mean())


def test_banks_highlight_lies_on_the_reflection_cone(scene, result):
    # Banks' specular is max(0, cos(θ_L + θ_V))^n: its brightest pixels have θ_V ≈ −θ_L
    for j in range(2):
        tl, _ = angles(scene.light(j))
        tv, _ = angles(scene.view)
        lum = result.panel("banks1994", j).sum(axis=-1)
        index = scene.hits.scatter(np.arange(scene.hits.count), -1)[..., 0].astype(int)
        idx = index[(lum > 0.9 * lum.max()) & (index >= 0)]
        assert idx.size > 10
        assert np.abs(tl[idx] + tv[idx]).max() < np.radians(12.0)


def test_table_and_direct_renders_agree_within_the_tables_interpolation_error(scene, result, tables, runtime):
    direct = rd.render(scene, {m: rd.DirectShader.like(rd.TableShader(t), "opencl", runtime)
                               for m, t in tables.items()})
    bound = rd.error_bound(result, tables)
    covered = scene.hits.mask.any(axis=-1)
    delta = np.abs(result.image - direct.image)[:, :, covered]
    assert np.all(delta <= bound[:, :, covered] + 1e-5)
    assert np.all(delta.max(axis=(1, 2, 3)) > 1e-4)  # they are not the same render
    for d in rd.compare(result, direct):  # on average far below the local worst case
        assert d.rms < 0.5 * np.sqrt(np.mean(bound[[r.key for r in result.rows].index(d.row)][:, covered] ** 2))
    # the bound is not vacuous: every row breaks it with a slightly different model (the Blinn
    # lobe instead of Phong's; Banks with his excess-brightness compensation ρ_L²)
    changed = {"banks1994": {"compensation": 2.0}, "poulin1990": {"lobe": "blinn"}, "hast2006": {"lobe": "blinn"}}
    other = {m: rd.DirectShader(m, get_model(m).params_type(**changed[m]), "opencl", runtime) for m in tables}
    wrong = rd.render(scene, other)
    over = np.abs(result.image - wrong.image)[:, :, covered] > bound[:, :, covered] + 1e-5
    assert over.any(axis=(1, 2, 3)).all()


@pytest.mark.slow
def test_finer_tables_agree_better_with_the_numpy_reference(runtime):
    small = rd.Scene(rd.Settings(width=48, height=40, samples=1, lights=rd.DEFAULT_LIGHTS[:1]))
    rows = rd.ROWS[1:3]
    ref = rd.render(small, {m: rd.DirectShader(m, get_model(m).params_type(), "numpy")
                            for m in ("poulin1990", "hast2006")}, rows)
    errors = []
    for res in (12, 24):
        tabs = rd.export_tables(20.0, resolution=res, heights=9, models=("poulin1990", "hast2006"), runtime=runtime)
        tbl = {m: from_tabulated(t) for m, t in tabs.items()}
        out = rd.render(small, {m: rd.TableShader(t) for m, t in tbl.items()}, rows)
        bound = rd.error_bound(out, tbl)
        covered = small.hits.mask.any(axis=-1)
        assert np.all(np.abs(out.image - ref.image)[:, :, covered] <= bound[:, :, covered] + 1e-5)
        errors.append(max(d.rms for d in rd.compare(out, ref)))
    assert errors[1] < 0.6 * errors[0]


def test_topology_mapping_changes_only_the_varying_topology_rows(tables):
    shaders = {m: rd.TableShader(t) for m, t in tables.items()}
    geo = rd.render(rd.Scene(rd.Settings(width=48, height=40, samples=1)), shaders)
    lin = rd.render(rd.Scene(rd.Settings(width=48, height=40, samples=1, topology="linear")), shaders)
    np.testing.assert_array_equal(geo.image[:2], lin.image[:2])
    assert np.abs(geo.image[2] - lin.image[2]).max() > 0.01


def test_renders_are_deterministic(tables):
    shaders = {m: rd.TableShader(t) for m, t in tables.items()}
    a = rd.render(rd.Scene(rd.Settings(width=40, height=32)), shaders)
    b = rd.render(rd.Scene(rd.Settings(width=40, height=32)), shaders)
    np.testing.assert_array_equal(a.image, b.image)


def test_settings_refuse_bad_values():
    with pytest.raises(ParameterError, match="light 2"):
        rd.Settings(lights=((0, 0, 1), (0, 0, 0)))
    with pytest.raises(ParameterError, match="diffuse"):
        rd.Settings(diffuse=(1.0, -1.0, 0.0))
    with pytest.raises(ParameterError, match="geometric, linear"):
        rd.Settings(topology="other")
    with pytest.raises(ParameterError, match="map_repeat"):
        rd.Settings(map_repeat=(0, 1))


def test_check_tables_refuses_what_the_figure_cannot_use(runtime):
    from fibertab.tabulate import make_spec, tabulate

    flat = from_tabulated(tabulate(make_spec("hast2006", theta_l=4, phi_l=4, theta_v=4, phi_e=4, height=0.5), runtime))
    with pytest.raises(ParameterError, match="4-D hast2006"):
        rd.check_tables([flat])
    pf = from_tabulated(tabulate(make_spec("poulin1990", theta_l=4, phi_l=4, theta_v=4, phi_e=4), runtime))
    with pytest.raises(ParameterError, match="two tables of model poulin1990"):
        rd.check_tables([pf, pf])


def test_brdf_tables_shade_like_intensity_tables(runtime):
    # a BRDF table stores f = I / (N·L): the shader multiplies N·L back (exact at the table's nodes)
    from fibertab.tabulate import make_spec, tabulate

    # uniform sampling: the adapted θ axes of intensity and BRDF tables differ (fibertab.tabulate.make_spec)
    shaders = {q: rd.TableShader(from_tabulated(tabulate(make_spec("poulin1990", theta_l=6, phi_l=6, theta_v=6,
                                                                   phi_e=6, quantity=q, sampling="uniform"),
                                                         runtime)))
               for q in ("intensity", "brdf")}
    ax = shaders["brdf"].table.axes
    grids = np.meshgrid(*(a.samples for a in ax), indexing="ij")
    light, view = direction(grids[0], grids[1]), direction(grids[2], grids[3])
    np.testing.assert_allclose(shaders["brdf"](light, view, None), shaders["intensity"](light, view, None),
                               rtol=1e-5, atol=1e-7)


# --- files ------------------------------------------------------------------------------------


def test_exr_holds_the_linear_grid(result, tmp_path):
    import OpenEXR

    grid = result.grid()
    path = image.write_exr(tmp_path / "grid.exr", grid, attributes=rd.exr_attributes(result, {"x": "y"}))
    f = OpenEXR.File(str(path), separate_channels=True)
    ch = f.channels()
    assert sorted(ch) == ["B", "G", "R"]
    for k, c in enumerate("RGB"):
        np.testing.assert_array_equal(ch[c].pixels, grid[..., k].astype(np.float32))
    doc = json.loads(f.header()["fibertab:render"])
    assert doc["layout"]["rows"] == [r.key for r in result.rows]
    assert doc["layout"]["panel"] == [128, 104]
    # a second, independent reader agrees
    oiio = pytest.importorskip("OpenImageIO")
    img = oiio.ImageInput.open(str(path))
    pixels = img.read_image("float")
    img.close()
    np.testing.assert_array_equal(pixels, grid.astype(np.float32))
    with pytest.raises(FibertabError, match="exists"):
        image.write_exr(path, grid)
    with pytest.raises(ParameterError):
        image.write_exr(tmp_path / "bad.exr", grid[..., :2])


def test_the_header_states_the_radiance_the_render_computes(scene, tmp_path):
    """The EXR header's (and the module docstring's) formula is the shading the pixels hold:
    with I_d = 0.5 and I_s = 0.25 on every hit, a covered pixel is E (k_d/π I_d + k_s I_s) + ambient k_d."""
    import OpenEXR

    def constant(light, view, H):
        return np.tile([0.5, 0.25], (len(light), 1))

    s = scene.settings
    result = rd.render(scene, {m: constant for m in rd.MODELS_NEEDED}, rows=rd.ROWS[:1])
    kd, ks = np.asarray(s.diffuse), np.asarray(s.specular)
    want = s.light_intensity * (kd / np.pi * 0.5 + ks * 0.25) + s.ambient * kd
    covered = scene.hits.mask.all(axis=-1)
    np.testing.assert_allclose(result.image[0, 0][covered], np.broadcast_to(want, (int(covered.sum()), 3)),
                               rtol=1e-12)
    assert rd.RADIANCE == "E (k_d/π I_d + k_s I_s) + ambient k_d"
    path = image.write_exr(tmp_path / "grid.exr", result.grid(), attributes=rd.exr_attributes(result, {}))
    doc = json.loads(OpenEXR.File(str(path), header_only=True).header()["fibertab:render"])
    assert doc["radiance"].startswith(rd.RADIANCE + ",")
    assert "E·(k_d/π I_d + k_s I_s) + ambient·k_d" in rd.__doc__


def test_png_figure_shows_the_panels_and_labels(result, tmp_path):
    from PIL import Image

    picture = fig.figure(result, row_notes={"banks1994": "n = 20"})
    path = image.write_png(tmp_path / "fig.png", picture)
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape[0] > 4 * 104 and img.shape[1] > 2 * 128
    # every panel is in the figure as its sRGB encoding
    for i in range(4):
        for j in range(2):
            x, y = fig.panel_origin(i, j, (128, 104))
            np.testing.assert_array_equal(img[y:y + 104, x:x + 128], fig.to_srgb8(result.image[i, j], fig.figure_exposure(result)))
    # labels: dark text in the left margin, next to each row
    margin = img[:, :150].min(axis=-1)
    assert (margin < 100).sum() > 200


# --- the figure: one exposure, difference rows, the wrap ---------------------------------------


def _figure_pixels(result):
    return np.asarray(fig.figure(result).convert("RGB")).astype(np.int16)


def test_one_exposure_keeps_every_row_below_white(result):
    img = _figure_pixels(result)
    e = fig.figure_exposure(result)
    covered = result.scene.hits.mask.any(axis=-1)
    assert e * result.image[:, :, covered].max() == pytest.approx(fig.AUTO_WHITE)
    for i in range(4):
        for j in range(2):
            x, y = fig.panel_origin(i, j, (128, 104))
            panel = img[y:y + 104, x:x + 128]
            assert panel.max() < 255, result.rows[i].key  # no row is blown out, Banks' included
            assert panel.max() > 110  # and each shows its highlight (k_d/π diffuse: darker than before)


def test_the_difference_rows_show_where_varying_topology_and_the_map_differ(result, scene):
    img = _figure_pixels(result)
    nr = len(result.rows)
    covered = scene.hits.mask.any(axis=-1)
    interior = _interior(covered) & ~fig.wrap_lines(scene)  # the wrap line is dotted over the colours
    v = np.abs(_pixels(scene, scene.hits.v))
    for k, diff in enumerate(fig.DIFFERENCES):
        delta = fig.difference(result, diff)
        for j in range(2):
            x, y = fig.panel_origin(nr + k, j, (128, 104))
            panel = img[y:y + 104, x:x + 128]
            off_white = np.abs(panel - 247).max(axis=-1) > 30
            strong = np.abs(delta[j]) > 0.25 * np.abs(delta[:, covered]).max()
            # where the rows differ, the panel is coloured; red where the minuend is brighter, blue where darker
            assert off_white[strong & interior].mean() > 0.9
            red = panel[..., 0] - panel[..., 2]
            assert np.all(red[strong & interior & (delta[j] > 0)] > 0)
            assert np.all(red[strong & interior & (delta[j] < 0)] < 0)
            # off the torus: grey
            assert np.all(panel[~covered] == fig.DIFFERENCE_BACKGROUND)
    # varying topology equals Poulin–Fournier where the fibres lie flat (the outer equator, H = 0)
    vt_pf = fig.difference(result, fig.DIFFERENCES[0])
    flat = interior & (v < 0.15)
    assert flat.any() and np.abs(vt_pf[:, flat]).max() < 0.05 * np.abs(vt_pf[:, covered]).max()
    # the colour bar beside each difference row runs from red (top) to blue (bottom)
    x, y = fig.panel_origin(nr, 1, (128, 104))
    bar = img[y + 6:y + 104 - 6, x + 128 + 10 + 7]
    assert bar[0, 0] > bar[0, 2] and bar[-1, 2] > bar[-1, 0]


def test_the_wrap_line_is_drawn_where_H_returns_from_sqrt3_to_0(result, scene):
    (v0,) = fig.wrap_angles()
    c = (TORUS_RADIUS_RATIO + np.cos(v0)) / (TORUS_RADIUS_RATIO + 1.0)
    assert c == pytest.approx(0.5)  # the first climb completes where the width per fibre has halved
    line = fig.wrap_lines(scene)
    v = np.abs(_pixels(scene, scene.hits.v))
    assert line.sum() > 40 and np.all(np.abs(v[line] - v0) < 0.12)
    img = _figure_pixels(result)
    x, y = fig.panel_origin(len(result.rows), 0, (128, 104))
    panel = img[y:y + 104, x:x + 128]
    dark = (panel.max(axis=-1) == 0)
    assert dark[line].mean() > 0.3 and not dark[~line].any()


def test_the_crease_at_the_wrap_is_the_models_not_the_renderers(scene):
    """MODEL.md §6.2 with §5.2: H jumps from √3 to 0 where a climb completes, and H = 0 and H = √3
    are the same flat layer, so without a map the shading is continuous there but its slope
    along the tube changes (a crease); with a map, H_eff = clamp(H + m) is clamped, not wrapped,
    so the shading jumps. The reference model itself shows both."""
    from fibertab.frame import tbn_from_tangent_normal, to_fibre_frame
    from fibertab.topology import effective_height, torus_height

    model = get_model("hast2006")
    params = model.params_type()
    (v0,) = fig.wrap_angles()
    eps = np.array([-2e-3, -1e-4, 1e-4, 2e-3])
    u = np.full_like(eps, -np.pi / 2 + 0.3)
    v = v0 + eps
    tbn = tbn_from_tangent_normal(scene.torus.fibre_tangent(u, v), scene.torus.normal(u, v))
    world = scene.camera.basis.T @ (np.array(rd.DEFAULT_LIGHTS[1]) / np.linalg.norm(rd.DEFAULT_LIGHTS[1]))
    tl, pl = angles(to_fibre_frame(world, tbn))
    tv, pe = angles(to_fibre_frame(scene.camera.view, tbn))

    def radiance(H):
        d, s = model.evaluate(tl, pl, tv, pe, H, params=params)
        return 0.36 * d + 0.9 * s

    H = torus_height(v)
    assert H[1] > 1.72 and H[2] < 0.03  # the wrap
    i = radiance(H)
    slope_before, slope_after = (i[1] - i[0]) / (eps[1] - eps[0]), (i[3] - i[2]) / (eps[3] - eps[2])
    assert abs(i[2] - i[1]) < 0.01 * abs(i[3] - i[0]) + 1e-4  # continuous ...
    assert abs(slope_after - slope_before) > 0.5 * abs(slope_before)  # ... with a crease
    texel = np.full_like(v, 0.2)  # m = −0.15: √3 − 0.15 before the wrap, clamped to 0 after it
    i_map = radiance(effective_height(H, texel))
    assert abs(i_map[2] - i_map[1]) > 20 * abs(i[2] - i[1])  # a step
