"""Topology: from a shading value or a topology-map texel to the height H (MODEL.md §5, §6).

These rules are the one definition that the exporter, the loaders and the renderer share.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import ParameterError
from fibertab.models.base import SQRT3

__all__ = ["SQRT3", "MAP_RANGE", "map_offset", "check_texels", "effective_height", "height_from_shading", "height_from_beta",
           "TORUS_RADIUS_RATIO", "TORUS_MAPPINGS", "torus_compression", "climb", "height_from_compression",
           "torus_height"]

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


def check_texels(b: ArrayLike) -> NDArray[np.float64]:
    """``b`` as float64 if every texel lies in [0, 1]; else the refusal of docs/FORMAT.md §9 (a
    texel outside [0, 1], or NaN, is a map that was not normalised: refused, never clamped). The
    one check of the rule, for every loader that sees texels as numbers: lookups, the renderer's
    maps and map images, the Mitsuba plugin's bitmap textures."""
    b = np.asarray(b, dtype=np.float64)
    bad = ~((b >= 0.0) & (b <= 1.0))
    if bad.any():
        first = b[bad].flat[0]
        raise ParameterError(f"topology-map texels b must lie in [0, 1] (MODEL.md §6.1); got {first} "
                             f"({int(bad.sum())} of {b.size} outside)")
    return b


def effective_height(H_math: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """H_eff = clamp(H_math + m(b), 0, √3): the height a topology map gives (clamped, not wrapped).

    ``H_math`` is the mathematical height of the surface at the point (what the lookup would use
    without a map); ``b`` the map's texel there, which must lie in [0, 1] (:func:`check_texels`).
    """
    b = check_texels(b)
    return np.clip(np.asarray(H_math, dtype=np.float64) + map_offset(b), 0.0, SQRT3)


# ---------------------------------------------------------------------------------------------
# The mathematical topology of the poster's test torus (MODEL.md §6.2, §12 A5)

#: R / r of the poster's torus: its outer circumference 2π(R + r) is 4× the inner one 2π(R − r)
TORUS_RADIUS_RATIO = 5.0 / 3.0

#: how a torus' fibre compression becomes a height: the geometric rule of §6.2, or β = 60°·s (A5)
TORUS_MAPPINGS = ("geometric", "linear")


def torus_compression(v: ArrayLike, ratio: float = TORUS_RADIUS_RATIO) -> NDArray[np.float64]:
    """c(v) = (R + r cos v) / (R + r) ∈ [(R − r)/(R + r), 1]: the width left per fibre at minor angle v.

    Fibres wound around the tube lie side by side on the outer equator (v = 0, c = 1); towards
    the inner equator (v = π) the same fibres share the circumference 2π(R + r cos v).
    """
    ratio = float(ratio)
    if not ratio > 1.0:
        raise ParameterError(f"a ring torus needs R / r > 1; got {ratio}")
    return (ratio + np.cos(np.asarray(v, dtype=np.float64))) / (ratio + 1.0)


def _max_climbs(ratio: float) -> int:
    # the number of times the fibres climb from the outer to the inner equator: ⌈log₂(outer/inner)⌉
    return max(1, math.ceil(math.log2((ratio + 1.0) / (ratio - 1.0)) - 1e-12))


def climb(c: ArrayLike, ratio: float = TORUS_RADIUS_RATIO) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The climb index k = ⌊log₂(1/c)⌋ and the shading value s = log₂(1/c) − k ∈ [0, 1] (§6.2).

    Each climb halves the width per fibre, so s is the fraction of the current climb that is
    done: s = 0 where the fibres lie flat (c = 2^−k), s = 1 where the climb is complete. k is
    capped at the last climb the torus has (k ∈ {0, 1} for the poster's torus), so s = 1 on its
    inner equator.
    """
    c = np.asarray(c, dtype=np.float64)
    if np.any(~(c > 0.0)) or np.any(c > 1.0 + 1e-12):
        raise ParameterError("the compression c must lie in (0, 1]")
    level = np.log2(1.0 / np.minimum(c, 1.0))
    k = np.clip(np.floor(level + 1e-12), 0, _max_climbs(ratio) - 1).astype(np.intp)
    return k, np.clip(level - k, 0.0, 1.0)


def height_from_compression(c: ArrayLike, ratio: float = TORUS_RADIUS_RATIO) -> NDArray[np.float64]:
    """The geometric rule of §6.2: cos β = 2^k c, so the per-fibre width 2 cos β tracks the width left.

    H = 2 sin β = 2 √(1 − (2^k c)²): 0 where the fibres lie flat, √3 where they have climbed
    (cos β = ½); the jump from √3 back to 0 when a climb completes joins equivalent topologies.
    """
    k, s = climb(c, ratio)
    cos_beta = np.clip(np.exp2(-s), 0.5, 1.0)  # = 2^k c
    return 2.0 * np.sqrt(1.0 - cos_beta * cos_beta)


def torus_height(v: ArrayLike, mapping: str = "geometric", ratio: float = TORUS_RADIUS_RATIO) -> NDArray[np.float64]:
    """H_math at the torus' minor angle v (v = 0 on the outer equator): flat there, climbing twice inwards.

    ``mapping`` is ``"geometric"`` (cos β = 2^k c, §6.2, the default) or ``"linear"``
    (β = 60°·s with the same shading value s of :func:`climb`, §12 A5). The two agree where a
    climb starts or ends and differ in between.
    """
    c = torus_compression(v, ratio)
    if mapping == "geometric":
        return height_from_compression(c, ratio)
    if mapping == "linear":
        return height_from_shading(climb(c, ratio)[1])
    raise ParameterError(f"unknown topology mapping {mapping!r}; choose one of: {', '.join(TORUS_MAPPINGS)}")
