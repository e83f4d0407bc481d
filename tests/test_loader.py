"""The Python loader: fibertab.load and Table lookups (interpolation, frames, topology maps) and
the refusal of foreign, damaged and hostile files."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import fibertab
from fibertab.io import exrio, schema
from fibertab.axes import Axis
from fibertab.errors import CorruptFileError, ForeignFileError, FormatVersionError, ParameterError, TableFileError
from fibertab.frame import direction
from fibertab.models.base import SQRT3
from fibertab.loaders.table import MAX_LOAD_CELLS, Table, from_tabulated, load
from fibertab.tabulate import make_spec, tabulate
from fibertab.topology import effective_height

HP = 0.5 * np.pi


@pytest.fixture(scope="module")
def table(small_table_path):
    return load(small_table_path)


def _random_angles(rng, n, margin=0.0):
    lo, hi = -HP + margin, HP - margin
    return [rng.uniform(lo, hi, n) for _ in range(4)] + [rng.uniform(0.0, SQRT3, n)]


def _brute_force(table: Table, point) -> np.ndarray:
    """Multilinear interpolation at one point, written out independently of fibertab.loaders.table."""
    corners = []
    for a, x in zip(table.axes, point):
        s = a.samples
        x = min(max(x, s[0]), s[-1])
        i = 0
        while i < s.size - 2 and s[i + 1] <= x:
            i += 1
        corners.append((i, (x - s[i]) / (s[i + 1] - s[i])))
    out = np.zeros(2)
    for bits in np.ndindex(*(2,) * len(corners)):
        w = 1.0
        idx = []
        for (i, t), b in zip(corners, bits):
            w *= t if b else 1.0 - t
            idx.append(i + b)
        out += w * table.data[tuple(idx)].astype(np.float64)
    return out


def test_load_round_trip(table, small_tab, small_spec):
    mem = from_tabulated(small_tab)
    assert table.model == "hast2006" and table.quantity == "intensity" and table.has_height
    assert table.axis_names == ["theta_l", "phi_l", "theta_v", "phi_e", "H"]
    assert table.shape == tuple(a.count for a in small_spec.axes)
    for a, b in zip(table.axes, small_spec.axes):
        np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_array_equal(table.data, mem.data)
    assert "small.exr" in repr(table) and "12x12x12x12x5" in repr(table)
    assert fibertab.load is load


def test_samples_are_reproduced_exactly(table):
    grids = np.meshgrid(*(a.samples for a in table.axes), indexing="ij")
    np.testing.assert_allclose(table.eval_angles(*grids), table.data, rtol=0, atol=1e-7)


def test_interpolation_matches_an_independent_implementation(table, rng):
    pts = np.array(_random_angles(rng, 40)).T
    pts[:5, :4] = rng.choice([-HP, HP], (5, 4))  # beyond the outermost samples: clamped
    got = table.eval_angles(*pts.T)
    want = np.array([_brute_force(table, p) for p in pts])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    # one point at a time (plain Python) and as arrays: the same numbers
    one = np.array([table.lookup(*map(float, p)) for p in pts])
    np.testing.assert_allclose(one, got, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(table.eval_angles(*map(float, pts[7])), one[7])


def test_multilinear_functions_are_interpolated_exactly(table, rng):
    # a function that is linear in each axis separately is reproduced exactly between samples
    coef = rng.uniform(0.5, 1.5, (5, 2))

    def f(*x):
        out = np.ones(np.broadcast_shapes(*(np.shape(v) for v in x)) + (2,))
        for k, v in enumerate(x):
            out = out * (coef[k] + 0.2 * np.asarray(v)[..., None])
        return out

    grids = np.meshgrid(*(a.samples for a in table.axes), indexing="ij")
    synthetic = Table(table.meta, table.axes, f(*grids).astype(np.float32))
    inside = [rng.uniform(a.samples[0], a.samples[-1], 500) for a in table.axes]
    np.testing.assert_allclose(synthetic.eval_angles(*inside), f(*inside), rtol=2e-6)


def test_clamps_outside_the_samples(table, rng):
    tl, pl, tv, pe, H = _random_angles(rng, 50)
    s = table.axis("phi_e").samples
    at_edge = table.eval_angles(tl, pl, tv, np.full(50, s[-1]), H)
    np.testing.assert_array_equal(table.eval_angles(tl, pl, tv, np.full(50, HP), H), at_edge)
    np.testing.assert_array_equal(table.eval_angles(tl, pl, tv, pe, np.full(50, 5.0)),
                                  table.eval_angles(tl, pl, tv, pe, np.full(50, SQRT3)))


def test_vectors_and_angles_agree(table, rng):
    tl, pl, tv, pe, H = _random_angles(rng, 200)
    by_angles = table.eval_angles(tl, pl, tv, pe, H)
    np.testing.assert_allclose(table.eval(direction(tl, pl), direction(tv, pe), H), by_angles, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(table.eval((tl, pl), (tv, pe), H), by_angles)
    below = direction(tl, pl) * np.array([1.0, 1.0, -1.0])  # mirrored below the surface
    assert (table.eval(below, direction(tv, pe), H) == 0).all()
    assert (table.eval(direction(tl, pl), below, H) == 0).all()


def test_lookups_broadcast(table, rng):
    L = direction(rng.uniform(-1, 1, (5, 1)), rng.uniform(-1, 1, (5, 1)))
    V = direction(rng.uniform(-1, 1, (1, 4)), rng.uniform(-1, 1, (1, 4)))
    out = table.eval(L, V, H=0.7)
    assert out.shape == (5, 4, 2)
    np.testing.assert_allclose(out[3, 2], table.eval(L[3, 0], V[0, 2], H=0.7), rtol=0, atol=1e-12)


def _rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_world_space_frame(table, rng):
    tl, pl, tv, pe, H = _random_angles(rng, 100, margin=0.05)
    L, V = direction(tl, pl), direction(tv, pe)  # (T, B, N) components
    R = _rotation(rng)  # columns: T, B, N in world space
    T, N = R[:, 0], R[:, 2]
    want = table.eval(L, V, H)
    np.testing.assert_allclose(table.eval_world(L @ R.T, V @ R.T, T, N, H), want, rtol=0, atol=1e-6)
    # a tangent that is not orthogonal to the normal is made so; its length does not matter
    np.testing.assert_allclose(table.eval_world(L @ R.T, V @ R.T, 3.0 * T + 0.4 * N, N, H), want, rtol=0, atol=1e-6)
    # the frame is per point: flipping T (the fibre direction reversed) is a symmetry (MODEL.md §8.1)
    np.testing.assert_allclose(table.eval_world(L @ R.T, V @ R.T, -T, N, H), want, rtol=0, atol=2e-5)
    with pytest.raises(ParameterError, match="parallel"):
        table.eval_world(L @ R.T, V @ R.T, N, N, H)


def test_topology_map_rule(table, rng):
    tl, pl, tv, pe, H_math = _random_angles(rng, 300)
    b = rng.uniform(0.0, 1.0, 300)
    np.testing.assert_array_equal(table.eval_angles(tl, pl, tv, pe, H_math, topology=b),
                                  table.eval_angles(tl, pl, tv, pe, effective_height(H_math, b)))
    # clamped, not wrapped: a bright texel on the highest topology stays at H = √3 (MODEL.md §6.1)
    top = table.eval_angles(tl, pl, tv, pe, SQRT3, topology=1.0)
    np.testing.assert_array_equal(top, table.eval_angles(tl, pl, tv, pe, SQRT3))
    assert np.abs(top - table.eval_angles(tl, pl, tv, pe, 0.25)).max() > 0.01


def test_height_errors(table, runtime, rng):
    with pytest.raises(ParameterError, match="pass H"):
        table.eval_angles(0.1, 0.2, 0.3, 0.4)
    fixed = from_tabulated(tabulate(make_spec("hast2006", theta_l=4, phi_l=4, theta_v=4, phi_e=4, height=0.8),
                                    runtime))
    assert fixed.eval_angles(0.1, 0.2, 0.3, 0.4).shape == (2,)
    assert fixed.eval_angles(0.1, 0.2, 0.3, 0.4, H=0.8).shape == (2,)
    with pytest.raises(ParameterError, match="H = 0.8 only"):
        fixed.eval_angles(0.1, 0.2, 0.3, 0.4, H=1.0)
    with pytest.raises(ParameterError, match="no H axis"):
        fixed.eval_angles(0.1, 0.2, 0.3, 0.4, topology=0.5)


def test_folded_file_loads_unfolded(runtime, tmp_path):
    kw = dict(theta_l=6, phi_l=8, theta_v=6, phi_e=8, heights=3)
    folded = exrio.write_table(tmp_path / "f.exr", tabulate(make_spec("hast2006", fold=True, **kw), runtime))
    full = from_tabulated(tabulate(make_spec("hast2006", **kw), runtime, mirror=False))
    t = load(folded)
    assert not any(a.folded for a in t.axes) and t.shape == full.shape
    np.testing.assert_allclose(t.data, full.data, rtol=0, atol=2e-5)


# --- refusals ---------------------------------------------------------------------------------


def _write_raw(path, header, channels):
    import OpenEXR

    OpenEXR.File(header, channels).write(str(path))
    return path


def _doc(path):
    import OpenEXR

    return json.loads(OpenEXR.File(str(path), header_only=True).header()[schema.JSON_ATTRIBUTE])


def _channels(path):
    return exrio.read_table(path).channels


def test_refuses_foreign_and_damaged_files(small_table_path, tmp_path):
    (tmp_path / "a.exr").write_bytes(b"GIF89a not an image at all")
    with pytest.raises(ForeignFileError, match="not an OpenEXR file"):
        load(tmp_path / "a.exr")
    img = np.ones((3, 3), np.float32)
    with pytest.raises(ForeignFileError, match="not a fibertab table"):
        load(_write_raw(tmp_path / "b.exr", {}, {"R": img, "G": img, "B": img}))
    doc = _doc(small_table_path)
    doc["format_version"] = 7
    with pytest.raises(FormatVersionError, match="version 7"):
        load(_write_raw(tmp_path / "c.exr", {"fibertab": json.dumps(doc)}, _channels(small_table_path)))
    with pytest.raises(CorruptFileError, match="nests deeper"):
        load(_write_raw(tmp_path / "d.exr", {"fibertab": "{\"a\":" * 5000 + "1" + "}" * 5000},
                        _channels(small_table_path)))
    data = small_table_path.read_bytes()
    (tmp_path / "e.exr").write_bytes(data[: 2 * len(data) // 3])
    with pytest.raises(CorruptFileError, match="truncated or damaged"):
        load(tmp_path / "e.exr")
    with pytest.raises(TableFileError, match="does not exist"):
        load(tmp_path / "nothing.exr")


def test_refuses_non_finite_and_non_float_pixels(small_table_path, tmp_path):
    doc = json.dumps(_doc(small_table_path))
    chans = {k: v.copy() for k, v in _channels(small_table_path).items()}
    chans["specular"][3, 5] = np.nan
    with pytest.raises(CorruptFileError, match="1 non-finite"):
        load(_write_raw(tmp_path / "nan.exr", {"fibertab": doc}, chans))
    ints = {k: (v * 1000).astype(np.uint32) for k, v in _channels(small_table_path).items()}
    with pytest.raises(CorruptFileError, match="uint32 pixels"):
        load(_write_raw(tmp_path / "uint.exr", {"fibertab": doc}, ints))
    halves = {k: v.astype(np.float16) for k, v in _channels(small_table_path).items()}
    with pytest.raises(CorruptFileError, match="header says float32"):
        load(_write_raw(tmp_path / "half.exr", {"fibertab": doc}, halves))


def test_refuses_a_folded_table_with_asymmetric_partner(runtime, tmp_path):
    path = exrio.write_table(tmp_path / "f.exr", tabulate(make_spec("banks1994", theta_l=4, phi_l=4, theta_v=4,
                                                                    phi_e=4, fold=True), runtime))
    doc = _doc(path)
    doc["axes"][3]["samples"][0] -= 0.1  # phi_e, the partner of the folded phi_l
    with pytest.raises(CorruptFileError, match="phi_e samples symmetric"):
        load(_write_raw(tmp_path / "g.exr", {"fibertab": json.dumps(doc)}, _channels(path)))


def _hostile(tmp_path, counts):
    """A tiny file whose header claims a table of ``counts`` samples per axis (banks1994, 4-D):
    the JSON and the EXR data window both say so, the pixels are not there."""
    from fibertab.io.schema import build, dumps
    from fibertab.tabulate import TableSpec
    from fibertab.models import get_model

    m = get_model("banks1994")
    axes = tuple(Axis(n, np.linspace(-1.5, 1.5, c), "inset_nodes", (-HP, HP))
                 for n, c in zip(("theta_l", "phi_l", "theta_v", "phi_e"), counts))
    spec = TableSpec("banks1994", m.params_type(), axes)
    h, w = spec.image_shape
    img = np.zeros((4, 4), np.float32)
    path = _write_raw(tmp_path / "hostile.exr", {"fibertab": dumps(build(spec, "none", "0", "float", w, h))},
                      {"diffuse": img, "specular": img})
    raw = bytearray(path.read_bytes())
    for name in (b"dataWindow", b"displayWindow"):
        at = raw.index(name + b"\0box2i\0") + len(name) + 7 + 4
        raw[at:at + 16] = struct.pack("<4i", 0, 0, w - 1, h - 1)
    path.write_bytes(bytes(raw))
    return path


def test_refuses_huge_tables_before_reading_pixels(tmp_path, monkeypatch, small_table_path):
    path = _hostile(tmp_path, (1024, 1024, 32, 32))  # 2^30 cells: 8 GiB once read
    assert exrio.inspect(path, chunks=False).doc["layout"]["width"] == 32768  # a consistent header...

    def no_pixels(*a, **k):
        raise AssertionError("the pixels were read")

    monkeypatch.setattr(exrio, "read_rows", no_pixels)
    with pytest.raises(TableFileError, match=f"more than the {MAX_LOAD_CELLS}"):
        load(path)  # ...refused on its size alone
    with pytest.raises(TableFileError, match="max_cells"):
        load(small_table_path, max_cells=1000)


def test_damaged_files_never_crash_the_interpreter(small_table_path, tmp_path):
    """Truncations and random byte damage anywhere in a table, loaded in a child process: every
    outcome is a loaded table or a TableFileError, and the process survives."""
    script = tmp_path / "fuzz.py"
    script.write_text(textwrap.dedent("""
        import json, sys
        import numpy as np
        import fibertab
        from fibertab.errors import TableFileError

        src, out = sys.argv[1], sys.argv[2]
        data = open(src, "rb").read()
        rng = np.random.default_rng(1234)
        results = []
        for k in range(300):
            raw = bytearray(data)
            if k % 3 == 0:
                raw = raw[: int(rng.integers(0, len(raw)))]
            else:  # anywhere, or in the first half (the header and the JSON)
                end = len(raw) if k % 3 == 1 else len(raw) // 2
                for _ in range(int(rng.integers(1, 9))):
                    raw[int(rng.integers(0, end))] = int(rng.integers(0, 256))
            open(out, "wb").write(bytes(raw))
            try:
                t = fibertab.load(out)
                results.append("ok" if np.isfinite(t.data).all() else "non-finite")
            except TableFileError as exc:
                results.append(type(exc).__name__)
            except Exception as exc:
                results.append("UNEXPECTED " + type(exc).__name__ + ": " + str(exc)[:200])
        print(json.dumps(results))
    """))
    proc = subprocess.run([sys.executable, str(script), str(small_table_path), str(tmp_path / "damaged.exr")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    results = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(results) == 300
    assert not [r for r in results if r.startswith("UNEXPECTED") or r == "non-finite"]
    assert results.count("CorruptFileError") >= 100  # every truncation at least
