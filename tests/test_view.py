"""fibertab view: the close-up LOD against the models, no seam between the levels, the offscreen path
and its one-line errors. Headless: EGL (Mesa llvmpipe in CI); skips with a reason where there is none."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

from fibertab.models import get_model
from fibertab.view import closeup as cu


def dirv(theta: float, phi: float) -> np.ndarray:
    t, p = math.radians(theta), math.radians(phi)
    return np.array([math.sin(t), math.cos(t) * math.sin(p), math.cos(t) * math.cos(p)])


# --- the close-up's footprint average is the table's value (MODEL.md §3) -------------------------

@pytest.mark.parametrize("model,H,extra", [("hast2006", 0.0, {}), ("hast2006", 0.8, {}), ("hast2006", 1.5, {}),
                                           ("hast2006", math.sqrt(3.0), {}),
                                           ("poulin1990", 0.0, {"d": 3.0, "h": 0.5}),
                                           ("poulin1990", 0.0, {"d": 2.0, "h": 1.0})])
@pytest.mark.parametrize("lobe,spec_cos", [("phong", False), ("blinn", False), ("phong", True)])
def test_closeup_footprint_average_is_the_model(model: str, H: float, extra: dict, lobe: str, spec_cos: bool) -> None:
    m = get_model(model)
    params = m.params_type.from_mapping({"exponent": 20.0, "lobe": lobe, "spec_cos": spec_cos, **extra}, model)
    prof = cu.profile(model, H, **extra)
    rng = np.random.default_rng(17)
    for _ in range(4):
        tl, pl, tv, pe = rng.uniform(-70.0, 70.0, 4)
        ref = m.evaluate(*(math.radians(a) for a in (tl, pl, tv, pe)), H, params=params)
        got = cu.footprint_average(dirv(tl, pl), dirv(tv, pe), prof, samples=40000, exponent=20.0, lobe=lobe,
                                   spec_cos=spec_cos)
        # 40000 stratified samples: the shadow and hiding edges cost ~1/samples of a period each
        np.testing.assert_allclose(got, [float(ref[0]), float(ref[1])], rtol=2e-3, atol=2e-5)


def test_closeup_sanity_values() -> None:
    """MODEL.md §11: S4 (flat, L = V = N: π/4) and S5 (L at φ = 60°: 0.412856) from explicit fibres."""
    flat = cu.profile("hast2006", 0.0)
    assert cu.footprint_average(dirv(0, 0), dirv(0, 0), flat, samples=20000)[0] == pytest.approx(math.pi / 4, rel=1e-4)
    assert cu.footprint_average(dirv(0, 60), dirv(0, 0), flat, samples=20000)[0] == pytest.approx(0.412856, rel=1e-4)
    # H = 0 and H = √3 are the same layer (S8): the same average
    a = cu.footprint_average(dirv(-24.7, -55.9), dirv(21.1, -68.4), flat, samples=20000)
    b = cu.footprint_average(dirv(-24.7, -55.9), dirv(21.1, -68.4), cu.profile("hast2006", math.sqrt(3.0)), samples=20000)
    np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-5)
    assert a[0] == pytest.approx(0.756412, rel=1e-3)


def test_closeup_refuses_banks() -> None:
    with pytest.raises(Exception, match="no close-up level"):
        cu.profile("banks1994")


def test_tile_shift_joins_the_climbs() -> None:
    # the top layer at the end of climb 0 (H = √3: highs at ξ ≡ ½) lies on climb 1's fibres (ξ' ∈ ½ Z)
    d1 = cu.tile_shift(1)
    for phi0 in (0.5, 1.5, 2.5):  # k = 0 phase of a high fibre
        xi1 = phi0 / 2.0 + d1
        assert (2.0 * xi1) % 1.0 == pytest.approx(0.0, abs=1e-12) or (2.0 * xi1) % 1.0 == pytest.approx(1.0)


# --- GL: the shader's levels agree ---------------------------------------------------------------

@pytest.fixture(scope="module")
def gl_scene():
    pytest.importorskip("moderngl")
    from fibertab.figures import render as rd
    from fibertab.figures.bumpmap import fibrous_map
    from fibertab.loaders.table import from_tabulated
    from fibertab.view import renderer as vr
    from fibertab.view import scene as sc

    try:
        ctx = vr.offscreen_context()
    except vr.ViewError as exc:
        pytest.skip(f"no headless OpenGL: {exc}")
    # 17 heights: the table's linear interpolation in H stays below 0.1 % in the torus' mean (9: 0.6 %);
    # 32 angles: its angular interpolation stays below the 1 % that the no-seam test asks over blocks
    tabs = rd.export_tables(20.0, resolution=32, heights=17)
    tables = {m: from_tabulated(t) for m, t in tabs.items()}
    r = vr.Renderer(ctx, sc.torus_mesh(), tables, fibrous_map())
    yield r, sc, vr
    r.release()


def _block(img: np.ndarray, b: int) -> np.ndarray:
    h, w = img.shape[:2]
    return img.reshape(h // b, b, w // b, b, *img.shape[2:]).mean(axis=(1, 3))


@pytest.mark.parametrize("mode", ["poulin1990", "hast2006+map"])
def test_no_seam_fibres_box_filtered_match_the_table(gl_scene, mode: str) -> None:
    """Where a pixel covers ~4 fibres: --lod fibres at 8x, box-filtered 8x8, against --lod table at 1x.

    The mean over the torus agrees to 0.3 % (no bias between the levels). Pixel by pixel the
    box covers a whole number of tiles only by chance: the partial tile at its edge leaves a
    residual that falls with the tiles per box, shown by 2x2 and 4x4 blocks of pixels, where the
    1 % holds (MODEL.md §14)."""
    r, sc, vr = gl_scene
    base = sc.ViewSettings(width=128, height=96, fibres=1024, mode=mode)
    s = base.with_(camera=sc.Camera(vr.closeup_distance(base, 0.5)))  # 0.5 pixels a tile: 4 fibres a pixel
    table = vr.render_image(r, s.with_(lod="table"))
    big = s.with_(lod="fibres", width=1024, height=768)
    fibres = vr.render_image(r, big)
    inside = vr.coverage(r, big)
    errors = []
    for b in (1, 2, 4):
        full = _block(inside.astype(float), 8 * b) == 1.0
        a, t = _block(fibres, 8 * b)[full], _block(table, b)[full]
        assert full.sum() > 200 / b ** 2
        errors.append(float(np.sqrt(np.mean((a - t) ** 2)) / np.sqrt(np.mean(t ** 2))))
        if b == 1:
            assert a.mean() == pytest.approx(t.mean(), rel=3e-3)
    assert errors[0] < 0.03  # measured 1.2 % (poulin1990) and 2.4 % (hast2006+map)
    assert errors[2] < errors[1] < errors[0]
    assert errors[2] < 0.01  # 4x4 pixels, 16 fibres a side: measured 0.5 % and 0.8 %


def test_no_popping_auto_matches_the_table_in_the_mean(gl_scene) -> None:
    """--lod auto against --lod table in mean radiance over the torus at 8 distances across the transition."""
    r, sc, vr = gl_scene
    base = sc.ViewSettings(width=128, height=96, fibres=512, mode="hast2006+map")
    fractions = []
    for ppt in (1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 8.0):  # pixels a tile at the outer equator
        s = base.with_(camera=sc.Camera(vr.closeup_distance(base, ppt)))
        auto = vr.render_image(r, s.with_(lod="auto"))
        table = vr.render_image(r, s.with_(lod="table"))
        inside = vr.coverage(r, s)
        assert auto[inside].mean() == pytest.approx(table[inside].mean(), rel=0.01), ppt
        fractions.append(float(np.abs(auto - table)[inside].max()))
    # the close-up is really in use at the near end (the images differ pixel by pixel) and not at the far end
    assert fractions[-1] > 0.01
    assert fractions[0] < fractions[-1]


def test_modes_split_and_lights_change_the_picture(gl_scene) -> None:
    r, sc, vr = gl_scene
    s = sc.ViewSettings(width=96, height=64, lod="table")
    banks = vr.render_image(r, s.with_(mode="banks1994"))
    pf = vr.render_image(r, s.with_(mode="poulin1990"))
    split = vr.render_image(r, s.with_(mode="banks1994", split="poulin1990"))
    assert np.abs(banks - pf).max() > 0.01
    np.testing.assert_array_equal(split[:, :48], banks[:, :48])
    np.testing.assert_array_equal(split[:, 48:], pf[:, 48:])
    dark = vr.render_image(r, s.with_(lights_on=(False, False)))
    inside = vr.coverage(r, s)
    np.testing.assert_allclose(dark[inside], np.broadcast_to(s.ambient * np.asarray(s.diffuse), dark[inside].shape),
                               rtol=1e-5)


# --- the command line ----------------------------------------------------------------------------

def _cli():
    from fibertab_cli.main import cli

    return cli


@pytest.mark.parametrize("args,message,code", [
    (["--offscreen", "-o", "x.png", "--size", "0x10"], "--size: width and height must each lie in [1, 16384]", 2),
    (["--offscreen", "-o", "x.png", "-t", "missing.exr"], "'missing.exr' does not exist", 1),
    (["--offscreen", "-o", "x.png", "-t", "bad.exr"], "'bad.exr' is not an OpenEXR file", 1),
    (["--offscreen", "-o", "x.png", "--map", "map.png"], "'map.png' is not an image Pillow can read", 1),
    (["--offscreen", "-o", "x.png", "--mesh", "flat.obj"], "'flat.obj' has no vertex normals", 1),
    (["--offscreen"], "--offscreen needs -o FILE", 2),
    (["--offscreen", "-o", "x.png", "--exposure", "0"], "--exposure takes 'auto' or a number > 0", 2),
    (["--offscreen", "-o", "x.jpg"], "the image is .png or .exr", 2),
    (["--benchmark"], "--benchmark needs --offscreen", 2),
])
def test_bad_input_is_one_line(tmp_path, monkeypatch, args, message, code) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.exr").write_bytes(b"not an exr at all")
    (tmp_path / "map.png").write_text("not an image")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    res = CliRunner().invoke(_cli(), ["view", *args])
    assert res.exit_code == code, res.output
    assert message in res.output
    assert not (tmp_path / "x.png").exists()


def test_no_display_names_offscreen(monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    res = CliRunner().invoke(_cli(), ["view"])
    assert res.exit_code == 1
    assert "--offscreen" in res.output and "no display" in res.output


def test_offscreen_png_and_exr(tmp_path) -> None:
    pytest.importorskip("moderngl")
    import OpenEXR
    from PIL import Image

    png, exr = tmp_path / "t.png", tmp_path / "t.exr"
    common = ["view", "--offscreen", "--size", "96x64", "-r", "8", "--heights", "3", "-q"]
    res = CliRunner().invoke(_cli(), [*common, "-o", str(png)])
    if res.exit_code == 1 and "EGL" in res.output:
        pytest.skip(res.output)
    assert res.exit_code == 0, res.output
    img = np.asarray(Image.open(png))
    assert img.shape == (64, 96, 3)
    lum = img.astype(int).sum(axis=2)
    assert lum.max() > lum[0, 0] + 100 and (lum > lum[0, 0] + 30).mean() > 0.2  # the torus, on the background
    auto = tmp_path / "auto.png"
    res = CliRunner().invoke(_cli(), [*common, "-o", str(auto), "--exposure", "auto"])
    assert res.exit_code == 0, res.output
    assert 240 <= np.asarray(Image.open(auto)).max() <= 250  # the brightest pixel at 0.95: sRGB 248
    res = CliRunner().invoke(_cli(), [*common, "-o", str(exr), "--mode", "banks1994", "--lod", "table"])
    assert res.exit_code == 0, res.output
    r = OpenEXR.File(str(exr), separate_channels=True).channels()["R"].pixels
    assert r.shape == (64, 96) and r.dtype == np.float32
    assert r.max() > 10 * r[0, 0] > 0.0


def test_mesh_with_uvs_is_drawn(tmp_path, gl_scene) -> None:
    r, sc, vr = gl_scene
    obj = tmp_path / "quad.obj"
    obj.write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
                   "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    mesh = sc.load_mesh(obj)
    np.testing.assert_allclose(mesh.tangent, np.tile([1.0, 0.0, 0.0], (len(mesh.tangent), 1)), atol=1e-12)
    mr = vr.Renderer(r.ctx, mesh, r.tables, np.full((4, 4), 0.5))
    s = sc.ViewSettings(width=64, height=64, mode="hast2006", camera=sc.Camera(9.0, 0.0, 89.0), fibres=16)
    img = vr.render_image(mr, s)
    assert img[32, 32].sum() > 0.05  # lit, from above
    mr.release()


def test_benchmark_rows(gl_scene) -> None:
    r, sc, vr = gl_scene
    rows = vr.benchmark(r, sc.ViewSettings(width=64, height=48), frames=1)
    names = [row.name for row in rows]
    assert names[0] == "blinn-phong" and "hast2006+map (auto), tile 8 px" in names
    assert rows[names.index("hast2006+map (auto), tile 8 px")].distance < rows[names.index("blinn-phong, tile 1 px")].distance
    assert all(row.ms > 0 and row.ratio > 0 for row in rows)


# --- fibertab render --closeup: the same level in the offline figure -------------------------------

def test_render_closeup_rows_keep_the_tables_mean(gl_scene) -> None:
    from fibertab.figures import render as rd
    from fibertab.view.offline import CloseupShader, torus_tiles

    r, _, _ = gl_scene
    settings = rd.Settings(width=96, height=80, samples=1)
    scene = rd.Scene(settings)
    tables = {m: rd.TableShader(t) for m, t in r.tables.items()}
    rows = rd.ROWS[:3]
    plain = rd.render(scene, tables, rows)
    shaders = dict(tables)
    for m in ("poulin1990", "hast2006"):
        xi, w = torus_tiles(scene.hits, 32.0, m)
        assert 0.02 < np.median(w) < 0.25  # a tile spans 4 to 50 pixels: the close-up level
        shaders[m] = CloseupShader(tables[m], xi, w)
    near = rd.render(scene, shaders, rows)
    inside = scene.hits.mask.all(axis=-1)
    np.testing.assert_array_equal(near.image[0], plain.image[0])  # Banks: its table at every distance
    for i in (1, 2):
        a, b = near.image[i][:, inside], plain.image[i][:, inside]
        assert np.abs(a - b).max() > 0.05  # single fibres, with their grooves and shadows
        assert a.mean() == pytest.approx(b.mean(), rel=0.01)  # measured 0.2 % and 0.1 %: 32 and 16 tiles around


def test_render_closeup_cli(tmp_path) -> None:
    out = tmp_path / "c.png"
    res = CliRunner().invoke(_cli(), ["render", "-o", str(out), "--closeup", "--fibres", "40", "--panel-size", "64x48",
                                      "--rays", "1", "-r", "8", "--heights", "5", "-q"])
    assert res.exit_code == 0, res.output
    assert out.is_file()
    res = CliRunner().invoke(_cli(), ["render", "-o", str(out), "--closeup", "--direct", "-f"])
    assert res.exit_code == 2 and "--closeup and --direct cannot go together" in res.output
    res = CliRunner().invoke(_cli(), ["render", "-o", str(out), "--closeup", "--fibres", "1", "-f"])
    assert res.exit_code == 2 and "--fibres takes a number ≥ 2" in res.output


PLY = """ply
format ascii 1.0
element vertex 4
property float x
property float y
property float z
property float nx
property float ny
property float nz
property float s
property float t
element face 2
property list uchar int vertex_indices
end_header
-1 -1 0 0 0 1 0 0
1 -1 0 0 0 1 1 0
1 1 0 0 0 1 1 1
-1 1 0 0 0 1 0 1
3 0 1 2
3 0 2 3
"""
STL = """solid q
facet normal 0 0 1
outer loop
vertex -1 -1 0
vertex 1 -1 0
vertex 1 1 0
endloop
endfacet
endsolid q
"""


def test_ply_and_stl_meshes(tmp_path) -> None:
    from fibertab.view import scene as sc

    (tmp_path / "q.ply").write_text(PLY)
    (tmp_path / "q.stl").write_text(STL)
    ply = sc.load_mesh(tmp_path / "q.ply")
    assert ply.has_uv and len(ply.faces) == 2
    np.testing.assert_allclose(ply.normal, np.tile([0.0, 0.0, 1.0], (4, 1)))
    np.testing.assert_allclose(ply.tangent, np.tile([1.0, 0.0, 0.0], (4, 1)), atol=1e-12)  # ∂p/∂s
    with pytest.raises(sc.MeshFileError, match="no texture coordinates.*--tangent-axis"):
        sc.load_mesh(tmp_path / "q.stl")
    stl = sc.load_mesh(tmp_path / "q.stl", tangent_axis=(1.0, 1.0, 0.5))
    np.testing.assert_allclose(stl.normal, np.tile([0.0, 0.0, 1.0], (3, 1)))  # the facet's, by the vertex order
    np.testing.assert_allclose(stl.tangent, np.tile([2 ** -0.5, 2 ** -0.5, 0.0], (3, 1)), atol=1e-12)  # projected
    assert not stl.has_uv
    with pytest.raises(sc.MeshFileError, match="a mesh is .obj, .ply, .stl"):
        sc.load_mesh(tmp_path / "q.txt")


def test_frame_time_text() -> None:
    from fibertab.view.app import text_bitmap

    one, eight = text_bitmap("1"), text_bitmap("8")
    assert one.shape == eight.shape == (2 * 11, 2 * 9)  # 5 x 7 glyphs, a 2-pixel margin, twice the size
    assert (eight > 0).sum() > (one > 0).sum() > 0
    assert text_bitmap("12.5 ms").shape[1] == 2 * (7 * 6 - 1 + 4)
