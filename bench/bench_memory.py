"""Peak memory of loading a table, Python and C++, against FORMAT.md R48's budget.

    python bench/bench_memory.py [--cells-log2 28] [--pixel-type float16] [--baseline CHECKOUT]

Writes a small ZIP file of zeros that declares 2^28 cells (64^4 x 16, within R47's default), then
loads it in a child process, once with ``fibertab.load`` and once with the C++ header (a small
program built here with g++), and prints each child's peak resident memory (``getrusage``'s
``ru_maxrss`` of that child alone) against the budget: 8 bytes per unfolded cell (two float32
channels), which is what R48 compares with half of the machine's memory. ``--baseline`` runs the
same against another checkout (for example fibertab 0.2.0, ``git archive v0.2.0``) for comparison.
Also loads a copy cut to its first 148 kB, whose offset table shows it cannot hold its pixels:
refused before anything is allocated.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: what a loader may use beyond its table's cells: one block of rows (32 MiB per channel, and
#: Python's bytes of it), the interpreter with NumPy and OpenEXR, or the C++ program
OVERHEAD_BYTES = 256 << 20


def zeros_table(path: Path, log2_cells: int = 28, pixel_type: str = "float16") -> Path:
    """A valid table of zeros with 2^log2_cells cells, ZIP-compressed (about 1 MB for 2^28 half cells)."""
    import numpy as np

    from fibertab.io import exrio
    from fibertab.tabulate import make_spec

    if log2_cells < 16 or log2_cells % 4:
        raise SystemExit("--cells-log2 must be a multiple of 4, at least 16")
    r = 1 << ((log2_cells - 4) // 4)  # r^4 angle cells and 16 heights
    spec = make_spec("hast2006", theta_l=r, phi_l=r, theta_v=r, phi_e=r, heights=16,
                     precision="half" if pixel_type == "float16" else "float")
    height, width = spec.image_shape
    rows = max(1, (8 << 20) // (2 * width))
    zeros = np.zeros((rows, width), dtype=spec.dtype)
    with exrio.stream_table(path, spec, "zeros", overwrite=True) as write:
        for y in range(0, height, rows):
            k = min(rows, height - y)
            write({c: zeros[:k] for c in spec.channels})
    return path


def build_probe(checkout: Path, out: Path) -> Path:
    header = next(p for p in (checkout / "loaders" / "cpp", checkout / "fibertab" / "loaders" / "cpp")
                  if (p / "fibertab.hpp").exists())
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", "OpenEXR"], capture_output=True, text=True,
                           check=True).stdout.split()
    subprocess.run(["g++", "-std=c++17", "-O2", f"-I{header}", str(checkout / "tests" / "cpp" / "probe.cpp"),
                    "-o", str(out), *flags], check=True)
    return out


def peak(cmd: list[str], env: dict[str, str] | None = None, cwd: Path | None = None) -> tuple[int, str]:
    """Run ``cmd`` in a child of a fresh Python; its peak RSS in bytes and its output's last line."""
    code = ("import resource, subprocess, sys\n"
            "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024)\n"
            "print((p.stdout + p.stderr).strip().splitlines()[-1] if (p.stdout + p.stderr).strip() else '')")
    out = subprocess.run([sys.executable, "-c", code, *cmd], capture_output=True, text=True, env=env, cwd=cwd,
                         check=True)
    rss, last = out.stdout.split("\n", 1)
    return int(rss), last.strip()


def measure(checkout: Path, table: Path, probe: Path) -> dict[str, tuple[int, str]]:
    env = {**os.environ, "PYTHONPATH": f"{checkout}{os.pathsep}{checkout / 'cli'}"}
    load = ("import sys, fibertab\n"
            "try:\n t = fibertab.load(sys.argv[1]); print('loaded', t.data.nbytes, 'from', fibertab.__file__)\n"
            "except Exception as e:\n print(type(e).__name__, e)")
    idle = "import fibertab, fibertab.io.exrio, OpenEXR, numpy; print('imported')"
    return {
        "python (imports only)": peak([sys.executable, "-c", idle], env, checkout),  # cwd: sys.path[0] of -c
        "python fibertab.load": peak([sys.executable, "-c", load, str(table)], env, checkout),
        "c++ Table::load": peak([str(probe), "check", str(table)]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells-log2", type=int, default=28)
    ap.add_argument("--pixel-type", default="float16", choices=("float16", "float32"))
    ap.add_argument("--baseline", type=Path, help="another checkout to measure the same way")
    args = ap.parse_args()
    sys.path[:0] = [str(ROOT), str(ROOT / "cli")]
    folder = Path(tempfile.mkdtemp(prefix="fibertab-memory-"))
    try:
        table = zeros_table(folder / "zeros.exr", args.cells_log2, args.pixel_type)
        cut = folder / "cut.exr"
        cut.write_bytes(table.read_bytes()[:148_000])
        cells = 1 << args.cells_log2
        budget = 8 * cells
        print(f"file: {cells} cells ({args.pixel_type} zeros, ZIP), {table.stat().st_size / 1e6:.2f} MB; "
              f"R48 budget 8 bytes/cell = {budget / 2**30:.2f} GiB, + {OVERHEAD_BYTES >> 20} MiB allowed overhead")
        checkouts = [("this checkout", ROOT)] + ([("baseline", args.baseline)] if args.baseline else [])
        for label, checkout in checkouts:
            probe = build_probe(checkout, folder / f"probe-{len(label)}")
            print(f"\n{label} ({checkout}):")
            for name, path in (("declared 2^%d cells" % args.cells_log2, table), ("cut to 148 kB", cut)):
                for what, (rss, said) in measure(checkout, path, probe).items():
                    if what.endswith("(imports only)") and path is cut:
                        continue
                    print(f"  {name:22s} {what:24s} peak {rss / 2**30:6.3f} GiB  "
                          f"({rss / budget:5.2f} x budget)  {said[:110]}")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
