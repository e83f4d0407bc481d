"""Renderer-grade tables: one shading convention in every loader, directional albedo and the
energy bound, importance sampling, reciprocity (docs/FORMAT.md §12)."""

from __future__ import annotations

import numpy as np
import pytest

from fibertab.frame import direction
from fibertab.loaders.sampling import sample_linear
from fibertab.loaders.shading import hat_weights
from fibertab.loaders.table import from_tabulated, load
from fibertab.tabulate import make_spec, tabulate

KD = np.array([0.8, 0.45, 0.2])
KS = np.array([0.35, 0.3, 0.25])


@pytest.fixture(scope="module")
def intensity(small_tab):
    return from_tabulated(small_tab)


@pytest.fixture(scope="module")
def brdf(runtime):
    spec = make_spec("hast2006", theta_l=10, phi_l=12, theta_v=10, phi_e=12, heights=4, quantity="brdf")
    return from_tabulated(tabulate(spec, runtime))


@pytest.fixture(scope="module")
def reciprocal(runtime):
    # the reciprocal spec_cos model at one height, as a BRDF, on equal axes for L and V (what the
    # defaults give: test_only_reciprocal_models_get_equal_axes)
    spec = make_spec("hast2006", {"spec_cos": True, "exponent": 10.0}, theta_l=10, phi_l=14, theta_v=10,
                     phi_e=14, height=0.8, quantity="brdf")
    return from_tabulated(tabulate(spec, runtime))


def _upper(rng, n):
    return direction(rng.uniform(-1.5, 1.5, n), rng.uniform(-1.5, 1.5, n))


# --- one convention ---------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["intensity", "brdf"])
def test_shade_is_kd_over_pi_diffuse_plus_ks_specular(intensity, brdf, rng, which):
    table = intensity if which == "intensity" else brdf
    L, V = _upper(rng, 200), _upper(rng, 200)
    ds = table.eval(L, V, 0.6)
    if which == "brdf":  # back to I = f·(N·L)
        ds = ds * L[:, 2:3]
    np.testing.assert_allclose(table.intensities(L, V, 0.6), ds, rtol=1e-12)
    np.testing.assert_allclose(table.shade(L, V, KD, KS, 0.6), KD * ds[:, :1] / np.pi + KS * ds[:, 1:], rtol=1e-12)


def test_the_diffuse_albedo_at_normal_light_is_the_models(runtime):
    """k_d = 1 with the 1/π is a Lambertian surface of albedo 1 folded into fibres: at L = N the
    albedo is MODEL.md S16, 0.80200 at H = 0 and 0.74546 at H = 1 (within interpolation)."""
    for H, want in ((0.0, 0.80200), (1.0, 0.74546)):
        spec = make_spec("hast2006", theta_l=9, phi_l=9, theta_v=24, phi_e=48, height=H)  # L = N is a node
        table = from_tabulated(tabulate(spec, runtime))
        a = table.albedo("importance")[4, 4, 0]
        assert a == pytest.approx(want, abs=2e-3)


