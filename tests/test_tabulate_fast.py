"""The fast tabulation kernel (kernels/ft_tab.h) against the direct per-cell kernel and the
float64 reference, on every model, across exponents, lobes, heights, quantities and axis
samplings, including grazing φ and the contact tangencies.

The two kernels are independent implementations (different quadrature nodes, different
powers, visibility per (H, φ) instead of per cell), so their agreement checks both. Tolerances
are absolute on intensities (BRDF values are compared after multiplying back by N·L), as in
tests/test_kernels.py: 2e-6 for the diffuse and 2e-5 for the specular between the kernels, and
each kernel against the reference at tests/test_kernels.py's tolerances, plus the float32
allowance near grazing views that the same file explains (GRAZING / cos φ_E).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fibertab.axes import Axis, angle_axis, chebyshev_axis, height_axis, inset_axis
from fibertab.errors import ParameterError
from fibertab.models import MODELS
from fibertab.tabulate import (SHARED_NODES, TableSpec, fast_plan, make_spec,
                               storage_grid, tabulate, tabulate_reference)

SQRT3 = math.sqrt(3.0)
TOL_D, TOL_S = 2e-6, 2e-5  # fast vs direct, MODEL.md-level agreement the issue asks for
GRAZING = 2e-8  # float32 endpoints near a grazing view cost about 1e-8 / cos φ_E (test_kernels.py)
#: exponents across every power path of the fast kernel: 0 and 1 (per-cell quadrature), 2.5 (real,
#: per cell), 20 (squaring, shared nodes), 20.5 (real, shared), 200.7 and 1000, 1e4 (log1p path)
EXPONENTS = [0.0, 1.0, 2.5, 20.0, 20.5, 200.7, 1000.0, 1e4]


def _as_intensity(spec: TableSpec, values: np.ndarray) -> np.ndarray:
    """Stored values as intensities: BRDF tables times N·L = cos θ_L cos φ_L."""
    v = values.astype(np.float64).reshape(spec.storage_shape)
    if spec.quantity == "brdf":
        TL, PL, *_ = storage_grid(spec)
        v = v * np.cos(TL) * np.cos(PL)
    return v


def _grazing(spec: TableSpec) -> np.ndarray:
    *_, PE, _ = storage_grid(spec)
    return GRAZING / np.cos(PE)


def assert_kernels_agree(spec: TableSpec, runtime, mirror: bool = True, tol=(TOL_D, TOL_S)) -> None:
    fast = tabulate(spec, runtime, kernel="fast", mirror=mirror)
    direct = tabulate(spec, runtime, kernel="direct", mirror=mirror)
    graze = _grazing(spec)
    for c, t in zip(("diffuse", "specular"), tol):
        a = _as_intensity(spec, fast.channels[c])
        b = _as_intensity(spec, direct.channels[c])
        assert np.isfinite(a).all()
        err = np.abs(a - b) - graze
        k = np.unravel_index(int(np.argmax(err)), err.shape)
        assert err[k] <= t, (f"{spec.model} {c}: fast {a[k]:.8g} vs direct {b[k]:.8g} at storage index {k} "
                             f"(H, θ_L, θ_V, φ_L, φ_E), |diff| − grazing allowance = {err[k]:.3g} > {t:g}")


def small(model: str, params=None, **kw) -> TableSpec:
    args = dict(theta_l=8, phi_l=8, theta_v=7, phi_e=10)
    if MODELS[model].has_height and "height" not in kw:
        args["heights"] = 4
    args.update(kw)
    return make_spec(model, params, **args)


@pytest.mark.parametrize("model", list(MODELS))
def test_fast_matches_direct_default_sampling(model, runtime):
    assert_kernels_agree(small(model), runtime)


@pytest.mark.parametrize("exponent", EXPONENTS)
@pytest.mark.parametrize("lobe", ["phong", "blinn"])
def test_fast_matches_direct_across_exponents(exponent, lobe, runtime):
    spec = small("hast2006", {"exponent": exponent, "lobe": lobe})
    assert_kernels_agree(spec, runtime)


@pytest.mark.parametrize("exponent", [1.0, 20.0, 1000.0])
def test_fast_matches_direct_spec_cos_and_brdf(exponent, runtime):
    for quantity in ("intensity", "brdf"):
        for lobe in ("phong", "blinn"):
            spec = small("hast2006", {"exponent": exponent, "lobe": lobe, "spec_cos": True}, quantity=quantity)
            assert_kernels_agree(spec, runtime)


@pytest.mark.parametrize("d, h", [(2.0, 1.0), (4.0, 1.0), (3.0, 0.3), (2.2, -0.6), (40.0, 1.0)])
def test_fast_matches_direct_poulin_geometries(d, h, runtime):
    for exponent, lobe in ((30.0, "phong"), (30.0, "blinn"), (1.0, "phong")):
        spec = small("poulin1990", {"exponent": exponent, "lobe": lobe, "d": d, "h": h})
        assert_kernels_agree(spec, runtime)


def test_fast_matches_direct_banks(runtime):
    for params in ({"exponent": 0.0}, {"exponent": 50.0, "compensation": 1.2}, {"exponent": 2.5},
                   {"exponent": 1e4}):
        for quantity in ("intensity", "brdf"):
            assert_kernels_agree(small("banks1994", params, quantity=quantity), runtime)


def _custom(name: str, samples) -> Axis:
    s = np.asarray(samples, dtype=np.float64)
    dom = (0.0, SQRT3) if name == "H" else (-0.5 * math.pi, 0.5 * math.pi)
    return Axis(name, s, "custom", dom)


def _tangent_dirs() -> list[float]:
    """φ along the centre lines of touching fibres and at the low fibre's contact points, for
    the heights below (the exact tangencies of MODEL.md §5.2), kept above the horizon."""
    edge = 0.5 * math.pi - 1e-3
    out = []
    for H in (0.0, 1.0, 0.5):
        beta = math.asin(H / 2)
        a = 2 * math.cos(beta)
        out += [math.atan2(a, H), 0.5 * math.pi - beta]
    return sorted({float(np.clip(t, -edge, edge)) for t in out} | {-float(np.clip(t, -edge, edge)) for t in out})


@pytest.mark.parametrize("mirror", [True, False])
def test_fast_matches_direct_at_grazing_and_tangencies(mirror, runtime):
    """Axes through the grazing band and the tangencies, symmetric so that both mirrors apply
    (mirror=True) or every cell is computed (mirror=False)."""
    edge = 0.5 * math.pi - 1e-3
    phis = sorted(set(_tangent_dirs()) | {-edge, edge, -1.2, 1.2, -0.3, 0.3})
    thetas = [-edge, -1.0, -0.4, 0.4, 1.0, edge]
    for exponent in (20.0, 1e4, 1.0):
        spec = TableSpec("hast2006", MODELS["hast2006"].params_type(exponent=exponent),
                         (_custom("theta_l", thetas), _custom("phi_l", phis), _custom("theta_v", thetas),
                          _custom("phi_e", phis), _custom("H", [0.0, 0.5, 1.0, SQRT3])))
        # at an exact tangency float32 moves an interval end by ~3e-4 rad (test_kernels.py
        # TANGENCY): both kernels see the same float32 angles, so they agree far closer than that
        assert_kernels_agree(spec, runtime, mirror=mirror)


def test_fast_matches_direct_on_asymmetric_and_odd_axes(runtime):
    """No mirror applies: odd counts, and axes that are not symmetric about 0."""
    spec = TableSpec("hast2006", MODELS["hast2006"].params_type(),
                     (_custom("theta_l", [-1.2, -0.1, 0.3, 0.9, 1.4]), _custom("phi_l", [-0.8, 0.2, 0.7]),
                      _custom("theta_v", [-1.5, -0.3, 0.5]), _custom("phi_e", np.linspace(-1.5, 1.2, 7)),
                      _custom("H", [0.2, 1.3])))
    assert_kernels_agree(spec, runtime)
    assert_kernels_agree(small("hast2006", theta_l=7, phi_l=5, theta_v=6, phi_e=9), runtime)


def test_fast_matches_direct_folded_uniform_and_4d(runtime):
    assert_kernels_agree(small("hast2006", fold=True), runtime)
    assert_kernels_agree(small("hast2006", sampling="uniform"), runtime)
    assert_kernels_agree(small("hast2006", height=0.8), runtime)
    # φ_E counts that are not a multiple of the lanes (the tail of a row is stored lane by lane)
    assert_kernels_agree(small("hast2006", phi_e=19, theta_v=3), runtime)


@pytest.mark.parametrize("model", list(MODELS))
def test_fast_against_reference(model, runtime):
    """The fast kernel against the float64 reference at test_kernels.py's tolerances."""
    tol_d, tol_s = {"banks1994": (1e-6, 2e-5)}.get(model, (2e-6, 2e-5))
    for params in ({}, {"exponent": 1000.0}):
        spec = make_spec(model, params, theta_l=6, phi_l=6, theta_v=5, phi_e=8,
                         **({"heights": 3} if MODELS[model].has_height else {}))
        got = tabulate(spec, runtime)
        ref = tabulate_reference(spec)
        graze = _grazing(spec)
        for c, t in (("diffuse", tol_d), ("specular", tol_s)):
            err = np.abs(_as_intensity(spec, got.channels[c]) - _as_intensity(spec, ref.channels[c])) - graze
            assert err.max() <= t, f"{model} {params} {c}: {err.max():.3g} > {t:g}"


