"""Loading a table and looking values up in it: the Python loader.

>>> import fibertab
>>> table = fibertab.load("silk.exr")                                       # doctest: +SKIP
>>> diffuse, specular = table.eval(L, V, H=0.8).T                          # L, V in (T, B, N)
>>> d_s = table.eval_world(L_world, V_world, tangent, normal, H=0.8)       # doctest: +SKIP
>>> d_s = table.eval(L, V, H=H_math, topology=b)      # a topology-map texel b ∈ [0, 1] (MODEL.md §6.1)

Every lookup interpolates multilinearly in the table's own axis samples and clamps outside the
outermost samples, as docs/FORMAT.md prescribes for every loader (the GLSL include and the
Mitsuba plugin do the same). Lookups are vectorised: arrays of directions and heights of any
broadcastable shapes go in, ``[..., 2]`` (diffuse, specular) comes out.
"""

from __future__ import annotations

import bisect
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import ANGLE_AXES, HEIGHT_AXIS, Axis
from fibertab.errors import CorruptFileError, ParameterError, TableFileError
from fibertab.frame import angles, tbn_from_tangent_normal, to_fibre_frame
from fibertab.topology import effective_height

CHANNELS = ("diffuse", "specular")
#: refuse to load tables with more cells than this (unfolded), before reading any pixel: two
#: float32 channels of 2**28 cells take 2 GiB. ``load(..., max_cells=...)`` raises or lowers it.
MAX_LOAD_CELLS = 1 << 28
#: a 4-D table accepts a lookup's H within this of its fixed height (the 32-bit header mirror is)
FIXED_HEIGHT_ATOL = 1e-6
#: lookups are evaluated this many points at a time (bounds the temporaries, keeps them in cache)
LOOKUP_BLOCK = 1 << 16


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


_locate = locate  # the name other modules used before


def _as_pairs(data: NDArray) -> NDArray:
    """The cells of ``data[..., 2]`` as one complex number each (diffuse + i·specular), so that
    one gather fetches both channels."""
    flat = np.ascontiguousarray(data, dtype=np.float32).reshape(-1, 2)
    return flat.view(np.complex64)[:, 0]


def _interpolate(pairs: NDArray, dims: tuple[int, ...], axes: Sequence[NDArray[np.float64]],
                 flat: Sequence[NDArray[np.float64]]) -> NDArray[np.complex128]:
    # the 2^k corners of each point's cell, built axis by axis: flat offsets and weights
    strides = np.cumprod((1,) + dims[:0:-1])[::-1]
    offset: list[NDArray[np.intp]] = [np.zeros(flat[0].size, dtype=np.intp)]
    weight: list[NDArray[np.float64]] = [np.ones(flat[0].size)]
    for s, x, stride in zip(axes, flat, strides):
        i, t = locate(s, x)
        base = i * int(stride)
        offset = [o + base for o in offset]
        offset = offset + [o + int(stride) for o in offset]
        weight = [w * (1.0 - t) for w in weight] + [w * t for w in weight]
    out = np.zeros(flat[0].size, dtype=np.complex128)
    for o, w in zip(offset, weight):
        out += w * pairs[o]
    return out


