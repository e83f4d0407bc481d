"""Lookup speed of the Python loader (and, with --gl, of the GLSL include).

    python bench/bench_lookup.py [--table FILE] [--points 1000000] [--repeat 3] [--gl]
    python bench/bench_lookup.py --shade [--repeat 3]

Without --table the default hast2006 table (``make_spec()``) and a small 12^4 x 5 one are
tabulated in memory first. For each, the script prints lookups per second of
``Table.eval_angles`` at uniformly random points (the worst case for the caches: every lookup
gathers 32 cells from anywhere in the table), at the same points sorted by cell (what coherent
queries such as neighbouring pixels see), in small batches, and through ``Table.eval`` (unit
vectors) and ``Table.eval_world`` (world vectors and a frame per point). The best of --repeat
runs counts.

With --shade it times a full-screen 960 x 540 pass of ``ft_shade_world`` (one light, a normal
and a fibre tangent per pixel, the height from a procedural topology map) from the dense default
table (``make_spec()``) and the factored default (``make_spec(factored=True)``), against a plain
Blinn–Phong pass of the same geometry in the same GL context (moderngl, EGL), and prints the
textures' GPU memory. The factored table is timed through the include as it ships (the kind a
uniform, both paths compiled), compiled for its kind alone (``expand_includes(fs, "factored")``)
and compiled for the table (``expand_includes(fs, table)``: also its warps, powers and quantity
as constants). The programs are timed in turn, round after round, the best round counting.
Then the factored lookups against the Python loader at 20 000 random angles, and the bound of
8-bit filter weights (:func:`fibertab.loaders.gl.filter_error_bound`).
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from typing import Any, Callable

import numpy as np

from fibertab.frame import direction
from fibertab.loaders.table import Table, from_tabulated, load

HP = 0.5 * np.pi


def best(fn: Callable[[], Any], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def points(table: Table, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    pts = [rng.uniform(-HP, HP, n) for _ in range(4)]
    if table.has_height:
        pts.append(rng.uniform(0.0, np.sqrt(3.0), n))
    return pts


def bench_table(label: str, table: Table, n: int, repeat: int, rng: np.random.Generator) -> None:
    shape = "x".join(str(c) for c in table.shape)
    print(f"\n{label}: {table.model} {shape} = {table.data.size // 2 / 1e6:.2f} M cells, "
          f"{table.data.nbytes / 2**20:.0f} MiB")
    pts = points(table, n, rng)
    H = pts[4] if table.has_height else None
    rows: list[tuple[str, float]] = []
    rows.append(("eval_angles, random points", n / best(lambda: table.eval_angles(*pts), repeat)))
    order = np.lexsort(pts[::-1])
    sorted_pts = [p[order] for p in pts]
    rows.append(("eval_angles, points sorted by cell", n / best(lambda: table.eval_angles(*sorted_pts), repeat)))
    L, V = direction(pts[0], pts[1]), direction(pts[2], pts[3])
    rows.append(("eval, unit vectors (T, B, N)", n / best(lambda: table.eval(L, V, H), repeat)))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    T, N = np.broadcast_to(q[:, 0], L.shape), np.broadcast_to(q[:, 2], L.shape)
    Lw, Vw = L @ q.T, V @ q.T
    rows.append(("eval_world, world vectors + frame per point",
                 n / best(lambda: table.eval_world(Lw, Vw, T, N, H), repeat)))
    for batch in (1, 100, 10000):
        k = max(1, min(n, 20000) // batch)
        chunks = [[p[i * batch:(i + 1) * batch] for p in pts] for i in range(k)]

        def run() -> None:
            for c in chunks:
                table.eval_angles(*c)

        rows.append((f"eval_angles, batches of {batch}", k * batch / best(run, repeat)))
    for name, rate in rows:
        print(f"  {name:<46} {rate / 1e6:8.3f} M lookups/s")


def bench_gl(table: Table, n: int, rng: np.random.Generator) -> None:
    import moderngl

    from fibertab.loaders import gl

    ctx = moderngl.create_standalone_context(backend="egl")
    side = int(np.sqrt(n))
    vs = "#version 330 core\nin vec2 pos; void main() { gl_Position = vec4(pos, 0.0, 1.0); }"
    fs = """#version 330 core
