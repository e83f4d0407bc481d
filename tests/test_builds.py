"""No waiting on builds: a model's programs depend on the model, the kernel kind and the
precision only, so new exponents, lobes, n·L and quantities reuse them; the first table of a
kernel in a runtime compiles it and counts that as build time; `fibertab devices --warm`
compiles them all ahead."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from fibertab.models import MODELS
from fibertab.tabulate import make_spec, program_defines, tabulate, warm_up
from fibertab.tabulate.opencl import Runtime


def small(model: str, params: dict | None = None, **kw):
    return make_spec(model, params or {}, theta_l=4, phi_l=4, theta_v=4, phi_e=6,
                     heights=3 if MODELS[model].has_height else None, **kw)


def test_parameters_build_nothing_new():
    """Once a runtime has built a model's programs, tables at other exponents (every way of the
    power, whole and real), lobes, n·L and quantities build no program: only new kernels of
    the same programs are compiled, each once."""
    rt = Runtime()
    tabulate(small("hast2006"), rt)
    tabulate(small("hast2006"), rt, kernel="direct")
    programs = set(rt._programs)
    assert len(programs) == 3  # setup, main, direct
    variants = [{"exponent": 37.0}, {"exponent": 3.0}, {"exponent": 20.25}, {"exponent": 999.0},
                {"lobe": "blinn"}, {"spec_cos": True}, {"exponent": 1e5}]
    for params in variants:
        for quantity in ("intensity", "brdf"):
            for kernel in ("fast", "direct"):
                tabulate(small("hast2006", params, quantity=quantity), rt, kernel=kernel)
    assert set(rt._programs) == programs
    kernels = {k[1] for k in rt.compiled}
    assert kernels == {"direct", "ft_tabulate_fast_int", "ft_tabulate_cells", "ft_tabulate_fast_real",
                       "ft_tabulate_fast_big"}
    assert rt.build_seconds > 0


def test_program_defines_hold_no_parameter():
    """The build options are those of the model and kind: no exponent or option among them."""
    for m in MODELS.values():
        for kind in ("direct", "setup", "main"):
            d = program_defines(m, kind)
            assert not any(k in d for k in ("FT_N_INT", "FT_N_REAL", "FT_LOBE_BLINN", "FT_SPEC_COS", "FT_BRDF",
                                            "FT_SHARED", "FT_K_MAX", "FT_Q_W0", "FT_GL_N"))
        assert program_defines(m, "main", "half")["FT_OUT_HALF"] == 1


def test_compile_run_is_not_the_table():
    """The first table of a kernel runs a tiny table through it first (its build); the result
    is the same as a runtime that had compiled it already."""
    rt1, rt2 = Runtime(), Runtime()
    spec = small("poulin1990", {"d": 3.0, "exponent": 33.0})
    tabulate(small("poulin1990", {"d": 3.0, "exponent": 12.0}), rt2)  # compiles ft_tabulate_fast_int
    a, b = tabulate(spec, rt1), tabulate(spec, rt2)
    for c in a.channels:
        np.testing.assert_array_equal(a.channels[c], b.channels[c])
    assert len(rt1.compiled) == 1 and len(rt2.compiled) == 1


def test_warm_up_compiles_every_kernel_once():
    rt = Runtime()
    n, seconds = warm_up(rt, ["banks1994"])
    assert seconds > 0
    assert n == 1 + 3 * 2  # direct; three powers × two precisions
    assert warm_up(rt, ["banks1994"])[0] == 0  # all there already
    before = rt.build_seconds
    tabulate(small("banks1994", {"exponent": 55.5}, precision="half"), rt)
    assert rt.build_seconds == before


@pytest.mark.slow  # compiles every model's kernels where PoCL's cache is empty (~30 s on 2 cores)
def test_devices_warm_cli():
    from fibertab_cli.main import cli

    res = CliRunner().invoke(cli, ["devices", "--warm"])
    assert res.exit_code == 0, res.output
    assert "kernels of 3 models ready on" in res.output


def test_devices_device_needs_warm():
    from fibertab_cli.main import cli

    res = CliRunner().invoke(cli, ["devices", "--device", "cpu"])
    assert res.exit_code == 2 and "--device applies with --warm" in res.output


@pytest.mark.parametrize("n", [0.0, 1.0, 2.0, 3.0, 4.0, 7.0, 20.0, 64.0, 127.0, 128.0])
def test_every_whole_power_matches_the_reference(n, runtime):
    """The switch over the run-time n (kernels/fibertab.h ft_pow_int) takes the right case:
    Banks' specular is the power alone, (2.2) cos(θ_L + θ_V)^n where positive, else 0."""
    from fibertab.tabulate import storage_grid

    spec = small("banks1994", {"exponent": n})
    tab = tabulate(spec, runtime)
    TL, _, TV, *_ = storage_grid(spec)
    c = np.cos(TL.astype(np.float32).astype(np.float64) + TV.astype(np.float32).astype(np.float64))
    ref = np.where(c > 0.0, np.abs(c) ** n, 0.0)
    got = tab.channels["specular"].astype(np.float64).reshape(ref.shape)
    np.testing.assert_allclose(got, ref, atol=3e-6, rtol=0)


