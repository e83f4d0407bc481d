"""How well a table reproduces the model it names: ``fibertab validate``.

The model named in the file's header is evaluated directly, with the float64 NumPy reference and
the header's parameters, quantity and fixed height, at two sets of points:

* **samples**: cells of the table's own grid (random cells, plus every corner of the grid).
  There the table must hold the model's values up to the kernel's float32 error and the pixel
  type's rounding: a larger difference means the pixels do not belong to the header (another
  model, parameter, height or quantity, or damaged data), and the table fails;
* **between**: random points spread uniformly over the axes' whole domain (θ, φ in (−π/2, π/2),
  H in [0, √3]), where a renderer looks values up: the interpolation error, clamping beyond the
  outermost samples included. Reported, never failed.

For each channel the report gives the maximum and RMS error, absolutely and relative to the
channel's peak (its largest stored value), and the inputs of the worst point (after loopy's
``auto_test_vs_ref``: L∞ and L2 errors with the worst input).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from numpy.typing import NDArray

from fibertab.axes import ANGLE_AXES, HEIGHT_AXIS
from fibertab.errors import ParameterError
from fibertab.loaders.table import CHANNELS, Table, TableBase, load

#: the table fails when a sample differs from the model by more than this fraction of the
#: channel's peak: float32 kernels err by ≤ 3e-4 there (MODEL.md tangencies, grazing views),
#: half-precision pixels round by ≤ 4.9e-4 of the value
#: largest error at the samples, as a fraction of the channel's peak, by pixel type: float32
#: tables hold the model to ~1e-5 (MODEL.md asks 1e-4); half rounds values by up to 5e-4
DEFAULT_TOLERANCE = 1e-4
HALF_TOLERANCE = 2e-3
DEFAULT_POINTS = 20000
DEFAULT_SAMPLES = 2000
#: reference evaluations per call (bounds the temporaries)
BLOCK = 1 << 14


@dataclass(frozen=True)
class ChannelError:
    """The error of one channel at one set of points."""

    channel: str
    peak: float
    max_abs: float
    rms_abs: float
    #: the inputs of the worst point (radians, fibre radii), with the table's and the model's values
    worst: dict[str, float]

    @property
    def max_rel(self) -> float:
        return _rel(self.max_abs, self.peak)

    @property
    def rms_rel(self) -> float:
        return _rel(self.rms_abs, self.peak)

    def to_json(self) -> dict[str, Any]:
        return {"channel": self.channel, "peak": self.peak, "max_abs": self.max_abs, "rms_abs": self.rms_abs,
                "max_rel": self.max_rel, "rms_rel": self.rms_rel, "worst": self.worst}


def _rel(err: float, peak: float) -> float:
    if peak > 0.0:
        return err / peak
    return 0.0 if err == 0.0 else math.inf


@dataclass
class Validation:
    """The outcome of :func:`validate`."""

    path: Path | None
    model: str
    parameters: dict[str, Any]
    quantity: str
    shape: tuple[int, ...]
    axis_names: list[str]
    seed: int
    tolerance: float
    samples: list[ChannelError] = field(default_factory=list)
    between: list[ChannelError] = field(default_factory=list)
    n_samples: int = 0
    n_between: int = 0
    #: the largest directional albedo per transport mode and channel (Table.max_albedo)
    albedo: dict[str, dict[str, float]] = field(default_factory=dict)

    @property
    def matches_header(self) -> bool:
        """Whether the table holds the model's values at its own samples (within ``tolerance``)."""
        return all(c.max_abs <= self.tolerance * c.peak + 1e-12 for c in self.samples)

    def mismatches(self) -> list[str]:
        return [f"{c.channel} differs by up to {c.max_abs:.4g} ({c.max_rel:.3%} of its peak {c.peak:.4g}; "
                f"tolerance {self.tolerance:.2%})" for c in self.samples
                if c.max_abs > self.tolerance * c.peak + 1e-12]

    def to_json(self) -> dict[str, Any]:
        return {
            "path": None if self.path is None else str(self.path),
            "model": self.model, "parameters": self.parameters, "quantity": self.quantity,
            "shape": list(self.shape), "axes": self.axis_names, "seed": self.seed,
            "tolerance": self.tolerance, "matches_header": self.matches_header,
            "samples": {"points": self.n_samples, "channels": [c.to_json() for c in self.samples]},
            "between": {"points": self.n_between, "distribution": "uniform over the axes' domains",
                        "channels": [c.to_json() for c in self.between]},
            "max_albedo": self.albedo,
        }

    def lines(self) -> Iterator[str]:
        """The report in readable form."""
        where = str(self.path) if self.path is not None else "table"
        params = ", ".join(f"{k}={json.dumps(v)}" for k, v in self.parameters.items())
        yield f"{where}: {self.model} ({params}), {self.quantity}, {' x '.join(map(str, self.shape))} cells"
        yield (f"  against the float64 reference of {self.model}, seed {self.seed}")
        for title, n, rows in (("at the samples", self.n_samples, self.samples),
                               ("between the samples (uniform over the domain)", self.n_between, self.between)):
            yield f"  {title}: {n} points"
            yield (f"    {'channel':<9} {'peak':>8} {'max err':>10} {'max/peak':>9} {'RMS err':>10} {'RMS/peak':>9}"
                   f"   worst at ({', '.join(_SYMBOL[a] for a in self.axis_names)}) table / model")
            for c in rows:
                at = ", ".join(_fmt_input(a, c.worst[a]) for a in self.axis_names)
                yield (f"    {c.channel:<9} {c.peak:8.4g} {c.max_abs:10.3e} {c.max_rel:9.3%} {c.rms_abs:10.3e} "
                       f"{c.rms_rel:9.3%}   ({at}) {c.worst['table']:.5g} / {c.worst['model']:.5g}")
        for line in albedo_lines(self.albedo):
            yield line
        if self.matches_header:
            yield (f"  the table matches its header at the samples (every channel within "
                   f"{self.tolerance:.2%} of its peak)")
        else:
            yield "  the table does NOT match its header at the samples: " + "; ".join(self.mismatches())


