"""Hast's fibres of varying topology (Hast 2006), MODEL.md §5.

Every second fibre has climbed by H onto its neighbours: an alternating low/high zig-zag of unit
circles, low ones at (2ka, 0), high ones at ((2k+1)a, H), with H = 2 sin β, β ∈ [0°, 60°] and
a = 2 cos β. The whole repeated tile (one low and one high fibre) is integrated as in
Poulin–Fournier. H = 0 is Poulin–Fournier with adjacent fibres; H = √3 equals H = 0.

References
----------
A. Hast, "A model for anisotropic shading of fibers with varying topology", SCCG 2006, 44–50.
A. Hast, "Topology maps for anisotropic shading", WSCG poster.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fibertab.models._ft import HALF_PI, Arc, Dirs, integrate_factors, integrate_profile
from fibertab.models.base import SQRT3, Array, IntegratingParams, Model, Params


@dataclass(frozen=True)
class Hast2006Params(IntegratingParams):
    pass


def profile(H: Array) -> tuple[list[Arc], Array]:
    """The low and high fibre of one tile and the period P = 2a (MODEL.md §5.2–§5.3)."""
    H = np.clip(np.asarray(H, dtype=np.float64), 0.0, SQRT3)
    beta = np.arcsin(0.5 * H)
    a = 2.0 * np.cos(beta)
    low = Arc(0.0, 0.0, -(HALF_PI - beta), HALF_PI - beta, [(-a, H), (a, H)])
    high = Arc(a, H, -(HALF_PI + beta), HALF_PI + beta, [(0.0, 0.0), (2.0 * a, 0.0), (-a, H), (3.0 * a, H)])
    return [low, high], 2.0 * a


class Hast2006(Model):
    name = "hast2006"
    title = "Hast varying topology (climbing fibres, height H)"
    citation = "A. Hast, A model for anisotropic shading of fibers with varying topology, SCCG 2006"
    params_type = Hast2006Params
    has_height = True
    tile_segments = (2, 0)  # the arcs and floors of kernels/hast2006.cl ft_tile_*
    tile_occluders = 4
    parameter_help = {
        "exponent": "specular exponent n ≥ 0",
        "lobe": "specular lobe: phong (R·V, default) or blinn (n·h)",
        "spec_cos": "multiply the lobe by n·L (reciprocal specular)",
    }

    def intensities(self, d: Dirs, H: Array, params: Params) -> tuple[Array, Array]:
        assert isinstance(params, Hast2006Params)
        arcs, period = profile(H)
        return integrate_profile(d, arcs, [], period, params.lobe, params.exponent, params.spec_cos)

    def factors(self, phi_l: Array, phi_e: Array, H: Array, r: Array, params: Params) -> tuple[Array, Array]:
        assert isinstance(params, Hast2006Params)
        phi_l, phi_e, H, r = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (phi_l, phi_e, H, r)))
        shape = H.shape
        phi_l, phi_e, H, r = (x.ravel() for x in (phi_l, phi_e, H, r))
        arcs, period = profile(H)
        D, G = integrate_factors(phi_l, phi_e, r, arcs, [], period, params.exponent, params.spec_cos)
        return D.reshape(shape), G.reshape(shape)

    def kernel_args(self, params: Params) -> tuple[float, float, float]:
        assert isinstance(params, Hast2006Params)
        return params.exponent, 0.0, 0.0


model = Hast2006()
