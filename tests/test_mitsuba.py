"""The Mitsuba 3 plugin: eval against the Python loader, valid sampling, and real renders in
scalar_rgb and (where Debian's libllvm19 is installed) llvm_ad_rgb."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fibertab.frame import direction
from fibertab.loaders.table import load
from fibertab.tabulate import make_spec, tabulate
from fibertab.topology import effective_height

mi = pytest.importorskip("mitsuba", reason="the mitsuba extra is not installed")

HERE = Path(__file__).resolve().parent
# Dr.Jit's LLVM backend needs LLVM ≥ 16 here (LLVM 15 crashes): Debian's libllvm19
LLVM_CANDIDATES = ["/usr/lib/x86_64-linux-gnu/libLLVM-19.so", "/usr/lib/aarch64-linux-gnu/libLLVM-19.so",
                   "/usr/lib/llvm-19/lib/libLLVM-19.so", "/usr/lib/llvm-19/lib/libLLVM.so"]

KD = [0.8, 0.45, 0.2]
KS = 0.35
IRRADIANCE = 2.0
LIGHT_TRAVEL = np.array([-0.3, -0.5, -0.8])  # the directional emitter's direction (light travels along it)
CHECKS = (0.1, 0.9)  # the checkerboard topology map's two texel values


@pytest.fixture
def scalar():
    mi.set_variant("scalar_rgb")
    import fibertab.loaders.mitsuba_plugin as plugin

    plugin.register()
    return plugin


@pytest.fixture(scope="module")
def brdf_table_path(runtime, tmp_path_factory):
    from fibertab.io.exrio import write_table

    spec = make_spec("hast2006", theta_l=8, phi_l=10, theta_v=8, phi_e=10, heights=4, quantity="brdf")
    return write_table(tmp_path_factory.mktemp("mi") / "brdf.exr", tabulate(spec, runtime))


def _upper(rng, n):
    return direction(rng.uniform(-1.5, 1.5, n), rng.uniform(-1.5, 1.5, n))


def _si(wi, uv=(0.5, 0.5)):
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(*wi)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0.0, 0.0, 1.0))
    si.uv = mi.Point2f(*uv)
    return si


@pytest.mark.parametrize("which", ["intensity", "brdf"])
def test_eval_matches_the_python_loader(scalar, small_table_path, brdf_table_path, rng, which):
    path = small_table_path if which == "intensity" else brdf_table_path
    table = load(path)
    bsdf = mi.load_dict({"type": "fibertab", "filename": str(path), "height": 0.7,
                         "diffuse_reflectance": {"type": "rgb", "value": KD}, "specular_reflectance": KS})
    L, V = _upper(rng, 60), _upper(rng, 60)
    ds = table.eval(L, V, 0.7)
    if which == "brdf":  # f·cos θ_L
        ds = ds * L[:, 2:3]
    want = np.array(KD) * ds[:, :1] / np.pi + KS * ds[:, 1:2]
    ctx = mi.BSDFContext()
    got = np.array([list(bsdf.eval(ctx, _si(v), mi.Vector3f(*l))) for l, v in zip(L, V)])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)
    # importance transport evaluates the adjoint: f(L = wi, V = wo)·cos θ_o
    ctx_imp = mi.BSDFContext(mi.TransportMode.Importance)
    adj = np.array([list(bsdf.eval(ctx_imp, _si(l), mi.Vector3f(*v))) for l, v in zip(L, V)])
    np.testing.assert_allclose(adj, want * (V[:, 2] / L[:, 2])[:, None], rtol=1e-5, atol=1e-7)
    # nothing below the surface, from either side
    below = L[0] * [1, 1, -1]
    assert list(bsdf.eval(ctx, _si(V[0]), mi.Vector3f(*below))) == [0, 0, 0]
    assert list(bsdf.eval(ctx, _si(below), mi.Vector3f(*V[0]))) == [0, 0, 0]


def test_topology_map_texture(scalar, small_table_path, rng):
    table = load(small_table_path)
    b = 0.83
    bsdf = mi.load_dict({"type": "fibertab", "filename": str(small_table_path), "height": 1.6,
                         "diffuse_reflectance": 1.0, "specular_reflectance": 1.0,
                         "topology": {"type": "uniform", "value": b}})
    L, V = _upper(rng, 30), _upper(rng, 30)
    ds = table.eval(L, V, effective_height(1.6, b))  # 1.6 + 0.165 clamps to √3
    want = ds[:, 0] / np.pi + ds[:, 1]
    got = np.array([bsdf.eval(mi.BSDFContext(), _si(v), mi.Vector3f(*l))[0] for l, v in zip(L, V)])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)


def test_bad_properties(scalar, small_table_path, tmp_path):
    with pytest.raises(Exception, match="needs a 'filename'"):
        mi.load_dict({"type": "fibertab"})
    with pytest.raises(Exception, match="does not exist"):
        mi.load_dict({"type": "fibertab", "filename": str(tmp_path / "none.exr")})
    with pytest.raises(Exception, match="height must lie"):
        mi.load_dict({"type": "fibertab", "filename": str(small_table_path), "height": 2.5})


def test_sampling_is_consistent_and_the_albedo_is_the_models(scalar, small_table_path, rng):
    """sample() and pdf() agree, the weight is eval/pdf, and the Monte Carlo single-scattering
    albedo at V = N, H = 0 is MODEL.md's S16 (0.80200) within the table's interpolation error."""
    bsdf = mi.load_dict({"type": "fibertab", "filename": str(small_table_path), "height": 0.0,
                         "diffuse_reflectance": 1.0, "specular_reflectance": 0.0})
    ctx = mi.BSDFContext()
    si = _si((0.0, 0.0, 1.0))
    u = rng.random((6000, 2))
    weights = []
    for k, (a, b) in enumerate(u):
        bs, w = bsdf.sample(ctx, si, 0.5, mi.Point2f(a, b))
        assert bs.wo[2] > 0 and bs.pdf > 0
        if k < 50:
            value, pdf = bsdf.eval_pdf(ctx, si, bs.wo)
            assert pdf == pytest.approx(bs.pdf, rel=1e-5) and pdf == pytest.approx(bs.wo[2] / np.pi, rel=1e-5)
            assert w[0] == pytest.approx(value[0] / pdf, rel=1e-5)
        weights.append(w[0])
    weights = np.array(weights)
    assert weights.mean() == pytest.approx(0.80200, abs=0.03)
    assert weights.std() / np.sqrt(weights.size) < 0.005
    # sampling from below the surface yields nothing
    _, w = bsdf.sample(ctx, _si((0.0, 0.3, -0.95)), 0.5, mi.Point2f(0.3, 0.6))
    assert list(w) == [0, 0, 0]


# --- renders ----------------------------------------------------------------------------------


def rectangle_scene(table_path: str, size: int = 32) -> dict:
    """A tilted rectangle with fibres along its x axis and a checkerboard topology map, seen by an
    orthographic camera and lit by a directional light, rendered with direct lighting only:
    every pixel is IRRADIANCE · eval(V, L), with no noise."""
    T = mi.ScalarTransform4f
    return {
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "sensor": {"type": "orthographic", "to_world": T().look_at(origin=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": 1}},
        "light": {"type": "directional", "direction": LIGHT_TRAVEL.tolist(), "irradiance": IRRADIANCE},
        "fibres": {"type": "rectangle", "to_world": T().rotate([1, 0, 0], 30).scale(0.8),
                   "bsdf": {"type": "fibertab", "filename": table_path, "height": 0.9,
                            "diffuse_reflectance": {"type": "rgb", "value": KD}, "specular_reflectance": KS,
                            "topology": {"type": "checkerboard", "color0": CHECKS[0], "color1": CHECKS[1],
                                         "to_uv": mi.ScalarTransform3f().scale([3, 3])}}},
    }


def rectangle_expected(table_path) -> np.ndarray:
    """The two colours of the rectangle's pixels, from the Python loader ([2, 3])."""
    a = np.radians(30)
    T, N = np.array([1.0, 0, 0]), np.array([0, -np.sin(a), np.cos(a)])
    L = -LIGHT_TRAVEL / np.linalg.norm(LIGHT_TRAVEL)
    V = np.array([0, 0, 1.0])
    table = load(table_path)
    ds = table.eval_world(L, V, T, N, 0.9, topology=np.array(CHECKS))  # [2 checks, 2 channels]
    return IRRADIANCE * (np.array(KD) * ds[:, :1] / np.pi + KS * ds[:, 1:2])


