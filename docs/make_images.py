"""Regenerate every image of the README from the command printed under it.

    python docs/make_images.py                  # rewrite docs/images/*.png, as the README shows them made
    python docs/make_images.py --small --out D  # the same commands at small sizes, into the folder D (the test)

For each ``![...](docs/images/NAME.png)`` in README.md, the first ``sh`` block after it holds the
commands that make the image; they run as they are printed (each through ``python -m
fibertab_cli``, in a scratch folder), with the image's path moved to the output folder. The
tables those commands read (``silk.exr``) come from the quick start's ``fibertab export``
commands, run first in the same folder. ``--small`` appends options that shrink the work (click
takes the last value of an option given twice), so a test can run the README's own commands
in seconds and look at their pixels.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
IMAGE = re.compile(r"!\[[^\]]*\]\((docs/images/[\w.-]+\.png)\)")
SH_BLOCK = re.compile(r"```sh\n(.*?)```", re.S)

#: options appended to each command with --small: small tables, panels, windows; no progress
SMALL = {
    "export": ["-r", "8", "--heights", "5", "-q"],
    "render": ["--panel-size", "96x80", "--rays", "1", "-r", "8", "--heights", "5", "-q"],
    "plot": ["--window-size", "480x300", "--directions", "16", "-q"],
    "view": ["--size", "160x120", "-r", "8", "--heights", "5", "-q"],
}


@dataclass
class Image:
    path: str  # as the README names it, e.g. docs/images/torus.png
    commands: list[list[str]]  # the fibertab commands under it, as argument lists (without "fibertab")


def commands_of(block: str) -> list[list[str]]:
    """The ``fibertab`` commands of an sh block (lines and ``&&`` chains; comments dropped)."""
    out = []
    for line in block.splitlines():
        words = shlex.split(line, comments=True)
        part: list[str] = []
        for w in words + ["&&"]:
            if w == "&&":
                if part and part[0] == "fibertab":
                    out.append(part[1:])
                part = []
            else:
                part.append(w)
    return out


def readme_images(text: str) -> tuple[list[list[str]], list[Image]]:
    """The quick start's ``fibertab export`` commands, and each image with the commands under it."""
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    setup = [c for block in SH_BLOCK.findall(quick) for c in commands_of(block) if c[:1] == ["export"]]
    images = []
    for m in IMAGE.finditer(text):
        block = SH_BLOCK.search(text, m.end())
        if block is None:
            raise SystemExit(f"README.md: no sh block under {m.group(1)}")
        cmds = commands_of(block.group(1))
        if not any(m.group(1) in c for c in cmds):
            raise SystemExit(f"README.md: the commands under {m.group(1)} do not write it: {cmds}")
        images.append(Image(m.group(1), cmds))
    return setup, images


def run(args: list[str], cwd: Path) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "cli"), env.get("PYTHONPATH", "")])
    print("fibertab " + shlex.join(args), flush=True)
    done = subprocess.run([sys.executable, "-m", "fibertab_cli", *args], cwd=cwd, env=env)
    if done.returncode != 0:
        raise SystemExit(f"failed ({done.returncode}): fibertab {shlex.join(args)}")


def make(out: Path, small: bool = False, only: list[str] | None = None) -> list[Path]:
    """Run the README's commands for its images, writing them into ``out``; returns the images written."""
    setup, images = readme_images(README.read_text(encoding="utf-8"))
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory(prefix="fibertab-images-") as scratch:
        work = Path(scratch)
        for cmd in setup:
            run(cmd + (SMALL.get(cmd[0], []) if small else []), work)
        for image in images:
            name = Path(image.path).name
            if only and name not in only:
                continue
            target = out / name
            for cmd in image.commands:
                if cmd[:1] == ["export"] and any(c == cmd for c in setup):
                    continue  # the quick start's table, made above
                args = [str(target) if a == image.path else a for a in cmd]
                run(args + (SMALL.get(cmd[0], []) if small else []), work)
            written.append(target)
    return written


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images", help="folder for the images")
    ap.add_argument("--small", action="store_true", help="small sizes (for the test)")
    ap.add_argument("names", nargs="*", help="only these images (e.g. torus.png)")
    a = ap.parse_args()
    for path in make(a.out, a.small, a.names or None):
        print(path)


if __name__ == "__main__":
    main()