_SYMBOL = {"theta_l": "θ_L", "phi_l": "φ_L", "theta_v": "θ_V", "phi_e": "φ_E", "H": "H"}


def _fmt_input(name: str, v: float) -> str:
    return f"{v:.4g}" if name == HEIGHT_AXIS else f"{math.degrees(v):.2f}°"


def _reference(table: TableBase, coords: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    from fibertab.io.schema import parameters

    model, params = parameters(table.meta)
    n = coords[0].size
    if table.has_height:
        H = coords[4]
    else:
        H = np.full(n, table.fixed_height if table.fixed_height is not None else 0.0)
    out = np.empty((n, 2))
    for s in range(0, n, BLOCK):
        sl = slice(s, s + BLOCK)
        d, sp = model.evaluate(*(c[sl] for c in coords[:4]), H[sl], params=params, quantity=table.quantity)
        out[sl, 0], out[sl, 1] = d, sp
    return out


def _errors(table: TableBase, coords: list[NDArray[np.float64]], got: NDArray[np.float64],
            peaks: NDArray[np.float64], names: list[str]) -> list[ChannelError]:
    ref = _reference(table, coords)
    err = np.abs(got - ref)
    out = []
    for c, name in enumerate(CHANNELS):
        k = int(np.argmax(err[:, c]))
        worst = {a: float(x[k]) for a, x in zip(names, coords)}
        worst.update(table=float(got[k, c]), model=float(ref[k, c]))
        out.append(ChannelError(name, float(peaks[c]), float(err[k, c]), float(np.sqrt(np.mean(err[:, c] ** 2))),
                                worst))
    return out


def sample_cells(table: Table, count: int, rng: np.random.Generator) -> NDArray[np.intp]:
    """``count`` distinct random cells of the grid and its 2^k corners, as index rows ``[m, k]``."""
    dims = table.shape
    total = math.prod(dims)
    flat = rng.choice(total, size=min(count, total), replace=False) if count > 0 else np.zeros(0, np.intp)
    idx = np.stack(np.unravel_index(flat, dims), axis=-1) if flat.size else np.zeros((0, len(dims)), np.intp)
    corners = np.array(list(np.ndindex(*(2,) * len(dims)))) * (np.array(dims) - 1)
    return np.unique(np.concatenate([idx, corners]), axis=0)


def factored_sample_points(table: Any, count: int, rng: np.random.Generator) -> list[NDArray[np.float64]]:
    """(θ_L, φ_L, θ_V, φ_E[, H]) at random nodes of a factored table's (φ_L, φ_E[, H], r) grid and
    its corners, θ chosen so that r is the node's r exactly (docs/FORMAT.md §13.1): θ_V = −θ_L,
    cos² θ_L = r/2 for r ≤ 2 (c = 1), θ_V = θ_L with cos² θ_L = r / (2 (r − 1)) above (c = 2 cos² θ_L − 1).
    There a lookup interpolates nothing: it is the stored factors times the analytic ones."""
    dims = tuple(a.count for a in table.axes)
    total = math.prod(dims)
    flat = rng.choice(total, size=min(count, total), replace=False) if count > 0 else np.zeros(0, np.intp)
    idx = np.stack(np.unravel_index(flat, dims), axis=-1) if flat.size else np.zeros((0, len(dims)), np.intp)
    corners = np.array(list(np.ndindex(*(2,) * len(dims)))) * (np.array(dims) - 1)
    idx = np.unique(np.concatenate([idx, corners]), axis=0)
    if table.quantity == "brdf":
        # a brdf lookup clamps θ_L to 0.001 rad short of the poles (docs/FORMAT.md §13.1): r = 0, the
        # pole itself, is no node it can look up exactly
        idx = idx[idx[:, -1] > 0]
    x = [a.samples[idx[:, k]] for k, a in enumerate(table.axes)]
    r = x[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(r <= 2.0, np.arccos(np.sqrt(np.clip(r / 2.0, 0.0, 1.0))),
                     np.arccos(np.sqrt(np.clip(r / (2.0 * (r - 1.0)), 0.0, 1.0))))
    # (r = 0 is the pole θ_L = ±π/2, where cos θ_L = 6e-17 gives r ≈ 1e-32: the node itself)
    sign = np.where(rng.random(t.size) < 0.5, -1.0, 1.0)
    tl = sign * t
    tv = np.where(r <= 2.0, -tl, tl)
    return [tl, x[0], tv, x[1]] + ([x[2]] if table.has_height else [])


def validate(source: Table | str | os.PathLike[str], *, points: int = DEFAULT_POINTS,
             samples: int = DEFAULT_SAMPLES, seed: int = 0, tolerance: float | None = None) -> Validation:
    """Compare a table (or the table file at a path) with its model; see the module's description.

    ``tolerance`` (a fraction of each channel's peak) defaults to DEFAULT_TOLERANCE for float32
    tables and HALF_TOLERANCE for half-precision ones.
    """
    if points < 1 or samples < 0:
        raise ParameterError(f"validate needs points ≥ 1 and samples ≥ 0; got {points} and {samples}")
    if tolerance is not None and not (0.0 < tolerance < 1.0):
        raise ParameterError(f"the tolerance is a fraction of the peak in (0, 1); got {tolerance}")
    table = source if isinstance(source, TableBase) else load(source)
    if tolerance is None:
        tolerance = HALF_TOLERANCE if table.meta.get("pixel_type") == "float16" else DEFAULT_TOLERANCE
    rng = np.random.default_rng(seed)
    peaks = table.peaks
    factored = table.kind == "factored"
    names = list(ANGLE_AXES) + ([HEIGHT_AXIS] if table.has_height else []) if factored else table.axis_names
    rep = Validation(table.path, table.model, table.parameters, table.quantity, table.shape, names,
                     seed, tolerance)

    if factored:
        # at the samples: points whose lookup is exactly the stored factors times the analytic ones
        at = factored_sample_points(table, samples, rng)
        stored = table.eval_angles(*at[:4], at[4] if table.has_height else None)
    else:
        # at the samples: the stored values themselves
        cells = sample_cells(table, samples, rng)
        at = [a.samples[cells[:, k]] for k, a in enumerate(table.axes)]
        stored = table.data[tuple(cells.T)].astype(np.float64)
    rep.samples, rep.n_samples = _errors(table, at, stored, peaks, names), len(at[0])

    # between the samples: uniform over each axis' domain
    # (open at the angle axes' ends: the horizon and the poles are not valid inputs)
    half = 0.5 * math.pi
    domains = [(-half, half)] * 4 + ([(0.0, math.sqrt(3.0))] if table.has_height else []) if factored \
        else [a.domain for a in table.axes]
    between = [rng.uniform(np.nextafter(lo, hi), hi, points) for lo, hi in domains]
    got = table.eval_angles(*between[:4], between[4] if table.has_height else None)
    rep.between, rep.n_between = _errors(table, between, got, peaks, names), points
    rep.albedo = table.max_albedo()
    return rep


def albedo_lines(albedo: dict[str, dict[str, float]]) -> Iterator[str]:
    """The largest directional albedo (k_d = k_s = 1, k_d/π·D̃ + k_s·S̃; docs/FORMAT.md §12)."""
    if not albedo:
        return
    yield "  largest directional albedo (k_d = k_s = 1; > 1 gains energy, see FORMAT.md §12):"
    for mode, title in (("radiance", "radiance (fixed V, over L)"), ("importance", "importance (fixed L, over V)")):
        a = albedo[mode]
        yield f"    {title:<30} diffuse {a['diffuse']:.4g}, specular {a['specular']:.4g}"


__all__ = ["albedo_lines", "validate", "Validation", "ChannelError", "DEFAULT_TOLERANCE", "HALF_TOLERANCE", "DEFAULT_POINTS", "DEFAULT_SAMPLES"]
