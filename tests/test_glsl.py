"""The GLSL loader in a real headless OpenGL context (moderngl, EGL): renders agree with the Python
loader to 1e-3 of the peak."""

from __future__ import annotations

import numpy as np
import pytest

from fibertab.loaders.table import from_tabulated
from fibertab.tabulate import make_spec, tabulate

moderngl = pytest.importorskip("moderngl", reason="the gl extra (moderngl) is not installed")
gl = pytest.importorskip("fibertab.loaders.gl")

HP = 0.5 * np.pi
SIZE = 80  # pixels a side of the sphere render

VERTEX = """
#version 330 core
in vec2 pos;
void main() { gl_Position = vec4(pos, 0.0, 1.0); }
"""

# An orthographic view of the unit sphere, fibres wound around the vertical axis, one distant
# light, and the height from a procedural topology map: the geometry depends only on the pixel.
SPHERE = """
#version 330 core
#include "fibertab.glsl"
uniform vec2 size;
uniform vec3 light;
uniform float H_math;
out vec2 colour;
void main()
{
    vec2 p = 2.0 * gl_FragCoord.xy / size - 1.0;
    float r2 = dot(p, p);
    if (r2 > 0.95) { colour = vec2(-1.0); return; }
    vec3 n = vec3(p, sqrt(1.0 - r2));
    vec3 tangent = vec3(-n.z, 0.0, n.x);
    float b = 0.5 + 0.5 * sin(7.0 * p.x + 3.0 * p.y);
    colour = ft_lookup_world(light, vec3(0.0, 0.0, 1.0), tangent, n, ft_effective_height(H_math, b));
}
"""

# One lookup per pixel at angles read from a float texture.
ANGLES = """
#version 330 core
#include "fibertab.glsl"
uniform sampler2D queries_a;   // (theta_l, phi_l, theta_v, phi_e)
uniform sampler2D queries_h;   // H
out vec2 colour;
void main()
{
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 q = texelFetch(queries_a, px, 0);
    colour = ft_lookup_angles(q.x, q.y, q.z, q.w, texelFetch(queries_h, px, 0).r);
}
"""


@pytest.fixture(scope="module")
def ctx():
    try:
        c = moderngl.create_standalone_context(backend="egl")
    except Exception as exc:  # no EGL driver on this machine
        pytest.skip(f"no headless OpenGL context (EGL): {exc}")
    yield c
    c.release()


@pytest.fixture(scope="module")
def table(small_tab):
    return from_tabulated(small_tab)


def _render(ctx, shader, gpu, size, uniforms=None, textures=(), expand=True):
    prog = ctx.program(vertex_shader=VERTEX, fragment_shader=gl.expand_includes(shader) if expand else shader)
    quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4").tobytes())
    vao = ctx.vertex_array(prog, [(quad, "2f", "pos")])
    target = ctx.texture(size, 2, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[target])
    fbo.use()
    gpu.bind(prog)
    for unit, (name, tex) in enumerate(textures, start=2):
        tex.use(location=unit)
        prog[name].value = unit
    for k, v in (uniforms or {}).items():
        prog[k].value = v
    vao.render(moderngl.TRIANGLE_STRIP)
    out = np.frombuffer(fbo.read(components=2, dtype="f4"), dtype=np.float32).reshape(size[1], size[0], 2)
    for o in (vao, quad, fbo, target, prog):
        o.release()
    return out.astype(np.float64)


