"""Loading a table and looking values up in it: the Python loader.

>>> import fibertab
>>> table = fibertab.load("silk.exr")                        # doctest: +SKIP
>>> diffuse, specular = table.eval(L, V, H=0.8).T           # doctest: +SKIP

``eval`` interpolates multilinearly in the table's own axes (θ_L, φ_L, θ_V, φ_E[, H]) and clamps
outside the outermost samples, as docs/FORMAT.md prescribes for every loader.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import ANGLE_AXES, HEIGHT_AXIS, Axis
from fibertab.errors import CorruptFileError, ParameterError
from fibertab.frame import angles

CHANNELS = ("diffuse", "specular")


def storage_to_canonical(image: NDArray, axes: Sequence[Axis]) -> NDArray:
    """A channel image (rows × columns) as the N-D array in canonical axis order (a view)."""
    n = {a.name: a.count for a in axes}
    if HEIGHT_AXIS in n:
        arr = image.reshape(n["H"], n["theta_l"], n["theta_v"], n["phi_l"], n["phi_e"])
        return arr.transpose(1, 3, 2, 4, 0)
    arr = image.reshape(n["theta_l"], n["theta_v"], n["phi_l"], n["phi_e"])
    return arr.transpose(0, 2, 1, 3)


def _mirror(axis: Axis) -> Axis:
    s = axis.samples
    return Axis(axis.name, np.concatenate([-s[::-1], s]), axis.sampling, axis.domain, False)


def _symmetric(axis: Axis) -> bool:
    s = axis.samples
    return bool(np.allclose(s, -s[::-1], rtol=0, atol=1e-12))


def unfold(data: NDArray, axes: list[Axis]) -> tuple[NDArray, list[Axis]]:
    """Undo the symmetry folding (MODEL.md §8.1) of canonical-order data ``[..., channel]``."""
    axes = list(axes)
    names = [a.name for a in axes]
    pairs = {"phi_l": "phi_e", "theta_l": "theta_v"}  # folded axis -> the axis mirrored with it
    for name, partner in pairs.items():
        i = names.index(name)
        if not axes[i].folded:
            continue
        j = names.index(partner)
        if not _symmetric(axes[j]):
            raise CorruptFileError(f"a table folded in {name} needs {partner} samples symmetric about 0")
        mirrored = np.flip(np.flip(data, axis=i), axis=j)
        data = np.concatenate([mirrored, data], axis=i)
        axes[i] = _mirror(axes[i])
    return data, axes


def _locate(samples: NDArray[np.float64], x: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Lower sample index and the linear weight of the upper one, clamped at the ends."""
    x = np.clip(x, samples[0], samples[-1])
    i = np.clip(np.searchsorted(samples, x, side="right") - 1, 0, samples.size - 2)
    t = (x - samples[i]) / (samples[i + 1] - samples[i])
    return i, t


def multilinear(data: NDArray, axes: Sequence[NDArray[np.float64]], coords: Sequence[NDArray]) -> NDArray:
    """Interpolate ``data[*axes, channel]`` at ``coords`` (one array per axis), clamping."""
    shape = np.broadcast_shapes(*(np.shape(c) for c in coords))
    flat = [np.broadcast_to(np.asarray(c, dtype=np.float64), shape).ravel() for c in coords]
    located = [_locate(s, c) for s, c in zip(axes, flat)]
    dims = data.shape[:-1]
    table = data.reshape(-1, data.shape[-1])
    out = np.zeros((flat[0].size, data.shape[-1]), dtype=np.float64)
    k = len(axes)
    for corner in range(1 << k):
        w = np.ones(flat[0].size)
        idx = []
        for a, (i, t) in enumerate(located):
            up = (corner >> a) & 1
            w = w * (t if up else 1.0 - t)
            idx.append(i + up)
        out += w[:, None] * table[np.ravel_multi_index(idx, dims)]
    return out.reshape(shape + (data.shape[-1],))


