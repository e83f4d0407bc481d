"""The float64 reference against MODEL.md's closed forms and sanity values (§11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fibertab.models import MODELS
from fibertab.models._ft import Arc, Dirs, ft_F, ft_visible_arc, ft_visible_floor
from fibertab.models.banks1994 import Banks1994Params
from fibertab.models.hast2006 import Hast2006Params, profile
from fibertab.models.poulin1990 import Poulin1990Params
from fibertab.models.poulin1990 import profile as poulin_profile

M1, M2, M3 = MODELS["banks1994"], MODELS["poulin1990"], MODELS["hast2006"]
SQRT3 = math.sqrt(3.0)
rad = np.radians

# Sanity values are quoted to 6 digits in MODEL.md; quadrature values carry ±2e-6.
TOL = 1e-6
TOL_QUAD = 3e-6


def dirs(tl, pl, tv, pe) -> Dirs:
    return Dirs(*(np.atleast_1d(np.asarray(rad(x), dtype=np.float64)) for x in (tl, pl, tv, pe)))


def test_S1_banks_normal_incidence():
    for n in (0.0, 1.0, 20.0, 500.0):
        i_d, i_s = M1.evaluate(0, 0, 0, 0, params=Banks1994Params(exponent=n))
        assert i_d == pytest.approx(1.0, abs=TOL) and i_s == pytest.approx(1.0, abs=TOL)


def test_S2_banks_mirror_cone():
    i_d, i_s = M1.evaluate(rad(45), 0, rad(-45), 0)
    assert i_s == pytest.approx(1.0, abs=TOL) and i_d == pytest.approx(0.707107, abs=TOL)
    _, i_s_same = M1.evaluate(rad(45), 0, rad(45), 0)
    assert i_s_same == pytest.approx(0.0, abs=1e-12)


def test_banks_specular_depends_on_theta_only(rng):
    tl, tv = rng.uniform(-1.5, 1.5, (2, 200))
    a = M1.evaluate(tl, rng.uniform(-1.5, 1.5, 200), tv, rng.uniform(-1.5, 1.5, 200))[1]
    b = M1.evaluate(tl, 0.0, tv, 0.0)[1]
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)
    np.testing.assert_allclose(b, np.maximum(0, np.cos(tl + tv)) ** 20, rtol=1e-12, atol=1e-300)


@pytest.mark.parametrize("delta_deg, expected", [(0.0, 0.785398), (60.0, 0.478306)])
def test_S3_isolated_cylinder_phase_law(delta_deg, expected):
    # no neighbours: visible and lit halves of a lone cylinder, ∫_V cos = 2
    phi_l, phi_e = np.array([rad(delta_deg) / 2]), np.array([-rad(delta_deg) / 2])
    arc = Arc(0.0, 0.0, -np.pi, np.pi, [])
    av, bv = ft_visible_arc(arc, phi_e)
    al, bl = ft_visible_arc(arc, phi_l)
    a, b = np.maximum(av, al), np.minimum(bv, bl)
    ratio = (ft_F(b, phi_l, phi_e) - ft_F(a, phi_l, phi_e)) / 2.0
    assert ratio[0] == pytest.approx(expected, abs=TOL)
    closed = (math.sin(rad(delta_deg)) + (math.pi - rad(delta_deg)) * math.cos(rad(delta_deg))) / 4
    assert ratio[0] == pytest.approx(closed, abs=1e-12)


def test_S4_flat_normal_incidence():
    i_d, _ = M3.evaluate(0, 0, 0, 0, 0.0)
    d_brdf, _ = M3.evaluate(0, 0, 0, 0, 0.0, quantity="brdf")
    assert i_d == pytest.approx(math.pi / 4, abs=1e-12) and d_brdf == pytest.approx(math.pi / 4, abs=1e-12)
    assert M2.evaluate(0, 0, 0, 0)[0] == pytest.approx(math.pi / 4, abs=1e-12)


def test_S5_flat_oblique_light():
    i_d, _ = M3.evaluate(0, rad(60), 0, 0, 0.0)
    d_brdf, _ = M3.evaluate(0, rad(60), 0, 0, 0.0, quantity="brdf")
    assert i_d == pytest.approx(0.412856, abs=TOL)
    assert d_brdf == pytest.approx(0.825712, abs=TOL)
    assert 2 * i_d == pytest.approx(math.pi / 8 + math.sqrt(3) / 4, abs=1e-12)


@pytest.mark.parametrize("H", [0.0, 0.37, 1.0, 1.5, SQRT3])
@pytest.mark.parametrize("phi_e_deg", [-70.0, -40.0, 0.0, 40.0, 85.0])
def test_S6_projected_width_identity(H, phi_e_deg):
    arcs, period = profile(np.array([H]))
    phi_e = np.array([rad(phi_e_deg)])
    total = 0.0
    for arc in arcs:
        a, b = ft_visible_arc(arc, phi_e)
        if b[0] > a[0]:
            total += math.sin(b[0] - phi_e[0]) - math.sin(a[0] - phi_e[0])
    beta = math.asin(H / 2)
    assert total == pytest.approx(4 * math.cos(beta) * math.cos(phi_e[0]), abs=1e-12)
    assert float(period[0]) == pytest.approx(4 * math.cos(beta), abs=1e-15)


def test_S6_example_value():
    arcs, _ = profile(np.array([1.0]))
    phi_e = np.array([rad(40.0)])
    total = sum(float(np.sin(b - phi_e)[0] - np.sin(a - phi_e)[0])
                for a, b in (ft_visible_arc(arc, phi_e) for arc in arcs) if b[0] > a[0])
    assert total == pytest.approx(2.653656, abs=TOL)


@pytest.mark.parametrize("H, expected", [(0.0, 0.785398), (0.5, 0.803438), (1.0, 0.834512),
                                         (1.25, 0.842661), (1.5, 0.833467), (SQRT3, 0.785398)])
def test_S7_normal_incidence_closed_form(H, expected):
    i_d, _ = M3.evaluate(0, 0, 0, 0, H)
    assert i_d == pytest.approx(expected, abs=TOL)
    beta = math.asin(H / 2)
    phi0 = math.asin(2 * math.cos(beta) - 1)
    closed = (math.pi / 2 + phi0 + 0.5 * math.sin(2 * phi0)) / (4 * math.cos(beta))  # (5.1)
    assert i_d == pytest.approx(closed, abs=1e-12)


def test_S7_maximum():
    H = np.linspace(1.2, 1.35, 3001)
    i_d, _ = M3.evaluate(0, 0, 0, 0, H)
    k = int(np.argmax(i_d))
    assert i_d[k] == pytest.approx(0.842771, abs=TOL)
    assert H[k] == pytest.approx(1.2781, abs=2e-4)


def test_S8_topology_wraps_at_sqrt3():
    args = (rad(-24.7), rad(-55.9), rad(21.1), rad(-68.4))
    p = Hast2006Params(exponent=20)
    d0, s0 = M3.evaluate(*args, 0.0, p)
    d1, s1 = M3.evaluate(*args, SQRT3, p)
    assert d0 == pytest.approx(0.756412, abs=TOL) and d1 == pytest.approx(0.756412, abs=TOL)
    assert s0 == pytest.approx(0.034478, abs=TOL_QUAD) and s1 == pytest.approx(0.034478, abs=TOL_QUAD)
    assert abs(d0 - d1) < 1e-12 and abs(s0 - s1) < 1e-12


def test_S9_reciprocity():
    L, V = (rad(25), rad(40)), (rad(-20), rad(-5))
    p = Hast2006Params(exponent=10)
    d_lv, s_lv = M3.evaluate(*L, *V, 0.8, p, quantity="brdf")
    d_vl, s_vl = M3.evaluate(*V, *L, 0.8, p, quantity="brdf")
    assert d_lv == pytest.approx(0.719728, abs=TOL) and d_vl == pytest.approx(0.719728, abs=TOL)
    assert s_lv == pytest.approx(0.285030, abs=TOL_QUAD) and s_vl == pytest.approx(0.273246, abs=TOL_QUAD)
    pc = Hast2006Params(exponent=10, spec_cos=True)
    c_lv = M3.evaluate(*L, *V, 0.8, pc, quantity="brdf")[1]
    c_vl = M3.evaluate(*V, *L, 0.8, pc, quantity="brdf")[1]
    assert c_lv == pytest.approx(0.234089, abs=TOL_QUAD) and c_vl == pytest.approx(0.234088, abs=TOL_QUAD)
    assert abs(c_lv - c_vl) < 1e-9


def test_S10_diffuse_independent_of_theta():
    for tl in (0.0, 30.0, 60.0):
        for tv in (-70.0, 0.0, 45.0):
            i_d, _ = M3.evaluate(rad(tl), rad(50), rad(tv), rad(-10), 1.0)
            assert i_d / math.cos(rad(tl)) == pytest.approx(0.380023, abs=TOL)
    d1 = M3.evaluate(rad(20), rad(50), rad(-35), rad(-10), 1.0, quantity="brdf")[0]
    d2 = M3.evaluate(rad(-35), rad(-10), rad(20), rad(50), 1.0, quantity="brdf")[0]
    assert d1 == pytest.approx(0.591211, abs=TOL) and d2 == pytest.approx(0.591211, abs=TOL)


@pytest.mark.parametrize("H, middle_only", [(0.0, 0.785398), (1.0, 0.901602), (1.7, 0.999522)])
def test_S11_full_tile_is_not_the_middle_only_variant(H, middle_only):
    # the discriminating variant: integrate the low fibre alone, normalised by its own visible width
    arcs, _ = profile(np.array([H]))
    low = arcs[0]
    zero = np.zeros(1)
    a, b = ft_visible_arc(low, zero)
    J = ft_F(b, zero, zero) - ft_F(a, zero, zero)
    G = np.sin(b) - np.sin(a)
    # S11 is the rejected variant, kept only to tell the two readings apart; its literals are
    # those of the closed form of MODEL.md §5.6
    assert float(J[0] / G[0]) == pytest.approx(middle_only, abs=TOL)
    phi0 = math.asin(2 * math.cos(math.asin(H / 2)) - 1)
    assert float(J[0] / G[0]) == pytest.approx((phi0 + math.sin(phi0) * math.cos(phi0)) / (2 * math.sin(phi0)), abs=1e-12)
    full = float(M3.evaluate(0, 0, 0, 0, H)[0])
    if H > 0:
        assert abs(full - middle_only) > 0.05


def visible_width(arcs, floors, phi_e: float) -> float:
    """Σ∫_𝒱 cos(φ − φ_E) over one period: the arcs' and the floor's parts seen from φ_E (identity (3.2))."""
    pe = np.array([phi_e])
    total = 0.0
    for arc in arcs:
        a, b = ft_visible_arc(arc, pe)
        if b[0] > a[0]:
            total += math.sin(b[0] - phi_e) - math.sin(a[0] - phi_e)
    for floor in floors:
        a, b = ft_visible_floor(floor, pe)
        total += max(0.0, float(b[0] - a[0])) * math.cos(phi_e)
    return total


def test_S12_flat_retro_reflection():
    i_d, _ = M3.evaluate(0, rad(60), 0, rad(60), 0.0)
    assert i_d == pytest.approx(math.pi / 4, abs=1e-12)
    arcs, _ = profile(np.array([0.0]))
    assert visible_width(arcs, [], rad(60)) == pytest.approx(2.0, abs=1e-12)  # P cos 60°, P = 4


@pytest.mark.parametrize("lobe, n, expected", [
    ("phong", 1, math.sqrt(2) / 3), ("phong", 10, 0.191103), ("phong", 100, 0.062432),
    ("blinn", 1, math.pi / 4), ("blinn", 10, 0.369408), ("blinn", 100, 0.124401)])
def test_S13_specular_normal_incidence(lobe, n, expected):
    _, i_s = M3.evaluate(0, 0, 0, 0, 0.0, Hast2006Params(exponent=n, lobe=lobe))
    assert i_s == pytest.approx(expected, abs=TOL)
    if lobe == "blinn":  # ½√π Γ((n+2)/2)/Γ((n+3)/2)
        closed = 0.5 * math.sqrt(math.pi) * math.exp(math.lgamma((n + 2) / 2) - math.lgamma((n + 3) / 2))
        assert i_s == pytest.approx(closed, abs=1e-9)


def test_S13_phong_laplace_limit():
    _, i_s = M3.evaluate(0, 0, 0, 0, 0.0, Hast2006Params(exponent=1e4))
    assert i_s == pytest.approx(0.5 * math.sqrt(math.pi / 2e4), rel=2e-3)


def test_S14_generic_reference():
    L, V = (rad(25), rad(40)), (rad(-20), rad(-5))
    i_d, i_s = M3.evaluate(*L, *V, 0.8, Hast2006Params(exponent=10))
    assert i_d == pytest.approx(0.499687, abs=TOL) and i_s == pytest.approx(0.197889, abs=TOL_QUAD)
    assert M3.evaluate(*L, *V, 0.8, Hast2006Params(exponent=10, lobe="blinn"))[1] == pytest.approx(0.346748, abs=TOL_QUAD)
    m1_d, m1_s = M1.evaluate(*L, *V, params=Banks1994Params(exponent=10))
    assert m1_d == pytest.approx(0.906308, abs=TOL) and m1_s == pytest.approx(math.cos(rad(5)) ** 10, abs=1e-12)


def test_S15_poulin_fournier_floor():
    i_d, _ = M2.evaluate(0, rad(30), 0, rad(-20), params=Poulin1990Params(d=4, h=1))
    assert i_d == pytest.approx(0.47773, abs=1e-5)
    arcs, floors = poulin_profile(4.0, 1.0)
    assert visible_width(arcs, floors, rad(-20)) == pytest.approx(3.758770, abs=1e-6)
    assert visible_width(arcs, floors, rad(-20)) == pytest.approx(4 * math.cos(rad(20)), abs=1e-12)
    i_far, _ = M2.evaluate(0, 0, 0, 0, params=Poulin1990Params(d=40, h=1))
    assert i_far == pytest.approx((math.pi / 2 + 38) / 40, abs=1e-12)


@pytest.mark.parametrize("H, expected", [(0.0, 0.80200), (SQRT3, 0.80200), (1.0, 0.74546)])
def test_S16_single_scattering_albedo(H, expected):
    # ½ ∫ I_d(L = N, V = (0, φ_E)) cos φ_E dφ_E, by Gauss–Legendre on (−π/2, π/2)
    x, w = np.polynomial.legendre.leggauss(400)
    phi_e = 0.5 * np.pi * x
    i_d, _ = M3.evaluate(0.0, 0.0, 0.0, phi_e, H)
    albedo = 0.5 * np.sum(w * 0.5 * np.pi * i_d * np.cos(phi_e))
    assert albedo == pytest.approx(expected, abs=2e-5)


def test_m2_adjacent_equals_m3_at_zero(rng):
    tl, pl, tv, pe = rng.uniform(-1.55, 1.55, (4, 500))
    for p3, p2 in ((Hast2006Params(), Poulin1990Params()),
                   (Hast2006Params(exponent=5, lobe="blinn", spec_cos=True),
                    Poulin1990Params(exponent=5, lobe="blinn", spec_cos=True))):
        a = M3.evaluate(tl, pl, tv, pe, 0.0, p3)
        b = M2.evaluate(tl, pl, tv, pe, params=p2)
        np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-12)


def test_finite_and_bounded(rng):
    tl, pl, tv, pe = rng.uniform(-1.5707, 1.5707, (4, 4000))
    H = rng.uniform(0, SQRT3, 4000)
    for name, m in MODELS.items():
        i_d, i_s = m.evaluate(tl, pl, tv, pe, H)
        assert np.isfinite(i_d).all() and np.isfinite(i_s).all(), name
        assert (i_d >= 0).all() and (i_s >= 0).all(), name
        assert i_d.max() <= 1 + 1e-12 and i_s.max() <= 1 + 1e-12, name


def test_parameter_validation():
    from fibertab.errors import ParameterError

    with pytest.raises(ParameterError, match="exponent"):
        Hast2006Params(exponent=-1)
    with pytest.raises(ParameterError, match="lobe"):
        Hast2006Params(lobe="ward")
    with pytest.raises(ParameterError, match="spacing d"):
        Poulin1990Params(d=1.5)
    with pytest.raises(ParameterError, match="axis height h"):
        Poulin1990Params(h=-1.0)
    with pytest.raises(ParameterError, match="unknown parameter 'd'"):
        Hast2006Params.from_mapping({"d": 3}, "hast2006")
