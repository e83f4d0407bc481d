"""Builds: what an export and a sweep wait for, and the kernel speed, against 0.2.0's kernels.

    python bench/bench_builds.py [--baseline REF] [--rounds 5]

0.2.0 built one program per exponent (-D options); now a program depends on the model, the
kernel kind and the precision only, and every parameter is a kernel argument. The baseline is
a checkout of ``REF`` (default: the commit this work started from, whose kernels are 0.2.0's),
unpacked with ``git archive`` into a temporary folder and run in its own processes beside this
checkout's, so that both are measured in the same run, interleaved (A B A B ...), best of
``--rounds``. The machine may be shared: each figure is the best of its rounds, and the CPU
time (all threads of the process) is given beside the wall time of the kernel runs.

1. Kernel speed: ``tabulate`` of the default table (hast2006, n = 20) and of 32⁴ × 9 at n = 32
   (the issue's two grids), plus n = 20.5 and n = 1000 on the default grid, in two persistent
   processes (old, new) after each has built and compiled its kernels.
2. First export, whole processes (``fibertab export`` of the default table): with an empty
   PoCL cache (``POCL_CACHE_DIR`` a fresh folder), then with a warm cache at an exponent used
   before, at a whole exponent never used and at a real one never used.
3. A sweep over 16 exponents of 16⁴ × 5 tables on a 1-worker Dask cluster, split into build /
   tabulate / write (the manifest rows' timings) against its wall time: with an empty PoCL
   cache and with a warm one (other exponents than the first run's), for both checkouts.
"""

from __future__ import annotations

import argparse
import io
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: the commit before the kernel-argument change (issue 18): 0.2.0's kernels and host
BASELINE = "6465cb0"

WORKER = r"""
import sys, time
from fibertab.tabulate import make_spec, tabulate
from fibertab.tabulate.opencl import Runtime
rt = Runtime()
big = dict(theta_l=32, phi_l=32, theta_v=32, phi_e=32, heights=9)
grids = {"default": make_spec("hast2006"),
         "32": make_spec("hast2006", {"exponent": 32.0}, **big),
         "default-20.5": make_spec("hast2006", {"exponent": 20.5}),
         "default-1000": make_spec("hast2006", {"exponent": 1000.0})}
for g in grids.values():
    tabulate(g, rt)
print("ready", flush=True)
for line in sys.stdin:
    g, reps = line.split()
    wall = cpu = float("inf")
    for _ in range(int(reps)):
        t, c = time.perf_counter(), time.process_time()
        tabulate(grids[g], rt)
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    print(wall, cpu, flush=True)
"""


