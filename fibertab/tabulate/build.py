"""The build options the tabulation kernels share: a model's ``-D`` options for its parameters
and quantity, and the specular quadrature rule of the per-cell integration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fibertab.models.base import Model, Params
from fibertab.tabulate.opencl import c_floats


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

    def options(self) -> dict[str, str]:
        x, w = np.polynomial.legendre.leggauss(self.nodes)
        return {"FT_GL_N": str(self.nodes), "FT_GL_X": c_floats(x), "FT_GL_W": c_floats(w),
                "FT_N_BREAKS": str(len(self.breaks)), "FT_BREAKS": c_floats(self.breaks)}



def kernel_defines(model: Model, params: Params, quantity: str) -> dict[str, object]:
    """The ``-D`` build options of a model's program for these parameters and quantity."""
    defines: dict[str, object] = dict(model.kernel_options(params))
    defines["FT_BRDF"] = int(quantity == "brdf")
    defines.update(QuadratureRule.for_exponent(model.kernel_args(params)[0]).options())
    return defines
