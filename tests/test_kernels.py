"""Every OpenCL kernel against its float64 NumPy reference.

Tolerances are absolute, on intensities that lie in [0, 1] (BRDF values are compared after
multiplying back by N·L); the float32 kernels lose about 1e-7 per operation, the specular
quadrature of the kernels (fewer nodes than the reference's) adds its own error, stated per
exponent below.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fibertab.models import MODELS
from fibertab.tabulate import evaluate_cl

SQRT3 = math.sqrt(3.0)
EDGE = 0.5 * math.pi - 1e-3  # grazing, 0.06° from the horizon

# (diffuse, specular) tolerance per model, for the exponents of SPEC_EXPONENTS
TOLERANCES = {
    "banks1994": (1e-6, 2e-5),
    "poulin1990": (2e-6, 2e-5),
    "hast2006": (2e-6, 2e-5),
}
# covering each class of QuadratureRule.for_exponent, at both ends
SPEC_EXPONENTS = [0.0, 1.0, 9.9, 10.0, 20.0, 49.0, 50.0, 100.0, 1000.0, 1e4]
# Near a grazing view the values are ratios of two vanishing quantities (J over the visible
# width P cos φ_E); float32 endpoints then cost about 1e-8 / cos φ_E (1e-5 at 0.06° from the horizon).
GRAZING = 2e-8


def random_points(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    tl, pl, tv, pe = rng.uniform(-EDGE, EDGE, (4, n))
    H = rng.uniform(0.0, SQRT3, n)
    return tl, pl, tv, pe, H


# At an exact tangency (a ray along the line through two touching fibres) the visible arc's
# end moves like the square root of the direction's error, so float32's 1e-7 in an angle moves
# an interval end by ~3e-4 rad: the values there carry up to this much extra error.
TANGENCY = 2e-4


def edge_points() -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """Grazing angles, H at both ends, contact tangencies, the specular ridge and retro-reflection.

    Returns the points and a mask of those whose light or view runs along a tangency.
    """
    rows, tangent = [], []
    grazing = [-EDGE, -1.2, -0.3, 0.0, 0.7, EDGE]
    for H in (0.0, 1.0, SQRT3, 0.5):
        beta = math.asin(H / 2)
        a = 2 * math.cos(beta)
        contact = 0.5 * math.pi - beta  # low fibre's contact points
        tangent_dirs = [math.atan2(a, H), -math.atan2(a, H), contact, -contact]  # along centre lines
        tangent_dirs = [float(np.clip(t, -EDGE, EDGE)) for t in tangent_dirs]  # inputs stay above the horizon
        for pl in grazing + tangent_dirs:
            for pe in grazing + tangent_dirs + [pl, -pl]:
                on_tangent = pl in tangent_dirs or pe in tangent_dirs
                for tl in (-EDGE, 0.4, 0.0):
                    rows.append((tl, pl, -tl, pe, H))  # on the ridge θ_V = −θ_L
                    rows.append((tl, pl, EDGE * 0.999, pe, H))
                    tangent += [on_tangent, on_tangent]
    return tuple(np.array(c) for c in zip(*rows)), np.array(tangent)


def compare(model, params, pts, quantity="intensity", tol=None, runtime=None, extra=0.0):
    m = MODELS[model]
    # the kernels see float32 inputs: give the reference the same, rounded, points
    pts = tuple(np.asarray(p, dtype=np.float32).astype(np.float64) for p in pts)
    ref_d, ref_s = m.evaluate(*pts, params=params, quantity=quantity)
    got_d, got_s = evaluate_cl(model, *pts, params=params, quantity=quantity, runtime=runtime)
    scale = 1.0
    if quantity == "brdf":  # compare as intensities: f·(N·L)
        scale = np.cos(pts[0]) * np.cos(pts[1])
    tol_d, tol_s = tol if tol is not None else TOLERANCES[model]
    err_d = np.abs((got_d - ref_d) * scale)
    err_s = np.abs((got_s - ref_s) * scale)
    graze = GRAZING / np.cos(pts[3]) + extra
    for err, t, ch in ((err_d, tol_d + graze, "diffuse"), (err_s, tol_s + graze, "specular")):
        k = int(np.argmax(err - t))
        assert err[k] <= t[k], (f"{model} {ch}: max error {err[k]:.3g} > {t[k]:g} at "
                             f"θ_L, φ_L, θ_V, φ_E, H = {[float(p[k]) for p in pts]}, "
                             f"RMS {np.sqrt(np.mean(err ** 2)):.3g}")
    assert np.isfinite(got_d).all() and np.isfinite(got_s).all()


@pytest.mark.parametrize("model", list(MODELS))
def test_kernel_matches_reference_random(model, runtime, rng):
    compare(model, None, random_points(rng, 20000), runtime=runtime)


@pytest.mark.parametrize("model", list(MODELS))
def test_kernel_matches_reference_edges(model, runtime):
    pts, tangent = edge_points()
    compare(model, None, pts, runtime=runtime, extra=np.where(tangent, TANGENCY, 0.0))
    # away from the tangencies the ordinary tolerances hold
    compare(model, None, tuple(p[~tangent] for p in pts), runtime=runtime)


@pytest.mark.parametrize("exponent", SPEC_EXPONENTS)
@pytest.mark.parametrize("lobe", ["phong", "blinn"])
@pytest.mark.parametrize("spec_cos", [False, True])
def test_hast2006_quadrature_across_exponents(exponent, lobe, spec_cos, runtime, rng):
    from fibertab.models.hast2006 import Hast2006Params

    params = Hast2006Params(exponent=exponent, lobe=lobe, spec_cos=spec_cos)
    compare("hast2006", params, random_points(rng, 6000), runtime=runtime)


@pytest.mark.parametrize("d, h", [(2.0, 1.0), (4.0, 1.0), (3.0, 0.3), (2.2, -0.6), (40.0, 1.0)])
def test_poulin1990_geometries(d, h, runtime, rng):
    from fibertab.models.poulin1990 import Poulin1990Params

    for lobe in ("phong", "blinn"):
        params = Poulin1990Params(exponent=30.0, lobe=lobe, d=d, h=h)
        compare("poulin1990", params, random_points(rng, 5000), runtime=runtime)


def test_banks1994_compensation(runtime, rng):
    from fibertab.models.banks1994 import Banks1994Params

    compare("banks1994", Banks1994Params(exponent=50.0, compensation=1.2), random_points(rng, 5000),
            runtime=runtime)


@pytest.mark.parametrize("model", list(MODELS))
def test_kernel_brdf_quantity(model, runtime, rng):
    compare(model, None, random_points(rng, 5000), quantity="brdf", runtime=runtime)


def test_kernel_at_sanity_points(runtime):
    """A few of MODEL.md §11's values straight from the kernels."""
    from fibertab.models.hast2006 import Hast2006Params

    rad = np.radians
    d, s = evaluate_cl("hast2006", rad(25), rad(40), rad(-20), rad(-5), 0.8,
                       params=Hast2006Params(exponent=10), runtime=runtime)
    assert float(d) == pytest.approx(0.499687, abs=2e-6) and float(s) == pytest.approx(0.197889, abs=1e-5)
    d, _ = evaluate_cl("hast2006", 0.0, 0.0, 0.0, 0.0, np.array([0.0, 1.25, SQRT3]), runtime=runtime)
    np.testing.assert_allclose(d, [0.785398, 0.842661, 0.785398], atol=2e-6)


@pytest.mark.parametrize("width", [1, 4])
def test_other_vector_widths(width, monkeypatch, rng):
    """GPUs run the kernels with one cell per work item (FT_W = 1); CPUs with floatN lanes."""
    from fibertab.tabulate.opencl import Runtime

    monkeypatch.setenv("FIBERTAB_VECTOR_WIDTH", str(width))
    rt = Runtime()
    assert rt.vector_width == width
    pts = random_points(rng, 3001)  # not a multiple of the width: the tail lanes are masked
    for model in MODELS:
        compare(model, None, pts, runtime=rt)


def test_bad_vector_width(monkeypatch):
    from fibertab.errors import DeviceError
    from fibertab.tabulate.opencl import Runtime

    monkeypatch.setenv("FIBERTAB_VECTOR_WIDTH", "3")
    with pytest.raises(DeviceError, match="must be 1, 2, 4, 8 or 16"):
        Runtime()
