"""Tabulation speed: the fast kernel, the direct kernel and the NumPy reference, in one run.

    python bench/bench_speed.py              # the run whose output BENCHMARKS.md quotes
    python bench/bench_speed.py --quick      # fewer repetitions

For the default export (hast2006, n = 20) and for 32⁴ × 9 at n = 32, on the same cells:

* cells per second of the fast kernel (kernels/ft_tab.h, the default), of the direct kernel
  (kernels/ft_entry.h, every cell from scratch), of the direct kernel as fibertab 0.1.0 built
  it (FT_PLAIN_INLINE=1: PoCL then calls every helper and built-in instead of inlining it), and of
  the float64 NumPy reference on a random sample of the table's cells; their ratios;
* per computed cell (the kernels compute θ_L > 0, φ_L > 0 and mirror the rest): transcendental
  calls and arithmetic flops, counted from the kernel source (INVENTORY below; fma = 2 flops,
  add, sub, mul, min, max, compare = 1; built-ins are counted as calls, never as flops). The fast
  kernel's node evaluations per cell are counted by the kernel itself (FT_COUNT_NODES);
* the fraction of this machine's measured FMA peak (independent float16 FMA chains) that the
  arithmetic flops alone reach.

Then the fast kernel at a real exponent (20.5) against the integer one (20), and a whole export:
tabulation against the EXR write at each compression.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

import fibertab.tabulate.direct as direct  # the module itself: the benchmark swaps its model_defines
from fibertab.tabulate import KERNELS, QuadratureRule, fast_plan, make_spec, storage_grid, tabulate
from fibertab.tabulate._pages import output_array
from fibertab.tabulate.fast import _tabulate_fast
from fibertab.tabulate.opencl import Runtime

# --- what each kernel computes, counted from its source (hast2006, Phong, intensities) --------
# direct kernel, per cell (ft_entry.h ft_tabulate → hast2006.cl ft_model → fibertab.h)
DIRECT_OPS: dict[str, dict[str, float]] = {
    "dirs": {"calls": 2},                               # 2 sincos
    "lobe_phong": {"flop": 20, "calls": 8},             # sin, 2 sqrt, asin, 2 div, 2 sincos
    "hast_geometry": {"flop": 10, "calls": 2},          # asin, sqrt
    "occlude": {"flop": 24, "calls": 3},                # asin, acos, sqrt
    "visible_arc": {"flop": 4, "calls": 1},             # sincos
    "arc_combine": {"flop": 3},
    "F_diff": {"flop": 9, "calls": 3},                  # 2 cos, sin
    "spec_integral": {"flop": 10},
    "piece": {"flop": 9},
    "node": {"flop": 16 + 22, "calls": 2},              # log1p, exp; sin/cos are polynomials
    "normalise": {"flop": 4, "calls": 3},               # cos, 2 div
}


def direct_inventory(exponent: float) -> dict[str, float]:
    rule = QuadratureRule.for_exponent(exponent)
    pieces = len(rule.breaks)
    total: dict[str, float] = {}

    def add(name: str, times: float = 1.0) -> None:
        for k, v in DIRECT_OPS[name].items():
            total[k] = total.get(k, 0.0) + v * times

    add("dirs")
    add("lobe_phong")
    add("hast_geometry")
    for n_occ in (2, 4):  # the low fibre, the high fibre
        add("visible_arc", 2)
        add("occlude", 2 * n_occ)
        add("arc_combine")
        add("F_diff")
        add("spec_integral")
        add("piece", 2 * pieces)
        add("node", 2 * pieces * rule.nodes)
    add("normalise")
    return total


def fast_inventory(spec, nodes_per_cell: float) -> dict[str, float]:
    """Per computed cell of the fast kernel: the main pass, plus the setup passes shared out over
    the cells that use them (per (H, φ): 2 arcs; per triple: its nodes and header)."""
    n = float(spec.params.exponent)
    n_int = int(n)
    assert n == n_int, "the inventory counts the integer (squaring) path"
    nh, ntl, ntv, npl, npe = spec.storage_shape
    computed = spec.cells / 4  # both mirrors apply to the axes benchmarked here
    triples = nh * (npl // 2) * npe
    h_phi = nh * (npl + npe)
    pow_flops = (n_int.bit_length() - 1) + (bin(n_int).count("1") - 1)
    per_node = 2 + 1 + 1 + pow_flops + 2  # fma(A2, s, x0), 1 − x, max, the power, fma into the sum
    per_cell = 1 + 4 + 1 / 16 * 2  # ρ_L·J_n, two clamps; per pair and lane-vector: 1 − x0 and a division
    setup_node = 2 + 22 + 2 + 6 + 3  # node position, sin/cos polynomials, sin², weight, sort (≈)
    setup_triple = 40 + 2 * 30  # header and two arcs' intervals and F(b) − F(a), besides the nodes
    arcs_h_phi = 2 * 4 + 6 * 24 + 20  # the two arcs' occluders (ft_occlude) and ranges
    # nodes per triple ≈ what the cells evaluate at most; the setup places all of them
    return {
        "flop": per_node * nodes_per_cell + per_cell
        + (setup_triple + setup_node * _NODES_PER_TRIPLE[0]) * triples / computed
        + arcs_h_phi * h_phi / computed,
        "calls": (7 * triples + 24 * h_phi) / computed,  # sincos, cos φ_E, cos φ_L, 2 × (sin, cos); asin, acos, sqrt
        "divisions": 1 / 16 + 2 * triples / computed,
    }


_NODES_PER_TRIPLE = [0.0]  # filled in by nodes_per_cell()

# --- measurements ------------------------------------------------------------------------------
CHAINS = 12
ITER = 4096


def _chain_kernel(body: str) -> str:
    decl = "\n".join(f"    float16 x{i} = (float16)(0.1f + 0.001f * (gid + {i}));" for i in range(CHAINS))
    step = "\n".join(f"        x{i} = {body.format(x=f'x{i}')};" for i in range(CHAINS))
    total = " + ".join(f"x{i}" for i in range(CHAINS))
    return f"""
