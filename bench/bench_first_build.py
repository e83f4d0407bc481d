"""What the first export on a machine pays: the OpenCL kernel builds, against an export whose
builds are cached.

    python bench/bench_first_build.py            # the default table (hast2006, 24x56x18x64 x 23)
    python bench/bench_first_build.py -r 16      # any `fibertab export` options

Runs `fibertab export` in child processes with PoCL's kernel cache (POCL_CACHE_DIR) and
pyopencl's (XDG_CACHE_HOME) in a new, empty folder: the first run builds every kernel, the
second finds them cached. Each run is timed as a whole (the process' wall time, Python and
imports included) and by the export's own line "tabulated N cells in T s" (the tabulation,
the kernel builds included, without the EXR write). Three warm runs; the median is shown.
"""

from __future__ import annotations

import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def export(folder: Path, env: dict[str, str], args: list[str]) -> tuple[float, float]:
    out = folder / "t.exr"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "fibertab_cli", "export", "-o", str(out), "-f", *args],
                          capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(proc.stderr)
    m = re.search(r"tabulated \d+ cells in ([\d.]+) s", proc.stderr)
    if m is None:
        raise SystemExit(f"no 'tabulated' line in: {proc.stderr}")
    out.unlink()
    return wall, float(m.group(1))


def main() -> None:
    args = sys.argv[1:]
    with tempfile.TemporaryDirectory(prefix="fibertab-bench-build-") as tmp:
        folder = Path(tmp)
        env = {**os.environ, "POCL_CACHE_DIR": str(folder / "pocl"), "XDG_CACHE_HOME": str(folder / "cache"),
               "PYTHONPATH": os.pathsep.join(p for p in [str(ROOT), str(ROOT / "cli"), os.environ.get("PYTHONPATH")]
                                             if p)}
        cold = export(folder, env, args)
        warm = [export(folder, env, args) for _ in range(3)]
    wall_w = statistics.median(w for w, _ in warm)
    tab_w = statistics.median(t for _, t in warm)
    print(f"`fibertab export {' '.join(args) or '(the default table)'}`, on {os.cpu_count()} logical CPUs; "
          "one cold run, the median of three warm ones")
    print()
    print("| run | kernel builds | whole command s | tabulation s (builds included) |")
    print("|---|---|---|---|")
    print(f"| first on this machine | built | {cold[0]:.2f} | {cold[1]:.2f} |")
    print(f"| later | cached | {wall_w:.2f} | {tab_w:.2f} |")
    print(f"| first − later | | {cold[0] - wall_w:.2f} | {cold[1] - tab_w:.2f} |")


if __name__ == "__main__":
    main()