def _sphere_reference(table, light, H_math):
    c = (np.arange(SIZE) + 0.5) / SIZE * 2.0 - 1.0
    x, y = np.meshgrid(c, c)  # row = gl_FragCoord.y (fbo.read returns the bottom row first)
    r2 = x * x + y * y
    inside = r2 <= 0.95
    n = np.stack([x, y, np.sqrt(np.clip(1.0 - r2, 0.0, None))], axis=-1)
    tangent = np.stack([-n[..., 2], np.zeros_like(x), n[..., 0]], axis=-1)
    b = 0.5 + 0.5 * np.sin(7.0 * x + 3.0 * y)
    view = np.broadcast_to([0.0, 0.0, 1.0], n.shape)
    want = table.eval_world(np.broadcast_to(light, n.shape), view, np.where(inside[..., None], tangent, 1.0),
                            np.where(inside[..., None], n, [0.0, 0.0, 1.0]), H_math, topology=b)
    return want, inside


LIGHT = np.array([0.5, 0.6, 0.62]) / np.linalg.norm([0.5, 0.6, 0.62])


def test_limits_are_queried(ctx):
    lim = gl.limits(ctx)
    assert lim["max_texture_size"] >= 1024 and lim["max_array_texture_layers"] >= 256


def test_sphere_render_matches_the_python_loader(ctx, table):
    gpu = gl.upload(ctx, table)
    assert gpu.layout.layers == 1 and gpu.layout.width * gpu.layout.rows >= table.data.size // 2
    got = _render(ctx, SPHERE, gpu, (SIZE, SIZE), {"size": (SIZE, SIZE), "light": tuple(LIGHT), "H_math": 0.9})
    gpu.release()
    want, inside = _sphere_reference(table, LIGHT, 0.9)
    assert (got[~inside] == -1.0).all()
    peak = table.peaks
    err = np.abs(got[inside] - want[inside]) / peak
    assert err.max() <= 1e-3, f"max error {err.max(axis=0)} of the peak"
    # the picture holds a lit sphere with a highlight, and a shadowed side where L·N ≤ 0
    lit = want[inside][:, 0] > 0.2 * peak[0]
    assert lit.mean() > 0.3 and (want[inside][:, 1] > 0.1 * peak[1]).sum() > 20
    assert (got[inside][:, 0] == 0).sum() > 50


def test_layout_across_rows_and_layers(ctx, table):
    """A narrow texture of few rows per layer spreads the cells over many layers: same picture."""
    whole = gl.upload(ctx, table)
    split = gl.upload(ctx, table, width=97, rows=31)
    assert split.layout.layers > 10 and split.layout.width == 97
    uniforms = {"size": (SIZE, SIZE), "light": tuple(LIGHT), "H_math": 1.3}
    a = _render(ctx, SPHERE, whole, (SIZE, SIZE), uniforms)
    b = _render(ctx, SPHERE, split, (SIZE, SIZE), uniforms)
    np.testing.assert_array_equal(a, b)
    whole.release()
    split.release()


@pytest.mark.parametrize("kind", ["5-D", "4-D"])
def test_random_angles_match_the_python_loader(ctx, table, runtime, rng, kind):
    if kind == "4-D":  # a fixed-height table with uneven axes
        table = from_tabulated(tabulate(make_spec("hast2006", theta_l=5, phi_l=9, theta_v=7, phi_e=6, height=0.4),
                                        runtime))
    w, h = 64, 40
    q = rng.uniform(-HP, HP, (h, w, 4))
    q[:3] = rng.choice([-HP, HP], (3, w, 4))  # the horizon and the poles: clamped
    H = rng.uniform(-0.2, 1.9, (h, w))  # beyond [0, √3] too: clamped
    qa = ctx.texture((w, h), 4, q.astype("f4").tobytes(), dtype="f4")
    qh = ctx.texture((w, h), 1, H.astype("f4").tobytes(), dtype="f4")
    gpu = gl.upload(ctx, table)
    got = _render(ctx, ANGLES, gpu, (w, h), textures=[("queries_a", qa), ("queries_h", qh)])
    qf = q.astype(np.float32).astype(np.float64)  # the shader sees float32 inputs
    want = table.eval_angles(*np.moveaxis(qf, -1, 0), H.astype(np.float32) if table.has_height else None)
    assert np.abs(got - want).max() <= 1e-3 * table.peaks.max()
    for o in (qa, qh):
        o.release()
    gpu.release()