#include "fibertab.glsl"
uniform sampler2D qa; uniform sampler2D qh; out vec2 colour;
void main() { ivec2 p = ivec2(gl_FragCoord.xy); vec4 q = texelFetch(qa, p, 0);
              colour = ft_lookup_angles(q.x, q.y, q.z, q.w, texelFetch(qh, p, 0).r); }"""
    prog = ctx.program(vertex_shader=vs, fragment_shader=gl.expand_includes(fs))
    pts = points(table, side * side, rng)
    qa = ctx.texture((side, side), 4, np.stack(pts[:4], -1).astype("f4").tobytes(), dtype="f4")
    h = pts[4] if table.has_height else np.zeros(side * side)
    qh = ctx.texture((side, side), 1, h.astype("f4").tobytes(), dtype="f4")
    gpu = gl.upload(ctx, table)
    gpu.bind(prog)
    qa.use(2)
    qh.use(3)
    prog["qa"].value, prog["qh"].value = 2, 3
    quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4").tobytes())
    vao = ctx.vertex_array(prog, [(quad, "2f", "pos")])
    fbo = ctx.framebuffer(color_attachments=[ctx.texture((side, side), 2, dtype="f4")])
    fbo.use()

    def run() -> None:
        vao.render(moderngl.TRIANGLE_STRIP)
        ctx.finish()

    run()
    rate = side * side / best(run, 3)
    print(f"  GLSL ft_lookup_angles on {ctx.info['GL_RENDERER']}: {rate / 1e6:8.3f} M lookups/s "
          f"({gpu.layout.width} x {gpu.layout.rows} x {gpu.layout.layers} texels)")


SHADE_VS = "#version 330 core\nin vec2 pos; void main() { gl_Position = vec4(pos, 0.0, 1.0); }"
# the same geometry for every pass: a sphere-like normal field over the whole screen, fibres wound
# about the vertical axis, the height from a procedural topology map
SHADE_GEOMETRY = """
uniform vec2 size; uniform vec3 light; uniform vec3 kd; uniform vec3 ks; out vec4 colour;
void geometry(out vec3 n, out vec3 t, out vec3 v, out float b)
{
    vec2 p = 1.9 * gl_FragCoord.xy / size - 0.95;
    n = normalize(vec3(p, sqrt(max(1.0 - dot(p, p), 0.05))));
    t = vec3(-n.z, 0.0, n.x);
    v = vec3(0.0, 0.0, 1.0);
    b = 0.5 + 0.5 * sin(7.0 * p.x + 3.0 * p.y);
}
"""
SHADE_FT = """#version 330 core
#include "fibertab.glsl"
""" + SHADE_GEOMETRY + """
void main() { vec3 n, t, v; float b; geometry(n, t, v, b);
              colour = vec4(ft_shade_world(light, v, t, n, ft_effective_height(0.9, b), kd, ks), 1.0); }"""
SHADE_BLINN = """#version 330 core
""" + SHADE_GEOMETRY + """
void main() { vec3 n, t, v; float b; geometry(n, t, v, b);
              vec3 h = normalize(light + v);
              float nl = max(dot(n, light), 0.0);
              colour = vec4(kd * (0.3183098861837907 * nl) + ks * pow(max(dot(n, h), 0.0), 20.0 + b) * nl, 1.0); }"""


def bench_shade(repeat: int) -> None:
    import moderngl

    from fibertab.loaders import gl
    from fibertab.loaders.table import from_tabulated
    from fibertab.tabulate import make_spec, tabulate

    size = (960, 540)
    ctx = moderngl.create_standalone_context(backend="egl")
    print(f"GLSL, a full-screen {size[0]} x {size[1]} pass on {ctx.info['GL_RENDERER']} (software GL on the CPU; "
          f"ratios within this run)")
    quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4").tobytes())
    fbo = ctx.framebuffer(color_attachments=[ctx.texture(size, 4, dtype="f1")])
    fbo.use()
    light = tuple(np.array([0.5, 0.6, 0.62]) / np.linalg.norm([0.5, 0.6, 0.62]))

    def program(fs: str, gpu: Any = None) -> tuple[Any, Any, Any]:
        prog = ctx.program(vertex_shader=SHADE_VS, fragment_shader=fs)
        vao = ctx.vertex_array(prog, [(quad, "2f", "pos")])
        for k, v in {"size": size, "light": light, "kd": (0.6, 0.2, 0.2), "ks": (0.3, 0.3, 0.3)}.items():
            prog[k].value = v
        return prog, vao, gpu

    def timed(runs: dict[str, tuple[Any, Any, Any]], rounds: int) -> dict[str, float]:
        """Seconds per pass, the best of ``rounds`` rounds that time every program in turn (so that
        a busy spell of the shared CPU hits them alike)."""
        out = {k: math.inf for k in runs}
        for prog, vao, gpu in runs.values():  # warm up: compile, upload
            if gpu is not None:
                gpu.bind(prog)
            vao.render(moderngl.TRIANGLE_STRIP)
        ctx.finish()
        for _ in range(rounds):
            for name, (prog, vao, gpu) in runs.items():
                if gpu is not None:
                    gpu.bind(prog)
                t0 = time.perf_counter()
                for _ in range(4):
                    vao.render(moderngl.TRIANGLE_STRIP)
                ctx.finish()
                out[name] = min(out[name], (time.perf_counter() - t0) / 4)
        return out

    t0 = time.perf_counter()
    dense = from_tabulated(tabulate(make_spec()))
    t_dense = time.perf_counter() - t0
    t0 = time.perf_counter()
    factored = from_tabulated(tabulate(make_spec(factored=True)))
    t_fac = time.perf_counter() - t0
    print(f"  tables: dense default {'x'.join(map(str, dense.shape))} tabulated in {t_dense:.1f} s, "
          f"factored default {'x'.join(str(a.count) for a in factored.axes)} in {t_fac:.1f} s")
    g_dense = gl.upload(ctx, dense)
    g_fac = gl.upload(ctx, factored)
    runs = {"plain Blinn-Phong": program(SHADE_BLINN),
            "ft_shade_world, dense default": program(gl.expand_includes(SHADE_FT), g_dense),
            "ft_shade_world, factored default": program(gl.expand_includes(SHADE_FT), g_fac),
            "  compiled for the factored kind": program(gl.expand_includes(SHADE_FT, "factored"), g_fac),
            "  compiled for this table": program(gl.expand_includes(SHADE_FT, factored), g_fac)}
    memory = {"ft_shade_world, dense default": g_dense.nbytes}
    times = timed(runs, 3 * repeat)
    blinn = times["plain Blinn-Phong"]
    for name, t in times.items():
        nbytes = memory.get(name, g_fac.nbytes if "factored" in name or "table" in name else 0)
        mem = f"{nbytes / 1e6:8.2f} MB" if nbytes else " " * 11
        print(f"  {name:<44} {t * 1e3:8.2f} ms/pass {t / blinn:6.2f}x Blinn-Phong   GPU memory {mem}")
    g_dense.release()
    del dense
    # the lookups against the Python loader
    err, bound = factored_gl_error(ctx, factored, g_fac)
    print(f"  factored lookups, GLSL against the Python loader at 20000 random angles: max |difference| "
          f"{err[0]:.2e} (diffuse), {err[1]:.2e} (specular) of the peak; 8-bit filter weights would allow "
          f"up to {bound[0]:.2e}, {bound[1]:.2e}")
    g_fac.release()


def factored_gl_error(ctx: Any, table: Any, gpu: Any, n: int = 20000) -> tuple[np.ndarray, np.ndarray]:
    """max |GLSL − Python| / peak per channel at n random angles, and the 8-bit filter bound / peak."""
    import moderngl

    from fibertab.loaders import gl

    rng = np.random.default_rng(16)
    w = 200
    h = n // w
    q = rng.uniform(-HP, HP, (h, w, 4)).astype("f4")
    H = rng.uniform(0.0, np.sqrt(3.0), (h, w)).astype("f4")
    fs = """#version 330 core
