"""Sweep throughput on this machine: tables/s and cells/s with 1 and 2 Dask workers, and the cost
per table of a sweep over plain exports.

    python bench/bench_sweep.py [--tables 24] [--repeat 2]

For each table size, a plan of ``--tables`` hast2006 tables (exponents 4 … 512, so all three
quadrature rules occur) runs on an embedded ``LocalCluster`` of 1 and of 2 single-threaded
workers (each worker's PoCL spreads its kernels over all cores). Every configuration first runs
the plan once into a scratch folder (worker start-up, kernel builds), then ``--repeat`` times into
fresh folders; the best of those is reported. The export baselines, on the same tables: "export
in-process" is `tabulate` + `write_table` one table after the other in this process (warm
runtime, kernels built beforehand), what the sweep's tasks do; "export CLI" is `fibertab export` in a new process per
table, what a shell loop pays (three tables timed, per table). Last, the client's peak memory for
one large table that the client writes, whole and in slabs.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fibertab.io import exrio
from fibertab.tabulate import sweep as sw
from fibertab.tabulate.opencl import get_runtime
from fibertab.tabulate import tabulate

SIZES = [("small", {"resolution": 8, "heights": 4}), ("medium", {"resolution": 16, "heights": 8})]


def jobs_for(n: int, size: dict) -> list[sw.Job]:
    exponents = np.geomspace(4, 512, n)
    rows = [{**size, "exponent": float(round(e, 3))} for e in exponents]
    return sw.plan_jobs(rows)


def export_in_process(jobs: list[sw.Job], folder: Path) -> float:
    rt = get_runtime()
    for job in jobs:  # warm: every kernel build the tables need
        tabulate(job.spec, rt)
    t0 = time.perf_counter()
    for job in jobs:
        exrio.write_table(folder / job.name, tabulate(job.spec, rt), overwrite=True)
    return time.perf_counter() - t0


def export_cli(jobs: list[sw.Job], folder: Path) -> float:
    t0 = time.perf_counter()
    for job in jobs[:3]:
        r, h = job.settings["theta_l_samples"], job.settings["heights"]
        subprocess.run([sys.executable, "-m", "fibertab_cli", "export", "-o", str(folder / job.name), "-r", str(r),
                        "--heights", str(h), "-n", str(job.parameters["exponent"]), "--force", "-q"],
                       check=True, capture_output=True)
    return (time.perf_counter() - t0) / 3


def sweep_time(engine: sw.Engine, jobs: list[sw.Job], scratch: Path, repeat: int) -> float:
    sw.run_sweep(jobs, scratch / "warm", engine)
    best = float("inf")
    for k in range(repeat):
        t0 = time.perf_counter()
        result = sw.run_sweep(jobs, scratch / f"run{k}", engine)
        best = min(best, time.perf_counter() - t0)
        if result.failed or len(result.rows) != len(jobs):
            raise SystemExit(f"the sweep failed: {result.rows}")
    return best


CLIENT = """
import resource, sys
from fibertab_cli.main import cli
try:
    cli(sys.argv[1:], prog_name="fibertab", standalone_mode=False)
finally:
    print(f"peak-rss-kib {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}", file=sys.stderr)
"""


def client_memory(scratch: Path, r: int, nh: int) -> None:
    """The sweep client's peak memory for one large table written by the client: whole, and in
    slabs of one H slice (the workers' memory is their own)."""
    cells = r ** 4 * nh
    print()
    print(f"One {r}^4 x {nh} table ({cells} cells, {cells * 8 / 2**20:.0f} MiB of pixels), written by the "
          "client (--writer client), 2 workers:")
    print()
    print("| how | client peak RSS | time |")
    print("| --- | ---: | ---: |")
    for label, extra in (("whole table, one task", []), (f"{nh} slabs of one H slice", ["--slab-cells", str(r ** 4)])):
        out = scratch / f"mem-{len(extra)}"
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", CLIENT, "sweep", "-o", str(out), "-p", f"resolution={r}",
                               "-p", f"heights={nh}", "--writer", "client", "--workers", "2", "-q", *extra],
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(proc.stderr)
        kib = int(proc.stderr.split("peak-rss-kib")[-1])
        print(f"| {label} | {kib / 2**10:.0f} MiB | {wall:.1f} s (with cluster start) |")
        shutil.rmtree(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tables", type=int, default=24)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="fibertab-bench-sweep-"))
    try:
        print(f"{os.cpu_count()} cores; {args.tables} hast2006 tables per sweep, exponents 4 … 512 "
              f"(geometric); best of {args.repeat} runs after a warm-up run")
        print()
        print("| tables | cells each | engine | time | tables/s | M cells/s | per table |")
        print("| --- | ---: | --- | ---: | ---: | ---: | ---: |")
        overheads = []
        for label, size in SIZES:
            jobs = jobs_for(args.tables, size)
            n, cells = len(jobs), jobs[0].cells
            (scratch / "export").mkdir(exist_ok=True)
            t_exp = export_in_process(jobs, scratch / "export")
            t_cli = export_cli(jobs, scratch / "export")
            times = {}
            for workers in (1, 2):
                t_start = time.perf_counter()
                engine = sw.start_engine(None, workers, n_tasks=n)
                started = time.perf_counter() - t_start
                try:
                    times[workers] = sweep_time(engine, jobs, scratch / f"{label}{workers}", args.repeat)
                finally:
                    engine.close()
                t = times[workers]
                print(f"| {n} {label} | {cells} | sweep, {workers} worker{'s' if workers > 1 else ''} "
                      f"(cluster start {started:.1f} s) | {t:.2f} s | {n / t:.1f} | {n * cells / t / 1e6:.2f} "
                      f"| {t / n * 1e3:.0f} ms |")
            print(f"| {n} {label} | {cells} | export in-process, one after the other | {t_exp:.2f} s | "
                  f"{n / t_exp:.1f} | {n * cells / t_exp / 1e6:.2f} | {t_exp / n * 1e3:.0f} ms |")
            print(f"| {n} {label} | {cells} | `fibertab export` per table (new process) | {t_cli * n:.2f} s "
                  f"(extrapolated) | {1 / t_cli:.1f} | {cells / t_cli / 1e6:.2f} | {t_cli * 1e3:.0f} ms |")
            overheads.append((label, cells, (times[1] - t_exp) / n, t_cli - times[1] / n))
            shutil.rmtree(scratch / "export")
        print()
        for label, cells, over, saved in overheads:
            print(f"{label} tables ({cells} cells): a 1-worker sweep costs {over * 1e3:+.0f} ms per table over "
                  f"in-process exports, and saves {saved * 1e3:.0f} ms per table over a shell loop of exports")
        client_memory(scratch, 24, 32)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
