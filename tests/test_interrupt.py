"""An interrupt during the EXR write of the default table takes effect within a second (the
issue's requirement: fibertab.io.exrio.write_table writes in blocks, and Python handles the
signal between two), and leaves neither the table nor its temporary file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fibertab.io.exrio import TMP_PREFIX

ROOT = Path(__file__).resolve().parents[1]


def _partial(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(TMP_PREFIX)]


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_during_the_write_of_the_default_table(tmp_path, sig, code):
    out = tmp_path / "default.exr"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "cli"), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-m", "fibertab_cli", "export", "-o", str(out), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        # the write has begun once its temporary file holds bytes (the header, then pixel blocks)
        deadline = time.monotonic() + 300
        while not any(p.stat().st_size > 0 for p in _partial(tmp_path)):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the export never started writing"
            time.sleep(0.02)
        t0 = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert "nothing was written" in err
    print(f"stopped {took:.3f} s after the signal")
    assert took < 1.0, f"the export took {took:.2f} s to stop"
    assert list(tmp_path.iterdir()) == []  # neither the table nor a partial file