#include "fibertab.glsl"
uniform sampler2D qa; uniform sampler2D qh; out vec2 colour;
void main() { ivec2 p = ivec2(gl_FragCoord.xy); vec4 q = texelFetch(qa, p, 0);
              colour = ft_lookup_angles(q.x, q.y, q.z, q.w, texelFetch(qh, p, 0).r); }"""
    prog = ctx.program(vertex_shader=SHADE_VS, fragment_shader=gl.expand_includes(fs))
    qa = ctx.texture((w, h), 4, q.tobytes(), dtype="f4")
    qh = ctx.texture((w, h), 1, H.tobytes(), dtype="f4")
    gpu.bind(prog)
    qa.use(2)
    qh.use(3)
    prog["qa"].value, prog["qh"].value = 2, 3
    quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4").tobytes())
    vao = ctx.vertex_array(prog, [(quad, "2f", "pos")])
    target = ctx.texture((w, h), 2, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[target])
    fbo.use()
    vao.render(moderngl.TRIANGLE_STRIP)
    got = np.frombuffer(fbo.read(components=2, dtype="f4"), dtype=np.float32).reshape(h, w, 2).astype(np.float64)
    want = table.eval_angles(*np.moveaxis(q.astype(np.float64), -1, 0), H.astype(np.float64) if table.has_height else None)
    for o in (vao, quad, fbo, target, qa, qh, prog):
        o.release()
    peak = table.peaks
    return np.abs(got - want).reshape(-1, 2).max(axis=0) / peak, gl.filter_error_bound(table) / peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table", help="a table file (default: tabulate the default and a small table)")
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--gl", action="store_true", help="also time the GLSL include (moderngl, EGL)")
    ap.add_argument("--shade", action="store_true",
                    help="only time full-screen ft_shade_world passes, dense and factored, against Blinn-Phong")
    args = ap.parse_args()
    if args.shade:
        bench_shade(args.repeat)
        return
    rng = np.random.default_rng(0)
    print(f"fibertab lookups on {platform.processor() or platform.machine()}, numpy {np.__version__}, "
          f"{args.points} points")
    if args.table:
        tables = [(args.table, load(args.table))]
    else:
        from fibertab.tabulate import make_spec, tabulate

        tables = [("default table (make_spec())", from_tabulated(tabulate(make_spec()))),
                  ("small table", from_tabulated(tabulate(make_spec(theta_l=12, phi_l=12, theta_v=12, phi_e=12,
                                                                    heights=5))))]
    for label, table in tables:
        bench_table(label, table, args.points, args.repeat, rng)
        if args.gl:
            bench_gl(table, min(args.points, 1 << 20), rng)


if __name__ == "__main__":
    main()