def _check_rectangle(img, expected):
    inside = img.sum(axis=-1) > 0
    assert 0.3 < inside.mean() < 0.8  # the rectangle, tilted, and black background around it
    px = img[inside]
    d = np.abs(px[:, None, :] - expected[None]).max(axis=-1) / expected.max()
    match = d.min(axis=1) < 1e-4
    assert match.mean() > 0.75, f"only {match.mean():.0%} of the pixels are the loader's values"
    assert (d[match].argmin(axis=1) == 0).sum() > 20 and (d[match].argmin(axis=1) == 1).sum() > 20


def test_render_scalar_rgb(scalar, small_table_path):
    img = np.array(mi.render(mi.load_dict(rectangle_scene(str(small_table_path))), spp=1))
    assert np.isfinite(img).all() and (img >= 0).all()
    _check_rectangle(img, rectangle_expected(small_table_path))


def test_path_traced_sphere_in_a_white_furnace(scalar, small_table_path):
    """A fibre sphere (k_d = 1, k_s = 0) under uniform unit radiance, one bounce: each pixel is the
    single-scattering albedo, which never exceeds 1 and is 0.74–0.85 for these topologies
    (MODEL.md S16). Exercises sample(), pdf() and eval() in a path tracer with MIS."""
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 2},
        "sensor": {"type": "perspective", "fov": 30,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 6], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 16, "height": 16, "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": 24}},
        "sky": {"type": "constant", "radiance": 1.0},
        "ball": {"type": "sphere", "bsdf": {"type": "fibertab", "filename": str(small_table_path), "height": 1.0,
                                            "diffuse_reflectance": 1.0, "specular_reflectance": 0.0}},
    })
    img = np.array(mi.render(scene, seed=3))[..., 0]
    c = img[5:11, 5:11]  # the sphere's middle, away from the silhouette
    assert np.isfinite(img).all() and (img >= 0).all()
    assert 0.6 < c.mean() < 0.9 and c.max() < 1.3  # noisy per pixel, but no energy gain on average
    assert img[0, 0] == pytest.approx(1.0, abs=1e-6)  # the sky itself


def _libllvm() -> str | None:
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env and Path(env).is_file():
        return env
    return next((p for p in LLVM_CANDIDATES if Path(p).is_file()), None)


