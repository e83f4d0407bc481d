"""The dense table kind in memory (:class:`Table`): the channels at every cell of the
(θ_L, φ_L, θ_V, φ_E[, H]) grid, looked up multilinearly in the axes' own samples (docs/FORMAT.md §9)."""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import Axis
from fibertab.errors import ParameterError
from fibertab.loaders.interpolate import LOOKUP_BLOCK, _as_pairs, _interpolate
from fibertab.loaders.base import CHANNELS, TableBase, _as_angles  # noqa: F401 - _as_angles for callers


@dataclass(eq=False)  # compared and hashed by identity (the plugin keys its uploads by table)
class Table(TableBase):
    """A dense fibertab table in memory, symmetry unfolded.

    ``data`` has the shape ``(n_θL, n_φL, n_θV, n_φE[, n_H], 2)``, the last axis holding the
    diffuse and specular channels; ``axes`` lists the matching :class:`~fibertab.axes.Axis`.
    """

    meta: dict[str, Any]
    axes: list[Axis]
    data: NDArray[np.float32]
    path: Path | None = None

    def __post_init__(self) -> None:
        self._pairs: NDArray | None = None
        self._scalar: tuple[Any, ...] | None = None
        self._samplers: dict[str, Any] = {}
        self._albedo: dict[str, NDArray] = {}

    __repr__ = TableBase.__repr__

    @property
    def peaks(self) -> NDArray[np.float64]:
        """The largest stored value of each channel, (diffuse, specular)."""
        return self.data.reshape(-1, 2).max(axis=0).astype(np.float64)

    def channel(self, name: str) -> NDArray[np.float32]:
        """One channel as an N-D array in canonical axis order."""
        return self.data[..., CHANNELS.index(name)]

    def eval_angles(self, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_e: ArrayLike,
                    H: ArrayLike | None = None, *, topology: ArrayLike | None = None) -> NDArray[np.float64]:
        """Interpolated (diffuse, specular) at fibre-frame angles, shape ``(..., 2)``.

        ``H`` is the height (required when the table has an H axis); with ``topology`` (map
        texels b ∈ [0, 1]) it is the mathematical height, and the lookup uses
        H_eff = clamp(H + 0.5·b − 0.25, 0, √3) (MODEL.md §6.1).
        """
        h = self._heights(H, topology)
        args = (theta_l, phi_l, theta_v, phi_e) + (() if h is None else (h,))
        if all(isinstance(c, (float, int)) or np.ndim(c) == 0 for c in args):
            return np.array(self.lookup(*(float(c) for c in args)))
        coords = [np.asarray(c, dtype=np.float64) for c in args]
        if self._pairs is None:
            self._pairs = _as_pairs(self.data)
        shape = np.broadcast_shapes(*(c.shape for c in coords))
        flat = [np.broadcast_to(c, shape).ravel() for c in coords]
        dims = self.data.shape[:-1]
        samples = [a.samples for a in self.axes]
        n = flat[0].size
        out = np.empty((n, 2), dtype=np.float64)
        for s in range(0, n, LOOKUP_BLOCK):
            block = _interpolate(self._pairs, dims, samples, [f[s:s + LOOKUP_BLOCK] for f in flat])
            out[s:s + LOOKUP_BLOCK, 0] = block.real
            out[s:s + LOOKUP_BLOCK, 1] = block.imag
        return out.reshape(shape + (2,))

    def lookup(self, *x: float) -> tuple[float, float]:
        """(diffuse, specular) at one point given as floats (θ_L, φ_L, θ_V, φ_E[, H]): the same
        interpolation as :meth:`eval_angles`, in plain Python, for callers that shade one
        point at a time (about 10× less overhead than a NumPy call)."""
        if self._scalar is None:
            dims = self.data.shape[:-1]
            strides = [int(v) for v in np.cumprod((1,) + dims[:0:-1])[::-1]]
            flat = memoryview(np.ascontiguousarray(self.data, dtype=np.float32).reshape(-1))
            self._scalar = ([a.samples.tolist() for a in self.axes], strides, flat)
        lists, strides, flat = self._scalar
        if len(x) != len(lists):
            raise ParameterError(f"this table has {len(lists)} axes; got {len(x)} coordinates")
        corners = [(0, 1.0)]
        for s, v, stride in zip(lists, x, strides):
            v = min(max(v, s[0]), s[-1])
            i = min(max(bisect.bisect_right(s, v) - 1, 0), len(s) - 2)
            t = (v - s[i]) / (s[i + 1] - s[i])
            corners = [(o + i * stride, w * (1.0 - t)) for o, w in corners] + \
                      [(o + (i + 1) * stride, w * t) for o, w in corners]
        d = sp = 0.0
        for o, w in corners:
            d += w * flat[2 * o]
            sp += w * flat[2 * o + 1]
        return d, sp

    def albedo(self, mode: str = "radiance") -> NDArray[np.float64]:
        """Directional albedo per channel with k_d = k_s = 1 at every node of the fixed direction,
        ``(n_θ, n_φ[, n_H], 2)``: in ``radiance`` transport a(V) = ∫ f_r (N·L) dω_L (the camera
        side), in ``importance`` transport a(L) = ∫ f_r (N·V) dω_V (the adjoint). Exact for the
        table's interpolant; computed once per mode."""
        from fibertab.loaders.shading import albedo, check_mode

        if check_mode(mode) not in self._albedo:
            self._albedo[mode] = albedo(self, mode)
        return self._albedo[mode]

    def energy_conserving(self) -> "Table":
        """This table with its energy bounded: every cell (L, V, H) of each channel scaled by
        min(1, 1/a_radiance(V, H), 1/a_importance(L, H)), its albedos at the cell's nodes. The
        values only shrink, and only where an albedo exceeds 1, so afterwards every directional
        albedo of each channel is ≤ 1 in both transport modes, and k_d + k_s ≤ 1 conserves
        energy (docs/FORMAT.md §12). ``energy_scale`` holds the smallest factor per channel."""
        scale = np.ones(self.data.shape, dtype=np.float32)
        for mode in ("radiance", "importance"):
            a = self.albedo(mode)
            # (n_θ, n_φ[, n_H], 2) at the fixed direction; a hair below 1/a, for float32 rounding
            f = np.where(a > 1.0, (1.0 - 1e-6) / np.maximum(a, 1.0), 1.0).astype(np.float32)
            if mode == "radiance":   # fixed V: axes 2, 3 (and 4)
                f = f[None, None]
            else:                    # fixed L: axes 0, 1 (and 4)
                f = f[:, :, None, None]
            np.minimum(scale, f, out=scale)
        if np.all(scale == 1.0):
            return self
        meta = dict(self.meta)
        meta["energy_scale"] = {c: float(scale[..., k].min()) for k, c in enumerate(CHANNELS)}
        return Table(meta, list(self.axes), np.ascontiguousarray(self.data * scale, dtype=np.float32), self.path)
