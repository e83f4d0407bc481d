"""The fibre frame of MODEL.md §1: angles, directions and the (T, B, N) basis.

* T is the fibre tangent, N the macro-surface normal, B = N × T lies across the fibres,
  so that (T, B, N) is right-handed with N = T × B.
* θ = asin(ω·T) ∈ [−π/2, π/2] is the inclination out of the fibre's normal plane and
  φ = atan2(ω·B, ω·N) ∈ (−π/2, π/2) the azimuth around the fibre, for ω in the upper hemisphere.
* L and V point away from the surface.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import ParameterError

__all__ = ["angles", "direction", "tbn_from_tangent_normal", "to_fibre_frame"]


def angles(w: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Fibre-frame angles (θ, φ) of unit vectors ``w[..., (T, B, N)]`` (MODEL.md §1.2)."""
    w = np.asarray(w, dtype=np.float64)
    if w.shape[-1:] != (3,):
        raise ParameterError(f"directions must have 3 components (T, B, N); got shape {w.shape}")
    theta = np.arcsin(np.clip(w[..., 0], -1.0, 1.0))
    phi = np.arctan2(w[..., 1], w[..., 2])
    return theta, phi


def direction(theta: ArrayLike, phi: ArrayLike) -> NDArray[np.float64]:
    """Unit vector (T, B, N) with fibre-frame angles θ, φ: the inverse of :func:`angles`."""
    theta = np.asarray(theta, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    ct = np.cos(theta)
    return np.stack([np.sin(theta), ct * np.sin(phi), ct * np.cos(phi)], axis=-1)


def tbn_from_tangent_normal(tangent: ArrayLike, normal: ArrayLike) -> NDArray[np.float64]:
    """Orthonormal fibre frames from world-space fibre tangents and surface normals.

    The normal is kept; the tangent is made orthogonal to it (Gram–Schmidt) and B = N × T.
    Returns an array ``[..., 3, 3]`` whose rows are T, B and N.
    """
    t = np.asarray(tangent, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    t = t - np.sum(t * n, axis=-1, keepdims=True) * n
    norm = np.linalg.norm(t, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ParameterError("the fibre tangent must not be parallel to the surface normal")
    t = t / norm
    b = np.cross(n, t)
    return np.stack([t, b, n], axis=-2)


def to_fibre_frame(w: ArrayLike, tbn: ArrayLike) -> NDArray[np.float64]:
    """Components (ω·T, ω·B, ω·N) of world-space vectors ``w`` in the frames ``tbn``."""
    w = np.asarray(w, dtype=np.float64)
    tbn = np.asarray(tbn, dtype=np.float64)
    return np.einsum("...ij,...j->...i", tbn, w)