@pytest.mark.slow  # an LLVM JIT render
@pytest.mark.skipif(_libllvm() is None, reason="Dr.Jit's llvm variants need libLLVM 19 (apt-get install -y libllvm19)")
def test_render_llvm_ad_rgb(small_table_path, tmp_path):
    """The same render with the JIT lookup (Dr.Jit gathers), in a child process: a crash of the
    LLVM backend fails this test instead of ending the test run."""
    out = tmp_path / "img.npy"
    script = f"""
import sys, json, numpy as np
sys.path.insert(0, {str(HERE)!r})
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
import fibertab.loaders.mitsuba_plugin as plugin
plugin.register()
import test_mitsuba as t
np.save({str(out)!r}, np.array(mi.render(mi.load_dict(t.rectangle_scene({str(small_table_path)!r})), spp=1)))
# eval on a batch of directions, against the loader
from fibertab.loaders.table import load
from fibertab.frame import direction
import drjit as dr
rng = np.random.default_rng(5)
L = direction(rng.uniform(-1.5, 1.5, 500), rng.uniform(-1.5, 1.5, 500))
V = direction(rng.uniform(-1.5, 1.5, 500), rng.uniform(-1.5, 1.5, 500))
bsdf = mi.load_dict({{"type": "fibertab", "filename": {str(small_table_path)!r}, "height": 0.4,
                     "diffuse_reflectance": 1.0, "specular_reflectance": 1.0}})
si = dr.zeros(mi.SurfaceInteraction3f, 500)
si.wi = mi.Vector3f(*V.T)
si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
got = np.array(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(*L.T)))
got = got[:, 0] if got.shape[0] == 500 else got[0]
ds = load({str(small_table_path)!r}).eval(L, V, 0.4)
print(json.dumps({{"eval_err": float(np.abs(got - (ds[:, 0] / np.pi + ds[:, 1])).max())}}))
"""
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=_libllvm())
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["eval_err"] < 1e-5
    img = np.load(out)
    assert np.isfinite(img).all() and (img >= 0).all()
    _check_rectangle(img, rectangle_expected(small_table_path))


# --- the plugin as a scene author meets it ------------------------------------------------------


def _eval(bsdf, L, V, ctx=None, uv=(0.5, 0.5)):
    return np.array(list(bsdf.eval(ctx or mi.BSDFContext(), _si(V, uv), mi.Vector3f(*L))))


def test_filename_goes_through_the_file_resolver(scalar, small_table_path, tmp_path, monkeypatch):
    """A relative filename in a scene file is found next to the scene, whatever the working folder."""
    import shutil

    scene_dir = tmp_path / "scene"
    scene_dir.mkdir()
    shutil.copy(small_table_path, scene_dir / "silk.exr")
    (scene_dir / "ball.xml").write_text(
        '<scene version="3.0.0"><shape type="sphere"><bsdf type="fibertab">'
        '<string name="filename" value="silk.exr"/><float name="height" value="0.5"/>'
        '</bsdf></shape></scene>')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scene = mi.load_file(str(scene_dir / "ball.xml"))
    bsdf = scene.shapes()[0].bsdf()
    assert Path(bsdf.path) == (scene_dir / "silk.exr").resolve()


def test_instances_share_one_table(scalar, small_table_path, brdf_table_path):
    """Materials that differ only in colour share the table; a second file does not evict it."""
    import fibertab.loaders.mitsuba_plugin as plugin

    a = [mi.load_dict({"type": "fibertab", "filename": str(small_table_path), "diffuse_reflectance": c})
         for c in (0.1, 0.4, 0.7, 0.9)]
    other = mi.load_dict({"type": "fibertab", "filename": str(brdf_table_path)})
    again = mi.load_dict({"type": "fibertab", "filename": str(small_table_path)})
    assert all(b.table is a[0].table for b in a[1:] + [again])
    assert other.table is not a[0].table
    assert plugin.tables_in_memory() >= 2
    saved = mi.load_dict({"type": "fibertab", "filename": str(small_table_path), "conserve_energy": True})
    assert saved.table is not a[0].table and saved.table.energy_scale[1] < 1.0


def test_components_are_flagged_and_selectable(scalar, small_table_path, rng):
    """Component 0 is the diffuse (DiffuseReflection), 1 the specular (GlossyReflection);
    ctx.component and ctx.type_mask select them in eval, pdf and sample."""
    F = mi.BSDFFlags
    bsdf = mi.load_dict({"type": "fibertab", "filename": str(small_table_path), "height": 0.6,
                         "diffuse_reflectance": {"type": "rgb", "value": KD}, "specular_reflectance": KS})
    assert bsdf.component_count() == 2
    assert bsdf.flags(0) & F.DiffuseReflection and not bsdf.flags(0) & F.GlossyReflection
    assert bsdf.flags(1) & F.GlossyReflection and not bsdf.flags(1) & F.DiffuseReflection
    table = load(small_table_path)
    L, V = _upper(rng, 10), _upper(rng, 10)
    ds = table.intensities(L, V, 0.6)
    only_d, only_s = mi.BSDFContext(), mi.BSDFContext()
    only_d.component, only_s.component = 0, 1
    by_mask = mi.BSDFContext()
    by_mask.type_mask = +F.GlossyReflection
    for k in range(10):
        np.testing.assert_allclose(_eval(bsdf, L[k], V[k], only_d), np.array(KD) * ds[k, 0] / np.pi, rtol=1e-5, atol=1e-8)
        np.testing.assert_allclose(_eval(bsdf, L[k], V[k], only_s), KS * ds[k, 1] * np.ones(3), rtol=1e-5, atol=1e-8)
        np.testing.assert_allclose(_eval(bsdf, L[k], V[k], by_mask), KS * ds[k, 1] * np.ones(3), rtol=1e-5, atol=1e-8)
    # sampling one component samples its own distribution: the diffuse one is the cosine
    for u in rng.random((20, 3)):
        bs, _ = bsdf.sample(only_d, _si(V[0]), float(u[0]), mi.Point2f(u[1], u[2]))
        assert bs.sampled_component == 0 and bs.pdf == pytest.approx(bs.wo[2] / np.pi, rel=1e-5)
        bs, _ = bsdf.sample(only_s, _si(V[0]), float(u[0]), mi.Point2f(u[1], u[2]))
        assert bs.sampled_component == 1
        assert bs.pdf == pytest.approx(float(table.pdf(np.array(V[0]), np.array(bs.wo), 0.0, KS, 0.6)), rel=1e-4)


