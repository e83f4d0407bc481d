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


# --- the OpenCL kernel against the float64 factors ---------------------------------------------

#: kernels/ft_factored.h against reference_factors, absolute: D (float32 of the closed form) and
#: Ĝ relative to max(1, Ĝ) (the shared nodes at 1.5e-6 of the lobe, the per-cell quadrature below
#: n = 4, the power's float32 rounding n·3e-8 and the fitted log2/exp2 of real exponents)
KERNEL_TOL_D = 2e-6
KERNEL_TOL_G = {"shared": 2e-5, "per_cell": 5e-5}


@pytest.mark.parametrize("model,params,mode", [
    ("hast2006", {}, "shared"), ("hast2006", {"spec_cos": True}, "shared"),
    ("hast2006", {"exponent": 12.5}, "shared"), ("hast2006", {"exponent": 300.0}, "shared"),
    ("hast2006", {"exponent": 2.0}, "per_cell"), ("poulin1990", {"d": 4.0, "h": 0.5}, "shared"),
    ("poulin1990", {"d": 3.0, "h": 0.2, "exponent": 1.5, "spec_cos": True}, "per_cell")])
def test_kernel_matches_the_reference(model, params, mode, runtime):
    from fibertab.tabulate.factored import tabulate_factored

    spec = make_factored_spec(model, params, phi_l=10, phi_e=12, heights=5, r_samples=9)
    got = tabulate_factored(spec, runtime).values.astype(np.float64)
    want = reference_factors(spec)
    err_d = np.abs(got[:, :, 0] - want[:, :, 0])
    err_g = np.abs(got[:, :, 1:] - want[:, :, 1:]) / np.maximum(1.0, np.abs(want[:, :, 1:]))
    worst = np.unravel_index(np.argmax(err_g), err_g.shape)
    assert err_d.max() <= KERNEL_TOL_D, f"D: L∞ {err_d.max():.3g}, L2 {np.sqrt((err_d ** 2).mean()):.3g}"
    assert err_g.max() <= KERNEL_TOL_G[mode], (f"Ĝ: L∞ {err_g.max():.3g} at (H, φ_L, r, φ_E) index {worst}, "
                                               f"L2 {np.sqrt((err_g ** 2).mean()):.3g}")


@pytest.mark.parametrize("params,mode", [({}, "shared"), ({"exponent": 2.0}, "per_cell")])
def test_kernel_r_samples_past_one_block(params, mode, runtime):
    """More r samples than the kernel's private accumulators hold (FT_R_BLOCK = 32, so a
    second pass over the nodes): every plane still matches the float64 factors."""
    from fibertab.tabulate.factored import tabulate_factored

    spec = make_factored_spec("hast2006", params, phi_l=6, phi_e=8, heights=3, r_samples=41)
    got = tabulate_factored(spec, runtime).values.astype(np.float64)
    want = reference_factors(spec)
    err_g = np.abs(got[:, :, 1:] - want[:, :, 1:]) / np.maximum(1.0, np.abs(want[:, :, 1:]))
    assert np.abs(got[:, :, 0] - want[:, :, 0]).max() <= KERNEL_TOL_D
    assert err_g.max() <= KERNEL_TOL_G[mode], f"Ĝ: L∞ {err_g.max():.3g} at {np.unravel_index(np.argmax(err_g), err_g.shape)}"


def test_kernel_mirror_is_the_full_computation(runtime):
    """With the B → −B mirror (φ_L > 0 computed, the rest written reversed) the factors are those
    computed everywhere, and exactly even in (φ_L, φ_E) together."""
    from fibertab.tabulate.factored import tabulate_factored

    spec = make_factored_spec("hast2006", phi_l=10, phi_e=12, heights=4, r_samples=6)
    fast = tabulate_factored(spec, runtime).values
    full = tabulate_factored(spec, runtime, mirror=False).values
    np.testing.assert_allclose(fast, full, rtol=0, atol=2e-6)
    assert np.array_equal(fast, fast[:, ::-1, :, ::-1])


