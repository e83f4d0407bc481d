"""Lookup speed of the Python loader (and, with --gl, of the GLSL include).

    python bench/bench_lookup.py [--table FILE] [--points 1000000] [--repeat 3] [--gl]

Without --table the default hast2006 table (``make_spec()``) and a small 12^4 x 5 one are
tabulated in memory first. For each, the script prints lookups per second of
``Table.eval_angles`` at uniformly random points (the worst case for the caches: every lookup
gathers 32 cells from anywhere in the table), at the same points sorted by cell (what coherent
queries such as neighbouring pixels see), in small batches, and through ``Table.eval`` (unit
vectors) and ``Table.eval_world`` (world vectors and a frame per point). The best of --repeat
runs counts.
"""

from __future__ import annotations

import argparse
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table", help="a table file (default: tabulate the default and a small table)")
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--gl", action="store_true", help="also time the GLSL include (moderngl, EGL)")
    args = ap.parse_args()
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