def test_include_ships_and_expands():
    src = gl.glsl_source()
    assert "vec2 ft_lookup_world(" in src and "uniform sampler2DArray ft_data;" in src
    assert gl.glsl_path().is_file() and gl.glsl_path().name == "fibertab.glsl"
    out = gl.expand_includes('#version 330 core\n  #include "fibertab.glsl"\nvoid main() {}\n')
    assert out.startswith("#version 330 core\n") and "ft_locate" in out and "#include" not in out.split("\n")[1]
    with pytest.raises(ValueError, match="no line"):
        gl.expand_includes("#version 330 core\nvoid main() {}\n")


def test_moderngl_include_directive(ctx, table):
    # moderngl's own #include finds the file once registered: the same picture as expanded
    gl.register_include(ctx)
    gpu = gl.upload(ctx, table)
    uniforms = {"size": (SIZE, SIZE), "light": tuple(LIGHT), "H_math": 0.5}
    prog = ctx.program(vertex_shader=VERTEX, fragment_shader=SPHERE)
    assert "ft_data" in prog
    prog.release()
    np.testing.assert_array_equal(_render(ctx, SPHERE, gpu, (SIZE, SIZE), uniforms),
                                  _render(ctx, SPHERE, gpu, (SIZE, SIZE), uniforms, expand=False))
    gpu.release()


def test_too_large_tables_are_refused():
    with pytest.raises(gl.GLError, match="GL_MAX_ARRAY_TEXTURE_LAYERS"):
        gl.Layout.plan(10**9, max_size=4096, max_layers=16)
    lay = gl.Layout.plan(35_610_624, max_size=16384, max_layers=2048)
    assert (lay.width, lay.rows, lay.layers) == (8192, 4347, 1)


