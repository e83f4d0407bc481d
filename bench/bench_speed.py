"""Tabulation speed against the NumPy reference and against this machine's peak.

    python bench/bench_speed.py              # the full run whose output BENCHMARKS.md quotes
    python bench/bench_speed.py --quick      # a smaller run

What it measures, in one run:

1. The device's single-precision peak, two ways: the nominal figure
   cores × SIMD lanes × FMA units × 2 flops × clock (cores from OpenCL, 16 lanes of AVX-512, two
   FMA units per core, the base clock from /proc/cpuinfo), and a measured one: an OpenCL kernel
   of independent float16 FMA chains. The fractions of peak are taken of the measured one, which
   the cores reach at their turbo clock.
2. The cost of each built-in the kernels call (sincos, exp, log1p, asin, acos, sqrt, divide),
   timed the same way and expressed in FMAs: a built-in that takes as long as k FMAs counts as
   2k flops.
3. The floating-point work per table cell, counted from the kernel source (the inventory in
   OPS below, per helper of kernels/fibertab.h), for the exponent's quadrature rule.
4. For several table sizes and exponents: the OpenCL export (cells per second, GFLOP/s, fraction
   of the measured peak), and the float64 NumPy reference on a random sample of the same table's
   cells (its cost per cell does not depend on the cell), with the ratio of the two.

Exports compute a quarter of the cells and mirror the rest (MODEL.md §8.1); the cells/s figures
count table cells, and the GFLOP/s count only the work the kernel did.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from fibertab.opencl import QuadratureRule, Runtime
from fibertab.tabulate import can_mirror, make_spec, storage_grid, tabulate

# Operations of each device helper (kernels/fibertab.h, hast2006.cl, ft_entry.h), counted from
# the source: "flop" counts add, sub, mul, min, max, compare and select as 1 and fma as 2;
# the built-ins are listed by name and weighted by their measured cost.
OPS: dict[str, dict[str, float]] = {
    "dirs": {"sincos": 2},
    "lobe_phong": {"flop": 20, "sin": 1, "sqrt": 2, "asin": 1, "div": 2, "sincos": 2},
    "hast_geometry": {"flop": 10, "asin": 1, "sqrt": 1},
    "occlude": {"flop": 24, "asin": 1, "acos": 1},
    "visible_arc": {"flop": 4, "sincos": 1},
    "arc_combine": {"flop": 3},
    "F_diff": {"flop": 9, "cos": 2, "sin": 1},
    "spec_integral": {"flop": 10},
    "piece": {"flop": 9},
    # the nodes' sin/cos are Taylor polynomials (ft_sincos_small): 11 FMAs, counted as flops
    "node": {"flop": 16 + 22, "log1p": 1, "exp": 1},
    "normalise": {"flop": 4, "cos": 1, "div": 2},
}
BUILTINS = ["sincos", "sin", "cos", "exp", "log1p", "asin", "acos", "sqrt", "div"]


def cell_inventory(exponent: float) -> dict[str, float]:
    """Operations per hast2006 cell (Phong lobe, intensities) for the exponent's quadrature."""
    rule = QuadratureRule.for_exponent(exponent)
    pieces = len(rule.breaks)
    total: dict[str, float] = {}

    def add(name: str, times: float = 1.0) -> None:
        for k, v in OPS[name].items():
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


def _time_kernel(rt: Runtime, src: str, name: str, gsize: int, *args) -> float:
    import pyopencl as cl

    prg = cl.Program(rt.ctx, src).build()
    knl = cl.Kernel(prg, name)
    knl(rt.queue, (gsize,), None, *args)
    rt.queue.finish()
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        knl(rt.queue, (gsize,), None, *args)
        rt.queue.finish()
        best = min(best, time.perf_counter() - t0)
    return best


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


def measure_builtins(rt: Runtime) -> tuple[float, dict[str, float]]:
    """(measured FMA peak in GFLOP/s, cost of each built-in in FMAs)."""
    import pyopencl as cl

    gsize = 2048 * rt.info.compute_units  # enough work that launch overhead does not count
    out = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, size=gsize * 64)
    a, b = np.float32(0.999), np.float32(1e-4)
    # a·b + c, which the compiler contracts into FMA instructions (the kernels do the same;
    # PoCL's fma() built-in is much slower on vectors)
    t_fma = _time_kernel(rt, _chain_kernel("{x} * a + b"), "chain", gsize, out, a, b)
    peak = gsize * ITER * CHAINS * 16 * 2 / t_fma / 1e9
    bodies = {
        "sincos": "sincos({x}, &tmp) * a + tmp * b",
        "sin": "sin({x}) * a + b", "cos": "cos({x}) * a + b",
        "exp": "exp(-{x}) * a + b", "log1p": "log1p({x}) * a + b",
        "asin": "asin({x}) * a + b", "acos": "acos({x}) * a + b - 1.0f",
        "sqrt": "sqrt({x}) * a + b", "div": "(b / ({x} + 1.0f)) * a + b",
    }
    costs = {}
    for name, body in bodies.items():
        src = _chain_kernel(body)
        if "tmp" in body:
            src = src.replace("int gid = get_global_id(0);", "int gid = get_global_id(0);\n    float16 tmp;")
        t = _time_kernel(rt, src, "chain", gsize, out, a, b)
        costs[name] = max(t / t_fma - 1.0, 0.0)  # minus the FMA every body has
    out.release()
    return peak, costs