def test_three_loaders_give_one_colour(small_table_path, tmp_path, rng):
    """The same directions, k_d and k_s through the Python loader, the GLSL include and the
    Mitsuba plugin: the same colours (for an intensity and a brdf table, dense and factored)."""
    moderngl = pytest.importorskip("moderngl", reason="the gl extra is not installed")
    mi = pytest.importorskip("mitsuba", reason="the mitsuba extra is not installed")
    from fibertab.loaders import gl
    from fibertab.io.exrio import write_table
    from fibertab.tabulate.opencl import Runtime

    try:
        ctx = moderngl.create_standalone_context(backend="egl")
    except Exception as exc:
        pytest.skip(f"no headless OpenGL context (EGL): {exc}")
    brdf_path = write_table(tmp_path / "brdf.exr", tabulate(
        make_spec("hast2006", theta_l=8, phi_l=10, theta_v=8, phi_e=10, heights=4, quantity="brdf"), Runtime()))
    mi.set_variant("scalar_rgb")
    import fibertab.loaders.mitsuba_plugin as plugin

    plugin.register()
    n = 48
    L, V = _upper(rng, n), _upper(rng, n)
    H = 0.7
    shader = """
#version 330 core
#include "fibertab.glsl"
uniform sampler2D dirs_l;
uniform sampler2D dirs_v;
uniform vec3 kd;
uniform vec3 ks;
out vec4 colour;
void main()
{
    ivec2 px = ivec2(gl_FragCoord.xy);
    colour = vec4(ft_shade(texelFetch(dirs_l, px, 0).xyz, texelFetch(dirs_v, px, 0).xyz, 0.7, kd, ks), 1.0);
}
"""
    vertex = "#version 330 core\nin vec2 pos;\nvoid main() { gl_Position = vec4(pos, 0.0, 1.0); }\n"
    from fibertab.io.exrio import write_factored
    from fibertab.tabulate.factored import make_factored_spec, tabulate_reference

    factored = [write_factored(tmp_path / f"factored-{q}.exr", tabulate_reference(
        make_factored_spec("hast2006", phi_l=9, phi_e=11, heights=4, r_samples=7, quantity=q))) for q in ("intensity", "brdf")]
    for path in (small_table_path, brdf_path, *factored):
        table = load(path)
        want = table.shade(L, V, KD, KS, H)
        # GLSL
        gpu = gl.upload(ctx, table)
        prog = ctx.program(vertex_shader=vertex, fragment_shader=gl.expand_includes(shader))
        tl = ctx.texture((n, 1), 3, L.astype("f4").tobytes(), dtype="f4")
        tv = ctx.texture((n, 1), 3, V.astype("f4").tobytes(), dtype="f4")
        target = ctx.texture((n, 1), 4, dtype="f4")
        fbo = ctx.framebuffer(color_attachments=[target])
        fbo.use()
        gpu.bind(prog)
        tl.use(location=2)
        tv.use(location=3)
        prog["dirs_l"].value, prog["dirs_v"].value = 2, 3
        prog["kd"].value, prog["ks"].value = tuple(KD), tuple(KS)
        quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4").tobytes())
        vao = ctx.vertex_array(prog, [(quad, "2f", "pos")])
        vao.render(moderngl.TRIANGLE_STRIP)
        got_gl = np.frombuffer(fbo.read(components=4, dtype="f4"), dtype=np.float32).reshape(n, 4)[:, :3]
        for o in (vao, quad, fbo, target, tl, tv, prog):
            o.release()
        gpu.release()
        # Mitsuba: eval = f·cos θ_o with wo = L, si.wi = V
        bsdf = mi.load_dict({"type": "fibertab", "filename": str(path), "height": H,
                             "diffuse_reflectance": {"type": "rgb", "value": KD.tolist()},
                             "specular_reflectance": {"type": "rgb", "value": KS.tolist()}})
        got_mi = []
        for l, v in zip(L, V):
            si = mi.SurfaceInteraction3f()
            si.wi = mi.Vector3f(*v)
            si.sh_frame = mi.Frame3f(mi.Vector3f(0.0, 0.0, 1.0))
            got_mi.append(list(bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(*l))))
        peak = want.max()
        assert peak > 0.05
        # GLSL: float32 inputs and the driver's asin/atan (test_glsl.py's 1e-3 of the stored peak)
        stored = KD.max() / np.pi * table.peaks[0] + KS.max() * table.peaks[1]
        if table.kind == "factored" and "llvmpipe" not in ctx.info["GL_RENDERER"]:  # 8-bit filter weights
            bound = gl.filter_error_bound(table)
            stored += (KD.max() / np.pi * bound[0] + KS.max() * bound[1]) / 1e-3
        assert np.abs(got_gl - want).max() <= 1e-3 * stored, "GLSL"
        assert np.abs(np.array(got_mi) - want).max() <= 1e-5 * peak, "Mitsuba"
    ctx.release()


# --- albedo and energy ------------------------------------------------------------------------


def test_hat_weights_integrate_the_interpolant_exactly():
    s = np.array([-1.4, -0.5, 0.2, 1.1, 1.5])
    g = np.array([0.3, 1.0, 0.2, 0.7, 0.9])
    x = np.linspace(-np.pi / 2, np.pi / 2, 400001)
    interp = np.interp(x, s, g)  # np.interp clamps outside, like the loaders
    for p in (0, 1, 2):
        y = interp * np.cos(x) ** p
        want = 0.5 * np.sum((y[1:] + y[:-1]) * np.diff(x))  # the trapezoid rule (np.trapezoid is NumPy ≥ 2)
        assert hat_weights(s, p) @ g == pytest.approx(want, rel=1e-8)


