"""``fibertab plot`` through click's runner: off-screen PNGs, and the error paths with their exit codes."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyvista")
image = pytest.importorskip("matplotlib.image")

SMALL = ["--window-size", "400x260", "--directions", "16", "-q"]


def test_help_lists_the_options(run):
    result = run("plot", "-h")
    assert result.exit_code == 0
    for option in ("--screenshot", "--theta-l", "--phi-l", "--height", "--channel", "--log", "--model"):
        assert option in result.output


def test_screenshots_of_a_table_differ_with_the_height(run, small_table_path, tmp_path):
    pictures = []
    for H in (0.0, 1.0):
        out = tmp_path / f"lobe-{H}.png"
        result = run("plot", small_table_path, "--theta-l", 30, "--phi-l", 10, "-H", H, "-c", "specular", "--log",
                     "-o", out, *SMALL)
        assert result.exit_code == 0, result.output
        assert result.output.strip() == str(out)
        img = image.imread(out)[..., :3]
        assert img.shape[:2] == (260, 400)
        pictures.append(img)
    assert np.mean(np.abs(pictures[0] - pictures[1]).max(axis=-1) > 0.1) > 0.01


def test_a_model_alone_needs_no_table(run, tmp_path):
    out = tmp_path / "model.png"
    result = run("plot", "--model", "banks1994", "-p", "exponent=50", "--no-slices", "-o", out, *SMALL)
    assert result.exit_code == 0, result.output
    img = image.imread(out)[..., :3]
    assert img.std() > 0.05


@pytest.mark.parametrize("args, message", [
    ([], "give a table FILE, or --model MODEL"),
    (["--model", "nosuch"], "unknown model 'nosuch'"),
    (["--model", "hast2006", "-p", "d=3"], "unknown parameter 'd'"),
    (["--model", "banks1994", "-H", "1"], "no topology height"),
    (["--model", "hast2006", "-H", "2"], "√3"),
    (["--model", "hast2006", "--theta-l", "95"], "θ_L"),
    (["--model", "hast2006", "--kd", "-1"], "weights"),
    (["--model", "hast2006", "--scale", "big"], "'global', 'lobe' or a positive number"),
    (["--model", "hast2006", "--window-size", "10x10"], "[64, 8192]"),
    (["--model", "hast2006", "--no-overlay"], "needs a table FILE"),
])
def test_usage_errors_exit_2(run, args, message, tmp_path):
    result = run("plot", *args, "-o", tmp_path / "x.png")
    assert result.exit_code == 2
    assert message in result.output
    assert not (tmp_path / "x.png").exists()


def test_a_table_shows_its_own_quantity(run, small_table_path, tmp_path):
    result = run("plot", small_table_path, "--quantity", "brdf", "-o", tmp_path / "x.png")
    assert result.exit_code == 2 and "quantity it stores" in result.output


def test_file_errors_exit_1(run, small_table_path, tmp_path):
    result = run("plot", tmp_path / "missing.exr", "-o", tmp_path / "x.png")
    assert result.exit_code == 1 and result.output.startswith("Error: ")
    existing = tmp_path / "there.png"
    existing.write_bytes(b"keep")
    result = run("plot", small_table_path, "-o", existing, *SMALL)
    assert result.exit_code == 1 and "--force" in result.output
    assert existing.read_bytes() == b"keep"
    result = run("plot", small_table_path, "-o", existing, "-f", *SMALL)
    assert result.exit_code == 0 and existing.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_no_display_means_a_clear_error_not_a_window(run, small_table_path, monkeypatch):
    monkeypatch.setattr("sys.platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    result = run("plot", small_table_path)
    assert result.exit_code == 1
    assert "no display" in result.output and "-o PNG" in result.output


def test_progress_on_stderr_and_checks_before_any_work(run, small_table_path, tmp_path, monkeypatch):
    out = tmp_path / "lobe.png"
    r = run("plot", small_table_path, "-o", out, *[a for a in SMALL if a != "-q"])
    assert r.exit_code == 0 and r.stdout.strip() == str(out)
    assert "rendering the lobe off-screen" in r.stderr and "done in" in r.stderr
    r = run("plot", small_table_path, "-o", tmp_path / "lobe.exr", *SMALL)
    assert r.exit_code == 2 and "a screenshot is .png" in r.output and len(r.output.splitlines()) == 1
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyvista" else real(name, *a))
    r = run("plot", small_table_path, "-o", tmp_path / "x.png")
    assert r.exit_code == 1 and "needs pyvista" in r.output and len(r.output.splitlines()) == 1


@pytest.mark.parametrize("H,message", [(5, "H must lie in [0, 1.73205]"), (-0.5, "H must lie in [0, 1.73205]")])
def test_a_height_the_table_cannot_show_is_refused_before_its_pixels_are_read(run, small_table_path, tmp_path,
                                                                             monkeypatch, H, message):
    from fibertab.io import exrio

    def no_pixels(*a, **k):
        raise AssertionError("the table's pixels were read")

    monkeypatch.setattr(exrio, "read_rows", no_pixels)
    monkeypatch.setattr(exrio, "read_table", no_pixels)
    r = run("plot", small_table_path, "-H", H, "-o", tmp_path / "lobe.png", "-q")
    assert r.exit_code == 2 and message in r.output and len(r.output.strip().splitlines()) == 1, r.output
