"""The C++ loader (fibertab/loaders/cpp/fibertab.hpp) against the Python one: the same lookups to float
precision, the same refusals of FORMAT.md §10 with the same messages.

The loader is compiled here with g++ and ``pkg-config OpenEXR`` (Debian: libopenexr-dev,
nlohmann-json3-dev, which .ci/run installs); the tests skip with the reason when they are absent.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import fibertab
from fibertab import errors
from fibertab.io import exrio
from fibertab.frame import direction
from fibertab.models.base import SQRT3
from fibertab.tabulate import make_spec, tabulate
from format_cases import CASES, FORMAT_MD, Source, refusals

#: every test here needs the loader compiled with g++ (about 10 s on 2 cores)
pytestmark = pytest.mark.slow

ROOT = FORMAT_MD.parents[1]
HEADER = ROOT / "fibertab" / "loaders" / "cpp" / "fibertab.hpp"
HP = 0.5 * np.pi


def _compile(source, out):
    if shutil.which("g++") is None or shutil.which("pkg-config") is None:
        pytest.skip("g++ or pkg-config is not installed (Debian: g++, pkg-config)")
    flags = subprocess.run(["pkg-config", "--cflags", "--libs", "OpenEXR"], capture_output=True, text=True)
    if flags.returncode != 0:
        pytest.skip("OpenEXR's C++ headers are not installed (Debian: libopenexr-dev)")
    if not any((Path(p) / "nlohmann" / "json.hpp").exists() for p in ("/usr/include", "/usr/local/include")):
        pytest.skip("nlohmann's JSON header is not installed (Debian: nlohmann-json3-dev)")
    cmd = ["g++", "-std=c++17", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", f"-I{HEADER.parent}",
           str(source), "-o", str(out), *flags.stdout.split()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    return _compile(ROOT / "tests" / "cpp" / "probe.cpp", tmp_path_factory.mktemp("cpp") / "probe")


@pytest.fixture(scope="module")
def tables(runtime, tmp_path_factory):
    """Small tables of every shape a loader meets: 5-D, folded in both axes, half, 4-D at a
    fixed H, and a model without a height (brdf, uniform sampling)."""
    folder = tmp_path_factory.mktemp("cpp_tables")
    specs = {
        "5d": make_spec("hast2006", theta_l=7, phi_l=9, theta_v=6, phi_e=10, heights=4),
        "folded": make_spec("hast2006", theta_l=6, phi_l=8, theta_v=5, phi_e=8, heights=3, fold=True),
        "half": make_spec("poulin1990", theta_l=5, phi_l=6, theta_v=5, phi_e=7, precision="half"),
        "fixed": make_spec("hast2006", theta_l=5, phi_l=6, theta_v=5, phi_e=6, height=0.8),
        "banks_brdf": make_spec("banks1994", theta_l=6, phi_l=6, theta_v=6, phi_e=6, quantity="brdf",
                                sampling="uniform"),
    }
    return {k: exrio.write_table(folder / f"{k}.exr", tabulate(s, runtime)) for k, s in specs.items()}


def _ask(probe, path, lines):
    proc = subprocess.run([str(probe), "lookup", str(path)], input="\n".join(lines) + "\n", capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc.stdout.splitlines()


def _numbers(answers):
    return np.array([[float(v) for v in a.split()] for a in answers])


def _points(rng, n, table):
    # inside, beyond the outermost samples (clamped), and on the samples themselves
    pts = [rng.uniform(-HP, HP, n) for _ in range(4)]
    if table.has_height:
        pts.append(rng.uniform(-0.2, SQRT3 + 0.2, n))
    pts = np.array(pts).T
    pts[: n // 10, :4] = rng.choice([-HP, HP, -2.0, 2.0], (n // 10, 4))
    for k, a in enumerate(table.axes):
        pts[n // 10: n // 5, k] = rng.choice(a.samples, n // 10)
    return pts


@pytest.mark.parametrize("name", ["5d", "folded", "half", "fixed", "banks_brdf"])
def test_lookups_match_the_python_loader(name, probe, tables, rng):
    table = fibertab.load(tables[name])
    pts = _points(rng, 4000, table)
    op = "h" if table.has_height else "a"
    got = _numbers(_ask(probe, tables[name], [f"{op} " + " ".join(repr(float(v)) for v in p) for p in pts]))
    want = table.eval_angles(*pts.T)
    scale = max(1.0, float(np.abs(want).max()))
    assert np.abs(got - want).max() <= 1e-7 * scale, np.abs(got - want).max()


def test_vectors_heights_and_topology_match(probe, tables, rng):
    table = fibertab.load(tables["5d"])
    n = 500
    tl, pl, tv, pe = (rng.uniform(-HP, HP, n) for _ in range(4))
    H, b = rng.uniform(0, SQRT3, n), rng.uniform(0, 1, n)
    L, V = direction(tl, pl), direction(tv, pe)
    V[:50, 2] *= -1  # below the surface: 0
    lines = [f"w {' '.join(map(repr, map(float, [*L[k], *V[k], H[k]])))}" for k in range(n)]
    lines += [f"m {' '.join(map(repr, map(float, [tl[k], pl[k], tv[k], pe[k], H[k], b[k]])))}" for k in range(n)]
    got = _numbers(_ask(probe, tables["5d"], lines))
    np.testing.assert_allclose(got[:n], table.eval(L, V, H), rtol=0, atol=1e-7)
    assert (got[:50] == 0).all()
    np.testing.assert_allclose(got[n:], table.eval_angles(tl, pl, tv, pe, H, topology=b), rtol=0, atol=1e-7)


def test_height_rules_match(probe, tables):
    """FORMAT.md §9: the same lookups are answered, and the same refused, by both loaders."""
    cases = [("5d", "a 0.1 0.2 0.3 0.4", dict(H=None)),
             ("5d", "m 0.1 0.2 0.3 0.4 0.9 1.5", dict(H=0.9, topology=1.5)),
             ("5d", "m 0.1 0.2 0.3 0.4 0.9 -0.5", dict(H=0.9, topology=-0.5)),
             ("fixed", "a 0.1 0.2 0.3 0.4", dict(H=None)),
             ("fixed", "h 0.1 0.2 0.3 0.4 0.8000009", dict(H=0.8000009)),
             ("fixed", "h 0.1 0.2 0.3 0.4 0.8000011", dict(H=0.8000011)),
             ("fixed", "h 0.1 0.2 0.3 0.4 0.3", dict(H=0.3)),
             ("fixed", "m 0.1 0.2 0.3 0.4 0.8 0.5", dict(H=0.8, topology=0.5)),
             ("banks_brdf", "h 0.1 0.2 0.3 0.4 0.8", dict(H=0.8)),
             ("banks_brdf", "a 0.1 0.2 0.3 0.4", dict(H=None))]
    for name, line, kw in cases:
        table = fibertab.load(tables[name])
        (answer,) = _ask(probe, tables[name], [line])
        try:
            want = table.eval_angles(0.1, 0.2, 0.3, 0.4, kw["H"], topology=kw.get("topology"))
        except errors.ParameterError as exc:
            assert answer.startswith("ERR ParameterError\t"), (name, line, answer)
            cpp = answer.split("\t", 1)[1]
            # the same message up to the formatting of the numbers in it
            assert cpp.split(";")[0].split(" (")[0].split(" = ")[0] == str(exc).split(";")[0].split(" (")[0].split(" = ")[0]
        else:
            np.testing.assert_allclose(_numbers([answer])[0], want, rtol=0, atol=1e-7, err_msg=f"{name}: {line}")


def _check(probe, path, max_cells=None):
    args = [str(probe), "check", str(path)] + ([] if max_cells is None else [str(max_cells)])
    proc = subprocess.run(args, capture_output=True, text=True, timeout=120)
    return proc.returncode, proc.stdout.strip()


def test_the_sound_tables_load(probe, tables):
    for path in tables.values():
        assert _check(probe, path) == (0, "ok")


@pytest.fixture(scope="module")
def source(tables, runtime, tmp_path_factory):
    sound = exrio.write_table(tmp_path_factory.mktemp("cpp_src") / "small.exr",
                              tabulate(make_spec("hast2006", theta_l=12, phi_l=12, theta_v=12, phi_e=12, heights=5),
                                       runtime))
    return Source(sound, tables["folded"])


@pytest.mark.parametrize("rid", [r for r in CASES if CASES[r] is not None])
def test_refuses_what_the_python_loader_refuses(rid, probe, source, tmp_path):
    row = refusals()[rid]
    path, max_cells = CASES[rid](source, tmp_path)
    with pytest.raises(errors.TableFileError) as info:
        fibertab.load(path, **({} if max_cells is None else {"max_cells": max_cells}))
    rc, out = _check(probe, path, max_cells)
    assert rc == 3, out
    kind, message = out.split("\t", 1)
    assert kind == row.error == type(info.value).__name__
    assert row.pattern(path).match(message), f"{rid}: {message}"
    # the message itself, up to the library's own words for a reason ({reason} rows)
    if "{reason}" not in row.message and rid not in ("R13",):
        assert message == str(info.value)


def test_example_program_builds_and_runs(tables, tmp_path):
    exe = _compile(ROOT / "fibertab" / "loaders" / "cpp" / "example.cpp", tmp_path / "example")
    proc = subprocess.run([str(exe), str(tables["5d"]), "25", "40", "-20", "-5", "0.8"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    d, s = (float(v) for v in proc.stdout.split("diffuse")[1].replace("specular", "").split())
    want = fibertab.load(tables["5d"]).eval_angles(*np.radians([25, 40, -20, -5]), 0.8)
    np.testing.assert_allclose([d, s], want, rtol=1e-8)
    assert "hast2006" in proc.stdout and "H[4:" in proc.stdout
