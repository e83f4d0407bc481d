"""The shader's close-up (fibertab/view/shaders/closeup.glsl) against its float64 NumPy twin
(fibertab.view.closeup), sample by sample, on seeded random tile positions, directions and heights.

Each fragment of a 64 x 64 target evaluates ``cu_sample`` for its own inputs (read from two
RGBA32F textures) and writes (i_d, i_s). float32 ray casts can flip a sample that lies within
~1e-5 of a shadow or hiding edge, or of a contact point; so the test asks that 99.5 % of the
samples agree to 2e-4 (absolute, the values lie in [0, 1]), and that the rest lie near an edge
(the NumPy sample moved by 1e-3 of a radius across the tile changes there)."""

from __future__ import annotations

import numpy as np
import pytest

from fibertab.view import closeup as cu

VS = """#version 330 core
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""
FS = """#version 330 core
#include "closeup.glsl"
uniform sampler2D u_a;   // x (fraction of the tile), H, L.x, L.y
uniform sampler2D u_b;   // L.z, V.x, V.y, V.z
uniform int u_model;     // 1 poulin1990, 2 hast2006
uniform float u_d;
uniform float u_h;
uniform float u_exponent;
uniform int u_blinn;
uniform int u_spec_cos;
out vec4 frag;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 a = texelFetch(u_a, p, 0);
    vec4 b = texelFetch(u_b, p, 0);
    CuProfile prof = u_model == 1 ? cu_poulin(u_d, u_h) : cu_hast(a.y);
    vec2 ds = cu_sample(a.x * prof.period, vec3(a.z, a.w, b.x), b.yzw, prof, u_exponent, u_blinn, u_spec_cos);
    frag = vec4(ds, 0.0, 1.0);
}
"""
N = 64


def _dirs(rng: np.random.Generator, n: int) -> np.ndarray:
    th, ph = rng.uniform(-1.45, 1.45, n), rng.uniform(-1.45, 1.45, n)
    return np.stack([np.sin(th), np.cos(th) * np.sin(ph), np.cos(th) * np.cos(ph)], axis=-1)


@pytest.fixture(scope="module")
def ctx():
    pytest.importorskip("moderngl")
    from fibertab.view import renderer as vr

    try:
        return vr.offscreen_context()
    except vr.ViewError as exc:
        pytest.skip(f"no headless OpenGL: {exc}")


@pytest.mark.parametrize("model,lobe,spec_cos", [("hast2006", "phong", False), ("hast2006", "blinn", False),
                                                 ("hast2006", "phong", True), ("poulin1990", "phong", False),
                                                 ("poulin1990", "blinn", True)])
def test_glsl_closeup_matches_numpy(ctx, model: str, lobe: str, spec_cos: bool) -> None:
    from importlib import resources

    rng = np.random.default_rng(2006)
    n = N * N
    x, H = rng.random(n), rng.uniform(0.0, np.sqrt(3.0), n)
    L, V = _dirs(rng, n), _dirs(rng, n)
    d, h, exponent = 3.0, 0.4, 20.0
    src = FS.replace('#include "closeup.glsl"',
                     (resources.files("fibertab.view") / "shaders" / "closeup.glsl").read_text(encoding="utf-8"))
    prog = ctx.program(vertex_shader=VS, fragment_shader=src)
    a = np.stack([x, H, L[:, 0], L[:, 1]], axis=-1).astype(np.float32)
    b = np.stack([L[:, 2], V[:, 0], V[:, 1], V[:, 2]], axis=-1).astype(np.float32)
    ta, tb = (ctx.texture((N, N), 4, t.tobytes(), dtype="f4") for t in (a, b))
    for t in (ta, tb):
        t.filter = (ctx.NEAREST, ctx.NEAREST)
    ta.use(0)
    tb.use(1)
    values = {"u_a": 0, "u_b": 1, "u_model": 1 if model == "poulin1990" else 2, "u_d": d, "u_h": h,
              "u_exponent": exponent, "u_blinn": int(lobe == "blinn"), "u_spec_cos": int(spec_cos)}
    for k, v in values.items():
        if k in prog:
            prog[k].value = v
    quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype=np.float32).tobytes())
    vao = ctx.vertex_array(prog, [(quad, "2f", "in_pos")])
    fbo = ctx.framebuffer(color_attachments=[ctx.texture((N, N), 4, dtype="f4")])
    fbo.use()
    ctx.viewport = (0, 0, N, N)
    vao.render(mode=ctx.TRIANGLE_STRIP)
    got = np.frombuffer(fbo.read(components=4, dtype="f4"), dtype=np.float32).reshape(n, 4)[:, :2]

    def ref(xs: np.ndarray) -> np.ndarray:
        prof = cu.profile(model, H, d=d, h=h) if model == "hast2006" else cu.profile(model, d=d, h=h)
        return cu.intensities(xs * prof.period, L, V, prof, exponent=exponent, lobe=lobe, spec_cos=spec_cos)

    want = ref(x)
    err = np.abs(got - want).max(axis=-1)
    ok = err <= 2e-4
    assert ok.mean() >= 0.995, f"{(~ok).sum()} of {n} samples differ; worst {err.max():.3g}"
    # the others sit at an edge: a nudge of 1e-3 across the tile changes the reference there
    edge = (np.abs(ref(x + 1e-3 / 4) - want).max(axis=-1) > 1e-3) | (np.abs(ref(x - 1e-3 / 4) - want).max(axis=-1) > 1e-3)
    assert edge[~ok].all(), f"{(~ok & ~edge).sum()} samples differ away from any edge; worst {err[~edge].max():.3g}"
    assert (want[:, 0] > 0).mean() > 0.2 and (want[:, 1] > 1e-3).mean() > 0.01  # lit samples and highlights
    for obj in (vao, quad, fbo, ta, tb, prog):
        obj.release()
