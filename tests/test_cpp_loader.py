"""The C++ loader (fibertab/loaders/cpp/fibertab.hpp) against the Python one: the same lookups to float
precision, the same refusals of FORMAT.md §10 with the same messages.

The loader is compiled here with g++ and ``pkg-config OpenEXR`` (Debian: libopenexr-dev,
nlohmann-json3-dev, which .ci/run installs); the tests skip with the reason when they are absent.
"""

from __future__ import annotations

import json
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
from format_cases import CASES, FORMAT_MD, HOSTILE, Source, expected, refusals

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
    if "{reason}" not in row.message or rid in ("R13",):  # R13's reasons are FORMAT.md §5's, not a library's
        assert message == str(info.value)


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_files_get_the_python_loaders_refusal(name, probe, source, tmp_path):
    """Issue 20's hostile files: the C++ loader refuses each with the Python loader's kind and
    exactly its message (JSON faults with FORMAT.md §5's reasons and byte offsets, values shown
    as Python shows them, truncations found in the offset table)."""
    build, error, message = HOSTILE[name]
    path = build(source, tmp_path)
    with pytest.raises(errors.TableFileError) as info:
        fibertab.load(path)
    rc, out = _check(probe, path)
    assert rc == 3, out
    kind, cpp = out.split("\t", 1)
    assert kind == error == type(info.value).__name__
    assert cpp == str(info.value)
    if message is not None:
        assert cpp == expected(message, path)


def test_damaged_documents_get_the_same_answer(probe, source, tmp_path):
    """1 to 3 bytes of the JSON document replaced (by NUL, quotes, backslashes, brackets, digits,
    UTF-8 lead bytes or anything), 150 times: the C++ loader loads what Python loads and refuses
    the rest with exactly Python's kind and message."""
    import struct

    data = source.path.read_bytes()
    tag = b"fibertab\0string\0"
    at = data.index(tag) + len(tag)
    start = at + 4
    end = start + struct.unpack("<i", data[at:at + 4])[0]
    rng = np.random.default_rng(20)
    picks = [0, 0x22, 0x5C, 0x7B, 0x7D, 0x5B, 0x2C, 0x3A, 0x31, 0x2E, 0x65, 0x2D, 0x75, 0xC3, 0xED, 0xFF]
    path = tmp_path / "damaged.exr"
    outcomes = set()
    for _ in range(150):
        raw = bytearray(data)
        for _ in range(int(rng.integers(1, 4))):
            raw[int(rng.integers(start, end))] = int(rng.choice(picks)) if rng.random() < 0.8 else int(rng.integers(256))
        path.write_bytes(bytes(raw))
        try:
            fibertab.load(path)
            want = "ok"
        except errors.TableFileError as exc:
            want = f"{type(exc).__name__}\t{exc}"
        proc = subprocess.run([str(probe), "check", str(path)], capture_output=True, timeout=60)
        assert proc.stdout.decode("utf-8").strip() == want
        outcomes.add(want.split("(")[0] if want != "ok" else "ok")
    assert len(outcomes) > 5  # the damage reaches many different rules