def test_sanity_value_through_the_table(runtime):
    """MODEL.md S14 at its exact cell: H = 0.8, L = dirv(25°, 40°), V = dirv(−20°, −5°), n = 10."""
    r = math.radians
    spec = TableSpec("hast2006", MODELS["hast2006"].params_type(exponent=10.0),
                     (_custom("theta_l", [r(25)]), _custom("phi_l", [r(40)]), _custom("theta_v", [r(-20)]),
                      _custom("phi_e", [r(-5)])), fixed_height=0.8)
    t = tabulate(spec, runtime)
    assert float(t.channels["diffuse"][0, 0]) == pytest.approx(0.499687, abs=2e-6)
    assert float(t.channels["specular"][0, 0]) == pytest.approx(0.197889, abs=1e-5)


def test_half_precision_is_the_float_table_rounded(runtime):
    """vstore_half_rte in the kernel rounds as NumPy's float32 → float16 cast does."""
    f = tabulate(small("hast2006"), runtime)
    h = tabulate(small("hast2006", precision="half"), runtime)
    for c in f.channels:
        assert h.channels[c].dtype == np.float16
        np.testing.assert_array_equal(h.channels[c], f.channels[c].astype(np.float16))


@pytest.mark.parametrize("width", [1, 4])
def test_other_vector_widths(width, monkeypatch):
    """GPUs run the fast kernel with one φ_E per work item (FT_W = 1); CPUs with floatN lanes.
    φ_E = 10 samples leave a tail that is not a multiple of 4."""
    from fibertab.tabulate.opencl import Runtime

    monkeypatch.setenv("FIBERTAB_VECTOR_WIDTH", str(width))
    rt = Runtime()
    assert rt.vector_width == width
    for params in ({}, {"exponent": 1.0}, {"lobe": "blinn"}):
        assert_kernels_agree(small("hast2006", params), rt)
    assert_kernels_agree(small("poulin1990", {"d": 4.0}), rt)
    assert_kernels_agree(small("banks1994"), rt)