def test_the_tangent_turns(scalar, small_table_path, rng):
    """rotation turns the fibre tangent about the normal (dpdv = 90°), and a tangent map gives it
    per point: the values are the loader's in the turned frame."""
    table = load(small_table_path)
    L, V = _upper(rng, 12), _upper(rng, 12)

    def turned(w, deg):  # local vector -> fibre frame with T at deg from s
        a = np.radians(deg)
        c, s = np.cos(a), np.sin(a)
        return np.stack([c * w[:, 0] + s * w[:, 1], -s * w[:, 0] + c * w[:, 1], w[:, 2]], axis=-1)

    base = {"type": "fibertab", "filename": str(small_table_path), "height": 0.3,
            "diffuse_reflectance": 0.2, "specular_reflectance": 0.8}
    a = np.radians(35.0)
    tmap = {"type": "rgb", "value": [0.5 + 0.5 * np.cos(a), 0.5 + 0.5 * np.sin(a), 1.0]}
    for props, deg in (({}, 0.0), ({"tangent": "dpdv"}, 90.0), ({"rotation": 35.0}, 35.0),
                       ({"tangent": "dpdv", "rotation": -20.0}, 70.0), ({"tangent_map": tmap}, 35.0)):
        bsdf = mi.load_dict(dict(base, **props))
        want = table.shade(turned(L, deg), turned(V, deg), 0.2, 0.8, 0.3)[:, 0]
        got = np.array([_eval(bsdf, l, v)[0] for l, v in zip(L, V)])
        np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-7, err_msg=str(props))
    # a world axis, projected onto the surface (the shading frame here is the world's)
    axis = {"tangent_axis": [np.cos(a), np.sin(a), 0.7]}
    bsdf = mi.load_dict(dict(base, **axis))
    want = table.shade(turned(L, 35.0), turned(V, 35.0), 0.2, 0.8, 0.3)[:, 0]
    np.testing.assert_allclose([_eval(bsdf, l, v)[0] for l, v in zip(L, V)], want, rtol=2e-5, atol=1e-7)
    with pytest.raises(Exception, match="give one of"):
        mi.load_dict(dict(base, tangent_axis=[0, 1, 0], rotation=10.0))
    bsdf = mi.load_dict(dict(base, rotation=35.0))
    assert not np.allclose([_eval(bsdf, l, v)[0] for l, v in zip(L, V)],
                           table.shade(L, V, 0.2, 0.8, 0.3)[:, 0], rtol=1e-3)


@pytest.mark.parametrize("props, message", [
    ({}, "needs a 'filename'"),
    ({"filename": "none.exr"}, "does not exist"),
    ({"height": 2.5}, "height must lie"),
    ({"tangent": "along"}, "tangent must be one of"),
])
def test_errors_end_in_one_clear_message(scalar, small_table_path, props, message):
    d = {"type": "fibertab", "filename": str(small_table_path)} if "filename" not in props and props else {"type": "fibertab"}
    d.update(props)
    with pytest.raises(Exception) as info:
        mi.load_dict(d)
    text = str(info.value).strip()
    last = text.splitlines()[-1]
    assert message in last and last.startswith("FibertabError: fibertab BSDF: ")
    # no traceback through the plugin's and the loader's code: the one frame that re-raises
    assert text.count("fibertab/") <= 1 and "exrio.py" not in text and "table.py" not in text


