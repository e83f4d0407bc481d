"""The command line through click's runner (and real processes where signals are involved)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fibertab.models import MODELS
from fibertab_cli.main import cli

SMALL = ["-r", "6", "--heights", "3", "-q"]


def test_every_command_has_help(run):
    assert run("--help").exit_code == 0
    for name in cli.commands:
        result = run(name, "--help")
        assert result.exit_code == 0, name
        assert f"Usage: cli {name}" in result.output or f"Usage: fibertab {name}" in result.output
        assert len(result.output.splitlines()) > 3, name


def test_version(run):
    import fibertab

    r = run("--version")
    assert r.exit_code == 0 and fibertab.__version__ in r.output


def test_export_writes_a_readable_table(run, tmp_path):
    out = tmp_path / "silk.exr"
    r = run("export", "-o", out, *SMALL)
    assert r.exit_code == 0, r.output
    assert r.stdout.strip() == str(out)  # the written path, on stdout
    from fibertab import load

    t = load(out)
    assert t.model == "hast2006" and t.quantity == "intensity"
    assert t.data.shape == (6, 6, 6, 6, 3, 2)


def test_export_models_and_options(run, tmp_path):
    out = tmp_path / "pf.exr"
    r = run("export", "poulin1990", "-o", out, "-p", "d=4", "-p", "h=0.5", "-n", "50", "--lobe", "blinn",
            "--quantity", "brdf", "--precision", "half", "--fold", *SMALL)
    assert r.exit_code == 0, r.output
    info = json.loads(run("info", "--json", out).output)
    assert info["model"]["parameters"] == {"exponent": 50.0, "lobe": "blinn", "spec_cos": False, "d": 4.0, "h": 0.5}
    assert info["quantity"] == "brdf" and info["pixel_type"] == "float16"
    assert info["symmetry"]["folded"] == ["theta_l", "phi_l"]
    fixed = tmp_path / "fixed.exr"
    assert run("export", "-o", fixed, "--height", "0.8", *SMALL).exit_code == 0
    doc = json.loads(run("info", "--json", fixed).output)
    assert [a["name"] for a in doc["axes"]] == ["theta_l", "phi_l", "theta_v", "phi_e"]
    assert doc["fixed"] == {"H": 0.8}


def test_export_sampling(run, tmp_path):
    import math

    for sampling, name in (("uniform", "cell_centres"), ("adapted", "chebyshev")):
        out = tmp_path / f"{sampling}.exr"
        assert run("export", "-o", out, "--sampling", sampling, *SMALL).exit_code == 0
        doc = json.loads(run("info", "--json", out).output)
        phi_l = doc["axes"][1]
        assert phi_l["sampling"] == name
        assert max(abs(v) for v in phi_l["samples"]) < math.pi / 2  # never on the horizon


def test_info_explains_the_table(run, tmp_path):
    out = tmp_path / "t.exr"
    run("export", "-o", out, *SMALL)
    r = run("info", out, "--stats")
    assert r.exit_code == 0
    for needle in ("hast2006", "exponent=20.0", "intensity", "theta_l", "phi_e", "inset nodes", "chebyshev", "nodes",
                   "6 x 6 x 6 x 6 x 3 = 3888 cells", "rows H, theta_l, theta_v", "diffuse     min",
                   "largest directional albedo", "importance (fixed L, over V)"):
        assert needle in r.output, needle
    from fibertab.loaders.table import load

    a = load(out).max_albedo()["radiance"]["specular"]
    assert f"specular {a:.4g}" in r.output


def test_models_and_devices(run):
    r = run("models")
    assert r.exit_code == 0 and all(name in r.output for name in MODELS)
    listed = json.loads(run("models", "--json").output)
    assert [m["name"] for m in listed] == list(MODELS)
    r = run("devices")
    assert r.exit_code == 0 and r.output.startswith("* ")


@pytest.mark.parametrize("args, code, message", [
    (["export", "ward1992", "-o", "{tmp}/x.exr"], 2, "unknown model 'ward1992'; choose one of: banks1994"),
    (["export", "-o", "{tmp}/x.exr", "-p", "d=3"], 2, "unknown parameter 'd' for model 'hast2006'"),
    (["export", "-o", "{tmp}/x.exr", "--colour", "red"], 2, "No such option '--colour'"),
    (["export", "-o", "{tmp}/x.exr", "--sampling", "random"], 2, "'random' is not one of 'adapted', 'uniform'"),
    (["export", "-o", "{tmp}/x.exr", "--height", "2"], 2, "H must lie in [0, √3]"),
    (["export", "-o", "{tmp}/x.exr", "--height", "-0.1"], 2, "H must lie in [0, √3]"),
    (["export", "-o", "{tmp}/x.exr", "-n", "-1"], 2, "exponent must be a finite number ≥ 0"),
    (["export", "-o", "{tmp}/x.exr", "-r", "1"], 2, "resolution of axis theta_l must lie in [2, 4096]"),
    (["export", "-o", "{tmp}/x.exr", "--heights", "1"], 2, "resolution of axis H must lie in [2, 4096]"),
    (["export", "-o", "{tmp}/x.exr", "--fold", "-r", "7"], 2, "folded axis needs an even resolution"),
    (["export", "banks1994", "-o", "{tmp}/x.exr", "--lobe", "blinn"], 2, "model banks1994 has no parameter 'lobe'"),
    (["export", "banks1994", "-o", "{tmp}/x.exr", "--height", "1"], 2, "has no topology height"),
    (["export", "poulin1990", "-o", "{tmp}/x.exr", "-p", "d=1"], 2, "spacing d must lie in [2, 1e4]"),
    (["export", "-o", "{tmp}/no/such/x.exr"], 1, "output folder '{tmp}/no/such' does not exist"),
    (["export", "-o", "{tmp}/x.exr", "--device", "nosuchdevice"], 1, "no OpenCL device matches 'nosuchdevice'"),
    (["info", "{tmp}/missing.exr"], 1, "does not exist"),
])
def test_bad_input_gets_a_clear_error(run, tmp_path, args, code, message):
    r = run(*[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert r.exit_code == code, r.output
    assert message.replace("{tmp}", str(tmp_path)) in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "x.exr").exists()


def test_info_refuses_foreign_files(run, tmp_path):
    p = tmp_path / "a.exr"
    p.write_text("not an image")
    r = run("info", p)
    assert r.exit_code == 1 and "Error: " in r.output and "not an OpenEXR file" in r.output


def test_no_overwrite_without_force(run, tmp_path):
    out = tmp_path / "t.exr"
    out.write_bytes(b"keep me")
    r = run("export", "-o", out, *SMALL)
    assert r.exit_code == 1 and "exists; give --force to replace it" in r.output
    assert "overwrite=True" not in r.output  # the command line's words, not the library's
    assert out.read_bytes() == b"keep me"
    assert run("export", "-o", out, "--force", *SMALL).exit_code == 0
    assert out.read_bytes()[:4] == b"\x76\x2f\x31\x01"


def _cli_process(*args, env=None):
    return subprocess.Popen([sys.executable, "-m", "fibertab_cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {})})


def test_no_opencl_platform(tmp_path):
    proc = _cli_process("export", "-o", tmp_path / "x.exr", env={"OCL_ICD_VENDORS": str(tmp_path / "none")})
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert "no OpenCL platform found" in err and "pip install pocl-binary-distribution" in err
    assert "Traceback" not in err
    assert not (tmp_path / "x.exr").exists()


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_export_leaves_no_file(tmp_path, sig, code):
    out = tmp_path / "big.exr"
    proc = _cli_process("export", "-o", out, "-r", "48", "--heights", "33", "--chunk", "20000")
    # wait until the export has started (its first line on stderr), then interrupt it
    line = proc.stderr.readline()
    assert "cells" in line, line
    time.sleep(1.0)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "nothing was written" in err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left either


@pytest.mark.slow
def test_default_export_matches_the_model(tmp_path):
    """The README's main job: the default table agrees with the reference at its samples to 1e-4."""
    out = tmp_path / "default.exr"
    proc = subprocess.run([sys.executable, "-m", "fibertab_cli", "export", "-o", str(out)],
                          capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr
    from fibertab import load

    t = load(out)
    rng = np.random.default_rng(7)
    idx = [rng.integers(0, a.count, 3000) for a in t.axes]
    coords = [a.samples[i] for a, i in zip(t.axes, idx)]
    ref_d, ref_s = MODELS[t.model].evaluate(*coords, params=MODELS[t.model].params_type(**t.parameters))
    got = t.data[tuple(idx)]
    assert np.abs(got[:, 0] - ref_d).max() < 1e-4
    assert np.abs(got[:, 1] - ref_s).max() < 1e-4
    assert 0.0 <= t.data.min() and t.data.max() <= 1.0


def test_usage_errors_are_one_line(run, tmp_path):
    for args in (["export", "-o", tmp_path / "x.exr", "--colour", "red"], ["export"], ["plot", "--theta-l", "x"],
                 ["render", "-o", tmp_path / "f.png", "--light", "1,2"], ["validate", "x.exr", "--points", "0"]):
        r = run(*args)
        assert r.exit_code == 2, args
        lines = r.output.splitlines()
        assert len(lines) == 1 and lines[0].startswith("Error: "), r.output
        assert f"(see 'fibertab {args[0]} -h')" in lines[0] or f"(see 'cli {args[0]} -h')" in lines[0]


def _vocabulary(text: str) -> dict[str, str]:
    """The group help's vocabulary: {flag: its line(s)}, from the block after "Options mean the same"."""
    block = text.split("Options mean the same", 1)[1].split("Counts of an export", 1)[0]
    entries: dict[str, str] = {}
    current: list[str] = []
    for line in block.splitlines()[1:]:
        stripped = line.strip()
        if stripped.startswith("-"):
            flags = re.match(r"((?:--?[\w-]+(?:, )?)+)", stripped).group(1)
            current = [f.strip() for f in flags.split(",") if f.strip()]
            for f in current:
                entries[f] = stripped
        elif stripped and current:
            for f in current:
                entries[f] += " " + stripped
    return entries


def _meaning(p) -> tuple:
    """What an option takes: its name, metavar, flag-ness and repetition, and for a path a file or a folder."""
    import click

    kind = None
    if isinstance(p.type, click.Path):
        kind = "folder" if not p.type.file_okay else "file"
    return (p.name, p.metavar, p.is_flag, p.multiple, kind)


def test_one_meaning_per_flag(run):
    """The vocabulary in `fibertab --help` is true: every option two commands share takes the same
    thing in each, except in the commands its line names; a command that writes a file and has no
    -f is named in -f's line; the shared words are in each option's help."""
    import click

    vocabulary = _vocabulary(run("--help").output)
    for flag in ("-o", "--output", "-f", "--force", "--any-suffix", "--force-size", "-q", "-p", "-n", "-H", "-r",
                 "--heights", "--theta-l", "--device"):
        assert flag in vocabulary, flag
    by_flag: dict[str, dict[str, tuple]] = {}
    for name, command in cli.commands.items():
        for p in command.params:
            if isinstance(p, click.Option):
                for flag in p.opts:
                    by_flag.setdefault(flag, {})[name] = _meaning(p)
    for flag, uses in by_flag.items():
        if len(uses) < 2:
            continue
        assert flag in vocabulary, f"{flag} is shared by {sorted(uses)} but not in the vocabulary"
        common = max(set(uses.values()), key=lambda m: sum(v == m for v in uses.values()))
        for name, meaning in uses.items():
            if meaning != common:
                assert f"{name}:" in vocabulary[flag], (flag, name, meaning, common)
    writers = [n for n, c in cli.commands.items() if any(getattr(p, "name", "") == "output" for p in c.params)]
    for name in writers:
        if "-f" not in by_flag or name not in by_flag["-f"]:
            assert f"{name} has none" in vocabulary["-f"], name
    # the same words: -r counts samples on a table's angle axes, -n is the specular exponent
    words = {"-r": "angle axis", "-n": "exponent", "-H": "H", "--theta-l": "degrees"}
    for name, command in cli.commands.items():
        for p in command.params:
            for flag in getattr(p, "opts", ()):
                if flag in words:
                    assert words[flag] in (p.help or ""), (name, flag, p.help)
    # -f only overwrites: a suffix is --any-suffix's business
    for name, command in cli.commands.items():
        for p in command.params:
            if "-f" in getattr(p, "opts", ()):
                assert "suffix" not in p.help and ".exr" not in p.help and ".png" not in p.help, (name, p.help)


def test_a_count_is_never_read_as_the_default(run, tmp_path):
    for option in ("--theta-l-samples", "--phi-l-samples", "--theta-v-samples", "--phi-e-samples", "-r"):
        r = run("export", "-o", tmp_path / "x.exr", option, "0", "-q")
        assert r.exit_code == 2 and "must lie in [2, 4096]" in r.output, (option, r.output)
    assert not (tmp_path / "x.exr").exists()


def test_outputs_the_file_system_refuses_exit_1_in_every_command(run, tmp_path):
    """A missing output folder and a folder where the file goes are both what the file system
    holds: exit 1, one line, in export, render and plot alike; sweep's -o naming a file too; and
    so are a missing input and a folder given as one, in every command that reads a file."""
    (tmp_path / "dir.exr").mkdir()
    (tmp_path / "dir.png").mkdir()
    (tmp_path / "file").write_text("")
    cases = [
        (["export", "-o", tmp_path / "dir.exr", *SMALL], "it is a folder"),
        (["export", "-o", tmp_path / "no" / "x.exr", *SMALL], "does not exist"),
        (["render", "-o", tmp_path / "dir.png"], "it is a folder"),
        (["render", "-o", tmp_path / "no" / "x.png"], "does not exist"),
        (["plot", "--model", "banks1994", "-o", tmp_path / "dir.png"], "it is a folder"),
        (["plot", "--model", "banks1994", "-o", tmp_path / "no" / "x.png"], "does not exist"),
        (["sweep", "-p", "exponent=1", "-o", tmp_path / "file"], "it is a file, not a folder"),
        (["render", "-o", tmp_path / "f.png", "--save-tables", tmp_path / "no"], "does not exist"),
        (["render", "-o", tmp_path / "f.png", "--save-tables", tmp_path / "file"], "is a file, not a folder"),
    ]
    # and the inputs: a missing file, or a folder where the file should be
    (tmp_path / "dir.toml").mkdir()
    cases += [
        (["info", tmp_path / "no.exr"], "does not exist"), (["info", tmp_path / "dir.exr"], "is a folder"),
        (["validate", tmp_path / "no.exr"], "does not exist"), (["validate", tmp_path / "dir.exr"], "is a folder"),
        (["plot", tmp_path / "no.exr", "-o", tmp_path / "p.png"], "does not exist"),
        (["plot", tmp_path / "dir.exr", "-o", tmp_path / "p.png"], "is a folder"),
        (["render", "-o", tmp_path / "f.png", "-t", tmp_path / "no.exr"], "does not exist"),
        (["render", "-o", tmp_path / "f.png", "-t", tmp_path / "dir.exr"], "is a folder"),
        (["render", "-o", tmp_path / "f.png", "--map", tmp_path / "no.png"], "does not exist"),
        (["render", "-o", tmp_path / "f.png", "--map", tmp_path / "dir.png"], "is a folder"),
        (["sweep", tmp_path / "no.toml", "-o", tmp_path / "o"], "does not exist"),
        (["sweep", tmp_path / "dir.toml", "-o", tmp_path / "o"], "is a folder"),
    ]
    for args, message in cases:
        r = run(*args)
        assert r.exit_code == 1, (args, r.output)
        assert len(r.output.splitlines()) == 1 and message in r.output, (args, r.output)


def test_chunk_gives_its_default_in_cells(run):
    text = " ".join(run("export", "--help").output.split())
    default = text.split("--chunk CELLS", 1)[1].split("[default:", 1)[1].split("]", 1)[0]
    for kernel in default.split(";"):
        assert re.search(r"\d[\d ×()NθLV_]* cells", kernel), kernel


def test_logs_say_when_a_table_is_folded(tmp_path):
    from fibertab.figures import render as rd

    proc = _cli_process("export", "banks1994", "-o", tmp_path / "f.exr", "-r", "8", "--fold")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "banks1994 8x8x8x8 (folded: 4x4x8x8 stored)" in err
    labels = []
    rd.export_tables(20.0, resolution=4, heights=3, models=["banks1994"],
                     progress=lambda label, cells: labels.append(label))
    assert labels == ["banks1994 4x4x4x4 (folded: 2x2x4x4 stored)"]


def test_export_refuses_a_name_of_another_format_without_any_suffix(run, tmp_path):
    out = tmp_path / "table.png"
    r = run("export", "-o", out, *SMALL)
    assert r.exit_code == 2 and "a table is .exr, but the name ends in '.png'" in r.output
    assert "give --any-suffix" in r.output
    assert not out.exists()
    assert run("export", "-o", out, "--force", *SMALL).exit_code == 2  # -f overwrites, nothing else
    assert run("export", "-o", out, "--any-suffix", *SMALL).exit_code == 0
    assert out.read_bytes()[:4] == b"\x76\x2f\x31\x01"  # an EXR, as asked


def test_unwritable_output_fails_at_once(run):
    r = run("export", "-o", "/proc/x.exr", "-r", "6", "--heights", "3")
    assert r.exit_code == 1 and len(r.output.splitlines()) == 1
    assert r.output.startswith("Error: cannot write '/proc/x.exr'")
    assert "cells" not in r.output  # nothing was tabulated


def test_the_size_is_checked_before_any_work(run, tmp_path, monkeypatch):
    from fibertab_cli import common

    out = tmp_path / "big.exr"
    r = run("export", "-o", out, "-r", "200")
    assert r.exit_code == 1 and len(r.output.splitlines()) == 1
    assert "needs about 274.2" in r.output and "GiB is available" in r.output
    assert "--fold" in r.output and "--precision half" in r.output and "--force-size" in r.output
    # the estimate: the output arrays plus the staging buffers of one chunk; half the bytes in half precision
    monkeypatch.setattr(common, "available_memory", lambda: 1 << 20)
    r = run("export", "-o", out, "-r", "6", "--heights", "3", "--precision", "half")
    assert r.exit_code == 1 and "6 x" not in r.output and "needs about" in r.output
    r = run("export", "-o", out, "-r", "6", "--heights", "3", "--force-size", "-q")
    assert r.exit_code == 0 and out.exists()


def test_validate_shows_progress_and_refuses_bad_files_in_one_line(run, small_table_path, tmp_path):
    r = run("validate", small_table_path, "--points", "500", "--samples", "50")
    assert r.exit_code == 0
    assert "validating" in r.stderr and "done in" in r.stderr and "validating" not in r.stdout
    assert "validating" not in run("validate", small_table_path, "--points", "500", "-q").stderr
    r = run("validate", tmp_path / "missing.exr")
    assert r.exit_code == 1 and len(r.output.splitlines()) == 1 and "does not exist" in r.output


def test_counts_agree_with_their_nouns(run, tmp_path):
    r = run("sweep", "-o", tmp_path / "out", "-p", "model=banks1994", "-p", "resolution=4", "--dry-run")
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines()[-1].startswith("1 table: 1 to compute")
    r = run("sweep", "-o", tmp_path / "out", "-p", "model=banks1994", "-p", "resolution=4,6", "--dry-run")
    assert r.stdout.splitlines()[-1].startswith("2 tables: 2 to compute")
