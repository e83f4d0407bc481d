"""docs/FORMAT.md is normative: its required keys and its refusals (§10) are exactly what the
Python loader checks, each with the message FORMAT.md gives, and its worked example is what
docs/make_format_example.py makes from a real export."""

from __future__ import annotations

import importlib.util
import json
import math
import re

import numpy as np
import pytest

import fibertab
from fibertab import errors
from fibertab.io import exrio
from fibertab.loaders import table as table_module
from fibertab.tabulate import make_spec, tabulate
from format_cases import CASES, FORMAT_MD, HOSTILE, Source, expected, key_table, refusals, with_doc

ROOT = FORMAT_MD.parents[1]


@pytest.fixture(scope="session")
def source(small_table_path, runtime, tmp_path_factory):
    folded = exrio.write_table(tmp_path_factory.mktemp("folded") / "folded.exr",
                               tabulate(make_spec("hast2006", theta_l=6, phi_l=8, theta_v=6, phi_e=8, heights=3,
                                                  fold=True), runtime))
    return Source(small_table_path, folded)


def _refused(path, max_cells=None):
    kw = {} if max_cells is None else {"max_cells": max_cells}
    with pytest.raises(errors.TableFileError) as info:
        fibertab.load(path, **kw)
    return info.value


def test_every_refusal_has_a_case_and_every_case_a_row():
    rows = refusals()
    assert len(rows) >= 50 and list(rows) == [f"R{k}" for k in range(1, len(rows) + 1)]
    assert set(rows) == set(CASES)
    assert {r.error for r in rows.values()} <= {"TableFileError", "ForeignFileError", "CorruptFileError",
                                                 "FormatVersionError"}


@pytest.mark.parametrize("rid", [r for r in CASES if CASES[r] is not None])
def test_python_loader_refuses_with_the_documented_message(rid, source, tmp_path):
    row = refusals()[rid]
    path, max_cells = CASES[rid](source, tmp_path)
    exc = _refused(path, max_cells)
    assert type(exc).__name__ == row.error, str(exc)
    assert row.pattern(path).match(str(exc)), f"{rid}: {exc}"


def test_refuses_tables_larger_than_half_the_memory(source, tmp_path, monkeypatch):
    row = refusals()["R48"]
    monkeypatch.setattr(table_module, "_memory_bytes", lambda: 1 << 20)  # a 1 MiB machine
    exc = _refused(source.path)
    assert type(exc).__name__ == row.error and row.pattern(source.path).match(str(exc)), str(exc)


@pytest.mark.parametrize("bad,why", [("NaN", "unexpected character 'N'"), ("-Infinity", "invalid number"),
                                     ("1e999", "number 1e999 beyond float64"),
                                     ("1" + "0" * 400, "integer 1" + "0" * 39 + " beyond ±9007199254740991")])
def test_json_is_strict(bad, why, source, tmp_path):
    """NaN, Infinity and numbers beyond float64 are not (portable) JSON: refused as R13, as the C++
    parser refuses them, so that every number in a document is finite."""
    doc = source.doc()
    doc["axes"][1]["samples"][-1] = 12345.5
    text = json.dumps(doc).replace("12345.5", bad)
    assert bad in text
    exc = _refused(with_doc(source, tmp_path, "strict", None, text=text))
    assert refusals()["R13"].pattern(tmp_path / "strict.exr").match(str(exc)) and why in str(exc), str(exc)


def _drop(doc, where, key):
    obj = doc
    for k in where:
        obj = obj[k]
    del obj[key]


# each required key of FORMAT.md §5: where it lives, and the row that refuses its absence
REQUIRED = {
    "top": ((), {"format": "R15", "format_version": "R16", "model": "R18", "quantity": "R18", "pixel_type": "R18",
                 "axes": "R18", "layout": "R18", "channels": "R18", "symmetry": "R18"}),
    "model": (("model",), {"name": "R19", "parameters": "R19"}),
    "axis": (("axes", 0), {"name": "R23", "samples": "R23", "count": "R27", "sampling": "R28", "domain": "R29"}),
    "layout": (("layout",), {"width": "R35", "height": "R35", "storage_order": "R36", "rows": "R37",
                             "columns": "R37"}),
}


