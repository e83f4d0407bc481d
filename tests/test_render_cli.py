"""``fibertab render`` through click's runner: the figure, the EXR, the report, and refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest


TINY = ["--panel-size", "48x40", "--rays", "1", "-r", "8", "--heights", "5", "-q"]


def _exr(path):
    import OpenEXR

    f = OpenEXR.File(str(path), separate_channels=True)
    rgb = np.stack([f.channels()[c].pixels for c in "RGB"], axis=-1)
    return rgb, json.loads(f.header()["fibertab:render"])


def _both(path):
    """-o PATH and --exr for the same name with the suffix .exr."""
    return ["-o", path, "--exr", path.with_suffix(".exr")]


def test_render_has_help(run):
    r = run("render", "--help")
    assert r.exit_code == 0
    for option in ("--output", "--light", "--map", "--table", "--direct", "--topology", "--exponent", "--quiet"):
        assert option in r.output


def test_render_writes_the_figure_and_the_linear_exr(run, tmp_path):
    from PIL import Image

    out = tmp_path / "torus.png"
    r = run("render", *_both(out), *TINY)
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines() == [str(out), str(out.with_suffix(".exr"))]
    assert r.stderr == ""  # -q: no progress
    png = np.asarray(Image.open(out).convert("RGB"))
    assert png.shape[0] > 4 * 40 and png.shape[1] > 2 * 48
    rgb, doc = _exr(out.with_suffix(".exr"))
    assert rgb.shape == (4 * 40, 2 * 48, 3) and rgb.dtype == np.float32
    assert doc["layout"]["rows"] == ["banks1994", "poulin1990", "hast2006", "hast2006+map"]
    assert all("exported in memory" in s for s in doc["sources"].values())
    panels = rgb.reshape(4, 40, 2, 48, 3)
    assert np.all(panels.max(axis=(1, 3, 4)) > 0.1)  # every panel holds a lit torus
    assert not list(tmp_path.glob(".fibertab-partial-*"))
    # existing files are kept unless --force
    r = run("render", *_both(out), *TINY)
    assert r.exit_code == 1 and "exists" in r.output
    assert run("render", *_both(out), "-f", *TINY).exit_code == 0


def test_progress_goes_to_stderr(run, tmp_path):
    r = run("render", "-o", tmp_path / "a.png", *[a for a in TINY if a != "-q"])
    assert r.exit_code == 0
    assert "exporting hast2006" in r.stderr and "shading through the tables" in r.stderr
    assert "exporting" not in r.stdout


def test_direct_reports_the_difference_to_the_tables(run, tmp_path):
    out = tmp_path / "direct.png"
    r = run("render", *_both(out), "--direct", *TINY)
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[:2] == [str(out), str(out.with_suffix(".exr"))]
    assert "table vs direct (opencl)" in lines[2]
    rows = [line for line in lines[3:] if "max |Δ|" in line]
    assert [line.split()[0] for line in rows] == ["banks1994", "poulin1990", "hast2006", "hast2006+map"]
    for line in rows:
        assert "within the tables' interpolation bound at 100.00 %" in line
    _, doc = _exr(out.with_suffix(".exr"))
    assert all(s == "direct: opencl" for s in doc["sources"].values())


def test_given_tables_are_used_and_saved_tables_reused(run, tmp_path):
    saved = tmp_path / "tables"
    saved.mkdir()
    first = tmp_path / "first.png"
    r = run("render", *_both(first), "--save-tables", saved, *TINY)
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in saved.iterdir()) == ["banks1994.exr", "hast2006.exr", "poulin1990.exr"]
    second = tmp_path / "second.png"
    r = run("render", *_both(second), *TINY, *[x for m in ("banks1994", "poulin1990", "hast2006")
                                            for x in ("-t", saved / f"{m}.exr")])
    assert r.exit_code == 0, r.output
    a, _ = _exr(first.with_suffix(".exr"))
    b, doc = _exr(second.with_suffix(".exr"))
    np.testing.assert_array_equal(a, b)
    assert doc["sources"]["hast2006"] == f"table {saved / 'hast2006.exr'}"


def test_map_image_and_topology_change_only_their_rows(run, tmp_path):
    from PIL import Image

    base = tmp_path / "base.png"
    assert run("render", *_both(base), *TINY).exit_code == 0
    stripes = np.tile((np.arange(64) % 8 < 4).astype(np.uint8) * 255, (64, 1))
    Image.fromarray(stripes, "L").save(tmp_path / "stripes.png")
    mapped = tmp_path / "mapped.png"
    assert run("render", *_both(mapped), "--map", tmp_path / "stripes.png", *TINY).exit_code == 0
    linear = tmp_path / "linear.png"
    assert run("render", *_both(linear), "--topology", "linear", *TINY).exit_code == 0
    a = _exr(base.with_suffix(".exr"))[0].reshape(4, 40, 2, 48, 3)
    m = _exr(mapped.with_suffix(".exr"))[0].reshape(4, 40, 2, 48, 3)
    lin = _exr(linear.with_suffix(".exr"))[0].reshape(4, 40, 2, 48, 3)
    np.testing.assert_array_equal(a[:3], m[:3])
    assert np.abs(a[3] - m[3]).max() > 1e-3
    np.testing.assert_array_equal(a[:2], lin[:2])
    assert np.abs(a[2] - lin[2]).max() > 1e-3


@pytest.mark.parametrize("args, code, message", [
    (["-l", "1,2"], 2, "--light takes 3"),
    (["-l", "0,0,0"], 2, "zero vector"),
    (["--panel-size", "4x4"], 2, "at least 8 x 8"),
    (["--panel-size", "big"], 2, "WIDTHxHEIGHT"),
    (["--diffuse", "1,-1,0"], 2, "diffuse"),
    (["--map-repeat", "1.5,1"], 2, "whole numbers"),
    (["--map-seed", "3", "--map", "{png}"], 2, "--map-seed"),
    (["--map", "{missing}"], 1, "does not exist"),
    (["--map", "{bad}"], 1, "not an image"),
    (["-n", "30", "-t", "{table}"], 2, "differs from the given table"),
    (["-t", "{flat}"], 2, "4-D hast2006"),
    (["--exr", "{out}"], 2, "different file names"),
    (["--exposure", "0"], 2, "--exposure"),
])
def test_refusals(run, tmp_path, args, code, message):
    from PIL import Image

    Image.fromarray(np.zeros((4, 4), np.uint8), "L").save(tmp_path / "m.png")
    (tmp_path / "bad.png").write_text("no image")
    out = tmp_path / "x.png"
    if "{table}" in args or "{flat}" in args:
        assert run("export", "poulin1990", "-o", tmp_path / "p.exr", "-r", "4", "-q").exit_code == 0
        assert run("export", "-o", tmp_path / "h4.exr", "-r", "4", "-H", "0.5", "-q").exit_code == 0
    subst = {"{png}": tmp_path / "m.png", "{missing}": tmp_path / "nope.png", "{bad}": tmp_path / "bad.png",
             "{table}": tmp_path / "p.exr", "{flat}": tmp_path / "h4.exr", "{out}": out}
    r = run("render", "-o", out, *TINY, *[subst.get(a, a) for a in args])
    assert r.exit_code == code, r.output
    assert message in r.output
    assert not out.exists()


def test_the_linear_image_is_written_only_when_asked_and_a_table_beside_is_kept(run, tmp_path):
    out = tmp_path / "silk.png"
    table = tmp_path / "silk.exr"
    assert run("export", "-o", table, "-r", "4", "--heights", "3", "-q").exit_code == 0
    before = table.read_bytes()
    for extra in ([], ["-f"]):
        r = run("render", "-o", out, *extra, *TINY)
        assert r.exit_code == 0, r.output
        assert r.stdout.splitlines() == [str(out)]
        assert table.read_bytes() == before  # the table of the same stem is neither refused nor replaced


@pytest.mark.parametrize("args, message", [
    (["-o", "{tmp}/fig.exr"], "the figure is .png, but the name ends in '.exr'"),
    (["-o", "{tmp}/fig.png", "--exr", "{tmp}/lin.png"], "the linear image is .exr"),
])
def test_output_names_that_say_another_format_are_refused(run, tmp_path, args, message):
    r = run("render", *[a.replace("{tmp}", str(tmp_path)) for a in args], *TINY)
    assert r.exit_code == 2 and message in r.output and "--any-suffix" in r.output
    assert not list(tmp_path.iterdir())


def test_unwritable_outputs_and_too_large_renders_are_refused_before_any_work(run, tmp_path):
    r = run("render", "-o", "/proc/fig.png", *[a for a in TINY if a != "-q"])
    assert r.exit_code == 1 and r.output.startswith("Error: cannot write '/proc/fig.png'")
    assert "exporting" not in r.output and len(r.output.splitlines()) == 1
    r = run("render", "-o", tmp_path / "f.png", "-r", "256", "--heights", "257")
    assert r.exit_code == 1 and len(r.output.splitlines()) == 1
    assert "needs about" in r.output and "is available" in r.output and "--force-size" in r.output
    assert not list(tmp_path.iterdir())


def test_a_missing_optional_dependency_is_named_before_any_work(run, tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "PIL" else real(name, *a))
    r = run("render", "-o", tmp_path / "f.png", *[a for a in TINY if a != "-q"])
    assert r.exit_code == 1 and len(r.output.splitlines()) == 1
    assert "needs Pillow" in r.output and "pip install Pillow" in r.output


def test_the_main_install_has_what_render_and_plot_need():
    import pathlib
    import tomllib

    doc = tomllib.loads((pathlib.Path(__file__).parents[1] / "pyproject.toml").read_text())
    names = {d.split(">")[0].split("[")[0].split("=")[0].strip().lower() for d in doc["project"]["dependencies"]}
    assert {"pillow", "pyvista", "matplotlib"} <= names
