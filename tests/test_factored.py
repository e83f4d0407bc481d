"""Factored tables (docs/FORMAT.md §13): the float64 factors against the model's reference, the
files (round trip, refusals), and the loader's reconstruction against the dense model."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fibertab
from fibertab.errors import CorruptFileError, ParameterError
from fibertab.io import exrio
from fibertab.loaders.factored import FactoredTable
from fibertab.loaders.table import from_tabulated
from fibertab.models import get_model
from fibertab.tabulate.factored import make_factored_spec, r_max, reference_factors, tabulate_reference

RNG = np.random.default_rng(16)


def _random_points(n, rng=RNG):
    tl, tv = rng.uniform(-1.5, 1.5, (2, n))
    pl, pe = rng.uniform(-1.5, 1.5, (2, n))
    return tl, pl, tv, pe, rng.uniform(0.0, math.sqrt(3.0), n)


# --- the factors against the reference (MODEL.md §8.5) --------------------------------------

@pytest.mark.parametrize("model,params", [
    ("hast2006", {}), ("hast2006", {"spec_cos": True}), ("hast2006", {"exponent": 3.0}),
    ("hast2006", {"exponent": 200.0}), ("poulin1990", {"d": 4.0, "h": 0.5}), ("poulin1990", {"spec_cos": True}),
    ("banks1994", {"compensation": 1.2})])
def test_factors_reproduce_the_reference(model, params):
    """I_d = cos^a θ_L · D and I_s = c^n cos^b θ_L · G(r) at random points, to 1e-12 relative:
    the factorisation is exact (the reference's quadrature is the same)."""
    m = get_model(model)
    p = m.params_type.from_mapping(params, model)
    tl, pl, tv, pe, H = _random_points(400)
    c = np.cos(tl + tv)
    keep = c > 0.05
    tl, pl, tv, pe, H, c = (x[keep] for x in (tl, pl, tv, pe, H, c))
    r = 2.0 * np.cos(tl) * np.cos(tv) / c
    i_d, i_s = m.evaluate(tl, pl, tv, pe, H, p)
    D, G = m.factors(pl, pe, H, r, p)
    a, b = m.factor_powers(p)
    np.testing.assert_allclose(np.cos(tl) ** a * D, i_d, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(c ** p.exponent * np.cos(tl) ** b * G, i_s, rtol=1e-9, atol=1e-14)


def test_specular_vanishes_where_c_is_not_positive():
    m = get_model("hast2006")
    tl, pl, tv, pe, H = _random_points(300)
    keep = np.cos(tl + tv) <= 0.0
    _, i_s = m.evaluate(tl[keep], pl[keep], tv[keep], pe[keep], H[keep])
    assert keep.sum() > 20 and np.all(i_s == 0.0)


def test_blinn_does_not_factor():
    with pytest.raises(ParameterError, match="Blinn lobe does not factor"):
        make_factored_spec("hast2006", {"lobe": "blinn"})


def test_r_max_drops_only_a_negligible_specular():
    """Beyond r_max, c < 1/(r − 1) and c^n < 1e-6."""
    for n in (4.0, 20.0, 100.0, 1000.0):
        top = r_max(n)
        assert top >= 2.0 and (1.0 / (top - 1.0)) ** n <= 1.0000001e-6


# --- files -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_factored():
    return tabulate_reference(make_factored_spec("hast2006", phi_l=8, phi_e=10, heights=3, r_samples=6))


def test_round_trip_is_bit_exact(small_factored, tmp_path):
    path = exrio.write_factored(tmp_path / "f.exr", small_factored)
    table = fibertab.load(path)
    assert isinstance(table, FactoredTable) and table.kind == "factored"
    doc = exrio.read_header(path)
    assert doc["format_version"] == 2 and doc["kind"] == "factored"
    assert np.array_equal(exrio.read_table(path).channels["factors"], small_factored.image)
    direct = from_tabulated(small_factored)
    pts = _random_points(500)
    assert np.array_equal(table.eval_angles(*pts), direct.eval_angles(*pts))


def test_lookups_at_the_samples_are_the_reference(small_factored):
    """At a (φ_L, φ_E, H) sample and any θ, the diffuse is cos θ_L · D exactly (to float32); at an
    r sample too, the specular."""
    table = from_tabulated(small_factored)
    m = get_model("hast2006")
    pl, pe, H = (a.samples for a in table.axes[:3])
    PL, PE, HH = np.meshgrid(pl, pe, H, indexing="ij")
    theta = 0.4  # θ_V = −θ_L: c = 1, r = 2 cos² θ
    want_d, want_s = m.evaluate(theta, PL, -theta, PE, HH)
    got = table.eval_angles(theta, PL, -theta, PE, HH)
    np.testing.assert_allclose(got[..., 0], want_d, rtol=1e-6, atol=1e-7)
    r = table.r_axis.samples[3]
    t = math.acos(math.sqrt(r / 2.0))
    want_d, want_s = m.evaluate(t, PL, -t, PE, HH)
    got = table.eval_angles(t, PL, -t, PE, HH)
    np.testing.assert_allclose(got[..., 1], want_s, rtol=1e-5, atol=1e-7)


def test_scalar_lookup_is_the_vector_lookup(small_factored):
    table = from_tabulated(small_factored)
    pts = [x[:20] for x in _random_points(20)]
    vec = table.eval_angles(*pts)
    for k in range(20):
        assert table.lookup(*(float(x[k]) for x in pts)) == pytest.approx(tuple(vec[k]), rel=1e-12, abs=1e-15)


def test_nan_gives_nan(small_factored):
    table = from_tabulated(small_factored)
    out = table.eval_angles(np.array([np.nan, 0.1]), 0.2, 0.1, 0.3, 0.5)
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()


def test_refuses_a_factored_document_with_unevenly_spaced_samples(small_factored, tmp_path):
    import json
    import OpenEXR

    path = exrio.write_factored(tmp_path / "f.exr", small_factored)
    doc = exrio.read_header(path)
    doc.pop("_axes")
    doc["axes"][0]["samples"][1] += 1e-3
    header = exrio.factored_header(small_factored.spec, "x")
    header["fibertab"] = json.dumps(doc)
    bad = tmp_path / "bad.exr"
    OpenEXR.File(header, {"factors": small_factored.image}).write(str(bad))
    with pytest.raises(CorruptFileError, match="axis phi_l: its samples are not equally spaced"):
        fibertab.load(bad)