__kernel void chain(__global float16 *out, const float a, const float b)
{{
    int gid = get_global_id(0);
{decl}
    for (int it = 0; it < {ITER}; ++it) {{
{step}
    }}
    out[gid] = {total};
}}
"""


def fma_peak(rt: Runtime) -> float:
    """GFLOP/s of independent float16 FMA chains (a·b + c, which the compiler contracts)."""
    import pyopencl as cl

    gsize = 2048 * rt.info.compute_units
    out = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, size=gsize * 64)
    knl = cl.Program(rt.ctx, _chain_kernel("{x} * a + b")).build().chain
    a, b = np.float32(0.999), np.float32(1e-4)
    knl(rt.queue, (gsize,), None, out, a, b)
    rt.queue.finish()
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        knl(rt.queue, (gsize,), None, out, a, b)
        rt.queue.finish()
        best = min(best, time.perf_counter() - t0)
    out.release()
    return gsize * ITER * CHAINS * 16 * 2 / best / 1e9


def best_of(repeat: int, fn) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def nodes_per_cell(spec, rt: Runtime) -> float:
    """The quadrature nodes the fast kernel evaluated per computed cell, as it counts them."""
    tab = _tabulate_fast(spec, rt, None, None, True, {"FT_COUNT_NODES": 1})
    counts = tab.channels["specular"].astype(np.float64)
    # the nodes the setup placed per triple, for the setup's share of the work
    model = spec.model_obj
    k_max = fast_plan(model, spec.params, spec.quantity).k_max
    _NODES_PER_TRIPLE[0] = min(float(counts.max()), k_max)
    return float(counts.mean())


def reference_rate(spec, sample: int, rng: np.random.Generator) -> float:
    grids = [g.ravel() for g in storage_grid(spec)]
    idx = rng.choice(spec.cells, size=min(sample, spec.cells), replace=False)
    pts = [g[idx] for g in grids]
    t0 = time.perf_counter()
    for s in range(0, idx.size, 1 << 14):
        spec.model_obj.evaluate(*(p[s:s + (1 << 14)] for p in pts), params=spec.params, quantity=spec.quantity)
    return idx.size / (time.perf_counter() - t0)


def plain_inline_direct(spec, rt: Runtime) -> None:
    """The direct kernel built as in fibertab 0.1.0 (helpers not forced inline)."""
    orig = direct.model_defines
    direct.model_defines = lambda *a, **k: {**orig(*a, **k), "FT_PLAIN_INLINE": 1}
    try:
        direct._tabulate_direct(spec, rt, direct.DEFAULT_CHUNK, None, True)
    finally:
        direct.model_defines = orig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--device", default=None)
    ap.add_argument("--sample", type=int, default=20000, help="cells the NumPy reference evaluates")
    args = ap.parse_args()
    rt = Runtime(args.device)
    rng = np.random.default_rng(1)
    rep = 2 if args.quick else 3
    peak = fma_peak(rt)
    print(f"# fibertab tabulation benchmark ({time.strftime('%Y-%m-%d')})")
    print(f"machine: {platform.machine()}, {os.cpu_count()} logical CPUs; OpenCL device: {rt.info.name} "
          f"({rt.info.platform}), {rt.info.compute_units} compute units, vector width {rt.vector_width}")
    print(f"measured FMA peak (independent float16 FMA chains): {peak:.1f} GFLOP/s")
    print()
    grids = [("default export 24x56x18x64x23", make_spec("hast2006")),
             ("32^4 x 9", make_spec("hast2006", {"exponent": 32.0}, theta_l=32, phi_l=32, theta_v=32,
                                    phi_e=32, heights=9))]
    print("| table | n | cells | fast M cells/s | direct M cells/s | direct, 0.1.0 build | NumPy ref cells/s "
          "| fast / direct | fast / 0.1.0 direct | fast / NumPy |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    work = []
    for label, spec in grids:
        warm = make_spec("hast2006", spec.params, theta_l=4, phi_l=4, theta_v=4, phi_e=4, heights=2)
        for k in KERNELS:
            tabulate(warm, rt, kernel=k)
        plain_inline_direct(warm, rt)
        t_fast = best_of(rep, lambda: tabulate(spec, rt, kernel="fast"))
        t_direct = best_of(2, lambda: tabulate(spec, rt, kernel="direct"))
        t_plain = best_of(1, lambda: plain_inline_direct(spec, rt))
        ref = reference_rate(spec, args.sample, rng)
        n = spec.params.exponent
        r = lambda t: spec.cells / t  # noqa: E731
        print(f"| {label} | {n:g} | {spec.cells} | {r(t_fast) / 1e6:.1f} | {r(t_direct) / 1e6:.2f} "
              f"| {r(t_plain) / 1e6:.2f} | {ref:.0f} | {t_direct / t_fast:.1f}x | {t_plain / t_fast:.1f}x "
              f"| {r(t_fast) / ref:.0f}x |")
        work.append((label, spec, t_fast, t_direct))
    spec0 = grids[0][1]
    t_map = best_of(rep, lambda: [output_array(spec0.cells, np.float32) for _ in spec0.channels])
    outs = [output_array(spec0.cells, np.float32) for _ in spec0.channels]
    t_fill = best_of(rep, lambda: [o.fill(0.5) for o in outs])
    print()
    print(f"output floor of the default table ({spec0.cells * 8 / 2**20:.0f} MiB): mapping it (MAP_POPULATE) "
          f"{t_map:.3f} s, writing it once (NumPy fill, one core) {t_fill:.3f} s")
    print()
    print("Per computed cell (a quarter of the table's cells; the mirrors fill the rest), counted from the "
          "kernel source; arithmetic flops only against the measured FMA peak:")
    print()
    print("| table | kernel | nodes per cell | transcendental calls | divisions | arithmetic flops "
          "| arithmetic GFLOP/s | of measured peak |")
    print("|---|---|---|---|---|---|---|---|")
    for label, spec, t_fast, t_direct in work:
        computed = spec.cells / 4
        npc = nodes_per_cell(spec, rt)
        f = fast_inventory(spec, npc)
        d = direct_inventory(spec.params.exponent)
        nodes_direct = 4 * len(QuadratureRule.for_exponent(spec.params.exponent).breaks) \
            * QuadratureRule.for_exponent(spec.params.exponent).nodes
        for name, inv, t, nodes, div in (("fast", f, t_fast, f"{npc:.1f}", f["divisions"]),
                                         ("direct", d, t_direct, f"{nodes_direct}", 4)):
            gf = computed * inv["flop"] / t / 1e9
            print(f"| {label} | {name} | {nodes} | {inv['calls']:.2f} | {div:.2f} | {inv['flop']:.0f} "
                  f"| {gf:.1f} | {gf / peak:.1%} |")
    print()
    spec20 = make_spec("hast2006")
    spec_real = make_spec("hast2006", {"exponent": 20.5})
    tabulate(make_spec("hast2006", {"exponent": 20.5}, theta_l=4, phi_l=4, theta_v=4, phi_e=4, heights=2), rt)
    t_int = best_of(rep, lambda: tabulate(spec20, rt))
    t_real = best_of(rep, lambda: tabulate(spec_real, rt))
    print(f"real exponent: default export at n = 20.5 (2^(n log2 b), fitted polynomials) {t_real:.3f} s "
          f"against n = 20 (squaring) {t_int:.3f} s: {t_real / t_int:.2f}x the time")
    print()
    from fibertab.io import exrio

    tab = tabulate(spec20, rt)
    t_tab = best_of(rep, lambda: tabulate(spec20, rt))
    with tempfile.TemporaryDirectory() as tmp:
        print("| whole export of the default table | seconds | export / tabulation | file MiB |")
        print("|---|---|---|---|")
        print(f"| tabulation (fast kernel) | {t_tab:.3f} | 1.0 | |")
        for comp in ("zip", "piz", "none"):
            path = Path(tmp) / f"t_{comp}.exr"
            t_w = best_of(1, lambda: exrio.write_table(path, tab, overwrite=True, compression=comp))
            print(f"| + EXR write, {comp} | {t_tab + t_w:.2f} | {(t_tab + t_w) / t_tab:.1f} "
                  f"| {path.stat().st_size / 2**20:.0f} |")


if __name__ == "__main__":
    main()