def test_example_program_builds_and_runs(tables, factored_files, tmp_path):
    exe = _compile(ROOT / "fibertab" / "loaders" / "cpp" / "example.cpp", tmp_path / "example")
    proc = subprocess.run([str(exe), str(factored_files["default"]), "25", "40", "-20", "-5", "0.8"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "factored intensity table" in proc.stdout and "r[14:" in proc.stdout, proc.stderr
    d, s = (float(v) for v in proc.stdout.split("diffuse")[1].replace("specular", "").split())
    want = fibertab.load(factored_files["default"]).eval_angles(*np.radians([25, 40, -20, -5]), 0.8)
    np.testing.assert_allclose([d, s], want, rtol=1e-8)
    proc = subprocess.run([str(exe), str(tables["5d"]), "25", "40", "-20", "-5", "0.8"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    d, s = (float(v) for v in proc.stdout.split("diffuse")[1].replace("specular", "").split())
    want = fibertab.load(tables["5d"]).eval_angles(*np.radians([25, 40, -20, -5]), 0.8)
    np.testing.assert_allclose([d, s], want, rtol=1e-8)
    assert "hast2006" in proc.stdout and "H[4:" in proc.stdout


# --- factored tables (docs/FORMAT.md §13) ----------------------------------------------------

@pytest.fixture(scope="module")
def factored_files(runtime, tmp_path_factory):
    """Factored tables of every shape: the factored default (hast2006, n = 20), a 4-D one at a fixed
    H, a brdf one, spec_cos (b = 1), Banks (D = Ĝ = 1, a = p) and half floats."""
    from fibertab.tabulate.factored import make_factored_spec, tabulate_factored

    folder = tmp_path_factory.mktemp("cpp_factored")
    specs = {
        "default": make_spec(factored=True),
        "fixed": make_factored_spec("hast2006", phi_l=7, phi_e=9, height=0.8, r_samples=5),
        "brdf": make_factored_spec("hast2006", phi_l=6, phi_e=8, heights=3, r_samples=5, quantity="brdf"),
        "spec_cos": make_factored_spec("hast2006", {"spec_cos": True}, phi_l=6, phi_e=7, heights=3, r_samples=6),
        "banks": make_factored_spec("banks1994", {"compensation": 1.3}),
        "half": make_factored_spec("poulin1990", phi_l=6, phi_e=6, r_samples=4, precision="half"),
    }
    return {k: exrio.write_factored(folder / f"{k}.exr", tabulate(s, runtime)) for k, s in specs.items()}


def _factored_points(rng, n, table):
    pts = [rng.uniform(-HP, HP, n) for _ in range(4)]
    pts.append(rng.uniform(-0.2, SQRT3 + 0.2, n) if table.has_height else np.full(n, table.fixed_height or 0.0))
    pts = np.array(pts).T
    pts[: n // 10, :4] = rng.choice([-HP, HP, -2.0, 2.0], (n // 10, 4))  # the horizon, the poles, beyond
    by_name = {a.name: a for a in table.axes}
    for col, name in ((1, "phi_l"), (3, "phi_e"), (4, "H")):  # on the samples
        if name in by_name:
            pts[n // 10: n // 5, col] = rng.choice(by_name[name].samples, n // 10)
    return pts


@pytest.mark.parametrize("name", ["default", "fixed", "brdf", "spec_cos", "banks", "half"])
def test_factored_lookups_match_the_python_loader(name, probe, factored_files, rng):
    """20 000 lookups of the factored default (4000 of the others) agree with FactoredTable to 1e-7
    (relative to the largest value: a brdf table's grow like 1/N·L')."""
    table = fibertab.load(factored_files[name])
    assert table.kind == "factored"
    n = 20000 if name == "default" else 4000
    pts = _factored_points(rng, n, table)
    if table.has_height or table.fixed_height is not None:
        lines = ["h " + " ".join(repr(float(v)) for v in p) for p in pts]
    else:  # Banks: no height at all
        lines = ["a " + " ".join(repr(float(v)) for v in p[:4]) for p in pts]
    got = _numbers(_ask(probe, factored_files[name], lines))
    want = table.eval_angles(*pts[:, :4].T, pts[:, 4] if table.has_height else None)
    scale = max(1.0, float(np.abs(want).max()))
    assert np.abs(got - want).max() <= 1e-7 * scale, np.abs(got - want).max()
    assert (want[:, 1] > 0.1 * want[:, 1].max()).sum() > 10


def test_factored_vectors_heights_and_topology_match(probe, factored_files, rng):
    path = factored_files["spec_cos"]
    table = fibertab.load(path)
    n = 500
    tl, pl, tv, pe = (rng.uniform(-HP, HP, n) for _ in range(4))
    H, b = rng.uniform(0, SQRT3, n), rng.uniform(0, 1, n)
    L, V = direction(tl, pl), direction(tv, pe)
    V[:50, 2] *= -1
    lines = [f"w {' '.join(map(repr, map(float, [*L[k], *V[k], H[k]])))}" for k in range(n)]
    lines += [f"m {' '.join(map(repr, map(float, [tl[k], pl[k], tv[k], pe[k], H[k], b[k]])))}" for k in range(n)]
    lines += ["h nan 0.1 0.2 0.3 0.5", "a 0.1 0.2 0.3 0.4"]
    answers = _ask(probe, path, lines)
    got = _numbers(answers[: 2 * n])
    np.testing.assert_allclose(got[:n], table.eval(L, V, H), rtol=0, atol=1e-7)
    assert (got[:50] == 0).all()
    np.testing.assert_allclose(got[n:], table.eval_angles(tl, pl, tv, pe, H, topology=b), rtol=0, atol=1e-7)
    assert all(np.isnan(float(v)) for v in answers[-2].split()) and np.isnan(table.eval_angles(np.nan, 0.1, 0.2, 0.3, 0.5)).all()
    assert answers[-1].startswith("ERR ParameterError\t")  # a 5-D table needs its H, as for dense tables


def test_the_sound_factored_tables_load(probe, factored_files):
    for path in factored_files.values():
        assert _check(probe, path) == (0, "ok")


def _factored_damage(sound, folder):
    """Damaged factored files for the rules that a factored file shares with a dense one (R44, R47,
    R49–R52 of FORMAT.md §10): (path, max_cells) by rule."""
    import OpenEXR

    from factored_cases import _read, write

    _, doc, image = _read(sound)
    data = sound.read_bytes()
    (folder / "r49.exr").write_bytes(data[: len(data) - 40])  # the last chunk cut short
    nan = image.copy()
    nan[1, 2] = np.nan
    small = write(folder / "r44.exr", doc, np.ascontiguousarray(image[: image.shape[0] // 2]))
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, "fibertab": json.dumps(doc)}
    OpenEXR.File(header, {"factors": (image * 1000).astype(np.uint32)}).write(str(folder / "r50.exr"))
    return {"R44": (small, None), "R47": (sound, 100), "R49": (folder / "r49.exr", None),
            "R50": (folder / "r50.exr", None), "R51": (write(folder / "r51.exr", doc, image.astype(np.float16)), None),
            "R52": (write(folder / "r52.exr", doc, nan), None)}


@pytest.fixture(scope="module")
def factored_sound(runtime, tmp_path_factory):
    from fibertab.tabulate.factored import make_factored_spec, tabulate_factored

    tab = tabulate_factored(make_factored_spec("hast2006", phi_l=6, phi_e=6, heights=3, r_samples=4), runtime)
    return exrio.write_factored(tmp_path_factory.mktemp("fsound") / "sound.exr", tab)


@pytest.mark.parametrize("fid", [f"F{k}" for k in range(1, 29)] + ["R44", "R47", "R49", "R50", "R51", "R52", "R17"])
def test_refuses_the_damaged_factored_files_the_python_loader_refuses(fid, probe, factored_sound, tmp_path):
    """Every refusal of FORMAT.md §13.6 (tests/factored_cases.py) and the §10 rules a factored file
    shares: the same error class and, word for word, the same message as the Python loader."""
    from factored_cases import FCASES, edit, factored_refusals

    max_cells = None
    if fid.startswith("F"):
        path = FCASES[fid](factored_sound, tmp_path)
        pattern = factored_refusals()[fid].pattern(path)
    elif fid == "R17":
        path = edit(lambda d: d.update(format_version=3))(factored_sound, tmp_path)
        pattern = refusals()[fid].pattern(path)
    else:
        path, max_cells = _factored_damage(factored_sound, tmp_path)[fid]
        pattern = refusals()[fid].pattern(path)
    with pytest.raises(errors.TableFileError) as info:
        fibertab.load(path, **({} if max_cells is None else {"max_cells": max_cells}))
    rc, out = _check(probe, path, max_cells)
    assert rc == 3, out
    kind, message = out.split("\t", 1)
    assert kind == type(info.value).__name__
    assert pattern.match(message), f"{fid}: {message}"
    if fid not in ("R49",):  # R49 carries the EXR library's own words
        assert message == str(info.value)


def test_a_version_2_dense_document_is_dense_in_cpp(probe, tables, tmp_path, rng):
    """FORMAT.md §13.2: a version-2 document with kind "dense" (or none) is a dense table."""
    import OpenEXR

    f = OpenEXR.File(str(tables["5d"]), separate_channels=True)
    doc = json.loads(f.header()["fibertab"])
    chans = {k: np.array(v.pixels) for k, v in f.channels().items()}
    for extra in ({"kind": "dense"}, {}):
        doc2 = dict(doc, format_version=2, **extra)
        path = tmp_path / f"v2{len(extra)}.exr"
        OpenEXR.File({"fibertab": json.dumps(doc2)}, chans).write(str(path))
        assert _check(probe, path) == (0, "ok")
        table = fibertab.load(path)
        pts = _points(rng, 200, table)
        got = _numbers(_ask(probe, path, ["h " + " ".join(repr(float(v)) for v in p) for p in pts]))
        np.testing.assert_allclose(got, table.eval_angles(*pts.T), rtol=0, atol=1e-7)


def test_python_m_prints_the_include_folder():
    import os
    import sys

    proc = subprocess.run([sys.executable, "-m", "fibertab.loaders.cpp"], capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=60)
    assert proc.returncode == 0, proc.stderr
    folder = Path(proc.stdout.strip())
    assert (folder / "fibertab.hpp").is_file() and (folder / "example.cpp").is_file()
    from fibertab.loaders.cpp import include_dir

    assert folder == include_dir() == HEADER.parent


def _documented_builds() -> list[str]:
    """The g++ command lines that README.md and docs/FORMAT.md give for a program of one's own."""
    import re

    found = []
    for doc in (ROOT / "README.md", FORMAT_MD):
        for m in re.finditer(r"g\+\+ -std=c\+\+17[^`\n]*app\.cpp[^`\n]*", doc.read_text(encoding="utf-8")):
            found.append(m.group(0).strip())
    return found


@pytest.mark.slow
def test_the_documented_g_plus_plus_lines_build_a_program_elsewhere(tables, tmp_path):
    """Each documented build line, run in a folder of its own on a copy of example.cpp (app.cpp),
    finds the header by itself (through ``python -m fibertab.loaders.cpp``) and builds a program
    that reads a table."""
    import os
    import sys

    lines = _documented_builds()
    assert len(lines) >= 2, lines
    shutil.copy(ROOT / "fibertab" / "loaders" / "cpp" / "example.cpp", tmp_path / "app.cpp")
    env = {**os.environ, "PYTHONPATH": str(ROOT),
           "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")])}
    _compile(ROOT / "tests" / "cpp" / "probe.cpp", tmp_path / "unused")  # skips where g++ or a library is missing
    for line in dict.fromkeys(lines):
        exe = tmp_path / "app"
        proc = subprocess.run(["bash", "-c", f"{line} -o {exe}"], cwd=tmp_path, capture_output=True, text=True,
                              env=env, timeout=300)
        assert proc.returncode == 0, (line, proc.stderr[-2000:])
        run = subprocess.run([str(exe), str(tables["5d"])], capture_output=True, text=True, timeout=60)
        assert run.returncode == 0 and "intensity table of hast2006" in run.stdout, run.stdout + run.stderr
        exe.unlink()