CHI2 = """
import sys, json, numpy as np
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
import drjit as dr
import fibertab.loaders.mitsuba_plugin as plugin
plugin.register()
from mitsuba.chi2 import ChiSquareTest, BSDFAdapter, SphericalDomain
path = sys.argv[1]
ires = int(sys.argv[2]) if len(sys.argv) > 2 else 4
res = {}
def wi_of(deg):
    a = np.radians(deg)
    return [float(np.sin(a) * 0.6), float(np.sin(a) * 0.8), float(np.cos(a))]
for mat, kd, ks in [("specular", 0.0, 1.0), ("diffuse", 1.0, 0.0), ("mixed", 0.5, 0.5)]:
    for inc in (0, 50, 85):
        for rot in (0.0, 30.0):
            for mode in ("radiance", "importance"):
                d = {"type": "fibertab", "filename": path, "height": 0.7, "diffuse_reflectance": kd,
                     "specular_reflectance": ks, "rotation": rot}
                ctx = mi.BSDFContext(mi.TransportMode.Importance if mode == "importance" else mi.TransportMode.Radiance)
                sf, pf = BSDFAdapter("fibertab", d, wi=wi_of(inc), ctx=ctx)
                chi = ChiSquareTest(domain=SphericalDomain(), sample_func=sf, pdf_func=pf, sample_dim=3,
                                    sample_count=1000000, res=101, ires=ires)
                ok = chi.run(quiet=True)
                res[f"{mat} {inc}deg rot{rot:g} {mode}"] = [bool(ok), float(chi.p_value)]
# the JIT pdf and sampler against the Python loader's, and one upload shared by two instances
rng = np.random.default_rng(2)
n = 400
def upper(k):
    return np.stack([np.sin(t := rng.uniform(-1.5, 1.5, k)), np.cos(t) * np.sin(p := rng.uniform(-1.5, 1.5, k)),
                     np.cos(t) * np.cos(p)], axis=-1)
V, L = upper(n), upper(n)
b1 = mi.load_dict({"type": "fibertab", "filename": path, "height": 0.7, "diffuse_reflectance": 0.3,
                   "specular_reflectance": 0.6})
b2 = mi.load_dict({"type": "fibertab", "filename": path, "height": 0.7, "diffuse_reflectance": 0.9})
si = dr.zeros(mi.SurfaceInteraction3f, n)
si.wi = mi.Vector3f(*V.T)
si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
table = plugin.load_table(path)  # the plugin's own table (a factored one samples on FACTORED_SAMPLING_GRID)
got = np.array(b1.pdf(mi.BSDFContext(), si, mi.Vector3f(*L.T)))
want = table.pdf(V, L, 0.3, 0.6, 0.7)
res["pdf_err"] = float(np.abs(got - want).max() / want.max())
ev = np.array(b1.eval(mi.BSDFContext(), si, mi.Vector3f(*L.T)))
ev = ev[:, 0] if ev.shape[0] == n else ev[0]
ds = table.eval(L, V, 0.7)
res["eval_err"] = float(np.abs(ev - (0.3 * ds[:, 0] / np.pi + 0.6 * ds[:, 1])).max() / ev.max())
print(json.dumps({"res": res, "shared": b1.j is b2.j}))
"""


#: the χ² test's integration resolution per table kind (README.md states both): Mitsuba's default
#: for the dense kind, 16 (stricter) for the factored kind
CHI2_IRES = {"dense": 4, "factored": 16}


@pytest.mark.slow
@pytest.mark.skipif(_libllvm() is None, reason="Dr.Jit's llvm variants need libLLVM 19 (apt-get install -y libllvm19)")
@pytest.mark.parametrize("kind", ["dense", "factored"])
def test_chi_square_of_the_sampling(kind, small_table_path, factored_path, tmp_path):
    """Mitsuba's own χ² test (mitsuba.chi2 with BSDFAdapter, 10^6 samples): sample() draws what
    pdf() says, for specular-only, diffuse-only and mixed materials at normal, oblique and
    grazing incidence, with the tangent along s and turned 30° off it, in both transport modes.
    It needs a JIT variant (llvm_ad_rgb), run in a child process as above; the JIT pdf and eval
    are the Python loader's, and two instances share one upload. A factored table (its lookup
    from the factors, its sampler on the plugin's sampling grid) at an integration resolution of
    16 (ires) per bin."""
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=_libllvm())
    path, ires = (small_table_path if kind == "dense" else factored_path), CHI2_IRES[kind]
    # in a folder of its own: mitsuba.chi2 dumps chi2_data.py into the working folder when a case fails
    proc = subprocess.run([sys.executable, "-c", CHI2, str(path), str(ires)], capture_output=True, text=True,
                          timeout=900, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    res = out["res"]
    pdf_err = res.pop("pdf_err")
    eval_err = res.pop("eval_err")
    failed = {k: v[1] for k, v in res.items() if not (v[0] and v[1] > 0.01)}
    assert len(res) == 36 and not failed, f"χ² rejected (p-values): {failed}"
    assert pdf_err < 1e-4 and eval_err < 1e-5
    assert out["shared"]


# --- factored tables (docs/FORMAT.md §13) ------------------------------------------------------

@pytest.fixture(scope="module")
def factored_path(tmp_path_factory):
    from fibertab.io.exrio import write_factored
    from fibertab.tabulate.factored import make_factored_spec, tabulate_reference

    return write_factored(tmp_path_factory.mktemp("mif") / "factored.exr",
                          tabulate_reference(make_factored_spec("hast2006", phi_l=8, phi_e=10, heights=3, r_samples=6)))


@pytest.fixture(scope="module")
def factored_brdf_path(tmp_path_factory):
    from fibertab.io.exrio import write_factored
    from fibertab.tabulate.factored import make_factored_spec, tabulate_reference

    spec = make_factored_spec("hast2006", {"exponent": 4.0}, phi_l=7, phi_e=9, heights=3, r_samples=5, quantity="brdf")
    return write_factored(tmp_path_factory.mktemp("mif") / "factored-brdf.exr", tabulate_reference(spec))


@pytest.mark.parametrize("which", ["intensity", "brdf", "brdf conserve_energy"])
def test_factored_eval_matches_the_python_loader(scalar, factored_path, factored_brdf_path, rng, which):
    """A factored file shades as the Python FactoredTable says, in both transport modes (the
    adjoint's N·L clamped as FactoredTable.clamped_cos_light clamps it), with conserve_energy too."""
    path = factored_path if which == "intensity" else factored_brdf_path
    conserve = "conserve" in which
    table = load(path)
    table.sampling_grid = scalar.FACTORED_SAMPLING_GRID  # the plugin's grid (its albedo bounds the energy)
    if conserve:
        table = table.energy_conserving()
        assert table.energy is not None  # n = 4: the bound scales some lookups
    bsdf = mi.load_dict({"type": "fibertab", "filename": str(path), "height": 0.7, "conserve_energy": conserve,
                         "diffuse_reflectance": {"type": "rgb", "value": KD}, "specular_reflectance": KS})
    assert scalar.load_table(path, conserve).kind == "factored"
    L, V = _upper(rng, 60), _upper(rng, 60)
    ds = table.intensities(L, V, 0.7)
    want = np.array(KD) * ds[:, :1] / np.pi + KS * ds[:, 1:2]
    got = np.array([list(bsdf.eval(mi.BSDFContext(), _si(v), mi.Vector3f(*l))) for l, v in zip(L, V)])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)
    ctx_imp = mi.BSDFContext(mi.TransportMode.Importance)
    adj = np.array([list(bsdf.eval(ctx_imp, _si(l), mi.Vector3f(*v))) for l, v in zip(L, V)])
    np.testing.assert_allclose(adj, want * (V[:, 2] / table.clamped_cos_light(L))[:, None], rtol=1e-5, atol=1e-7)


