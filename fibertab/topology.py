"""Topology: from a shading value or a topology-map texel to the height H (MODEL.md §5, §6).

These rules are the one definition that the exporter, the loaders and the renderer share.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.models.base import SQRT3

__all__ = ["SQRT3", "MAP_RANGE", "map_offset", "effective_height", "height_from_shading", "height_from_beta"]

#: a topology map's texel b ∈ [0, 1] perturbs H by m ∈ [−MAP_RANGE, MAP_RANGE]
MAP_RANGE = 0.25


def height_from_beta(beta: ArrayLike) -> NDArray[np.float64]:
    """(5) H = 2 sin β for the climbing angle β ∈ [0, π/3]."""
    return 2.0 * np.sin(np.asarray(beta, dtype=np.float64))


def height_from_shading(s: ArrayLike) -> NDArray[np.float64]:
    """A shading value s ∈ [0, 1] as a height: β = 60°·s, H = 2 sin(π s / 3) (MODEL.md A5)."""
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    return 2.0 * np.sin(np.pi * s / 3.0)


def map_offset(b: ArrayLike) -> NDArray[np.float64]:
    """The height offset m = 0.5·b − 0.25 of a topology-map texel b ∈ [0, 1] (MODEL.md §6.1)."""
    return 0.5 * np.asarray(b, dtype=np.float64) - MAP_RANGE


def effective_height(H_math: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """H_eff = clamp(H_math + m(b), 0, √3): the height a topology map gives (clamped, not wrapped)."""
    return np.clip(np.asarray(H_math, dtype=np.float64) + map_offset(b), 0.0, SQRT3)