def test_banks_factors_are_one(runtime):
    from fibertab.tabulate.factored import tabulate_factored

    tab = tabulate_factored(make_factored_spec("banks1994", {"compensation": 1.3}), runtime)
    assert tab.values.shape == (1, 2, 3, 2) and np.all(tab.values == 1.0)
    table = from_tabulated(tab)
    tl, pl, tv, pe, _ = _random_points(300)
    want = get_model("banks1994").evaluate(tl, pl, tv, pe, 0.0, get_model("banks1994").params_type(compensation=1.3))
    np.testing.assert_allclose(table.eval_angles(tl, pl, tv, pe), np.stack(want, -1), rtol=1e-12, atol=1e-15)


def test_tabulate_dispatches_and_refuses_the_direct_kernel(runtime):
    from fibertab.tabulate import make_spec, tabulate

    spec = make_spec("hast2006", factored=True, phi_l=6, phi_e=6, heights=3, r_samples=4)
    assert spec.kind == "factored" and tabulate(spec, runtime).values.shape == (3, 6, 5, 6)
    with pytest.raises(ParameterError, match="its own kernel"):
        tabulate(spec, runtime, kernel="direct")
    with pytest.raises(ParameterError, match="no theta_l axis"):
        make_spec("hast2006", factored=True, theta_l=8)
    with pytest.raises(ParameterError, match="folds nothing"):
        make_spec("hast2006", factored=True, fold=True)


# --- the reconstruction against the dense model ---------------------------------------------------

@pytest.mark.parametrize("model,params,quantity,height", [
    ("hast2006", {}, "intensity", None), ("hast2006", {"spec_cos": True}, "brdf", None),
    ("poulin1990", {"d": 4.0, "h": 0.5}, "intensity", None), ("hast2006", {"exponent": 50.0}, "intensity", 0.9)])
def test_reconstruction_follows_the_model(model, params, quantity, height, runtime):
    """A small factored table (24 × 24 [× 9] × 10) against the model at random points: the
    factorisation is exact, so what is left is the interpolation of D and Ĝ: RMS ≤ 1.5 % and
    max ≤ 15 % of the peak at this resolution (brdf values compared where N·L ≥ 0.05)."""
    from fibertab.tabulate.factored import tabulate_factored

    spec = make_factored_spec(model, params, phi_l=24, phi_e=24, heights=9, height=height, r_samples=10,
                              quantity=quantity)
    table = from_tabulated(tabulate_factored(spec, runtime))
    m = get_model(model)
    tl, pl, tv, pe, H = _random_points(4000)
    if height is not None:
        H = np.full_like(H, height)
    if quantity == "brdf":
        keep = np.cos(tl) * np.cos(pl) >= 0.05
        tl, pl, tv, pe, H = (x[keep] for x in (tl, pl, tv, pe, H))
    want = np.stack(m.evaluate(tl, pl, tv, pe, H, m.params_type.from_mapping(params, model), quantity), -1)
    got = table.eval_angles(tl, pl, tv, pe, H if m.has_height and height is None else None)
    peak = want.max(axis=0)
    err = np.abs(got - want) / peak
    assert np.sqrt((err ** 2).mean(axis=0)).max() <= 0.015 and err.max() <= 0.15, (
        f"RMS {np.sqrt((err ** 2).mean(axis=0))}, max {err.max(axis=0)}")


def test_the_default_factored_table_is_small_and_accurate(runtime):
    """docs/FORMAT.md §13's default (hast2006, n = 20): ≤ 8 MB, and over 20 000 uniform random points
    against the float64 reference RMS ≤ 0.15 % and max ≤ 5 % of the peak in both channels
    (`fibertab validate`'s measure; bench/bench_factored.py has the dense default on the same points)."""
    from fibertab.tabulate.factored import tabulate_factored
    from fibertab.tabulate.validate import validate

    spec = make_factored_spec("hast2006")
    assert spec.nbytes <= 8_000_000
    rep = validate(from_tabulated(tabulate_factored(spec, runtime)), points=20000, samples=500, seed=16)
    assert rep.matches_header, rep.mismatches()
    for c in rep.between:
        assert c.rms_rel <= 0.0015 and c.max_rel <= 0.05, (c.channel, c.rms_rel, c.max_rel, c.worst)


