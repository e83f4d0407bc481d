"""Table axes: names, units and exact sample positions (MODEL.md §1.2, §9).

Angle axes sample cell centres of (−π/2, π/2), so that no sample lies on the horizon
(φ = ±90°) or at a pole; the height axis H samples nodes of [0, √3], both ends included.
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

SYMBOLS = {"theta_l": "θ_L", "phi_l": "φ_L", "theta_v": "θ_V", "phi_e": "φ_E", "H": "H"}
DESCRIPTIONS = {
    "theta_l": "light inclination out of the fibre's normal plane, asin(L·T)",
    "phi_l": "light azimuth around the fibre from N towards B, atan2(L·B, L·N)",
    "theta_v": "view inclination out of the fibre's normal plane, asin(V·T)",
    "phi_e": "view azimuth around the fibre from N towards B, atan2(V·B, V·N)",
    "H": "climbing height of the neighbouring fibres, in fibre radii (H = 2 sin β)",
}

MIN_SAMPLES = 2
MAX_SAMPLES = 4096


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
        return "rad" if self.name in ANGLE_AXES else "fibre_radius"

    @property
    def count(self) -> int:
        return int(self.samples.size)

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


def angle_axis(name: str, n: int, folded: bool = False) -> Axis:
    """n cell centres −π/2 + (i + ½)π/n; folded keeps the positive half (n must be even)."""
    n = _count(name, n)
    samples = -0.5 * math.pi + (np.arange(n) + 0.5) * (math.pi / n)
    if folded:
        if n % 2:
            raise ParameterError(f"a folded axis needs an even resolution; {name} has {n}")
        return Axis(name, samples[n // 2:], "cell_centres", (-0.5 * math.pi, 0.5 * math.pi), True)
    return Axis(name, samples, "cell_centres", (-0.5 * math.pi, 0.5 * math.pi))


def height_axis(n: int) -> Axis:
    """n nodes of [0, √3], both ends included (H = 0 and H = √3 are the same topology)."""
    n = _count(HEIGHT_AXIS, n)
    return Axis(HEIGHT_AXIS, np.linspace(0.0, SQRT3, n), "nodes", (0.0, SQRT3))