def test_mirrors_fill_exact_images(runtime):
    """With the mirrors, every cell holds exactly its mirror images' value (MODEL.md §8.1)."""
    spec = small("hast2006", theta_l=8, phi_l=8, theta_v=8, phi_e=8)
    d = tabulate(spec, runtime).channels["specular"].reshape(spec.storage_shape)
    np.testing.assert_array_equal(d, d[:, :, :, ::-1, ::-1])  # B → −B
    np.testing.assert_array_equal(d, d[:, ::-1, ::-1])  # T → −T


def test_shared_nodes_rule():
    """The shared-node quadrature applies to the Phong lobe from MIN_EXPONENT on; its slots bound
    every node the setup can place (a node list is cut, never overrun, at k_max)."""
    model = MODELS["hast2006"]
    params = model.params_type
    assert fast_plan(model, params(exponent=20.0), "intensity").kernel == "ft_tabulate_fast_int"
    assert fast_plan(model, params(exponent=1.0), "intensity").kernel == "ft_tabulate_cells"
    assert fast_plan(model, params(exponent=20.0, lobe="blinn"), "intensity").kernel == "ft_tabulate_cells"
    assert fast_plan(model, params(exponent=20.5), "intensity").kernel == "ft_tabulate_fast_real"
    assert fast_plan(model, params(exponent=200.0), "intensity").kernel == "ft_tabulate_fast_big"
    for n in (4.0, 20.0, 1e4, 1e5):
        w0 = SHARED_NODES.width(n)
        # pieces of one side reach π: w0·g^(k−1) ≥ π within the slots per side
        per_side = SHARED_NODES.slots(n, 1, 0) // (2 * SHARED_NODES.nodes)
        assert w0 * SHARED_NODES.growth ** (per_side - 1) >= math.pi