# --- albedo, energy and sampling -----------------------------------------------------------------

@pytest.fixture(scope="module")
def sampled(runtime):
    from fibertab.tabulate.factored import tabulate_factored

    table = from_tabulated(tabulate_factored(make_factored_spec("hast2006", phi_l=16, phi_e=16, heights=5,
                                                                r_samples=10), runtime))
    table.sampling_grid = (12, 16, 10, 16)
    return table


def test_albedo_is_the_dense_tables(sampled, runtime):
    """The albedo of a factored table is that of its sampling grid, a dense table of its values:
    the diffuse's at normal light is MODEL.md S16's 0.802 at H = 0 (to the grid's interpolation)."""
    a = sampled.albedo("importance")
    grid = sampled.sampling_table()
    i_t, i_p = np.argmin(np.abs(grid.axes[0].samples)), np.argmin(np.abs(grid.axes[1].samples))
    assert a[i_t, i_p, 0, 0] == pytest.approx(0.802, abs=0.03)
    assert set(sampled.max_albedo()) == {"radiance", "importance"}


@pytest.mark.parametrize("mode", ["radiance", "importance"])
def test_pdf_integrates_to_one(sampled, mode):
    from fibertab.frame import direction

    t = np.linspace(-np.pi / 2, np.pi / 2, 301)[1:-1]
    T, P = np.meshgrid(t, t, indexing="ij")
    other = direction(T, P)
    dw = np.cos(T) * (t[1] - t[0]) ** 2
    for out in (direction(0.0, 0.0), direction(0.5, -0.9)):
        for kd, ks in ((0.0, 1.0), (1.0, 0.0), (0.5, 0.5)):
            pdf = sampled.pdf(np.broadcast_to(out, other.shape), other, kd, ks, 0.9, mode=mode)
            assert (pdf >= 0).all() and (pdf * dw).sum() == pytest.approx(1.0, abs=5e-3)


def _chi2_p(observed, expected):
    """Pearson's χ² over cells with an expected count ≥ 5 (the rest pooled), and its p-value by the
    Wilson–Hilferty normal approximation."""
    keep = expected >= 5
    o = np.append(observed[keep], observed[~keep].sum())
    e = np.append(expected[keep], expected[~keep].sum())
    if e[-1] < 5:
        o, e = o[:-1], e[:-1]
    stat = float(((o - e) ** 2 / e).sum())
    k = o.size - 1
    z = ((stat / k) ** (1 / 3) - (1 - 2 / (9 * k))) / math.sqrt(2 / (9 * k))
    return 0.5 * math.erfc(z / math.sqrt(2))


@pytest.mark.parametrize("kd,ks", [(0.0, 1.0), (1.0, 0.0), (0.5, 0.5)], ids=["specular", "diffuse", "mixed"])
@pytest.mark.parametrize("mode", ["radiance", "importance"])
def test_chi_square_of_the_sampling(sampled, kd, ks, mode):
    """sample() draws what pdf() says (Pearson's χ² on a 24 × 48 grid of (sin θ, φ), 2·10⁵ draws),
    for specular, diffuse and mixed materials at normal, oblique and grazing incidence."""
    from fibertab.frame import angles, direction

    rng = np.random.default_rng(7)
    n = 200_000
    edges_s, edges_p = np.linspace(-1, 1, 25), np.linspace(-np.pi / 2, np.pi / 2, 49)
    sc, pc = 0.5 * (edges_s[1:] + edges_s[:-1]), 0.5 * (edges_p[1:] + edges_p[:-1])
    for out in (direction(0.0, 0.0), direction(0.6, -0.7), direction(-1.3, 1.2)):
        w, _, _ = sampled.sample(out, rng.random((n, 3)), kd, ks, 0.7, mode=mode)
        t, p = angles(w)
        observed, _, _ = np.histogram2d(np.sin(t), p, bins=[edges_s, edges_p])
        # expected: ∫ pdf dω over each cell, dω = d(sin θ) dφ, by a 4 × 4 midpoint rule
        sub = 4
        fs = (np.arange(sub) + 0.5) / sub
        ss = (edges_s[:-1, None] + np.diff(edges_s)[:, None] * fs).ravel()
        pp = (edges_p[:-1, None] + np.diff(edges_p)[:, None] * fs).ravel()
        S, PP = np.meshgrid(ss, pp, indexing="ij")
        other = direction(np.arcsin(S), PP)
        pdf = sampled.pdf(np.broadcast_to(out, other.shape), other, kd, ks, 0.7, mode=mode)
        cell = (edges_s[1] - edges_s[0]) * (edges_p[1] - edges_p[0]) / sub ** 2
        expected = pdf.reshape(sc.size, sub, pc.size, sub).sum(axis=(1, 3)) * cell * n
        assert expected.sum() == pytest.approx(n, rel=5e-3)
        p_value = _chi2_p(observed.ravel(), expected.ravel() * n / expected.sum())
        assert p_value > 0.001, (out, p_value)