def test_factored_sampling_is_consistent(scalar, factored_path, rng):
    """sample() and pdf() of a factored table agree, the weight is eval/pdf, and the pdf is the
    Python loader's on the plugin's sampling grid."""
    table = load(factored_path)
    table.sampling_grid = scalar.FACTORED_SAMPLING_GRID
    bsdf = mi.load_dict({"type": "fibertab", "filename": str(factored_path), "height": 0.5,
                         "diffuse_reflectance": 0.3, "specular_reflectance": 0.7})
    ctx = mi.BSDFContext()
    wi = np.array([0.3, 0.2, 0.93]) / np.linalg.norm([0.3, 0.2, 0.93])
    si = _si(wi)
    lobe = 0
    for a, b, c in rng.random((60, 3)):
        bs, w = bsdf.sample(ctx, si, float(a), mi.Point2f(b, c))
        assert bs.wo[2] > 0 and bs.pdf > 0
        value, pdf = bsdf.eval_pdf(ctx, si, bs.wo)
        assert pdf == pytest.approx(bs.pdf, rel=1e-5) and w[0] == pytest.approx(value[0] / pdf, rel=1e-5)
        want = table.pdf(wi[None], np.array([list(bs.wo)]), 0.3, 0.7, 0.5)[0]
        assert pdf == pytest.approx(want, rel=1e-4)
        lobe += int(bs.sampled_component) == 1
    assert lobe > 10  # the tabulated lobe is sampled, not only the cosine


def test_white_furnace_with_conserve_energy(scalar, small_table_path, rng):
    """conserve_energy with k_d + k_s ≤ 1: the sampled albedo (mean weight) stays ≤ 1 at normal,
    oblique and grazing incidence in both transport modes; without it the adjoint gains energy."""
    def albedo(bsdf, wi, mode, n=1500):
        ctx = mi.BSDFContext(mode)
        w = np.array([bsdf.sample(ctx, _si(wi), float(u[0]), mi.Point2f(u[1], u[2]))[1][0]
                      for u in rng.random((n, 3))])
        return w.mean(), w.std() / np.sqrt(n)

    props = {"type": "fibertab", "filename": str(small_table_path), "height": 0.3,
             "diffuse_reflectance": 0.4, "specular_reflectance": 0.6}
    safe = mi.load_dict(dict(props, conserve_energy=True))
    grazing = direction(load(small_table_path).axes[0].samples[-1], 0.0)  # the outermost θ_L sample, near T
    for wi in ((0.0, 0.0, 1.0), (0.5, 0.3, 0.81), tuple(grazing)):
        wi = np.array(wi) / np.linalg.norm(wi)
        for mode in (mi.TransportMode.Radiance, mi.TransportMode.Importance):
            mean, err = albedo(safe, wi, mode)
            assert mean <= 1.0 + 4 * err, (wi, mode, mean)
    mean, err = albedo(mi.load_dict(dict(props, diffuse_reflectance=0.0, specular_reflectance=1.0)), grazing,
                       mi.TransportMode.Importance)
    assert mean > 1.0 + 4 * err


# --- every variant: mono, RGB, spectral, polarised ------------------------------------------------