def test_unknown_kernel_is_refused(runtime):
    with pytest.raises(ParameterError, match="unknown kernel 'faster'; choose one of: fast, direct"):
        tabulate(small("banks1994"), runtime, kernel="faster")


def test_pow_polynomials_are_accurate():
    """The fitted log2/exp2 polynomials of the real-exponent powers (kernels/fibertab.h): the
    fixed ones (build options) and the per-n log1p fit of the argument block."""
    from fibertab.tabulate.fast import _fixed_polynomials, power_args

    def coeffs(text):
        return np.array([float(v.rstrip("f")) for v in text.strip("{}").split(",")])

    d = _fixed_polynomials()
    exp2 = np.polynomial.Polynomial(coeffs(d["FT_EXP2_C"]))
    f = np.linspace(-0.5, 0.5, 1001)
    assert np.max(np.abs(exp2(f) / np.exp2(f) - 1)) < 1.2e-6
    p = np.polynomial.Polynomial(coeffs(d["FT_LOG2_C"]))
    u = np.linspace(math.sqrt(0.5) - 1, math.sqrt(2) - 1, 1001)
    assert np.max(np.abs(u * p(u) - np.log2(1 + u))) < 1e-6
    for n in (128.5, 200.7, 1e4, 1e5):
        a = power_args(n)
        assert a["mode"] == 2
        q = np.polynomial.Polynomial(np.asarray(a["log1p_c"], dtype=np.float32).astype(np.float64))
        x = np.linspace(1e-9, a["x_cut"], 1001)
        approx = np.exp2(n * x * q(x))
        assert np.max(np.abs(approx / np.exp(n * np.log1p(-x)) - 1)) < 1e-5
    a = power_args(20.0)
    assert (a["mode"], a["n_int"]) == (0, 20) and a["b_min"] ** 20 == pytest.approx(2.0 ** -100)
    assert power_args(20.5)["mode"] == 1


def test_batches_do_not_change_the_table(runtime):
    """One (H, φ_L) row of triples per launch, against the whole table in one launch: the node
    slots that a batch's triples reuse must not keep what the previous batch left there."""
    for params in ({}, {"exponent": 1e4}, {"lobe": "blinn"}):
        spec = small("hast2006", params, phi_e=16)
        whole = tabulate(spec, runtime)
        done = []
        rows = tabulate(spec, runtime, chunk=1, progress=done.append)
        for c in whole.channels:
            np.testing.assert_array_equal(rows.channels[c], whole.channels[c])
        assert sum(done) == spec.cells and len(done) == spec.storage_shape[0] * spec.storage_shape[3] // 2


@pytest.mark.parametrize("params, quantity", [({}, "intensity"), ({"spec_cos": True}, "brdf"),
                                              ({"exponent": 1e4}, "intensity"), ({"spec_cos": True}, "intensity")])
def test_equal_theta_axes_use_the_swap(params, quantity, runtime):
    """With the same θ axis for L and V the shared-node sum is computed for |θ_V| ≤ θ_L only and
    stands for (θ_V, θ_L) too: the table still matches the direct kernel everywhere, and its
    specular sum is exactly symmetric (times ρ_L with spec_cos)."""
    spec = small("hast2006", params, theta_l=10, theta_v=10, quantity=quantity)
    assert_kernels_agree(spec, runtime)
    s = _as_intensity(spec, tabulate(spec, runtime).channels["specular"])
    TL, _, TV, *_ = storage_grid(spec)
    if params.get("spec_cos"):  # ρ_L of the float32 angle the kernel sees (tan θ ≈ 1000 at the poles)
        s = s / np.cos(TL.astype(np.float32).astype(np.float64))
    np.testing.assert_allclose(s, s.transpose(0, 2, 1, 3, 4), rtol=1e-6, atol=0)  # a few float32 roundings