def test_the_required_keys_are_those_format_md_lists():
    top = key_table("## 5. The JSON document")
    axis = key_table("Each axis object:")
    assert {k for k, v in top.items() if v == "required"} == set(REQUIRED["top"][1])
    assert {k for k, v in axis.items() if v.startswith("required")} == set(REQUIRED["axis"][1])
    text = FORMAT_MD.read_text(encoding="utf-8")
    for key in REQUIRED["model"][1]:
        assert f"`{key}` (string, required)" in text or f"`{key}` (object, required" in text
    for key in REQUIRED["layout"][1]:
        assert f"`{key}`" in text.split("| `layout` |")[1].split("\n")[0]
    assert set(fibertab.io.schema.REQUIRED_KEYS) | {"format", "format_version"} == set(REQUIRED["top"][1])


@pytest.mark.parametrize("where,key", [(w, k) for w, (_, keys) in REQUIRED.items() for k in keys])
def test_a_file_lacking_a_required_key_is_refused(where, key, source, tmp_path):
    doc = source.doc()
    _drop(doc, REQUIRED[where][0], key)
    path = with_doc(source, tmp_path, "lacking", doc)
    row = refusals()[REQUIRED[where][1][key]]
    exc = _refused(path)
    assert type(exc).__name__ == row.error and row.pattern(path).match(str(exc)), str(exc)
    if row.id == "R18":
        assert f"no '{key}'" in str(exc)


def test_optional_and_unknown_keys_may_be_absent_or_added(source, tmp_path):
    doc = source.doc()
    for key in ("fixed", "quantity_definition", "frame", "interpolation", "generator"):
        del doc[key]
    for a in doc["axes"]:
        for key in ("folded", "symbol", "description", "unit"):
            del a[key]
    for key in ("row_index", "column_index", "scanline_order", "description"):
        del doc["layout"][key]
    del doc["symmetry"]["folded"]
    doc["future_key"] = {"anything": [1, 2]}
    t = fibertab.load(with_doc(source, tmp_path, "minimal", doc))
    np.testing.assert_array_equal(t.data, fibertab.load(source.path).data)


def test_lookup_heights_follow_format_md(runtime):
    fixed = table_module.from_tabulated(tabulate(make_spec("hast2006", theta_l=4, phi_l=4, theta_v=4, phi_e=4,
                                                           height=0.8), runtime))
    plain = table_module.from_tabulated(tabulate(make_spec("banks1994", theta_l=4, phi_l=4, theta_v=4, phi_e=4),
                                                 runtime))
    at = (0.1, 0.2, 0.3, 0.4)
    np.testing.assert_array_equal(fixed.eval_angles(*at, H=0.8 + 9e-7), fixed.eval_angles(*at))
    for H in (0.8 + 2e-6, 0.3, float("nan")):
        with pytest.raises(errors.ParameterError, match="H = 0.8 only"):
            fixed.eval_angles(*at, H=H)
    with pytest.raises(errors.ParameterError, match="has no height H"):
        plain.eval_angles(*at, H=0.8)
    assert plain.eval_angles(*at).shape == (2,)


def test_topology_texels_outside_the_unit_interval_are_refused(small_table_path):
    t = fibertab.load(small_table_path)
    message = re.escape("topology-map texels b must lie in [0, 1] (MODEL.md §6.1); got ")
    assert "topology-map texels b must lie in [0, 1] (MODEL.md §6.1); got {b}" in FORMAT_MD.read_text("utf-8")
    for b in (2.0, -1.0, float("nan"), [0.5, 1.5]):
        with pytest.raises(errors.ParameterError, match=message):
            t.eval_angles(0.1, 0.2, 0.3, 0.4, 0.9, topology=b)
    inside = t.eval_angles(0.1, 0.2, 0.3, 0.4, 0.9, topology=[0.0, 1.0])
    assert np.isfinite(inside).all()


def _script():
    spec = importlib.util.spec_from_file_location("make_format_example", ROOT / "docs" / "make_format_example.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _json_block(block):
    return json.loads(block.split("```json\n")[1].split("```")[0])


def _close(a, b):
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-14, abs_tol=1e-15)
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b))
    return a == b


