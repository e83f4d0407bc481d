"""The geometry of the lobe scene, NumPy only: the view grid, the lobe's points, the fibre patch
and the mesh helpers that :mod:`fibertab.figures.lobes.scene` hands to pyvista."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import ParameterError
from fibertab.figures.lobes.sources import VIEW_EDGE, Array
from fibertab.frame import direction
from fibertab.models.base import SQRT3, Params

#: the fibres' radius in scene units, where a value equal to the scale reaches 1
FIBRE_RADIUS = 0.05
#: the fibre patch's half width in scene units
PATCH_HALF = 1.15


def view_grid(n_theta: int, n_phi: int | None = None, edge: float = VIEW_EDGE) -> tuple[Array, Array]:
    """View angles (θ_V, φ_E) in radians on a closed grid of nodes of [−edge°, edge°]², indexed "ij"."""
    n_phi = n_theta if n_phi is None else n_phi
    if min(n_theta, n_phi) < 3:
        raise ParameterError(f"a lobe needs at least 3 view directions per axis; got {n_theta} x {n_phi}")
    e = math.radians(edge)
    return np.meshgrid(np.linspace(-e, e, n_theta), np.linspace(-e, e, n_phi), indexing="ij")


def lobe_points(theta_v: ArrayLike, phi_e: ArrayLike, radius: ArrayLike) -> Array:
    """Points r·V of the lobe in scene coordinates (x, y, z) = (T, B, N), shape ``(..., 3)``."""
    return np.asarray(radius, dtype=np.float64)[..., None] * direction(theta_v, phi_e)


def fibre_profile(model: str, params: Params, H: float) -> tuple[Array, float | None]:
    """One period of the fibres' cross-section: centres (y, z) in fibre radii, and the floor's z.

    hast2006: the alternating low/high zig-zag of MODEL.md §5.2 (a = 2 cos β, H = 2 sin β);
    poulin1990: fibres spaced d with their axes h above a floor (§4.1); banks1994: an adjacent
    flat layer. :func:`fibre_centres` repeats the period across the patch.
    """
    if model == "hast2006":
        a = math.sqrt(max(4.0 - H * H, 0.0))
        return np.array([[0.0, 0.0], [a, H]]), None
    if model == "poulin1990":
        return np.array([[0.0, float(getattr(params, "h"))]]), 0.0
    return np.array([[0.0, 0.0]]), None


def fibre_centres(model: str, params: Params, H: float, half_width: float) -> tuple[Array, float | None]:
    """Fibre centres (y, z), in fibre radii, covering |y| ≤ half_width, and the floor's z (or None)."""
    centres, floor = fibre_profile(model, params, H)
    if model == "hast2006":
        period = 2.0 * centres[1, 0]
    elif model == "poulin1990":
        period = float(getattr(params, "d"))
    else:
        period = 2.0
    period = max(period, 1e-6)
    k = int(math.ceil(half_width / period)) + 1
    shifts = np.arange(-k, k + 1) * period
    tiled = (centres[None, :, :] + np.stack([shifts, np.zeros_like(shifts)], axis=-1)[:, None, :]).reshape(-1, 2)
    keep = np.abs(tiled[:, 0]) <= half_width
    return tiled[keep], floor


def patch_top(model: str, params: Params) -> float:
    """The z (fibre radii) of the highest point the model's fibres reach, at any H: the patch's fixed top."""
    if model == "hast2006":
        return SQRT3 + 1.0
    return float(np.max(fibre_profile(model, params, 0.0)[0][:, 1])) + 1.0


def _quads(n0: int, n1: int) -> NDArray[np.int64]:
    """The faces of a (n0 × n1) grid of points in Fortran order, as a VTK cell array of quads."""
    i, j = np.meshgrid(np.arange(n0 - 1), np.arange(n1 - 1), indexing="ij")
    p = (i + n0 * j).ravel()
    quads = np.stack([np.full_like(p, 4), p, p + 1, p + 1 + n0, p + n0], axis=1)
    return quads.ravel()


def _normals(points: Array) -> Array:
    """Unit normals of a parametric surface ``points[i, j, :]`` (zero where it degenerates)."""
    n = np.cross(np.gradient(points, axis=0), np.gradient(points, axis=1))
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.where(norm > 1e-12, n / np.where(norm > 1e-12, norm, 1.0), 0.0)


def _flat(a: Array) -> Array:
    """Grid arrays ``[i, j, ...]`` as point arrays in VTK's order (i fastest)."""
    a = np.asarray(a)
    return a.reshape((-1,) + a.shape[2:], order="F")
