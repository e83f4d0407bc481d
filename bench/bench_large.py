"""A large 5-D export: its time and its peak memory, against the size of its output.

    python bench/bench_large.py [--resolution 64] [--heights 16] [--out /tmp/large.exr]

Runs `fibertab export` in a child process (so that its peak resident memory is its own, read
from getrusage) and prints the cells, the output's size in memory, the time and the peak RSS.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--resolution", type=int, default=64)
    ap.add_argument("--heights", type=int, default=16)
    ap.add_argument("--out", default=None, help="where to write (default: a temporary folder)")
    ap.add_argument("--keep", action="store_true", help="keep the file")
    args = ap.parse_args()
    folder = tempfile.mkdtemp(prefix="fibertab-large-")
    out = args.out or os.path.join(folder, "large.exr")
    r, nh = args.resolution, args.heights
    cmd = [sys.executable, "-m", "fibertab_cli", "export", "-o", out, "-r", str(r), "--heights", str(nh), "--force"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.exit(proc.stderr)
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    cells = r ** 4 * nh
    output = cells * 2 * 4  # two float32 channels
    print(f"command: {' '.join(cmd[2:])}")
    print(proc.stderr.strip())
    print(f"cells {cells} ({cells:.2e}); output in memory {output / 2**30:.2f} GiB; "
          f"file {os.path.getsize(out) / 2**30:.2f} GiB (ZIP)")
    print(f"wall time {wall:.1f} s (tabulation, EXR compression and writing, process start)")
    print(f"peak resident memory {peak_kib / 2**20:.2f} GiB = output + {(peak_kib * 1024 - output) / 2**20:.0f} MiB")
    if not args.keep:
        os.remove(out)
        os.rmdir(folder) if not args.out else None


if __name__ == "__main__":
    main()
