"""Run the benchmarks and write their output, verbatim, into BENCHMARKS.md.

    python bench/write_benchmarks.py          # writes BENCHMARKS.md at the top of the checkout
    python bench/write_benchmarks.py --only bench_first_build.py   # reruns that section, keeps the others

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
    ("Tabulation: the fast kernel, the direct kernel and the NumPy reference",
     ["bench_speed.py"],
     """One run, the same machine, the same cells: the default export and 32⁴ × 9 at n = 32, through
`tabulate()` as an export calls it (a fresh, populated output included). "direct" is the per-cell
kernel (`--kernel direct`); "0.1.0 build" is the same kernel built as fibertab 0.1.0 built it,
before the helpers were forced inline (PoCL as pip ships it calls every helper and built-in that
is not). Per computed cell (a quarter of the table; the mirrors fill the rest): transcendental
calls and arithmetic flops counted from the kernel source (`bench/bench_speed.py` lists them; a
built-in is a call, never flops), the fast kernel's node evaluations counted by the kernel
itself, and the arithmetic flops alone against the measured FMA peak. What bounds the fast
kernel here is memory, not arithmetic: the default table's 272 MiB take about 0.08 s to map
and about 0.04 s to write (the line "output floor" below), of its whole time. Then a real
exponent against the integer one, and a whole export: tabulation against the EXR write, which
ZIP compression dominates."""),
    ("Factored tables against the dense default",
     ["bench_factored.py"],
     """The exact θ factorisation of the Phong models (docs/FORMAT.md §13): the factored default
(56 × 64 × 30 × 14, plus its D plane) and one of about 64 MB against the dense default, over the
same 20 000 uniform random points and float64 reference as `fibertab validate`, and their
tabulation times in one run (alternating; the cores are shared, so the ratios are what counts).
tests/test_factored.py asserts the default's size and accuracy."""),
    ("Builds: first exports, a sweep over exponents, and the kernel speed against 0.2.0",
     ["bench_builds.py"],
     """0.2.0 built one OpenCL program per exponent; now a program depends on the model, the kernel
kind and the precision only, and every parameter is a kernel argument (`bench/bench_builds.py`
says how it is measured). 0.2.0's checkout (`git archive` of the commit before the change) and
this one run in their own processes in the same run, interleaved, best of several rounds, each
with its own PoCL cache: first with an empty one (cold), then warm. The sweep's "build" is
what its worker spent building programs and compiling kernels (the first table of each kernel
compiles it through a 2⁴-cell table; `fibertab devices --warm` does all of them ahead). Kernel
speed in wall and CPU seconds (CPU: all threads of the process, steadier on a shared machine)."""),
    ("The same cells, whole table, both engines",
     ["bench_export.py"],
     "Both engines tabulate every cell of one small table; the ratio and their largest difference."),
    ("A large 5-D table",
     ["bench_large.py"],
     """64 samples on every angle axis and 16 heights, 2.7·10⁸ cells, exported by the command line
in a child process; its peak resident memory against the size of the output."""),
    ("Loading: peak memory against R48's budget",
     ["bench_memory.py"],
     """A 1.2 MB ZIP file of zeros declaring 2²⁸ half cells (R47's default limit) loaded by
`fibertab.load` and by the C++ header in a child process each: its peak resident memory against
8 bytes per unfolded cell, the budget R48 compares with half the machine's memory; and the
same file cut to 148 kB, refused from its offset table before anything is allocated."""),
    ("Lookups in a loaded table",
     ["bench_lookup.py"],
     "Vectorised multilinear lookups of `Table.eval` per second."),
    ("Shading in GLSL: dense and factored tables against Blinn–Phong",
     ["bench_lookup.py", "--shade"],
     """A full-screen 960 × 540 pass of `ft_shade_world` (a normal, a fibre tangent and a height per
pixel, one light) from the dense default and the factored default, against a plain Blinn–Phong
pass of the same geometry, in one GL context (Mesa's llvmpipe through EGL: software GL on the
shared CPU, so only the ratios within the run count); the factored table through the include as
it ships (the kind a uniform) and compiled for its kind (`expand_includes(src, "factored")`);
the textures' GPU memory; then the factored lookups against the Python loader."""),
    ("Importance sampling",
     ["bench_sampling.py", "--mitsuba"],
     """Pixel variance of a specular-only fibre sphere at equal samples per pixel, with the tables'
importance sampling (`Table.sample`, MIS with cosine sampling) and with cosine sampling alone,
in Python and through the Mitsuba plugin (llvm_ad_rgb), at n = 20 and 200 (`bench/bench_sampling.py`
describes the scene)."""),
    ("The Mitsuba plugin against Mitsuba's own BSDF",
     ["bench_mitsuba.py", "--factored", "--size", "96", "--spp", "16"],
     """Render time of a sphere with the `fibertab` BSDF against `roughconductor`, and against a
trivial Python BSDF (the floor of any Python plugin), per variant; then (llvm_ad_rgb) the factored
default against the dense 5-D default: render time and the resident memory each table's scene
adds."""),
    ("Sweeps on Dask",
     ["bench_sweep.py"],
     """`fibertab sweep` throughput (tables/s, cells/s) on an embedded Dask `LocalCluster` of 1 and 2
single-threaded workers on this machine, after a warm-up run, against the same tables exported
one after the other in one process and by a new `fibertab export` process each (what a shell
loop pays). Each worker's PoCL already uses every core, so a second worker on the same cores
overlaps one table's compression and writing with another's kernel, no more; more machines or
devices are what a sweep scales with."""),
    ("The first export on a machine",
     ["bench_first_build.py"],
     """What the first `fibertab export` on a machine pays to build its OpenCL kernels, which PoCL
(and pyopencl) then cache for every later export: the default export in a child process with
empty caches, then three times with them filled (`bench/bench_first_build.py`)."""),
    ("The real-time viewer against Blinn–Phong",
     ["bench_view.py"],
     """`fibertab view --offscreen --benchmark` at 1920×1080 on the GL at hand (here Mesa's llvmpipe,
software rasterisation on the shared CPU cores, so only the ratios in this one run mean anything):
each pass's median frame time against a plain Blinn–Phong pass of the same torus mesh at the same
distance. The tables are the viewer's defaults (dense, exported in memory); "tile 8 px" is where
the close-up fibres cover the torus but its inner side, "tile 1 px" where the table shades it all."""),
]


