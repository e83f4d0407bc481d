"""Table axes: names, units and exact sample positions (MODEL.md §1.2, §9).

The samples of every axis are stored explicitly in the table, so any strictly increasing set is
a valid axis; loaders locate a lookup with a binary search. The ways fibertab places them:

* ``cell_centres``: −π/2 + (i + ½)·π/n, equal cells of (−π/2, π/2) (the uniform scheme);
* ``inset_nodes``: n equally spaced points from −(π/2 − m) to π/2 − m; the θ axes of the adapted
  scheme, with a small inset m so that clamping beyond the outermost samples costs nothing;
* ``chebyshev``: −(π/2)·cos((2i + 1)π / 2n), the Chebyshev points of the first kind scaled to
  (−π/2, π/2); the φ axes of the adapted scheme. They crowd towards the horizon like
  1/√(π/2 − |φ|), which is what visibility needs: at grazing φ the models vary like the square
  root of the distance to the horizon (the visible part of a fibre's top shrinks like √δ), so
  uniform samples, which stop half a cell short of ±90° and clamp there, err by several per cent
  of the peak in a band along the horizon;
* ``nodes``: n equally spaced points of [0, √3], both ends included (the height axis H).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fibertab.errors import ParameterError
from fibertab.models.base import SQRT3

ANGLE_AXES = ("theta_l", "phi_l", "theta_v", "phi_e")
HEIGHT_AXIS = "H"
CANONICAL_ORDER = ANGLE_AXES + (HEIGHT_AXIS,)
#: order of the axes in the stored pixels (the last varies fastest); see docs/FORMAT.md
STORAGE_ORDER = (HEIGHT_AXIS, "theta_l", "theta_v", "phi_l", "phi_e")
ROW_AXES = (HEIGHT_AXIS, "theta_l", "theta_v")
COLUMN_AXES = ("phi_l", "phi_e")

#: the specular factor's variable of a factored table (docs/FORMAT.md §13)
R_AXIS = "r"
SYMBOLS = {"theta_l": "θ_L", "phi_l": "φ_L", "theta_v": "θ_V", "phi_e": "φ_E", "H": "H", "r": "r"}
DESCRIPTIONS = {
    "theta_l": "light inclination out of the fibre's normal plane, asin(L·T)",
    "phi_l": "light azimuth around the fibre from N towards B, atan2(L·B, L·N)",
    "theta_v": "view inclination out of the fibre's normal plane, asin(V·T)",
    "phi_e": "view azimuth around the fibre from N towards B, atan2(V·B, V·N)",
    "H": "climbing height of the neighbouring fibres, in fibre radii (H = 2 sin β)",
    "r": "r = 2 cos θ_L cos θ_V / cos(θ_L + θ_V) ≥ 0, the variable of the specular factor G",
}

MIN_SAMPLES = 2
MAX_SAMPLES = 4096

#: how the samples of an axis are placed (the ``sampling`` field of the file); any other name is
#: allowed in files, as the samples themselves are stored. (Not the table-wide sampling scheme
#: "adapted"/"uniform" of :data:`fibertab.tabulate.spec.SCHEMES`, which chooses among these.)
AXIS_SAMPLINGS = ("cell_centres", "inset_nodes", "chebyshev", "nodes")
#: a folded axis and the axis mirrored with it (MODEL.md §8.1, docs/FORMAT.md)
FOLD_PARTNERS = {"phi_l": "phi_e", "theta_l": "theta_v"}
#: samples symmetric about 0 to this (the mirror images of MODEL.md §8.1 map them onto each other)
SYMMETRY_ATOL = 1e-12
#: the inset m of ``inset_nodes`` θ axes of intensity tables, in radians: clamping in the last
#: m before a pole moves the diffuse by at most m·|∂I/∂θ| ≤ m
THETA_INSET = 1e-3


@dataclass(frozen=True)
class Axis:
    name: str
    samples: NDArray[np.float64] = field(repr=False)
    sampling: str  # "cell_centres" or "nodes"
    domain: tuple[float, float]
    #: stores only the half of a symmetric axis with positive values (MODEL.md §8.1)
    folded: bool = False

    @property
    def unit(self) -> str:
        if self.name == R_AXIS:
            return "1"
        return "rad" if self.name in ANGLE_AXES else "fibre_radius"

    @property
    def count(self) -> int:
        return int(self.samples.size)

    @property
    def symmetric(self) -> bool:
        """Whether the samples are symmetric about 0 (to :data:`SYMMETRY_ATOL`)."""
        s = self.samples
        return bool(np.all(np.abs(s + s[::-1]) <= SYMMETRY_ATOL))

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "symbol": SYMBOLS[self.name],
            "description": DESCRIPTIONS[self.name],
            "unit": self.unit,
            "count": self.count,
            "sampling": self.sampling,
            "domain": [float(self.domain[0]), float(self.domain[1])],
            "folded": self.folded,
            "samples": [float(v) for v in self.samples],
        }

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> "Axis":
        samples = np.asarray(obj["samples"], dtype=np.float64)
        return cls(str(obj["name"]), samples, str(obj["sampling"]),
                   (float(obj["domain"][0]), float(obj["domain"][1])), bool(obj.get("folded", False)))


def _count(name: str, n: int) -> int:
    if isinstance(n, bool) or int(n) != n:
        raise ParameterError(f"the resolution of axis {name} must be a whole number; got {n!r}")
    n = int(n)
    if not MIN_SAMPLES <= n <= MAX_SAMPLES:
        raise ParameterError(
            f"the resolution of axis {name} must lie in [{MIN_SAMPLES}, {MAX_SAMPLES}]; got {n}")
    return n


def _angle(name: str, samples: NDArray[np.float64], sampling: str, folded: bool) -> Axis:
    domain = (-0.5 * math.pi, 0.5 * math.pi)
    if folded:
        n = samples.size
        if n % 2:
            raise ParameterError(f"a folded axis needs an even resolution; {name} has {n}")
        return Axis(name, samples[n // 2:], sampling, domain, True)
    return Axis(name, samples, sampling, domain)


def _symmetrise(samples: NDArray[np.float64]) -> NDArray[np.float64]:
    # exact mirror images about 0, so that the exporter's and loaders' symmetry tests hold bit for bit
    return 0.5 * (samples - samples[::-1])


def angle_axis(name: str, n: int, folded: bool = False) -> Axis:
    """n cell centres −π/2 + (i + ½)π/n; folded keeps the positive half (n must be even)."""
    n = _count(name, n)
    samples = -0.5 * math.pi + (np.arange(n) + 0.5) * (math.pi / n)
    return _angle(name, _symmetrise(samples), "cell_centres", folded)


def inset_axis(name: str, n: int, inset: float = THETA_INSET, folded: bool = False) -> Axis:
    """n equally spaced samples from −(π/2 − inset) to π/2 − inset."""
    n = _count(name, n)
    if not 0.0 < inset < 0.5 * math.pi:
        raise ParameterError(f"the inset of axis {name} must lie in (0, π/2); got {inset}")
    edge = 0.5 * math.pi - inset
    return _angle(name, _symmetrise(np.linspace(-edge, edge, n)), "inset_nodes", folded)


def chebyshev_axis(name: str, n: int, folded: bool = False) -> Axis:
    """n Chebyshev points of the first kind on (−π/2, π/2): −(π/2)·cos((2i + 1)π / 2n).

    Dense towards ±π/2 (the outermost lies (π/2)(1 − cos(π/2n)) ≈ π³/16n² from the horizon),
    spaced π²/2n near 0: π/2 times the uniform spacing.
    """
    n = _count(name, n)
    samples = -0.5 * math.pi * np.cos((2.0 * np.arange(n) + 1.0) * math.pi / (2.0 * n))
    return _angle(name, _symmetrise(samples), "chebyshev", folded)


def height_axis(n: int) -> Axis:
    """n nodes of [0, √3], both ends included (H = 0 and H = √3 are the same topology)."""
    n = _count(HEIGHT_AXIS, n)
    return Axis(HEIGHT_AXIS, np.linspace(0.0, SQRT3, n), "nodes", (0.0, SQRT3))


def sqrt_axis(name: str, n: int, top: float) -> Axis:
    """n samples r_i = top · (i / (n − 1))² of [0, top]: equally spaced in √r (the r axis of a
    factored table, docs/FORMAT.md §13)."""
    n = _count(name, n)
    if not (math.isfinite(top) and top > 0.0):
        raise ParameterError(f"the largest sample of axis {name} must be a positive number; got {top}")
    t = np.arange(n) / (n - 1)
    return Axis(name, top * t * t, "sqrt_nodes", (0.0, float(top)))


#: the samplings whose samples are equally spaced in a closed-form warp w(x), so that a lookup
#: finds its cell without a search: u = (n − 1)·(w(x) − w(s_0)) / (w(s_{n−1}) − w(s_0))
#: (docs/FORMAT.md §13.3); the φ axes' Chebyshev points are equally spaced in acos(−2φ/π)
WARPS = {
    "cell_centres": "x",
    "inset_nodes": "x",
    "nodes": "x",
    "chebyshev": "acos(-2x/pi)",
    "sqrt_nodes": "sqrt(x)",
}


def warp(sampling: str, x: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """w(x) of a sampling in :data:`WARPS` (arguments beyond its domain are clamped into it)."""
    x = np.asarray(x, dtype=np.float64)
    if sampling == "chebyshev":
        return np.arccos(np.clip(-x / (0.5 * math.pi), -1.0, 1.0))
    if sampling == "sqrt_nodes":
        return np.sqrt(np.maximum(x, 0.0))
    if sampling in WARPS:
        return x
    raise ParameterError(f"unknown sampling {sampling!r}; the index maps know: {', '.join(WARPS)}")


def index_coordinate(axis: Axis, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The continuous sample index u ∈ [0, n − 1] of x on ``axis`` (clamped), from the closed
    form of its sampling (no search); u = i exactly at sample i up to rounding."""
    s = axis.samples
    w0, w1 = (float(v) for v in warp(axis.sampling, np.array([s[0], s[-1]])))
    u = (warp(axis.sampling, x) - w0) * ((s.size - 1) / (w1 - w0))
    return np.clip(u, 0.0, s.size - 1.0)


def evenly_warped(axis: Axis, rtol: float = 1e-9) -> bool:
    """Whether the samples are equally spaced in their sampling's warp (what index maps assume)."""
    if axis.sampling not in WARPS or axis.count < 2:
        return False
    w = warp(axis.sampling, axis.samples)
    step = (w[-1] - w[0]) / (axis.count - 1)
    if not step > 0.0:
        return False
    return bool(np.all(np.abs(w - (w[0] + step * np.arange(axis.count))) <= rtol * max(1.0, abs(w[-1]))))


def locate(samples: NDArray[np.float64], x: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Lower sample index i and the weight t of sample i + 1 for each x, clamped at the ends.

    ``samples[i] ≤ x ≤ samples[i + 1]`` with ``0 ≤ i ≤ n − 2``; x outside the samples is moved to
    the nearest end (t = 0 or 1). NaN stays NaN in t.
    """
    x = np.clip(x, samples[0], samples[-1])
    i = np.clip(np.searchsorted(samples, x, side="right") - 1, 0, samples.size - 2)
    lo = samples[i]
    t = (x - lo) / (samples[i + 1] - lo)
    return i, t
