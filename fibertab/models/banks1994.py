"""Banks' fast method for fibres (Banks 1994; Kajiya–Kay 1989), MODEL.md §2.

The diffuse term uses the normal perpendicular to T that maximises N·L, the specular term the
maximum of the Phong term over the fibre's normals, i.e. the reflection cone θ_V = −θ_L.

References
----------
D. Banks, "Illumination in diverse codimensions", SIGGRAPH 1994, 327–334.
J. Kajiya, T. Kay, "Rendering fur with three dimensional textures", SIGGRAPH 1989.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fibertab.errors import ParameterError
from fibertab.models._ft import Dirs
from fibertab.models.base import Array, Model, Params, check_exponent


@dataclass(frozen=True)
class Banks1994Params(Params):
    exponent: float = 20.0
    #: Banks' "excess brightness" compensation: the diffuse is ρ_L^p (MODEL.md §2.3); off (1)
    compensation: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "exponent", check_exponent(self.exponent))
        p = float(self.compensation)
        if not math.isfinite(p) or p <= 0.0:
            raise ParameterError(f"the compensation exponent must be > 0; got {p}")
        object.__setattr__(self, "compensation", p)


class Banks1994(Model):
    name = "banks1994"
    title = "Banks' fast method (Kajiya–Kay cone, minus form)"
    citation = "D. Banks, Illumination in diverse codimensions, SIGGRAPH 1994"
    params_type = Banks1994Params
    parameter_help = {
        "exponent": "specular exponent n ≥ 0",
        "compensation": "diffuse compensation exponent p > 0 (ρ_L^p; 1 = off)",
    }

    def intensities(self, d: Dirs, H: Array, params: Params) -> tuple[Array, Array]:
        assert isinstance(params, Banks1994Params)
        # (2.1) I_d = max_φ n(φ)·L = ρ_L
        i_d = np.power(d.rho_l, params.compensation)
        # (2.2) I_s = max(0, ρ_L ρ_V − L_T V_T)^n = max(0, cos(θ_L + θ_V))^n
        base = d.rho_l * d.rho_v - d.l_t * d.v_t
        pos = base > 0.0
        i_s = np.where(pos, np.power(np.where(pos, base, 1.0), params.exponent), 0.0)
        return i_d, i_s

    def factors(self, phi_l: Array, phi_e: Array, H: Array, r: Array, params: Params) -> tuple[Array, Array]:
        # (2.1), (2.2): I_d = ρ_L^p and I_s = max(0, c)^n, nothing depends on (φ_L, φ_E, r)
        shape = np.broadcast_shapes(*(np.shape(x) for x in (phi_l, phi_e, H, r)))
        return np.ones(shape), np.ones(shape)

    def factor_powers(self, params: Params) -> tuple[float, float]:
        assert isinstance(params, Banks1994Params)
        return params.compensation, 0.0

    def kernel_flags(self, params: Params) -> dict[str, int]:
        return {}

    def pair_diffuse(self, params: Params, rho_l: Array) -> Array:
        assert isinstance(params, Banks1994Params)
        return np.power(rho_l, params.compensation)  # (2.1)

    def kernel_args(self, params: Params) -> tuple[float, float, float]:
        assert isinstance(params, Banks1994Params)
        return params.exponent, params.compensation, 0.0


model = Banks1994()