def small_factored(model: str, params: dict | None = None, **kw):
    return make_spec(model, params or {}, factored=True, phi_l=4, phi_e=6, r_samples=5,
                     heights=3 if MODELS[model].has_height else None, **kw)


@pytest.mark.parametrize("model,base", [("hast2006", {}), ("poulin1990", {"d": 3.0, "h": 0.4})])
def test_factored_tables_build_nothing_new(model, base):
    """A factored table's kernels (kernels/ft_factored.h) are entries of the fast kernels' own
    programs: after a dense table, factored ones at every way of the power, the per-cell
    quadrature, n·L and both quantities build no program, and each factored kernel compiles
    once (its first table), counted as build time."""
    rt = Runtime()
    tabulate(small(model, base), rt)
    programs = set(rt._programs)
    assert len(programs) == 2  # setup, main
    tabulate(small_factored(model, base), rt)
    assert set(rt._programs) == programs
    before = rt.build_seconds
    assert before > 0
    variants = [{"exponent": 37.0}, {"exponent": 2.0}, {"exponent": 20.25}, {"exponent": 999.0},
                {"spec_cos": True}, {"exponent": 1e5}, {"exponent": 1.5, "spec_cos": True}]
    for params in variants:
        for quantity in ("intensity", "brdf"):
            tab = tabulate(small_factored(model, {**base, **params}, quantity=quantity), rt)
            assert np.all(np.isfinite(tab.values)) and tab.values.max() > 0
    assert set(rt._programs) == programs
    factored = sorted(k[1] for k in rt.compiled if k[1].startswith("ft_factored"))
    assert factored == ["ft_factored_planes_big", "ft_factored_planes_cells", "ft_factored_planes_int",
                        "ft_factored_planes_real"]
    assert rt.build_seconds > before  # three more kernels compiled, each by its tiny table


def test_warm_up_compiles_the_factored_kernels():
    """`fibertab devices --warm` covers factored tables too: afterwards one compiles nothing."""
    rt = Runtime()
    warm_up(rt, ["poulin1990"])
    assert {k[1] for k in rt.compiled} >= {"ft_factored_planes_int", "ft_factored_planes_real",
                                           "ft_factored_planes_big", "ft_factored_planes_cells"}
    before, programs = rt.build_seconds, set(rt._programs)
    for n in (12.0, 7.5, 400.0, 3.0):
        tabulate(small_factored("poulin1990", {"d": 3.0, "h": 0.4, "exponent": n}), rt)
    assert rt.build_seconds == before and set(rt._programs) == programs