def test_the_readme_include_line_expands():
    """The include line exactly as the README prints it, trailing comment and all."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    line = next(l for l in readme.splitlines() if re.match(r'\s*#include "fibertab\.glsl"', l))
    assert "//" in line  # the README's line carries a comment
    out = gl.expand_includes(f"#version 330 core\n{line}\nvoid main() {{}}\n")
    assert "ft_shade_world" in out and "#include" not in out.split("\n")[1]
    out = gl.expand_includes('#version 330 core\n#include "fibertab.glsl" /* the table */\nvoid main() {}\n')
    assert "ft_locate" in out


def test_gl_is_an_attribute_of_the_package():
    """``import fibertab`` then ``fibertab.gl.upload`` (the short name of fibertab.loaders.gl), without
    importing moderngl on import."""
    import subprocess
    import sys

    code = ("import sys, fibertab; assert 'moderngl' not in sys.modules and 'fibertab.loaders.gl' not in sys.modules; "
            "assert callable(fibertab.gl.upload) and callable(fibertab.shading.shade); "
            "assert fibertab.gl is sys.modules['fibertab.loaders.gl']; "
            "assert 'moderngl' not in sys.modules; print('ok')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_half_float_upload_and_half_tables(ctx, table, runtime, tmp_path):
    """upload(dtype='f2') stores RG16F texels, half the memory, within half precision of the
    float upload; a table exported with --precision half loads and uploads as half by default,
    losing nothing."""
    from fibertab.io.exrio import write_table
    from fibertab.loaders.table import load

    full = gl.upload(ctx, table)
    half = gl.upload(ctx, table, dtype="f2")
    assert full.dtype == "f4" and half.dtype == "f2"
    assert half.data.dtype == "f2" and full.data.dtype == "f4"
    assert 1.9 < full.nbytes / half.nbytes < 2.01
    uniforms = {"size": (SIZE, SIZE), "light": tuple(LIGHT), "H_math": 0.9}
    a = _render(ctx, SPHERE, full, (SIZE, SIZE), uniforms)
    b = _render(ctx, SPHERE, half, (SIZE, SIZE), uniforms)
    assert np.abs(a - b).max() <= 2 ** -10 * table.peaks.max()
    for o in (full, half):
        o.release()
    with pytest.raises(ValueError, match="unknown texel type"):
        gl.upload(ctx, table, dtype="f8")
    spec = make_spec("hast2006", theta_l=8, phi_l=8, theta_v=8, phi_e=8, heights=3, precision="half")
    path = write_table(tmp_path / "half.exr", tabulate(spec, runtime))
    ht = load(path)
    gpu = gl.upload(ctx, ht)
    assert gpu.dtype == "f2"
    got = _render(ctx, SPHERE, gpu, (SIZE, SIZE), uniforms)
    want, inside = _sphere_reference(ht, LIGHT, 0.9)
    assert np.abs(got[inside] - want[inside]).max() <= 1e-3 * ht.peaks.max()
    gpu.release()


TEXELS = """
#version 330 core
#include "fibertab.glsl"
uniform sampler2D texels;
uniform float H_math;
out vec2 colour;
void main()
{
    float b = texelFetch(texels, ivec2(gl_FragCoord.xy), 0).r;
    colour = vec2(ft_effective_height(H_math, b), b);
}
"""


def test_topology_texels_outside_the_unit_interval_are_saturated(ctx, table):
    """FORMAT.md §9: a shader cannot refuse a texel outside [0, 1]; ft_effective_height saturates
    it (b < 0 as 0, b > 1 as 1) and takes NaN as ½, and inside [0, 1] is the Python rule."""
    b = np.array([-1.0, -1e-6, 0.0, 0.3, 1.0, 1.5, 7.0, np.nan], dtype=np.float32)
    tex = ctx.texture((b.size, 1), 1, b.tobytes(), dtype="f4")
    gpu = gl.upload(ctx, table)
    for H_math in (0.1, 0.9, 1.6):
        got = _render(ctx, TEXELS, gpu, (b.size, 1), {"H_math": H_math}, textures=[("texels", tex)])[0, :, 0]
        saturated = np.where(np.isnan(b), 0.5, np.clip(b, 0.0, 1.0))
        from fibertab.topology import effective_height

        np.testing.assert_allclose(got, effective_height(H_math, saturated), rtol=0, atol=1e-6)
    gpu.release()
    tex.release()


# --- factored tables (docs/FORMAT.md §13) ----------------------------------------------------

@pytest.fixture(scope="module")
def factored_tables():
    from fibertab.tabulate.factored import make_factored_spec, tabulate_reference

    def make(**kw):
        return from_tabulated(tabulate_reference(make_factored_spec("hast2006", phi_l=9, phi_e=11, r_samples=7, **kw)))

    return {"5-D": make(heights=4), "4-D": make(height=0.4), "5-D brdf": make(heights=3, quantity="brdf"),
            "spec_cos": make(heights=3, params={"spec_cos": True})}


def _intensity_peaks(table):
    """The largest (I_d, I_s) of the table's intensities: D's largest value and G's (r = 0)."""
    return np.array([float(table.D.max()), float(table.G_hat[..., 0].max())])


def _factored_tolerance(ctx, table):
    """1e-3 of the intensities' peak (float32 angles and arithmetic, as for dense tables), plus
    what 8-bit filter weights may add (gl.filter_error_bound) unless the GL is llvmpipe, which
    filters in float32."""
    tol = 1e-3 * _intensity_peaks(table)
    if "llvmpipe" not in ctx.info["GL_RENDERER"]:
        tol = tol + gl.filter_error_bound(table)
    return tol