@pytest.mark.parametrize("mode", ["radiance", "importance"])
@pytest.mark.parametrize("which", ["intensity", "brdf"])
def test_albedo_is_the_monte_carlo_integral(intensity, brdf, rng, mode, which):
    """At a node of the fixed direction the albedo (exact quadrature of the interpolant) is the
    mean of the sampler's weights, for each channel."""
    table = intensity if which == "intensity" else brdf
    fixed = [table.axes[k] for k in ((2, 3) if mode == "radiance" else (0, 1))]
    i, j, h = 3, 4, 2
    out = direction(fixed[0].samples[i], fixed[1].samples[j])
    H = table.axis("H").samples[h]
    for c, (kd, ks) in enumerate(((1.0, 0.0), (0.0, 1.0))):
        _, _, w = table.sample(out, rng.random((40000, 3)), kd, ks, H, mode=mode)
        want = table.albedo(mode)[i, j, h, c]
        assert w.mean() == pytest.approx(want, abs=4 * w.std() / np.sqrt(w.shape[0]) + 1e-9)


def test_energy_option_bounds_the_albedo_in_both_modes(intensity, small_table_path, rng):
    """The poster's lobe gains energy (in the adjoint, the specular without n·L explodes at
    grazing light); with conserve_energy and k_d + k_s ≤ 1 the white furnace never exceeds 1."""
    raw = intensity.max_albedo()
    assert raw["importance"]["specular"] > 1.0
    table = load(small_table_path, conserve_energy=True)
    assert load(small_table_path).energy_scale == (1.0, 1.0)
    d_scale, s_scale = table.energy_scale
    assert s_scale < 1.0 and d_scale <= 1.0
    assert (table.data <= load(small_table_path).data).all()
    for mode in ("radiance", "importance"):
        assert table.albedo(mode).max() <= 1.0
    # white furnace by Monte Carlo, at random incidences (grazing ones included) and heights
    n_dir, n = 24, 4000
    outs = direction(rng.uniform(-1.57, 1.57, n_dir), rng.uniform(-1.57, 1.57, n_dir))
    Hs = rng.uniform(0, np.sqrt(3), n_dir)
    for mode in ("radiance", "importance"):
        for kd, ks in ((1.0, 0.0), (0.0, 1.0), (0.4, 0.6)):
            _, _, w = table.sample(np.repeat(outs, n, 0).reshape(n_dir, n, 3), rng.random((n_dir, n, 3)),
                                   kd, ks, np.repeat(Hs, n).reshape(n_dir, n), mode=mode)
            mean, err = w[..., 0].mean(axis=1), w[..., 0].std(axis=1) / np.sqrt(n)
            assert (mean <= 1.0 + 4 * err + 1e-6).all(), (mode, kd, ks, mean.max())


# --- sampling ---------------------------------------------------------------------------------


def test_sample_linear_inverts_its_cdf(rng):
    u = rng.random(1000)
    a, b = rng.random(1000), rng.random(1000)
    x = sample_linear(u, a, b)
    cdf = (a * x + 0.5 * (b - a) * x * x) / (0.5 * (a + b))
    np.testing.assert_allclose(cdf, u, atol=1e-9)


@pytest.mark.parametrize("mode", ["radiance", "importance"])
def test_pdf_integrates_to_one(intensity, mode):
    """∫ pdf dω = 1 with dω = cos θ dθ dφ, for lobe-only, cosine-only and mixed sampling."""
    t = np.linspace(-np.pi / 2, np.pi / 2, 401)[1:-1]
    p = np.linspace(-np.pi / 2, np.pi / 2, 401)[1:-1]
    T, P = np.meshgrid(t, p, indexing="ij")
    other = direction(T, P)
    dw = np.cos(T) * (t[1] - t[0]) * (p[1] - p[0])
    for out in (direction(0.0, 0.0), direction(0.5, -0.9), direction(-1.2, 1.4)):
        for kd, ks in ((0.0, 1.0), (1.0, 0.0), (0.5, 0.5)):
            pdf = intensity.pdf(np.broadcast_to(out, other.shape), other, kd, ks, 0.9, mode=mode)
            assert (pdf >= 0).all()
            assert (pdf * dw).sum() == pytest.approx(1.0, abs=4e-3)


