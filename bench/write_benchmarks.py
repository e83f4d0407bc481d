"""Run the benchmarks and write their output, verbatim, into BENCHMARKS.md.

    python bench/write_benchmarks.py          # writes BENCHMARKS.md at the top of the checkout

Each section names the command that produced it; rerun this script to refresh every figure.
Run it on a quiet machine: other processes on the same cores lower the OpenCL figures.
"""

from __future__ import annotations

import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

SECTIONS = [
    ("Tabulation against the NumPy reference and the machine's peak",
     ["bench_speed.py"],
     """Cells per second of the OpenCL export and of the float64 NumPy reference on the same
table's cells, their ratio, the floating-point work per cell and the achieved fraction of the
single-precision peak, at several table sizes and exponents (`bench/bench_speed.py` explains
every column: the flops are counted from the kernel source, the built-ins weighted by their
measured cost in FMAs; "arith" counts plain arithmetic only). The export computes the quarter
θ_L > 0, φ_L > 0 and mirrors the rest (MODEL.md §8.1): cells/s count table cells, GFLOP/s only
the work done. Time grows linearly with the number of cells (compare the sizes at n = 20; the
smallest table is too short to time well); the exponent changes the quadrature rule (8 nodes per
side below n = 10, 16 below 50, 18 above). Read the fraction of peak with care: the built-ins
are counted at their measured cost, so it says how busy the FMA units are with the work the
kernel needs; plain arithmetic alone (the figure in parentheses) is a few per cent of the peak,
because most of the time goes into log1p, exp, asin and acos, which the kernel already keeps
to the minimum (one log1p and one exp per quadrature node, polynomial sin/cos there)."""),
    ("The same cells, whole table, both engines",
     ["bench_export.py"],
     "Both engines tabulate every cell of one small table; the ratio and their largest difference."),
    ("A large 5-D table",
     ["bench_large.py"],
     """64 samples on every angle axis and 16 heights, 2.7·10⁸ cells, exported by the command line
in a child process; its peak resident memory against the size of the output."""),
    ("Lookups in a loaded table",
     ["bench_lookup.py"],
     "Vectorised multilinear lookups of `Table.eval` per second."),
    ("Sweeps on Dask",
     ["bench_sweep.py"],
     """`fibertab sweep` throughput (tables/s, cells/s) on an embedded Dask `LocalCluster` of 1 and 2
single-threaded workers on this machine, after a warm-up run, against the same tables exported
one after the other in one process and by a new `fibertab export` process each (what a shell
loop pays). Each worker's PoCL already uses every core, so a second worker on the same cores
overlaps one table's compression and writing with another's kernel, no more; more machines or
devices are what a sweep scales with."""),
]


def run(script: str) -> str:
    path = HERE / script
    proc = subprocess.run([sys.executable, str(path)], capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise SystemExit(f"{script} failed:\n{proc.stderr}")
    return proc.stdout.strip()


def as_markdown(text: str) -> list[str]:
    """Markdown tables (lines starting with '|') as they are, everything else in code blocks."""
    lines, block = [], []
    for line in text.splitlines() + ["|"]:
        if line.startswith("|"):
            if block:
                lines += ["```"] + block + ["```", ""]
                block = []
            lines.append(line)
        elif line.strip() or block:
            block.append(line)
    return [ln for ln in lines[:-1]]


def main() -> None:
    out = ["# Benchmarks", "",
           f"Written by `python bench/write_benchmarks.py` on {time.strftime('%Y-%m-%d')} "
           f"({platform.machine()}, Python {platform.python_version()}). Every figure below is the "
           "output of the command above it, from that one run. No GPU was at hand for this run: the "
           "kernels run on any OpenCL device (`--device gpu`), and GPU figures belong here when one is.", ""]
    for title, (script, *_), text in SECTIONS:
        if not (HERE / script).exists():
            continue
        print(f"running {script} ...", file=sys.stderr)
        result = run(script)
        out += [f"## {title}", "", text, "", f"`python bench/{script}`", ""]
        out += as_markdown(result) + [""]
    (ROOT / "BENCHMARKS.md").write_text("\n".join(out).rstrip() + "\n")
    print(f"wrote {ROOT / 'BENCHMARKS.md'}", file=sys.stderr)


if __name__ == "__main__":
    main()
