"""fibertab validate: the table against the model it names, at its samples and between them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fibertab.io import exrio, schema
from fibertab.loaders.table import from_tabulated
from fibertab.tabulate import make_spec, tabulate
from fibertab.tabulate.validate import validate


def _write_with_header(path, source, edit):
    """The pixels of the table file ``source`` under an edited copy of its JSON header."""
    import OpenEXR

    doc = json.loads(OpenEXR.File(str(source), header_only=True).header()[schema.JSON_ATTRIBUTE])
    edit(doc)
    OpenEXR.File({schema.JSON_ATTRIBUTE: json.dumps(doc)}, exrio.read_table(source).channels).write(str(path))
    return path


def test_small_table_matches_its_header(small_table_path):
    rep = validate(small_table_path, points=3000, samples=300, seed=1)
    assert rep.matches_header and rep.model == "hast2006" and rep.shape == (12, 12, 12, 12, 5)
    assert rep.n_samples >= 300 + 1  # the random cells and the grid's corners
    for at, between in zip(rep.samples, rep.between):
        assert at.max_abs < 1e-3 * at.peak  # float32 kernel against the float64 reference
        # between the samples the interpolation errs, far more than at them
        assert between.rms_abs > 10 * at.rms_abs and 0 < between.rms_abs <= between.max_abs
        w = between.worst
        assert abs(abs(w["table"] - w["model"]) - between.max_abs) < 1e-9
        assert all(-np.pi / 2 < w[a] < np.pi / 2 for a in ("theta_l", "phi_l", "theta_v", "phi_e"))
        assert 0 <= w["H"] <= np.sqrt(3)
    assert rep.between[1].max_rel == pytest.approx(rep.between[1].max_abs / rep.between[1].peak)


def test_finer_tables_err_less(runtime):
    rms = []
    for n, nh in ((8, 3), (16, 5)):
        t = from_tabulated(tabulate(make_spec("hast2006", theta_l=n, phi_l=n, theta_v=n, phi_e=n, heights=nh),
                                    runtime))
        rms.append([c.rms_rel for c in validate(t, points=4000, samples=50, seed=2).between])
    assert rms[1][0] < 0.6 * rms[0][0] and rms[1][1] < 0.6 * rms[0][1]


def test_adapted_axes_beat_uniform_ones(runtime):
    """At equal cell counts the default sampling (Chebyshev φ, θ up to the poles) errs less than
    uniform cell centres, which clamp in the last half cell before the horizon."""
    out = {}
    for sampling in ("adapted", "uniform"):
        spec = make_spec("hast2006", theta_l=16, phi_l=24, theta_v=16, phi_e=24, heights=7, sampling=sampling)
        out[sampling] = validate(from_tabulated(tabulate(spec, runtime)), points=5000, samples=50, seed=3)
    (ad, asp), (ud, usp) = out["adapted"].between, out["uniform"].between
    assert ad.rms_abs < 0.7 * ud.rms_abs and ad.max_abs < 0.7 * ud.max_abs
    assert asp.rms_abs < usp.rms_abs and asp.max_abs < usp.max_abs


@pytest.mark.parametrize("kind", ["brdf", "fixed-H", "banks1994"])
def test_other_tables_match_their_headers(kind, runtime):
    spec = {"brdf": lambda: make_spec("poulin1990", {"d": 3.0, "h": 0.5}, theta_l=6, phi_l=6, theta_v=6,
                                      phi_e=6, quantity="brdf"),
            "fixed-H": lambda: make_spec("hast2006", theta_l=6, phi_l=6, theta_v=6, phi_e=6, height=0.9),
            "banks1994": lambda: make_spec("banks1994", {"exponent": 5.0}, theta_l=6, phi_l=6, theta_v=6,
                                           phi_e=6, precision="half")}[kind]()
    rep = validate(from_tabulated(tabulate(spec, runtime)), points=500, samples=200)
    assert rep.matches_header, rep.mismatches()


@pytest.mark.parametrize("edit", [
    lambda d: d["model"]["parameters"].update(exponent=5.0),
    lambda d: d["model"].update(name="banks1994", parameters={"exponent": 20.0, "compensation": 1.0}),
    lambda d: d.update(quantity="brdf"),
])
def test_a_header_that_lies_fails(edit, small_table_path, tmp_path, run):
    liar = _write_with_header(tmp_path / "liar.exr", small_table_path, edit)
    assert not validate(liar, points=200, samples=200).matches_header
    r = run("validate", liar, "--points", "200", "--samples", "200")
    assert r.exit_code == 1
    assert "does not match its own header at the sample points" in r.output
    assert "does NOT match" in r.output


def test_cli_report(small_table_path, run):
    r = run("validate", small_table_path, "--points", "2000", "--samples", "100", "--seed", "5")
    assert r.exit_code == 0, r.output
    for needle in ("hast2006", "exponent=20.0", "12 x 12 x 12 x 12 x 5", "at the samples",
                   "between the samples", "RMS/peak", "max/peak", "diffuse", "specular", "matches its header"):
        assert needle in r.output, needle
    j = json.loads(run("validate", small_table_path, "--points", "2000", "--samples", "100", "--seed", "5",
                       "--json").stdout)
    assert j["matches_header"] and j["between"]["points"] == 2000 and j["seed"] == 5
    d = j["between"]["channels"][0]
    assert d["channel"] == "diffuse" and d["rms_rel"] == pytest.approx(d["rms_abs"] / d["peak"])
    # the same seed gives the same points, hence the same figures as the text report
    assert f"{d['rms_rel']:.3%}" in r.output
    # the largest directional albedo, per transport mode and channel
    from fibertab.loaders.table import load

    want = load(small_table_path).max_albedo()
    for mode in ("radiance", "importance"):
        assert j["max_albedo"][mode] == pytest.approx(want[mode])
    assert "largest directional albedo" in r.output and f"specular {want['importance']['specular']:.4g}" in r.output


def test_cli_errors(run, tmp_path, small_table_path):
    (tmp_path / "x.exr").write_text("not a table")
    r = run("validate", tmp_path / "x.exr")
    assert r.exit_code == 1 and "Error:" in r.output and "not an OpenEXR file" in r.output
    r = run("validate", small_table_path, "--tolerance", "2")
    assert r.exit_code == 2
    r = run("validate", small_table_path, "--points", "0")
    assert r.exit_code == 2


@pytest.mark.slow
@pytest.mark.slow  # the whole default table against 20 000 reference points
def test_default_export_meets_the_accuracy_targets(runtime):
    """The issue's targets for the default export: RMS error ≤ 1% of the peak (specular) and
    ≤ 0.2% (diffuse), between the samples, over uniform random points."""
    rep = validate(from_tabulated(tabulate(make_spec(), runtime)), points=20000, samples=500, seed=11)
    assert rep.matches_header
    diffuse, specular = rep.between
    assert diffuse.rms_rel <= 0.002, diffuse
    assert specular.rms_rel <= 0.01, specular


def test_default_tolerance_follows_the_pixel_type(runtime):
    """float32 tables must hold their model to 1e-4 of the peak at the samples; half to 2e-3."""
    from fibertab.tabulate.validate import DEFAULT_TOLERANCE, HALF_TOLERANCE

    spec = make_spec("hast2006", theta_l=6, phi_l=6, theta_v=6, phi_e=6, heights=3)
    table = from_tabulated(tabulate(spec, runtime))
    assert validate(table, points=100, samples=0).tolerance == DEFAULT_TOLERANCE
    table.data[0, 0, 0, 0, 0, 1] += 5e-4 * table.data[..., 1].max()  # one corner cell off by 0.05%
    assert not validate(table, points=100, samples=0).matches_header
    assert validate(table, points=100, samples=0, tolerance=1e-3).matches_header
    table.meta["pixel_type"] = "float16"
    assert validate(table, points=100, samples=0).tolerance == HALF_TOLERANCE