@pytest.mark.parametrize("mode", ["radiance", "importance"])
def test_samples_follow_the_lobe(intensity, rng, mode):
    """Lobe-only sampling (k_d = 0): every sample lands where the lobe is > 0, weight = value/pdf
    with the pdf that pdf() gives, and the variance is far below cosine sampling's."""
    out = direction(0.7, -0.8)
    n = 30000
    w, pdf, weight = intensity.sample(out, rng.random((n, 3)), 0.0, 1.0, 0.4, mode=mode)
    assert (w[:, 2] > 0).all()
    np.testing.assert_allclose(intensity.pdf(np.broadcast_to(out, w.shape), w, 0.0, 1.0, 0.4, mode=mode), pdf)
    value = intensity._value(np.broadcast_to(out, w.shape), w, 0.0, 1.0, 0.4, None, mode)[:, 0]
    assert (value > 0).all() and (pdf > 0).all()
    np.testing.assert_allclose(weight[:, 0], value / pdf, rtol=1e-12)
    # cosine sampling of the same integrand
    wc = direction(*[np.asarray(x) for x in _cosine_angles(rng, n)])
    vc = intensity._value(np.broadcast_to(out, wc.shape), wc, 0.0, 1.0, 0.4, None, mode)[:, 0]
    est_c = vc / (wc[:, 2] / np.pi)
    assert weight[:, 0].mean() == pytest.approx(est_c.mean(), abs=4 * est_c.std() / np.sqrt(n))
    assert weight[:, 0].var() < 0.05 * est_c.var()


def _cosine_angles(rng, n):
    from fibertab.frame import angles
    from fibertab.loaders.sampling import square_to_cosine_hemisphere

    return angles(square_to_cosine_hemisphere(rng.random(n), rng.random(n)))


def test_sampling_takes_arrays_and_colours(intensity, rng):
    out = _upper(rng, 12).reshape(3, 4, 3)
    w, pdf, weight = intensity.sample(out, rng.random((3, 4, 3)), KD, KS, rng.uniform(0, 1.7, (3, 4)))
    assert w.shape == (3, 4, 3) and pdf.shape == (3, 4) and weight.shape == (3, 4, 3)
    np.testing.assert_allclose(np.linalg.norm(w, axis=-1), 1.0)
    below = intensity.sample(np.array([0.0, 0.3, -0.95]), np.array([0.2, 0.5, 0.5]), KD, KS, 0.5)
    assert below[1] == 0 and (below[2] == 0).all()


# --- reciprocity ------------------------------------------------------------------------------


def test_a_reciprocal_table_is_reciprocal(reciprocal, rng):
    """A spec_cos BRDF table on equal L and V axes is reciprocal to float precision at its samples
    and between them."""
    ax = reciprocal.axes
    np.testing.assert_array_equal(ax[0].samples, ax[2].samples)
    np.testing.assert_array_equal(ax[1].samples, ax[3].samples)
    d = reciprocal.data
    swapped = np.transpose(d, (2, 3, 0, 1, 4))
    peak = reciprocal.peaks
    assert (np.abs(d - swapped).max(axis=(0, 1, 2, 3)) <= 1e-5 * peak).all()
    L, V = _upper(rng, 4000), _upper(rng, 4000)
    a, b = reciprocal.eval(L, V, 0.8), reciprocal.eval(V, L, 0.8)
    assert (np.abs(a - b).max(axis=0) <= 1e-5 * peak).all()


def test_only_reciprocal_models_get_equal_axes():
    plain = make_spec("hast2006", quantity="brdf")
    assert [a.count for a in plain.axes[:4]] != [plain.axes[2].count, plain.axes[3].count] * 2
    recip = make_spec("poulin1990", {"spec_cos": True}, quantity="brdf")
    assert recip.axes[0].count == recip.axes[2].count and recip.axes[1].count == recip.axes[3].count
    given = make_spec("hast2006", {"spec_cos": True}, theta_l=8, quantity="brdf")
    assert given.axes[0].count == 8