def run(script: str, *args: str) -> str:
    path = HERE / script
    proc = subprocess.run([sys.executable, str(path), *args], capture_output=True, text=True, cwd=ROOT)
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


def _sections(text: str) -> tuple[list[str], dict[str, list[str]]]:
    """The lines before the first section, and each section's lines by its title."""
    head: list[str] = []
    sections: dict[str, list[str]] = {}
    current = head
    for line in text.splitlines():
        if line.startswith("## "):
            current = sections.setdefault(line[3:].strip(), [])
        current.append(line)
    return head, sections


def section(title: str, script: str, args: list[str], text: str, rerun: bool = False) -> list[str]:
    print(f"running {script} ...", file=sys.stderr)
    result = run(script, *args)
    note = ([f"*Rerun on its own on {time.strftime('%Y-%m-%d %H:%M')} (`python bench/write_benchmarks.py --only "
             f"{script}`), after the run the header names.*", ""] if rerun else [])
    return [f"## {title}", "", text, "", *note, f"`python bench/{' '.join([script, *args])}`", ""] + as_markdown(result) + [""]


def main() -> None:
    if sys.argv[1:2] == ["--only"]:  # rerun the sections of the given scripts, keep the others as they are
        scripts = set(sys.argv[2:])
        path = ROOT / "BENCHMARKS.md"
        head, old = _sections(path.read_text() if path.exists() else "# Benchmarks\n")
        whole = "from that one run."
        out = [line.replace(whole, "from that one run, but for the sections marked as rerun on their own.")
               for line in head]
        for title, (script, *args), text in SECTIONS:
            if script in scripts:
                out += section(title, script, args, text, rerun=True)
            elif title in old:
                out += old[title]
        path.write_text("\n".join(out).rstrip() + "\n")
        print(f"wrote {path}", file=sys.stderr)
        return
    out = ["# Benchmarks", "",
           f"Written by `python bench/write_benchmarks.py` on {time.strftime('%Y-%m-%d')} "
           f"({platform.machine()}, Python {platform.python_version()}). Every figure below is the "
           "output of the command above it, from that one run. No GPU was at hand for this run: the "
           "kernels run on any OpenCL device (`--device gpu`), and GPU figures belong here when one is.", ""]
    for title, (script, *args), text in SECTIONS:
        if not (HERE / script).exists():
            continue
        out += section(title, script, args, text)
    (ROOT / "BENCHMARKS.md").write_text("\n".join(out).rstrip() + "\n")
    print(f"wrote {ROOT / 'BENCHMARKS.md'}", file=sys.stderr)


if __name__ == "__main__":
    main()