def test_lobe_sampling_beats_cosine_sampling(sampled):
    from fibertab.frame import direction

    rng = np.random.default_rng(3)
    out = direction(0.7, -0.8)
    n = 30000
    _, pdf, weight = sampled.sample(out, rng.random((n, 3)), 0.0, 1.0, 0.4)
    _, _, weight_c = sampled.sample(out, rng.random((n, 3)), 0.0, 1.0, 0.4, strategy="cosine")
    assert weight[:, 0].mean() == pytest.approx(weight_c[:, 0].mean(), abs=4 * weight_c[:, 0].std() / math.sqrt(n))
    assert weight[:, 0].var() < 0.05 * weight_c[:, 0].var()


def test_energy_option_bounds_the_albedo(sampled):
    bounded = sampled.energy_conserving()
    assert bounded is not sampled and bounded.kind == "factored"
    for mode in ("radiance", "importance"):
        assert bounded.albedo(mode).max() <= 1.0 + 1e-5
    pts = _random_points(500)
    assert np.all(bounded.eval_angles(*pts) <= sampled.eval_angles(*pts) + 1e-12)
    assert min(bounded.energy_scale) < 1.0


def test_one_point_sampling_is_the_vector_one(sampled):
    from fibertab.frame import direction

    out, other = direction(0.3, 0.4), direction(-0.2, 0.1)
    vec = float(sampled.pdf(out, other, 0.4, 0.6, 0.8))
    assert sampled.pdf_one(tuple(out), tuple(other), 0.4, 0.6, 0.8) == pytest.approx(vec, rel=1e-7)


# --- the refusals of docs/FORMAT.md §13.6 and the dense kind's version ---------------------------

@pytest.fixture(scope="module")
def sound_file(runtime, tmp_path_factory):
    from fibertab.tabulate.factored import tabulate_factored

    tab = tabulate_factored(make_factored_spec("hast2006", phi_l=6, phi_e=6, heights=3, r_samples=4), runtime)
    return exrio.write_factored(tmp_path_factory.mktemp("fsound") / "sound.exr", tab)


def test_every_factored_refusal_has_a_case():
    from factored_cases import FCASES, factored_refusals

    rows = factored_refusals()
    assert list(rows) == [f"F{k}" for k in range(1, len(rows) + 1)] and set(rows) == set(FCASES)


@pytest.mark.parametrize("fid", [f"F{k}" for k in range(1, 29)])
def test_loader_refuses_with_the_documented_message(fid, sound_file, tmp_path):
    from factored_cases import FCASES, factored_refusals

    path = FCASES[fid](sound_file, tmp_path)
    with pytest.raises(CorruptFileError) as info:
        fibertab.load(path)
    assert factored_refusals()[fid].pattern(path).match(str(info.value)), f"{fid}: {info.value}"


def test_the_sound_file_loads(sound_file):
    assert fibertab.load(sound_file).kind == "factored"


