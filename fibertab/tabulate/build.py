"""What the tabulation kernels are built with and what they are called with.

A program's ``-D`` build options (:func:`model_defines`, plus the fast kernel's
:func:`fibertab.tabulate.fast.fast_program_defines`; :func:`fibertab.tabulate.engine.program_defines`
names them by kind) depend on the model, the kernel kind and the output precision only: the
layouts of :mod:`fibertab.tabulate.layout`, the model's tile sizes and fixed polynomial constants. Every parameter value (the exponent, the lobe, n·L, the
quantity, the quadrature rule) goes into the argument block of :func:`kernel_args`, so that one
build per (model, kernel kind, device) serves every exponent, and PoCL's cache keeps it across
processes."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fibertab.errors import ParameterError
from fibertab.models.base import Model, Params
from fibertab.tabulate import layout

@dataclass(frozen=True)
class QuadratureRule:
    """The specular quadrature of the kernels: Gauss–Legendre with ``nodes`` points on each
    piece, pieces cut at ``breaks`` lobe widths σ from the peak, then to the end of the support."""

    nodes: int = 6
    breaks: tuple[float, ...] = (0.0, 1.5, 4.0)

    @classmethod
    def for_exponent(cls, exponent: float) -> "QuadratureRule":
        """The cheapest rule that keeps the specular within 1e-5 of the reference for this
        exponent (tests/test_kernels.py checks each class against the float64 reference):
        a lobe wider than the visible arcs needs one piece; narrower lobes need pieces at
        ~2σ, then at 1.5σ and 4σ."""
        if exponent < 10.0:
            return cls(8, (0.0,))
        if exponent < 50.0:
            return cls(8, (0.0, 2.5))
        return cls(6, (0.0, 1.5, 4.0))

    def args(self) -> dict[str, object]:
        """The rule's slots of the argument block (kernels/fibertab.h ft_spec_side)."""
        x, w = _gauss_legendre(self.nodes)
        return {"q_n": self.nodes, "q_nb": len(self.breaks), "q_x": x, "q_w": w, "q_b": self.breaks}


@functools.cache
def _gauss_legendre(nodes: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return np.polynomial.legendre.leggauss(nodes)


def kernel_args(model: Model, params: Params, quantity: str, **extra: object) -> NDArray[np.float32]:
    """The argument block (:data:`fibertab.tabulate.layout.ARGS`) of a model's kernels for these
    parameters and quantity; ``extra`` fills further slots (the fast kernel's power and nodes)."""
    if quantity not in ("intensity", "brdf"):
        raise ParameterError(f"unknown quantity {quantity!r}; choose 'intensity' or 'brdf'")
    n, p0, p1 = (float(v) for v in model.kernel_args(params))
    values: dict[str, object] = {"n": n, "p0": p0, "p1": p1, "brdf": int(quantity == "brdf"),
                                 **model.kernel_flags(params),
                                 **QuadratureRule.for_exponent(n).args(), **extra}
    return layout.ARGS.pack(values)


def model_defines(model: Model) -> dict[str, object]:
    """The ``-D`` build options every program of a model has (the direct program has these
    alone): the argument block's layout and the tile's sizes."""
    return dict(_model_defines(model))


@functools.cache
def _model_defines(model: Model) -> dict[str, object]:
    n_arcs, n_floors = model.tile_segments
    return {**layout.ARGS.defines(), "FT_N_ARCS": n_arcs, "FT_N_FLOORS": n_floors,
            "FT_MAX_OCC": model.tile_occluders}