def checkout(ref: str, into: Path) -> Path:
    """The package, kernels and CLI of ``ref``, unpacked into ``into``."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", ref, "fibertab", "kernels", "cli"],
                         check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as t:
        t.extractall(into, filter="data")
    return into


def env_for(root: Path, cache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = f"{root}{os.pathsep}{root / 'cli'}"
    env["POCL_CACHE_DIR"] = str(cache)
    return env


def kernel_speed(sides: dict[str, dict[str, str]], rounds: int) -> None:
    procs = {}
    for name, env in sides.items():
        p = subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True, env=env, cwd=tempfile.gettempdir())
        if p.stdout.readline().strip() != "ready":
            raise SystemExit(f"the {name} worker did not start")
        procs[name] = p
    grids = [("default", "default export 24x56x18x64x23, n = 20"), ("32", "32^4 x 9, n = 32"),
             ("default-20.5", "default export, n = 20.5 (real)"), ("default-1000", "default export, n = 1000")]
    best: dict[tuple[str, str], tuple[float, float]] = {}
    for _ in range(rounds):
        for g, _label in grids:
            for name, p in procs.items():  # A B, A B, ...
                p.stdin.write(f"{g} 3\n")
                p.stdin.flush()
                wall, cpu = map(float, p.stdout.readline().split())
                w0, c0 = best.get((g, name), (float("inf"), float("inf")))
                best[(g, name)] = (min(w0, wall), min(c0, cpu))
    for p in procs.values():
        p.stdin.close()
        p.wait()
    print(f"Kernel speed: `tabulate()` best of {rounds} interleaved rounds (3 runs each); CPU = all threads")
    print()
    print("| table | 0.2.0 wall s | now wall s | now / 0.2.0 (wall) | 0.2.0 CPU s | now CPU s | now / 0.2.0 (CPU) |")
    print("|---|---|---|---|---|---|---|")
    for g, label in grids:
        (wo, co), (wn, cn) = best[(g, "0.2.0")], best[(g, "now")]
        print(f"| {label} | {wo:.3f} | {wn:.3f} | {wn / wo:.3f} | {co:.3f} | {cn:.3f} | {cn / co:.3f} |")
    print()


def export(env: dict[str, str], out: Path, exponent: float) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "fibertab_cli", "export", "-o", str(out), "-n", repr(exponent),
                           "--force", "-q"], env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        raise SystemExit(f"export failed: {proc.stderr}")
    return time.perf_counter() - t0


def first_exports(sides: dict[str, dict[str, str]], tmp: Path, rounds: int) -> None:
    results: dict[tuple[str, str], float] = {}
    for name, env in sides.items():  # cold: each side's empty cache
        results[(name, "cold")] = export(env, tmp / f"{name}.exr", 20.0)
    fresh = iter(range(1000))
    for r in range(rounds):
        for name, env in sides.items():
            k = next(fresh)
            for case, n in (("used", 20.0), ("new whole", float(37 + k)), ("new real", 23.37 + 0.01 * k)):
                t = export(env, tmp / f"{name}.exr", n)
                results[(name, case)] = min(results.get((name, case), float("inf")), t)
    print(f"First export of the default table, whole `fibertab export` processes (ZIP write included), "
          f"best of {rounds} interleaved rounds; cold: once, with an empty PoCL cache:")
    print()
    print("| export | 0.2.0 s | now s |")
    print("|---|---|---|")
    for case, label in (("cold", "cold cache, n = 20"), ("used", "warm cache, n = 20 (used before)"),
                        ("new whole", "warm cache, a whole n never used (37, 38, ...)"),
                        ("new real", "warm cache, a real n never used (23.37, 23.38, ...)")):
        print(f"| {label} | {results[('0.2.0', case)]:.2f} | {results[('now', case)]:.2f} |")
    print()
    for case in ("new whole", "new real"):
        for name in sides:
            print(f"{name}: a {case.split()[1]} exponent never used costs "
                  f"{results[(name, case)] / results[(name, 'used')]:.2f}x the export with a used one")
    print()


def sweep(tmp: Path, sides: dict[str, dict[str, str]]) -> None:
    print("A sweep over 16 exponents (4 ... 512, geometric) of 16^4 x 5 hast2006 tables, 1 Dask worker "
          "(`fibertab sweep`'s engine), the manifest rows' timings summed (0.2.0's rows count its builds "
          "in their tabulation):")
    print()
    print("| code | PoCL cache | wall s | build s | tabulate s | write s | build / wall |")
    print("|---|---|---|---|---|---|---|")
    for label, shift in (("empty", 0.0), ("warm (other exponents)", 0.5)):
        for name, side in sides.items():
            cache = tmp / f"sweep-cache-{name}"
            if label == "empty":
                shutil.rmtree(cache, ignore_errors=True)
                cache.mkdir()
            code = SWEEP.format(shift=shift, out=str(tmp / f"sweep-{name}-{shift}"))
            env = {**side, "POCL_CACHE_DIR": str(cache)}
            proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                  cwd=tempfile.gettempdir())
            if proc.returncode != 0:
                raise SystemExit(f"the {name} sweep failed: {proc.stderr}")
            wall, build, tab, write = map(float, proc.stdout.split()[-4:])
            share = f"{build / wall:.1%}" if name != "0.2.0" else "(in tabulate)"
            shown = f"{build:.2f}" if name != "0.2.0" else "-"
            print(f"| {name} | {label} | {wall:.2f} | {shown} | {tab:.2f} | {write:.2f} | {share} |")
    print()


SWEEP = """
import time
import numpy as np
from fibertab.tabulate import sweep as sw
rows = [{{"resolution": 16, "heights": 5, "exponent": float(round(e, 3)) + {shift}}}
        for e in np.geomspace(4, 512, 16)]
jobs = sw.plan_jobs(rows)
engine = sw.start_engine(None, 1, n_tasks=len(jobs))
try:
    t0 = time.perf_counter()
    res = sw.run_sweep(jobs, "{out}", engine)
    wall = time.perf_counter() - t0
finally:
    engine.close()
assert not res.failed and len(res.rows) == 16, res.rows
t = [r["timings"] for r in res.rows]
print(wall, sum(x.get("build_s", 0) for x in t), sum(x["tabulate_s"] for x in t), sum(x.get("write_s", 0) for x in t))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default=BASELINE, help="the git ref of the 0.2.0 kernels")
    ap.add_argument("--rounds", type=int, default=8)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="fibertab-bench-builds-"))
    try:
        old = checkout(args.baseline, tmp / "old")
        sides = {"0.2.0": env_for(old, tmp / "cache-old"), "now": env_for(ROOT, tmp / "cache-now")}
        for d in ("cache-old", "cache-now"):
            (tmp / d).mkdir()
        print(f"{os.cpu_count()} logical CPUs (shared with other work: best of interleaved rounds); "
              f"0.2.0 = `git archive {args.baseline}`")
        print()
        first_exports(sides, tmp, max(2, args.rounds // 3))
        kernel_speed(sides, args.rounds)
        sweep(tmp, sides)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
