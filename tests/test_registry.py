"""The model registry, the kernel sources and the package layout agree."""

from __future__ import annotations

from pathlib import Path

import pytest

from fibertab.errors import UnknownModelError
from fibertab.models import MODELS, get_model
from fibertab.tabulate.build import QuadratureRule
from fibertab.tabulate.opencl import kernel_dir

REPO = Path(__file__).resolve().parents[1]


def test_registry_matches_kernel_sources():
    sources = {p.stem for p in kernel_dir().glob("*.cl")}
    assert sources == set(MODELS)
    modules = {p.stem for p in (REPO / "fibertab" / "models").glob("*.py") if not p.stem.startswith("_")}
    assert set(MODELS) <= modules


def test_each_model_names_itself():
    for name, model in MODELS.items():
        assert model.name == name
        assert model.params_type().as_dict()  # every model has parameters with defaults


def test_unknown_model_lists_the_valid_names():
    with pytest.raises(UnknownModelError, match="choose one of: banks1994, poulin1990, hast2006"):
        get_model("ward1992")


def test_quadrature_rule_is_gauss_legendre_in_the_argument_block():
    """The rule travels in the kernels' argument block (layout.ARGS), in float32."""
    import numpy as np

    from fibertab.tabulate import layout

    rule = QuadratureRule(nodes=6, breaks=(0.0, 2.0))
    block = layout.ARGS.pack(rule.args())
    at = layout.ARGS.offsets
    ref_x, ref_w = np.polynomial.legendre.leggauss(6)
    np.testing.assert_allclose(block[at["q_x"]:at["q_x"] + 6], ref_x, atol=1e-7)
    np.testing.assert_allclose(block[at["q_w"]:at["q_w"] + 6], ref_w, atol=1e-7)
    assert (block[at["q_n"]], block[at["q_nb"]]) == (6, 2)
    assert list(block[at["q_b"]:at["q_b"] + 2]) == [0.0, 2.0]


def test_nothing_heavy_at_import():
    import subprocess
    import sys

    code = "import sys, fibertab, fibertab.models; print(sorted(m for m in ('pyopencl', 'OpenEXR', 'pyvista', 'mitsuba') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
