"""FORMAT.md R48's memory budget is what loading really takes: 8 bytes per unfolded cell (two
float32 channels) plus at most bench_memory.OVERHEAD_BYTES, measured as the peak resident memory
of a child process, in Python and in C++, on a 1.2 MB ZIP file of zeros declaring 2^28 half
cells (R47's default limit). A copy cut to 148 kB is refused from its offset table before the
table is allocated."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("bench_memory", ROOT / "bench" / "bench_memory.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_loading_peaks_within_the_budget(tmp_path):
    if shutil.which("g++") is None or subprocess.run(["pkg-config", "--exists", "OpenEXR"]).returncode != 0:
        pytest.skip("g++ or OpenEXR's C++ headers are not installed (Debian: g++, libopenexr-dev)")
    bench = _bench()
    table = bench.zeros_table(tmp_path / "zeros.exr", 28, "float16")
    assert table.stat().st_size < 2 << 20
    cut = tmp_path / "cut.exr"
    cut.write_bytes(table.read_bytes()[:148_000])
    probe = bench.build_probe(ROOT, tmp_path / "probe")
    budget = 8 * (1 << 28) + bench.OVERHEAD_BYTES
    full = bench.measure(ROOT, table, probe)
    assert full["python fibertab.load"][1].startswith("loaded 2147483648"), full
    assert full["c++ Table::load"][1] == "ok", full
    for what in ("python fibertab.load", "c++ Table::load"):
        assert full[what][0] <= budget, (what, full[what][0] / 2**30)
    refused = bench.measure(ROOT, cut, probe)
    for what in ("python fibertab.load", "c++ Table::load"):
        assert "truncated or damaged" in refused[what][1], refused[what]
        assert refused[what][0] <= bench.OVERHEAD_BYTES, (what, refused[what][0] / 2**30)