def multilinear(data: NDArray, axes: Sequence[NDArray[np.float64]], coords: Sequence[ArrayLike]) -> NDArray:
    """Interpolate ``data[*axes, channel]`` at ``coords`` (one array per axis), clamping.

    Any number of channels; two (the tables' diffuse and specular) take a faster path that
    gathers both at once.
    """
    shape = np.broadcast_shapes(*(np.shape(c) for c in coords))
    flat = [np.broadcast_to(np.asarray(c, dtype=np.float64), shape).ravel() for c in coords]
    if len(flat) != data.ndim - 1:
        raise ParameterError(f"a table with {data.ndim - 1} axes takes {data.ndim - 1} coordinates; got {len(flat)}")
    dims = data.shape[:-1]
    n = flat[0].size
    nch = data.shape[-1]
    out = np.empty((n, nch), dtype=np.float64)
    if nch == 2:
        pairs = _as_pairs(data)
        for s in range(0, n, LOOKUP_BLOCK):
            block = _interpolate(pairs, dims, axes, [f[s:s + LOOKUP_BLOCK] for f in flat])
            out[s:s + LOOKUP_BLOCK, 0] = block.real
            out[s:s + LOOKUP_BLOCK, 1] = block.imag
    else:
        table = np.asarray(data).reshape(-1, nch)
        for c in range(nch):
            pairs = table[:, c].astype(np.complex128)
            for s in range(0, n, LOOKUP_BLOCK):
                out[s:s + LOOKUP_BLOCK, c] = _interpolate(pairs, dims, axes, [f[s:s + LOOKUP_BLOCK] for f in flat]).real
    return out.reshape(shape + (nch,))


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

    def __post_init__(self) -> None:
        self._pairs: NDArray | None = None
        self._scalar: tuple[Any, ...] | None = None

    def __repr__(self) -> str:
        shape = "x".join(str(a.count) for a in self.axes)
        where = f" from '{self.path}'" if self.path is not None else ""
        return f"<fibertab Table {self.model} ({self.quantity}) {shape}{where}>"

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

    @property
    def shape(self) -> tuple[int, ...]:
        """Samples per axis, canonical order (unfolded)."""
        return tuple(a.count for a in self.axes)

    @property
    def peaks(self) -> NDArray[np.float64]:
        """The largest stored value of each channel, (diffuse, specular)."""
        return self.data.reshape(-1, 2).max(axis=0).astype(np.float64)

    def axis(self, name: str) -> Axis:
        return self.axes[self.axis_names.index(name)]

    def channel(self, name: str) -> NDArray[np.float32]:
        """One channel as an N-D array in canonical axis order."""
        return self.data[..., CHANNELS.index(name)]

    def _heights(self, H: ArrayLike | None, topology: ArrayLike | None) -> NDArray[np.float64] | None:
        # the rules of docs/FORMAT.md §9 ("The height"): 5-D tables need H; a 4-D table takes none,
        # or its own fixed height (to FIXED_HEIGHT_ATOL); topology maps need an H axis
        if self.has_height:
            if H is None:
                raise ParameterError("this table has an H axis: pass H (a height in [0, √3], or an array)")
            H = np.asarray(H, dtype=np.float64)
            return H if topology is None else effective_height(H, topology)
        if topology is not None:
            raise ParameterError("a topology map perturbs H, but this 4-D table has no H axis")
        if H is not None:
            if self.fixed_height is None:
                raise ParameterError(f"this 4-D table ({self.model}) has no height H; pass no H")
            if not np.all(np.abs(np.asarray(H, dtype=np.float64) - self.fixed_height) <= FIXED_HEIGHT_ATOL):
                raise ParameterError(f"this 4-D table holds H = {self.fixed_height} only; got H = {H}")
        return None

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

    def eval(self, light: Any, view: Any, H: ArrayLike | None = None, *,
             topology: ArrayLike | None = None) -> NDArray[np.float64]:
        """Interpolated (diffuse, specular) for light and view directions, shape ``(..., 2)``.

        ``light`` and ``view`` are unit vectors ``[..., 3]`` in the fibre frame (T, B, N), or pairs
        ``(theta, phi)`` of fibre-frame angles. Directions below the surface (ω·N ≤ 0) give 0.
        ``H`` and ``topology`` as in :meth:`eval_angles`.
        """
        (tl, pl), below_l = _as_angles(light)
        (tv, pv), below_v = _as_angles(view)
        out = self.eval_angles(tl, pl, tv, pv, H, topology=topology)
        below = np.broadcast_to(below_l | below_v, out.shape[:-1])
        return np.where(below[..., None], 0.0, out)

    def eval_world(self, light: ArrayLike, view: ArrayLike, tangent: ArrayLike, normal: ArrayLike,
                   H: ArrayLike | None = None, *, topology: ArrayLike | None = None) -> NDArray[np.float64]:
        """:meth:`eval` for world-space unit vectors ``[..., 3]``, with the fibre frame built from the
        world-space fibre tangent and surface normal of each point.

        The normal is kept, the tangent made orthogonal to it, B = N × T
        (:func:`fibertab.frame.tbn_from_tangent_normal`); everything broadcasts.
        """
        tbn = tbn_from_tangent_normal(tangent, normal)
        return self.eval(to_fibre_frame(light, tbn), to_fibre_frame(view, tbn), H, topology=topology)