def test_the_worked_example_is_a_real_export():
    mod = _script()
    _, stored, _ = mod.split(FORMAT_MD.read_text(encoding="utf-8"))
    made = mod.example_block()
    # the sample positions may differ in their last bit from one libm to another: compare numbers
    assert _close(_json_block(stored), _json_block(made)), "run python docs/make_format_example.py"
    assert stored.split("```json")[0] == made.split("```json")[0]
    doc = _json_block(made)
    assert [a["count"] for a in doc["axes"]] == [2, 3, 4, 6, 3]  # stored (folded) counts
    assert doc["layout"]["width"] == 3 * 6 and doc["layout"]["height"] == 3 * 2 * 4
    assert "fibertab:generator" in stored and "fibertab:param:spec_cos      int     0" in stored


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_files_are_refused_with_one_line(name, source, tmp_path):
    """Issue 20's hostile files (JSON's edge cases, lossy compressions, truncations, non-UTF-8 channel
    names, samples out of range): a TableFileError with the message FORMAT.md gives, no traceback.
    tests/test_cpp_loader.py checks that the C++ loader gives the same message for each."""
    build, error, message = HOSTILE[name]
    path = build(source, tmp_path)
    exc = _refused(path)
    assert type(exc).__name__ == error, str(exc)
    assert "\n" not in str(exc)
    if message is not None:
        assert str(exc) == expected(message, path)


def test_json_at_its_limits_is_accepted(source, tmp_path):
    """What §5 accepts: a surrogate pair, escapes, ±(2^53 − 1), numbers that underflow to 0,
    samples exactly at ±π/2, unknown keys in any order."""
    doc = source.doc()
    doc["axes"][2]["samples"][0], doc["axes"][2]["samples"][-1] = -math.pi / 2, math.pi / 2
    text = json.dumps(doc).replace('"format": "fibertab"', '"note": "\\ud83d\\ude00 \\u00e9\\n", '
                                   '"big": [9007199254740991, -9007199254740991, 1e-400, 0.0e0], "format": "fibertab"')
    assert "\\ud83d" in text
    t = fibertab.load(with_doc(source, tmp_path, "limits", None, text=text))
    assert t.meta["note"] == "😀 é\n" and t.meta["big"][:2] == [2**53 - 1, -(2**53 - 1)]


def test_info_refuses_a_truncated_table_and_keeps_stdout_clean(source, tmp_path):
    """``fibertab info`` reads the offset table (cheap), so a copy cut in half exits 1 with one
    line; nothing of OpenEXR's own reporting reaches stdout or stderr, also when pixels are damaged."""
    import subprocess
    import sys

    data = source.path.read_bytes()
    cut = tmp_path / "cut.exr"
    cut.write_bytes(data[: len(data) // 2])
    env = {**__import__("os").environ, "PYTHONPATH": f"{ROOT}:{ROOT / 'cli'}"}
    proc = subprocess.run([sys.executable, "-m", "fibertab_cli", "info", str(cut)], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 1 and proc.stdout == "", proc.stdout
    assert proc.stderr.startswith("Error: ") and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "truncated" in proc.stderr and "Exception raised" not in proc.stderr
    # the chunks all there, one of them damaged inside: OpenEXR fails while decompressing it
    from fibertab.io.exrio import inspect
    head = inspect(source.path)
    raw = bytearray(data)
    mid = head.layout.header_end + 8 * head.layout.chunks + 200
    raw[mid:mid + 64] = bytes(range(64))
    bad = tmp_path / "bad.exr"
    bad.write_bytes(bytes(raw))
    code = "import fibertab, sys\nfrom fibertab.errors import TableFileError\ntry:\n fibertab.load(sys.argv[1])\nexcept TableFileError as e:\n print(e, file=sys.stderr)"
    proc = subprocess.run([sys.executable, "-c", code, str(bad)], capture_output=True, text=True, env=env, timeout=120)
    assert proc.stdout == "", proc.stdout
    assert len(proc.stderr.strip().splitlines()) == 1 and "cannot be read" in proc.stderr, proc.stderr