@dataclass
class Table:
    """A fibertab table in memory, symmetry unfolded.

    ``data`` has the shape ``(n_θL, n_φL, n_θV, n_φE[, n_H], 2)``, the last axis holding the
    diffuse and specular channels; ``axes`` lists the matching :class:`~fibertab.axes.Axis`.
    """

    meta: dict[str, Any]
    axes: list[Axis]
    data: NDArray[np.float32]
    path: Path | None = None

    @property
    def model(self) -> str:
        return str(self.meta["model"]["name"])

    @property
    def parameters(self) -> dict[str, Any]:
        return dict(self.meta["model"]["parameters"])

    @property
    def quantity(self) -> str:
        return str(self.meta["quantity"])

    @property
    def fixed_height(self) -> float | None:
        h = self.meta.get("fixed", {}).get(HEIGHT_AXIS)
        return None if h is None else float(h)

    @property
    def has_height(self) -> bool:
        return self.axes[-1].name == HEIGHT_AXIS

    @property
    def axis_names(self) -> list[str]:
        return [a.name for a in self.axes]

    def axis(self, name: str) -> Axis:
        return self.axes[self.axis_names.index(name)]

    def channel(self, name: str) -> NDArray[np.float32]:
        """One channel as an N-D array in canonical axis order."""
        return self.data[..., CHANNELS.index(name)]

    def eval_angles(self, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_e: ArrayLike,
                    H: ArrayLike | None = None) -> NDArray[np.float64]:
        """Interpolated (diffuse, specular) at fibre-frame angles, shape ``(..., 2)``."""
        coords = [np.asarray(c, dtype=np.float64) for c in (theta_l, phi_l, theta_v, phi_e)]
        if self.has_height:
            if H is None:
                raise ParameterError("this table has an H axis: pass H (a height in [0, √3], or an array)")
            coords.append(np.asarray(H, dtype=np.float64))
        elif H is not None and self.fixed_height is not None and not np.allclose(H, self.fixed_height):
            raise ParameterError(f"this 4-D table holds H = {self.fixed_height} only; got H = {H}")
        return multilinear(self.data, [a.samples for a in self.axes], coords)

    def eval(self, light: Any, view: Any, H: ArrayLike | None = None) -> NDArray[np.float64]:
        """Interpolated (diffuse, specular) for light and view directions, shape ``(..., 2)``.

        ``light`` and ``view`` are unit vectors ``[..., 3]`` in the fibre frame (T, B, N), or pairs
        ``(theta, phi)`` of fibre-frame angles. Directions below the surface (ω·N ≤ 0) give 0.
        """
        (tl, pl), below_l = _as_angles(light)
        (tv, pv), below_v = _as_angles(view)
        out = self.eval_angles(tl, pl, tv, pv, H)
        below = np.broadcast_to(below_l | below_v, out.shape[:-1])
        return np.where(below[..., None], 0.0, out)


def _as_angles(w: Any) -> tuple[tuple[NDArray, NDArray], NDArray[np.bool_]]:
    if isinstance(w, tuple) and len(w) == 2:
        t, p = (np.asarray(x, dtype=np.float64) for x in w)
        return (t, p), np.zeros(np.broadcast_shapes(t.shape, p.shape), dtype=bool)
    arr = np.asarray(w, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ParameterError("directions are unit vectors [..., 3] in (T, B, N) or (theta, phi) pairs")
    return angles(arr), arr[..., 2] <= 0.0


def from_tabulated(tab: Any) -> Table:
    """A :class:`Table` straight from a :class:`~fibertab.tabulate.Tabulated` (no file)."""
    from fibertab import __version__
    from fibertab.schema import build

    spec = tab.spec
    height, width = spec.image_shape
    meta = build(spec, tab.device, __version__, spec.precision, width, height)
    return _assemble(meta, list(spec.axes), tab.channels, None)


def _assemble(meta: dict[str, Any], axes: list[Axis], channels: dict[str, NDArray], path: Path | None) -> Table:
    stacked = np.stack([storage_to_canonical(channels[c], axes) for c in CHANNELS], axis=-1)
    data, full_axes = unfold(stacked.astype(np.float32, copy=False), axes)
    return Table(meta, full_axes, np.ascontiguousarray(data), path)


def load(path: str | os.PathLike[str]) -> Table:
    """Read a fibertab table file; foreign or damaged files raise a clear :class:`~fibertab.errors.TableFileError`."""
    from fibertab.exrio import read_table

    tf = read_table(path)
    return _assemble(tf.meta, tf.axes, tf.channels, tf.path)


__all__ = ["Table", "load", "from_tabulated", "multilinear", "storage_to_canonical", "unfold", "ANGLE_AXES"]
