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
from fibertab.table import load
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
    import fibertab.mitsuba_plugin as plugin

    plugin.register()
    return plugin


@pytest.fixture(scope="module")
def brdf_table_path(runtime, tmp_path_factory):
    from fibertab.exrio import write_table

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
import fibertab.mitsuba_plugin as plugin
plugin.register()
import test_mitsuba as t
np.save({str(out)!r}, np.array(mi.render(mi.load_dict(t.rectangle_scene({str(small_table_path)!r})), spp=1)))
# eval on a batch of directions, against the loader
from fibertab.table import load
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
