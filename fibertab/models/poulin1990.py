"""Poulin and Fournier's cylinders on a floor (Poulin & Fournier 1990), MODEL.md §3–§4.

Parallel unit cylinders centred at (k·d, h) above a floor y = 0: an exact average, over the
visible projected width, of the Lambertian diffuse (closed form) and a specular lobe
(Gauss–Legendre quadrature), with hiding and shadowing by the neighbours.

References
----------
P. Poulin, A. Fournier, "A model for anisotropic reflection", SIGGRAPH 1990, Computer Graphics
24(4), 273–282.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fibertab.errors import ParameterError
from fibertab.models._ft import Arc, Dirs, Floor, integrate_factors, integrate_profile
from fibertab.models.base import Array, IntegratingParams, Model, Params


@dataclass(frozen=True)
class Poulin1990Params(IntegratingParams):
    #: centre-to-centre spacing of the cylinders, in fibre radii (≥ 2: they do not overlap)
    d: float = 2.0
    #: height of the cylinder axes above the floor, in fibre radii (1: resting on it)
    h: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        d, h = float(self.d), float(self.h)
        if not math.isfinite(d) or not 2.0 <= d <= 1e4:
            raise ParameterError(f"the spacing d must lie in [2, 1e4] fibre radii; got {d}")
        if not math.isfinite(h) or not -1.0 < h <= 1.0:
            raise ParameterError(f"the axis height h must lie in (−1, 1] fibre radii; got {h}")
        object.__setattr__(self, "d", d)
        object.__setattr__(self, "h", h)


def profile(d: float, h: float) -> tuple[list[Arc], list[Floor]]:
    """One period of the profile: cylinder 0 and the floor to its right (MODEL.md §4.1)."""
    top = math.acos(-h)  # exposed: cos φ > −h
    arcs = [Arc(0.0, h, -top, top, [(-d, h), (d, h)])]
    w = math.sqrt(max(0.0, 1.0 - h * h))  # half-chord at floor level
    floors = [Floor(w, d - w, [(0.0, h), (d, h)])] if d - 2.0 * w > 0.0 else []
    return arcs, floors


class Poulin1990(Model):
    name = "poulin1990"
    title = "Poulin–Fournier cylinders (flat topology)"
    citation = "P. Poulin, A. Fournier, A model for anisotropic reflection, SIGGRAPH 1990"
    params_type = Poulin1990Params
    tile_segments = (1, 1)  # the arcs and floors of kernels/poulin1990.cl ft_tile_*
    tile_occluders = 2
    parameter_help = {
        "exponent": "specular exponent n ≥ 0",
        "lobe": "specular lobe: phong (R·V, default) or blinn (n·h)",
        "spec_cos": "multiply the lobe by n·L (reciprocal specular)",
        "d": "cylinder spacing in fibre radii, ≥ 2 (2 = adjacent)",
        "h": "axis height above the floor in fibre radii, (−1, 1] (1 = resting)",
    }

    def intensities(self, d: Dirs, H: Array, params: Params) -> tuple[Array, Array]:
        assert isinstance(params, Poulin1990Params)
        arcs, floors = profile(params.d, params.h)
        return integrate_profile(d, arcs, floors, np.float64(params.d),
                                 params.lobe, params.exponent, params.spec_cos)

    def factors(self, phi_l: Array, phi_e: Array, H: Array, r: Array, params: Params) -> tuple[Array, Array]:
        assert isinstance(params, Poulin1990Params)
        arcs, floors = profile(params.d, params.h)
        return integrate_factors(phi_l, phi_e, r, arcs, floors, np.float64(params.d),
                                 params.exponent, params.spec_cos)

    def kernel_args(self, params: Params) -> tuple[float, float, float]:
        assert isinstance(params, Poulin1990Params)
        return params.exponent, params.d, params.h


model = Poulin1990()