VARIANTS = """
import sys, json, numpy as np
import mitsuba as mi, drjit as dr
path = sys.argv[1]
out = {}
for variant in sys.argv[2:]:
    mi.set_variant(variant)
    import fibertab.loaders.mitsuba_plugin as plugin
    plugin.register()
    from fibertab.loaders.table import load
    rng = np.random.default_rng(1)
    def upper(n):
        t, p = rng.uniform(-1.4, 1.4, n), rng.uniform(-1.4, 1.4, n)
        return np.stack([np.sin(t), np.cos(t) * np.sin(p), np.cos(t) * np.cos(p)], -1)
    L, V = upper(30), upper(30)
    kd = {"type": "rgb", "value": [0.8, 0.45, 0.2]}
    fib = mi.load_dict({"type": "fibertab", "filename": path, "height": 0.5, "diffuse_reflectance": kd,
                        "specular_reflectance": 0.0})
    mixed = mi.load_dict({"type": "fibertab", "filename": path, "height": 0.5, "diffuse_reflectance": kd,
                          "specular_reflectance": {"type": "rgb", "value": [0.2, 0.3, 0.4]}})
    ref = mi.load_dict({"type": "diffuse", "reflectance": kd})  # Mitsuba's own upsampling of the colour
    ctx = mi.BSDFContext()
    ds = load(path).eval(L, V, 0.5)
    err, weight_err = 0.0, 0.0
    for k, (l, v) in enumerate(zip(L, V)):
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.wi = mi.Vector3f(*map(float, v))
        si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
        if mi.is_spectral:
            si.wavelengths = type(si.wavelengths)(450.0, 520.0, 580.0, 650.0)
        wo = mi.Vector3f(*map(float, l))
        a = np.array(fib.eval(ctx, si, wo)).ravel()
        b = np.array(ref.eval(ctx, si, wo)).ravel()
        on = np.abs(b) > 1e-6  # the colour's channels (a polarised value's Mueller element [0, 0])
        want = ds[k, 0] / l[2]  # fibertab / Lambert = I_d / cos θ_o in every channel
        err = max(err, float(np.abs(a[on] / b[on] - want).max()) / max(want, 1e-3))
        assert np.all(a[~on] == 0)
        bs, w = mixed.sample(ctx, si, 0.3, mi.Point2f(0.4, 0.7))
        value, pdf = mixed.eval_pdf(ctx, si, bs.wo)
        w, value = np.array(w).ravel(), np.array(value).ravel()
        weight_err = max(weight_err, float(np.abs(w - value / float(np.array(pdf).ravel()[0])).max()))
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 2},
        "sensor": {"type": "orthographic", "film": {"type": "hdrfilm", "width": 8, "height": 8,
                                                     "pixel_format": "luminance" if mi.is_monochromatic else "rgb"},
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
                   "sampler": {"type": "independent", "sample_count": 4}},
        "sky": {"type": "constant", "radiance": 1.0},
        "ball": {"type": "sphere", "bsdf": {"type": "fibertab", "filename": path, "height": 1.0,
                                            "diffuse_reflectance": kd, "specular_reflectance": 0.3}}})
    img = np.array(mi.render(scene, spp=4))
    out[variant] = {"eval_err": err, "weight_err": weight_err, "finite": bool(np.isfinite(img).all()),
                    "centre": float(img[3:5, 3:5].mean())}
print()
print(json.dumps(out))
"""


def _run_variants(path, variants):
    env = dict(os.environ)
    if _libllvm() is not None:
        env["DRJIT_LIBLLVM_PATH"] = _libllvm()
    proc = subprocess.run([sys.executable, "-c", VARIANTS, str(path), *variants], capture_output=True, text=True,
                          timeout=900, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(res) == set(variants)
    for variant, r in res.items():
        # the colours upsampled as Mitsuba's own diffuse BSDF does it, in every channel
        assert r["eval_err"] < 1e-5, (variant, r)
        assert r["weight_err"] < 1e-4, (variant, r)
        assert r["finite"] and 0.05 < r["centre"] < 1.0, (variant, r)


def test_scalar_spectral_and_polarised_variants(small_table_path):
    """scalar_spectral and scalar_spectral_polarized (a child process): eval equals Mitsuba's
    diffuse BSDF times I_d / cos θ_o at every wavelength, sample()'s weight is eval/pdf, and a
    path-traced sphere renders."""
    _run_variants(small_table_path, ["scalar_spectral", "scalar_spectral_polarized"])


@pytest.mark.slow
@pytest.mark.skipif(_libllvm() is None, reason="Dr.Jit's llvm variants need libLLVM 19 (apt-get install -y libllvm19)")
def test_jit_mono_spectral_and_polarised_variants(small_table_path):
    _run_variants(small_table_path, ["llvm_ad_mono", "llvm_ad_spectral", "llvm_ad_mono_polarized",
                                     "llvm_ad_spectral_polarized"])


def test_traverse_lists_the_colours_height_and_rotation(scalar, small_table_path):
    bsdf = mi.load_dict({"type": "fibertab", "filename": str(small_table_path), "height": 0.7, "rotation": 20.0,
                         "diffuse_reflectance": {"type": "rgb", "value": KD}, "specular_reflectance": KS,
                         "topology": {"type": "uniform", "value": 0.3}})
    params = mi.traverse(bsdf)
    assert {"diffuse_reflectance.value", "specular_reflectance.value", "topology.value", "height",
            "rotation"} <= set(params.keys())
    assert params["height"] == pytest.approx(0.7) and params["rotation"] == pytest.approx(20.0)
    assert list(params["diffuse_reflectance.value"]) == pytest.approx(KD)
    # the colours are textures of their own, writable here too; the numbers are read-only in scalar variants
    assert params.flags("height") & mi.ParamFlags.ReadOnly
    params["specular_reflectance.value"] = 0.0
    params.update()
    L, V = np.array([0.1, 0.2, 0.97]), np.array([-0.2, 0.1, 0.97])
    ds = load(small_table_path).eval(L[None] / np.linalg.norm(L), V[None] / np.linalg.norm(V), 0.7)
    got = _eval(bsdf, L / np.linalg.norm(L), V / np.linalg.norm(V))
    assert got[1] < np.array(KD)[1] * ds[0, 0] / np.pi * 1.5  # the specular is gone
    # new topology texels meet the load's check (FORMAT.md §9)
    params["topology.value"] = 1.5
    with pytest.raises(Exception, match=r"topology-map texels b must lie in \[0, 1\]"):
        params.update()


TRAVERSE = """
import sys, json, numpy as np
import mitsuba as mi, drjit as dr
mi.set_variant("llvm_ad_rgb")
import fibertab.loaders.mitsuba_plugin as plugin
plugin.register()
from fibertab.loaders.table import load
path = sys.argv[1]
bsdf = mi.load_dict({"type": "fibertab", "filename": path, "height": 0.7, "rotation": 10.0,
                     "diffuse_reflectance": 1.0, "specular_reflectance": 1.0})
params = mi.traverse(bsdf)
flags = {k: int(params.flags(k)) for k in params.keys()}
L, V = np.array([0.3, 0.2, 0.93]), np.array([-0.2, 0.25, 0.95])
L, V = L / np.linalg.norm(L), V / np.linalg.norm(V)
si = dr.zeros(mi.SurfaceInteraction3f)
si.wi = mi.Vector3f(*map(float, V))
si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
def value():
    return bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(*map(float, L)))[0]
params["height"] = mi.Float(1.2)
params["rotation"] = mi.Float(0.0)
params.update()
table = load(path)
ds = table.eval(L[None], V[None], 1.2)
set_err = abs(float(value()[0]) - float(ds[0, 0] / np.pi + ds[0, 1]))
grads = {}
for key, h in (("height", 1e-3), ("rotation", 1e-2)):
    x = params[key]
    dr.enable_grad(x)
    params.update()
    y = value()
    dr.backward(y)
    g = float(dr.grad(x)[0])
    dr.disable_grad(x)
    base = float(x[0])
    vals = []
    for s in (1, -1):
        params[key] = mi.Float(base + s * h)
        params.update()
        vals.append(float(value()[0]))
    params[key] = mi.Float(base)
    params.update()
    grads[key] = [g, (vals[0] - vals[1]) / (2 * h)]
try:
    params["height"] = mi.Float(2.5)
    params.update()
    refused = ""
except Exception as exc:
    refused = str(exc)
print()
print(json.dumps({"keys": sorted(params.keys()), "flags": flags, "set_err": set_err, "grads": grads,
                  "refused": refused.splitlines()[-1] if refused else ""}))
"""


@pytest.mark.skipif(_libllvm() is None, reason="Dr.Jit's llvm variants need libLLVM 19 (apt-get install -y libllvm19)")
def test_traverse_sets_and_differentiates_the_height_and_rotation(small_table_path):
    """llvm_ad_rgb, in a child process: the height and the rotation are differentiable scene
    parameters; setting them changes what eval returns to the loader's value there, and Dr.Jit's
    gradient through the JIT lookup matches central differences."""
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=_libllvm())
    proc = subprocess.run([sys.executable, "-c", TRAVERSE, str(small_table_path)], capture_output=True, text=True,
                          timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"height", "rotation", "diffuse_reflectance.value", "specular_reflectance.value"} <= set(res["keys"])
    for key in ("height", "rotation"):
        assert not res["flags"][key] & int(mi.ParamFlags.ReadOnly)
        assert not res["flags"][key] & int(mi.ParamFlags.NonDifferentiable)
    assert res["set_err"] < 1e-5
    for key, (ad, fd) in res["grads"].items():
        assert ad != 0.0 and ad == pytest.approx(fd, rel=2e-2, abs=1e-4), (key, ad, fd)
    assert "height must lie in [0, √3]" in res["refused"]