def test_dense_tables_still_write_version_1(small_tab, tmp_path):
    path = exrio.write_table(tmp_path / "d.exr", small_tab)
    doc = exrio.read_header(path)
    assert doc["format_version"] == 1 and "kind" not in doc
    assert type(fibertab.load(path)).__name__ == "Table"


def test_a_version_2_dense_document_is_read_as_dense(small_table_path, tmp_path):
    import json

    import OpenEXR

    f = OpenEXR.File(str(small_table_path), separate_channels=True)
    doc = json.loads(f.header()["fibertab"])
    doc.update(format_version=2, kind="dense")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, "fibertab": json.dumps(doc)}
    OpenEXR.File(header, {k: np.asarray(v.pixels) for k, v in f.channels().items()}).write(str(tmp_path / "v2.exr"))
    assert fibertab.load(tmp_path / "v2.exr").kind == "dense"


# --- the command line ------------------------------------------------------------------------------

def test_cli_export_info_validate(tmp_path):
    from click.testing import CliRunner

    from fibertab_cli.main import cli

    runner = CliRunner()
    out = tmp_path / "f.exr"
    res = runner.invoke(cli, ["export", "--factored", "--phi-l-samples", "8", "--phi-e-samples", "8", "--heights", "3",
                              "--r-samples", "5", "-q", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert fibertab.load(out).values.shape == (8, 8, 3, 6)
    res = runner.invoke(cli, ["info", str(out)])
    assert res.exit_code == 0 and "factored table" in res.output and "6 planes" in res.output
    res = runner.invoke(cli, ["validate", str(out), "--points", "300"])
    assert res.exit_code == 0 and "matches its header" in res.output, res.output
    res = runner.invoke(cli, ["export", "--factored", "--lobe", "blinn", "-q", "-o", str(tmp_path / "b.exr")])
    assert res.exit_code == 2 and "Blinn lobe does not factor" in res.output
    res = runner.invoke(cli, ["export", "--factored", "--fold", "-q", "-o", str(tmp_path / "b.exr")])
    assert res.exit_code == 2 and "--fold does not apply to a factored table" in res.output
    res = runner.invoke(cli, ["export", "--r-samples", "5", "-q", "-o", str(tmp_path / "b.exr")])
    assert res.exit_code == 2 and "--r-samples applies to factored tables only" in res.output
    assert not (tmp_path / "b.exr").exists()


def test_the_factored_worked_example_is_a_real_export():
    """docs/FORMAT.md §13.7 is what docs/make_format_example.py makes from a real `export --factored`."""
    import importlib.util
    import json

    from format_cases import FORMAT_MD

    spec = importlib.util.spec_from_file_location("make_format_example", FORMAT_MD.parent / "make_format_example.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    _, stored, _ = mod.split(FORMAT_MD.read_text(encoding="utf-8"), factored=True)
    made = mod.example_block(factored=True)
    assert stored.split("```json")[0] == made.split("```json")[0], "run python docs/make_format_example.py"
    a, b = (json.loads(x.split("```json\n")[1].split("```")[0]) for x in (stored, made))
    assert _close(a, b), "run python docs/make_format_example.py"
    assert b["kind"] == "factored" and b["layout"]["planes"] == 4 and b["layout"]["width"] == 16


def _close(a, b):
    """JSON values equal, numbers to 1e-14 (sample positions may differ in the last bit between libms)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-14, abs_tol=1e-15)
    return a == b


@pytest.mark.parametrize("quantity", ["intensity", "brdf"])
def test_validate_accepts_a_sound_factored_table(quantity, runtime):
    from fibertab.tabulate.factored import tabulate_factored
    from fibertab.tabulate.validate import validate

    spec = make_factored_spec("hast2006", phi_l=12, phi_e=12, heights=4, r_samples=6, quantity=quantity)
    rep = validate(from_tabulated(tabulate_factored(spec, runtime)), points=400, samples=300)
    assert rep.matches_header, rep.mismatches()
    assert rep.axis_names == ["theta_l", "phi_l", "theta_v", "phi_e", "H"]