@pytest.mark.parametrize("name", ["5-D", "4-D", "5-D brdf", "spec_cos"])
@pytest.mark.parametrize("kind", [None, "factored"])
def test_factored_random_angles_match_the_python_loader(ctx, factored_tables, rng, name, kind):
    """ft_lookup_angles of a factored table (hardware trilinear filtering, closed-form index maps)
    against FactoredTable.eval_angles at random angles, the horizon and the poles included, through
    the include as it ships (the kind a uniform) and compiled for the factored kind alone."""
    table = factored_tables[name]
    w, h = 64, 40
    q = rng.uniform(-HP, HP, (h, w, 4))
    q[:3] = rng.choice([-HP, HP], (3, w, 4))
    H = rng.uniform(-0.2, 1.9, (h, w))
    qa = ctx.texture((w, h), 4, q.astype("f4").tobytes(), dtype="f4")
    qh = ctx.texture((w, h), 1, H.astype("f4").tobytes(), dtype="f4")
    gpu = gl.upload(ctx, table)
    assert isinstance(gpu, gl.GLFactoredTable) and gpu.nbytes == table.values.nbytes
    shader = gl.expand_includes(ANGLES, kind)
    got = _render(ctx, shader, gpu, (w, h), textures=[("queries_a", qa), ("queries_h", qh)], expand=False)
    qf = q.astype(np.float32).astype(np.float64)
    want = table.eval_angles(*np.moveaxis(qf, -1, 0), H.astype(np.float32) if table.has_height else None)
    if table.quantity == "brdf":  # compare intensities: a brdf value is one over N·L' (up to 1/0.001) larger
        nl = np.cos(np.clip(qf[..., 0], -HP + 1e-3, HP - 1e-3)) * np.cos(np.clip(qf[..., 1], *table.axes[0].samples[[0, -1]]))
        got, want = got * nl[..., None], want * nl[..., None]
    err = np.abs(got - want).reshape(-1, 2).max(axis=0)
    peaks = _intensity_peaks(table)
    assert (err <= _factored_tolerance(ctx, table)).all(), f"max error {err} against peaks {peaks}"
    assert (want[..., 1] > 0.1 * peaks[1]).sum() > 20  # the lobe is in the sample
    for o in (qa, qh):
        o.release()
    gpu.release()


def test_factored_sphere_render_matches_the_python_loader(ctx, factored_tables):
    """ft_lookup_world (the vector path, θ from its sine and cosine) with a topology map."""
    table = factored_tables["5-D"]
    gpu = gl.upload(ctx, table)
    got = _render(ctx, SPHERE, gpu, (SIZE, SIZE), {"size": (SIZE, SIZE), "light": tuple(LIGHT), "H_math": 0.9})
    gpu.release()
    want, inside = _sphere_reference(table, LIGHT, 0.9)
    assert (got[~inside] == -1.0).all()
    err = np.abs(got[inside] - want[inside]).max(axis=0)
    assert (err <= _factored_tolerance(ctx, table)).all(), f"max error {err} against peaks {table.peaks}"
    assert (want[inside][:, 1] > 0.1 * _intensity_peaks(table)[1]).sum() > 20 and (got[inside][:, 0] == 0).sum() > 50


def test_one_program_shades_with_either_kind(ctx, factored_tables, table):
    """A program compiled once (the include as it ships) renders a dense and a factored table, each
    as its own program compiled for its kind alone renders it: bind() sets ft_kind and keeps the
    samplers of different types on different units."""
    uniforms = {"size": (SIZE, SIZE), "light": tuple(LIGHT), "H_math": 0.7}
    prog = ctx.program(vertex_shader=VERTEX, fragment_shader=gl.expand_includes(SPHERE))
    assert "ft_D" in prog and "ft_data" in prog
    prog.release()
    for t in (table, factored_tables["5-D"], table):
        gpu = gl.upload(ctx, t)
        both = _render(ctx, SPHERE, gpu, (SIZE, SIZE), uniforms)
        alone = _render(ctx, gl.expand_includes(SPHERE, t), gpu, (SIZE, SIZE), uniforms, expand=False)
        np.testing.assert_allclose(both, alone, rtol=0, atol=1e-6)
        want, inside = _sphere_reference(t, LIGHT, 0.7)
        assert np.abs(both[inside] - want[inside]).max() <= 1e-3 * t.peaks.max() + gl.filter_error_bound(t).max() \
            if t.kind == "factored" else 1e-3 * t.peaks.max()
        gpu.release()


