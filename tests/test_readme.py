"""What README.md promises about installs, speed and the loaders, against the project itself."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _extras() -> dict[str, list[str]]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    return doc["project"]["optional-dependencies"]


def _needs_table() -> dict[str, str]:
    """The quick start's table: {what: needs}."""
    block = README.split("| what | needs |", 1)[1].split("\n\n", 1)[0]
    rows = [line.strip().strip("|").split("|") for line in block.splitlines()[2:] if line.startswith("|")]
    return {what.strip(): needs.strip() for what, needs in rows}


def test_the_quick_start_says_what_each_part_needs_beyond_the_main_install():
    """Every optional extra with dependencies of its own (but the test extra) is named in the
    quick start's table, every extra the table names exists, and the commands it says the main
    install runs are every command but the ones the table lists."""
    from fibertab_cli.main import cli

    table = _needs_table()
    named = set(re.findall(r"fibertab\[(\w+)\]", " ".join(table.values())))
    extras = _extras()
    assert named <= set(extras), named - set(extras)
    own = {name for name, deps in extras.items()
           if name != "test" and any(not d.startswith("fibertab[") for d in deps)}
    assert own <= named, f"extras the README does not mention: {own - named}"
    main_line = README.split("This one install runs every `fibertab` command below but", 1)[1].split("\n\n", 1)[0]
    listed = set(re.findall(r"`(\w+)`", main_line.split("(", 1)[1].split(")", 1)[0]))
    needing = {w.split()[1].strip("`") for w in table if w.startswith("`fibertab ")}
    assert listed | needing == set(cli.commands), (listed, needing, set(cli.commands))
    assert not listed & needing


def test_sweep_without_dask_asks_for_what_the_readme_says(run, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if Dask were not installed
    r = run("sweep", "-p", "model=banks1994", "-p", "resolution=4", "-o", tmp_path / "out", "-q")
    assert r.exit_code == 1 and len(r.output.splitlines()) == 1
    install = re.search(r"`(pip install [^`]+)`", _needs_table()["`fibertab sweep`"]).group(1)
    assert install in r.output, (install, r.output)


def test_benchmarks_md_sections_the_readme_cites_exist():
    headings = set(re.findall(r"^## (.+)$", (ROOT / "BENCHMARKS.md").read_text(encoding="utf-8"), re.MULTILINE))
    cited = re.findall(r'BENCHMARKS\.md\'s "([^"]+)"', " ".join(README.split()))
    assert cited, "the README cites no section of BENCHMARKS.md by name"
    for title in cited:
        assert title in headings, title
    # and the first build is part of what the generator writes
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import write_benchmarks
    finally:
        sys.path.pop(0)
    assert any(script == "bench_first_build.py" for _, (script, *_), _ in write_benchmarks.SECTIONS)
    text = " ".join(README.split())
    assert "once its kernels are built" in text and "The first export on a machine builds the OpenCL kernels" in text


def test_the_readme_states_the_chi_square_resolution_the_test_uses():
    import test_mitsuba

    pytest.importorskip("mitsuba")
    used = test_mitsuba.CHI2_IRES  # per table kind
    text = " ".join(README.split())
    stated = re.search(r"Mitsuba's χ² test passes for .*? with `ires=(\d+)`, Mitsuba's default", text)
    assert stated and str(used["dense"]) == stated.group(1), (used, stated)
    factored = re.search(r"a factored table passes it with `ires=(\d+)`", text)
    assert factored and str(used["factored"]) == factored.group(1), (used, factored)
    import inspect

    from mitsuba.chi2 import ChiSquareTest

    assert str(inspect.signature(ChiSquareTest).parameters["ires"].default) == stated.group(1)


def test_the_readme_says_the_mitsuba_command_line_cannot_load_the_plugin():
    text = " ".join(README.split())
    assert "rendering goes through Python" in text and "the `mitsuba` command line cannot load it" in text