def _as_angles(w: Any) -> tuple[tuple[NDArray, NDArray], NDArray[np.bool_]]:
    if isinstance(w, tuple) and len(w) == 2:
        t, p = (np.asarray(x, dtype=np.float64) for x in w)
        return (t, p), np.zeros(np.broadcast_shapes(t.shape, p.shape), dtype=bool)
    arr = np.asarray(w, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ParameterError("directions are unit vectors [..., 3] in (T, B, N) or (theta, phi) pairs")
    return angles(arr), ~(arr[..., 2] > 0.0)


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


def unfolded_cells(axes: Sequence[Axis]) -> int:
    """The number of cells of a table once unfolded (a folded axis doubles)."""
    return math.prod(a.count * (2 if a.folded else 1) for a in axes)


def _memory_bytes() -> int | None:
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        return None


PIXEL_TYPES = {"float32": np.float32, "float16": np.float16}


def load(path: str | os.PathLike[str], *, max_cells: int = MAX_LOAD_CELLS) -> Table:
    """Read a fibertab table file.

    Foreign or damaged files raise a clear :class:`~fibertab.errors.TableFileError`: not an EXR,
    an EXR without fibertab's schema (:class:`~fibertab.errors.ForeignFileError`), another
    format version (:class:`~fibertab.errors.FormatVersionError`), and a header or pixels that
    are damaged or inconsistent (:class:`~fibertab.errors.CorruptFileError`). The header is
    checked before any pixel is read: a table larger than ``max_cells`` (unfolded) or than half
    the machine's memory is refused before memory is allocated for it.
    """
    from fibertab.exrio import read_header, read_table

    doc = read_header(path)
    axes = doc["_axes"]
    cells = unfolded_cells(axes)
    need = cells * 2 * 4  # two float32 channels in memory
    shape = "x".join(str(a.count) for a in axes)
    if cells > max_cells:
        raise TableFileError(f"'{path}': its axes ({shape}) describe {cells} cells, more than the {max_cells} "
                             "this loader accepts; pass max_cells=... to load larger tables")
    mem = _memory_bytes()
    if mem is not None and need > mem // 2:
        raise TableFileError(f"'{path}': the table ({shape}, {need / 2**30:.1f} GiB) needs more than half "
                             f"of this machine's {mem / 2**30:.1f} GiB of memory")
    tf = read_table(path)
    want = PIXEL_TYPES.get(str(tf.meta.get("pixel_type")))
    for name, img in tf.channels.items():
        if img.dtype not in (np.float32, np.float16):
            raise CorruptFileError(f"'{path}': channel {name} holds {img.dtype} pixels; tables hold float32 or float16")
        if want is not None and img.dtype != want:
            raise CorruptFileError(f"'{path}': channel {name} holds {img.dtype} pixels, but the header says "
                                   f"{tf.meta['pixel_type']}")
        if not np.isfinite(img).all():
            bad = int(np.size(img) - np.count_nonzero(np.isfinite(img)))
            raise CorruptFileError(f"'{path}': channel {name} holds {bad} non-finite values (NaN or infinity)")
    return _assemble(tf.meta, tf.axes, tf.channels, tf.path)


__all__ = ["Table", "load", "from_tabulated", "multilinear", "locate", "storage_to_canonical", "unfold",
           "unfolded_cells", "ANGLE_AXES", "CHANNELS", "MAX_LOAD_CELLS"]