def test_a_scene_file_loads_through_python_after_register(scalar, small_table_path, tmp_path):
    """What the README says instead of `mitsuba scene.xml`: mi.load_file after register()."""
    scene = tmp_path / "scene.xml"
    scene.write_text(f"""<scene version="3.0.0">
    <integrator type="direct"/>
    <sensor type="orthographic">
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/></film>
    </sensor>
    <emitter type="constant"><rgb name="radiance" value="1"/></emitter>
    <shape type="sphere">
        <bsdf type="fibertab"><string name="filename" value="{small_table_path.name}"/>
            <float name="height" value="0.5"/></bsdf>
    </shape>
</scene>
""")
    import shutil

    shutil.copy(small_table_path, tmp_path / small_table_path.name)  # found beside the scene, by the resolver
    img = np.array(mi.render(mi.load_file(str(scene)), spp=4))
    assert np.isfinite(img).all() and img[3:5, 3:5].mean() > 0.05


def test_topology_texels_outside_the_unit_interval(scalar, small_table_path, rng):
    """FORMAT.md §9's one rule: stored texels outside [0, 1] (a uniform value, a bitmap's data)
    are refused when the scene loads, with the loaders' message; what a lookup still meets
    outside [0, 1] (a texture computing it) is saturated, and NaN taken as ½, as the GLSL does."""
    base = {"type": "fibertab", "filename": str(small_table_path), "height": 0.9,
            "diffuse_reflectance": 1.0, "specular_reflectance": 1.0}
    message = r"topology-map texels b must lie in \[0, 1\] \(MODEL.md §6.1\); got "
    for texture in ({"type": "uniform", "value": 1.5},
                    {"type": "bitmap", "raw": True,
                     "bitmap": mi.Bitmap(np.array([[0.2, 0.4], [-0.3, 0.5]], dtype=np.float32))}):
        with pytest.raises(Exception, match=message):
            mi.load_dict({**base, "topology": texture})

    class Computed(mi.Texture):  # a texture whose lookups return a fixed number, with nothing stored
        def __init__(self, props):
            mi.Texture.__init__(self, props)
            self.b = props["b"]

        def eval_1(self, si, active=True):
            return self.b

        def traverse(self, callback):
            pass

    mi.register_texture("fibertab_test_computed", lambda props: Computed(props))
    L, V = _upper(rng, 20), _upper(rng, 20)

    def shade(b):
        bsdf = mi.load_dict({**base, "topology": {"type": "fibertab_test_computed", "b": b}})
        return np.array([bsdf.eval(mi.BSDFContext(), _si(v), mi.Vector3f(*l))[0] for l, v in zip(L, V)])

    np.testing.assert_array_equal(shade(2.5), shade(1.0))
    np.testing.assert_array_equal(shade(-4.0), shade(0.0))
    np.testing.assert_array_equal(shade(float("nan")), shade(0.5))
    assert not np.array_equal(shade(1.0), shade(0.0))