def test_kind_defines_and_refusals(ctx, factored_tables):
    assert gl.glsl_source("factored").startswith("#define FT_FACTORED 1\n")
    fixed = gl.glsl_source(factored_tables["4-D"])  # a table: its warps, powers and quantity too
    assert fixed.startswith("#define FT_FACTORED 1\n#define FT_WARPS int[4](1, 1, 0, 2)\n")
    assert "#define FT_POW_D 1.0\n#define FT_POW_S 0.0\n#define FT_BRDF 0\n" in fixed
    assert "#define FT_BRDF 1\n" in gl.glsl_source(gl.upload(ctx, factored_tables["5-D brdf"]))
    assert gl.glsl_source("dense").startswith("#define FT_FACTORED 0\n")
    assert not gl.glsl_source().startswith("#define")
    with pytest.raises(ValueError, match="unknown table kind"):
        gl.glsl_source("sparse")
    with pytest.raises(ValueError, match="two 3-D textures"):
        gl.upload(ctx, factored_tables["4-D"], width=64)
    from fibertab.tabulate.factored import make_factored_spec, tabulate_reference

    wide = tabulate_reference(make_factored_spec("hast2006", {"exponent": 3.0}, phi_l=6, phi_e=6, heights=2,
                                                 r_samples=4))
    conserving = from_tabulated(wide).energy_conserving()
    assert conserving.energy is not None  # n = 3: the specular albedo exceeds 1 somewhere
    with pytest.raises(ValueError, match="energy-conserving"):
        gl.upload(ctx, conserving)


def test_filter_error_bound_is_what_8_bit_weights_can_move():
    """filter_error_bound: 2^-8 of the largest neighbour step, summed over the filtered axes."""
    from fibertab.loaders.factored import FactoredTable

    class Fake:  # D = x along φ_E alone, Ĝ = 3 x along r alone
        pass

    t = Fake()
    v = np.zeros((2, 3, 5))
    v[..., 0] = np.arange(3)[None, :]
    v[..., 1:] = 3.0 * np.arange(4)[None, None, :]
    t.values = v
    t.kappa = 0.0
    t.r_axis = Fake()
    t.r_axis.samples = np.arange(4.0)
    np.testing.assert_allclose(gl.filter_error_bound(t), [1.0 / 256, 3.0 / 256])
    t.kappa = 3.0  # the r step between r_j and r_{j+1} reaches I_s at most 1/√(1 + κ r_j) = 1 at r_0 = 0
    np.testing.assert_allclose(gl.filter_error_bound(t), [1.0 / 256, 3.0 / 256])
    v[..., 1:] = 0.0
    v[1, ..., 2] = 2.0  # a φ_L step of 2 at r_1 = 1: used down to r_0 = 0, so not reduced
    np.testing.assert_allclose(gl.filter_error_bound(t), [1.0 / 256, (2.0 + 2.0) / 256])
    assert FactoredTable  # the real class holds ``values`` of this shape


def test_factored_default_fits_8_mb_of_gpu_memory(ctx, runtime):
    """The factored default (hast2006, n = 20) uploads as two 3-D textures of ≤ 8 MB together."""
    spec = make_spec(factored=True)
    table = from_tabulated(tabulate(spec, runtime))
    gpu = gl.upload(ctx, table)
    assert gpu.nbytes <= 8e6 and gpu.nbytes == table.values.nbytes
    assert (gpu.D.depth, gpu.G.depth) == (table.axis("H").count, table.axis("H").count * table.r_axis.count)
    gpu.release()
