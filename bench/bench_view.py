"""Frame times of ``fibertab view`` against a plain Blinn–Phong pass of the same mesh, on the same GL.

    python bench/bench_view.py [--size 1920x1080] [--frames 5] [--table FILE ...] [--distance D]

Runs ``fibertab view --offscreen --benchmark`` in a child process (the command a user runs) and
prints its rows as a Markdown table: the Blinn–Phong pass, every mode shaded from its table
(``--lod table``) and the "+ map" mode with the automatic level at --distance; then the "+ map"
mode (table, and automatic level) where a tile of two fibres on the outer equator spans 8 pixels
(the close-up level active) and 1 pixel (the table everywhere), each against a Blinn–Phong pass
at its distance. The passes of one distance are timed round-robin, a frame of each per round. Each row is the median of --frames
frames after a warm-up, each frame finished (``ctx.finish()``) before it is timed. Without
--table the tables are the viewer's defaults, exported in memory (factored, at their default
axes); give other tables with --table to measure them (dense ones too).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--distance", type=float, default=11.0)
    ap.add_argument("--table", action="append", default=[])
    a = ap.parse_args()
    cmd = [sys.executable, "-m", "fibertab_cli", "view", "--offscreen", "--benchmark", "-q", "--size", a.size,
           "--frames", str(a.frames), "--distance", str(a.distance)]
    for t in a.table:
        cmd += ["--table", t]
    # this checkout's fibertab, not whichever one is installed
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "cli"), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise SystemExit(proc.stderr.strip() or proc.stdout.strip())
    lines = proc.stdout.strip().splitlines()
    print(lines[0].lstrip("# "))
    print()
    print("| pass | distance | ms/frame | × Blinn–Phong |")
    print("| --- | ---: | ---: | ---: |")
    for line in lines[2:]:
        *name, dist, ms, ratio = line.split()
        print(f"| {' '.join(name)} | {dist} | {ms} | {ratio} |")
    print()
    print("`" + " ".join(["fibertab", *cmd[3:]]) + "`")


if __name__ == "__main__":
    main()