def flops_per_cell(exponent: float, costs: dict[str, float]) -> tuple[float, float]:
    """(arithmetic flops, flop-equivalents with the built-ins weighted) per kernel-evaluated cell."""
    inv = cell_inventory(exponent)
    arith = inv.get("flop", 0.0)
    weighted = arith + sum(2.0 * costs[b] * inv.get(b, 0.0) for b in BUILTINS)
    return arith, weighted


def reference_rate(spec, sample: int, rng: np.random.Generator) -> float:
    """Cells per second of the float64 NumPy reference on a random sample of ``spec``'s cells."""
    grids = [g.ravel() for g in storage_grid(spec)]
    idx = rng.choice(spec.cells, size=min(sample, spec.cells), replace=False)
    pts = [g[idx] for g in grids]
    model = spec.model_obj
    t0 = time.perf_counter()
    for s in range(0, idx.size, 1 << 14):
        model.evaluate(*(p[s:s + (1 << 14)] for p in pts), params=spec.params, quantity=spec.quantity)
    return idx.size / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer sizes and exponents")
    ap.add_argument("--device", default=None)
    ap.add_argument("--sample", type=int, default=20000, help="cells the NumPy reference evaluates")
    ap.add_argument("--fma-units", type=int, default=2,
                    help="FMA units per core (2 on AVX-512 Xeons; one unit would need a clock above 5 GHz "
                         "to reach the measured FMA throughput here)")
    args = ap.parse_args()
    rt = Runtime(args.device)
    rng = np.random.default_rng(1)

    clock_ghz = None
    try:
        with open("/proc/cpuinfo") as fh:
            mhz = [float(line.split(":")[1]) for line in fh if line.startswith("cpu MHz")]
        clock_ghz = max(mhz) / 1000 if mhz else None
    except OSError:
        pass
    peak, costs = measure_builtins(rt)
    lanes = 16  # float16 chains
    print(f"# fibertab tabulation benchmark ({time.strftime('%Y-%m-%d')})")
    print(f"machine: {platform.machine()}, {os.cpu_count()} logical CPUs, clock {clock_ghz or '?'} GHz")
    print(f"OpenCL device: {rt.info.name} ({rt.info.platform}), {rt.info.compute_units} compute units, "
          f"kernel vector width {rt.vector_width}")
    nominal = peak
    if clock_ghz:
        nominal = rt.info.compute_units * lanes * args.fma_units * 2 * clock_ghz
        implied = peak / (rt.info.compute_units * lanes * args.fma_units * 2)
        print(f"peak, nominal: {rt.info.compute_units} cores x {lanes} lanes x {args.fma_units} FMA units x 2 flops x "
              f"{clock_ghz:.2f} GHz (the base clock in /proc/cpuinfo) = {nominal:.1f} GFLOP/s; the measured peak "
              f"implies {implied:.2f} GHz, i.e. turbo")
    print(f"peak, measured (independent float16 FMA chains): {peak:.1f} GFLOP/s")
    print("cost of the built-ins in FMAs (float16, throughput): "
          + ", ".join(f"{k} {v:.1f}" for k, v in costs.items()))
    print()

    sizes = [(16, 5), (24, 9), (32, 9), (48, 9)] if not args.quick else [(16, 5), (32, 9)]
    exponents = [1.0, 20.0, 100.0, 1000.0] if not args.quick else [20.0]
    print("| table (angles^4 x H) | cells | exponent | OpenCL s | OpenCL M cells/s | flops/cell (arith / weighted) "
          "| GFLOP/s weighted (arith) | of measured peak | NumPy ref cells/s | ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    ref_cache: dict[float, float] = {}
    runs = [(None, None, 20.0)] + [(r, nh, n) for r, nh in sizes
                                   for n in (exponents if (r, nh) == (32, 9) else [20.0])]
    for r, nh, n in runs:
        if r is None:  # the default export, `fibertab export -o OUT.exr`
            spec = make_spec("hast2006", {"exponent": n})
        else:
            spec = make_spec("hast2006", {"exponent": n}, theta_l=r, phi_l=r, theta_v=r, phi_e=r, heights=nh)
        tabulate(make_spec("hast2006", {"exponent": n}, theta_l=4, phi_l=4, theta_v=4, phi_e=4, heights=2), rt)
        best = float("inf")
        for _ in range(2):
            t0 = time.perf_counter()
            tabulate(spec, rt)
            best = min(best, time.perf_counter() - t0)
        computed = spec.cells / 4 if can_mirror(spec) else spec.cells
        arith, weighted = flops_per_cell(n, costs)
        gflops = computed * weighted / best / 1e9
        if n not in ref_cache:
            ref_cache[n] = reference_rate(spec, args.sample, rng)
        ref = ref_cache[n]
        rate = spec.cells / best
        label = "default: " + "x".join(str(a.count) for a in spec.axes) if r is None else f"{r}^4 x {nh}"
        print(f"| {label} | {spec.cells} | {n:g} | {best:.2f} | {rate / 1e6:.2f} | {arith:.0f} / {weighted:.0f} "
              f"| {gflops:.1f} ({computed * arith / best / 1e9:.1f}) | {gflops / peak:.0%} | {ref:.0f} | {rate / ref:.0f}x |")


if __name__ == "__main__":
    main()
