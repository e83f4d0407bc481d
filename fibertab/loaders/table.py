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
from pathlib import Path
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import ANGLE_AXES, FOLD_PARTNERS, HEIGHT_AXIS, Axis, locate
from fibertab.errors import CorruptFileError, ParameterError, TableFileError
from fibertab.loaders.interpolate import LOOKUP_BLOCK, _as_pairs, _interpolate, multilinear
from fibertab.loaders.sampling import Sampling
from fibertab.frame import angles, tbn_from_tangent_normal, to_fibre_frame
from fibertab.topology import effective_height

CHANNELS = ("diffuse", "specular")
#: refuse to load tables with more cells than this (unfolded), before reading any pixel: two
#: float32 channels of 2**28 cells take 2 GiB. ``load(..., max_cells=...)`` raises or lowers it.
MAX_LOAD_CELLS = 1 << 28
#: a 4-D table accepts a lookup's H within this of its fixed height (the 32-bit header mirror is)
FIXED_HEIGHT_ATOL = 1e-6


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


def unfold(data: NDArray, axes: list[Axis]) -> tuple[NDArray, list[Axis]]:
    """Undo the symmetry folding (MODEL.md §8.1) of canonical-order data ``[..., channel]``."""
    axes = list(axes)
    names = [a.name for a in axes]
    for name, partner in FOLD_PARTNERS.items():
        i = names.index(name)
        if not axes[i].folded:
            continue
        j = names.index(partner)
        if not axes[j].symmetric:
            raise CorruptFileError(f"a table folded in {name} needs {partner} samples symmetric about 0")
        mirrored = np.flip(np.flip(data, axis=i), axis=j)
        data = np.concatenate([mirrored, data], axis=i)
        axes[i] = _mirror(axes[i])
    return data, axes




class TableBase(Sampling):
    """What every table kind offers, whatever it stores (dense :class:`Table`, factored
    :class:`~fibertab.loaders.factored.FactoredTable`): the description, the height rules,
    ``eval``/``eval_world``/``shade*``, and (from :class:`~fibertab.loaders.sampling.Sampling`)
    ``sample``/``pdf``. A kind provides ``meta``, ``axes``, ``eval_angles``, ``lookup``,
    ``albedo``, ``energy_conserving`` and the samplers' data."""

    meta: dict[str, Any]
    axes: list[Axis]
    path: Path | None
    #: "dense" or "factored" (docs/FORMAT.md §13); callers need not look at it
    kind = "dense"

    def __repr__(self) -> str:
        shape = "x".join(str(a.count) for a in self.axes)
        where = f" from '{self.path}'" if self.path is not None else ""
        label = "Table" if self.kind == "dense" else f"{self.kind} Table"
        return f"<fibertab {label} {self.model} ({self.quantity}) {shape}{where}>"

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
        return any(a.name == HEIGHT_AXIS for a in self.axes)

    @property
    def axis_names(self) -> list[str]:
        return [a.name for a in self.axes]

    @property
    def shape(self) -> tuple[int, ...]:
        """Samples per axis, canonical order (unfolded)."""
        return tuple(a.count for a in self.axes)

    def axis(self, name: str) -> Axis:
        return self.axes[self.axis_names.index(name)]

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

    # --- shading, albedo and sampling (docs/FORMAT.md §12, fibertab.loaders.shading) ------------------

    def intensities(self, light: Any, view: Any, H: ArrayLike | None = None, *,
                    topology: ArrayLike | None = None) -> NDArray[np.float64]:
        """(I_d, I_s) = f·(N·L) per channel, ``[..., 2]``: the stored values of an intensity table,
        the stored BRDF times N·L of a brdf table (directions as in :meth:`eval`)."""
        out = self.eval(light, view, H, topology=topology)
        if self.quantity == "brdf":
            (tl, pl), _ = _as_angles(light)
            out = out * np.maximum(np.cos(tl) * np.cos(pl), 0.0)[..., None]
        return out

    def shade(self, light: Any, view: Any, kd: ArrayLike = 0.5, ks: ArrayLike = 0.5, H: ArrayLike | None = None,
              *, topology: ArrayLike | None = None) -> NDArray[np.float64]:
        """f_r·(N·L) = k_d/π · I_d + k_s · I_s, the reflected radiance per unit irradiance of a
        distant light (the one shading convention, docs/FORMAT.md §12).

        ``kd``, ``ks`` (albedo of the fibres' Lambertian surface, specular colour) broadcast
        against ``[..., 1]``: colours ``[C]`` give ``[..., C]``, a number ``[..., 1]``.
        """
        from fibertab.loaders.shading import shade

        ds = self.intensities(light, view, H, topology=topology)
        return shade(ds[..., :1], ds[..., 1:], np.asarray(kd, dtype=np.float64), np.asarray(ks, dtype=np.float64))

    def shade_world(self, light: ArrayLike, view: ArrayLike, tangent: ArrayLike, normal: ArrayLike,
                    kd: ArrayLike = 0.5, ks: ArrayLike = 0.5, H: ArrayLike | None = None, *,
                    topology: ArrayLike | None = None) -> NDArray[np.float64]:
        """:meth:`shade` for world-space directions (the frame as in :meth:`eval_world`)."""
        tbn = tbn_from_tangent_normal(tangent, normal)
        return self.shade(to_fibre_frame(light, tbn), to_fibre_frame(view, tbn), kd, ks, H, topology=topology)

    def max_albedo(self) -> dict[str, dict[str, float]]:
        """The largest directional albedo of each channel in each transport mode."""
        return {mode: {c: float(self.albedo(mode)[..., k].max()) for k, c in enumerate(CHANNELS)}
                for mode in ("radiance", "importance")}

    @property
    def energy_scale(self) -> tuple[float, float]:
        """The smallest factors :meth:`energy_conserving` applied to (diffuse, specular); (1, 1) if none."""
        s = self.meta.get("energy_scale", {})
        return float(s.get("diffuse", 1.0)), float(s.get("specular", 1.0))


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



def _as_angles(w: Any) -> tuple[tuple[NDArray, NDArray], NDArray[np.bool_]]:
    if isinstance(w, tuple) and len(w) == 2:
        t, p = (np.asarray(x, dtype=np.float64) for x in w)
        return (t, p), np.zeros(np.broadcast_shapes(t.shape, p.shape), dtype=bool)
    arr = np.asarray(w, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ParameterError("directions are unit vectors [..., 3] in (T, B, N) or (theta, phi) pairs")
    return angles(arr), ~(arr[..., 2] > 0.0)


def from_tabulated(tab: Any) -> TableBase:
    """A :class:`Table` straight from a :class:`~fibertab.tabulate.Tabulated` (no file), or a
    :class:`~fibertab.loaders.factored.FactoredTable` from a factored one."""
    if getattr(tab.spec, "kind", "dense") == "factored":
        from fibertab.loaders.factored import from_factored

        return from_factored(tab)
    from fibertab._version import __version__
    from fibertab.io.schema import build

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


DTYPES = {"float32": np.float32, "float16": np.float16}  # of schema.PIXEL_TYPES


def load(path: str | os.PathLike[str], *, max_cells: int = MAX_LOAD_CELLS, conserve_energy: bool = False) -> TableBase:
    """Read a fibertab table file: a dense :class:`Table` or a
    :class:`~fibertab.loaders.factored.FactoredTable` (docs/FORMAT.md §13), with the same API.

    ``conserve_energy`` returns :meth:`Table.energy_conserving` of the table: the lobes scaled
    down where an albedo exceeds 1, so that k_d + k_s ≤ 1 conserves energy (docs/FORMAT.md §12);
    by default the values are the file's (the poster's unnormalised lobe).

    Foreign or damaged files raise a clear :class:`~fibertab.errors.TableFileError`: not an EXR,
    an EXR without fibertab's schema (:class:`~fibertab.errors.ForeignFileError`), another
    format version (:class:`~fibertab.errors.FormatVersionError`), and a header or pixels that
    are damaged or inconsistent (:class:`~fibertab.errors.CorruptFileError`). The header is
    checked before any pixel is read: a table larger than ``max_cells`` (unfolded) or than half
    the machine's memory is refused before memory is allocated for it.
    """
    from fibertab.io.exrio import read_header, read_table

    doc = read_header(path)
    axes = doc["_axes"]
    factored = doc.get("kind") == "factored"
    if factored:
        from fibertab.io.factored_schema import factored_cells

        cells = factored_cells(axes)
        need = cells * 4  # one float32 per stored value
    else:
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
    want = DTYPES.get(str(tf.meta.get("pixel_type")))
    for name, img in tf.channels.items():
        if img.dtype not in (np.float32, np.float16):
            raise CorruptFileError(f"'{path}': channel {name} holds {img.dtype} pixels; tables hold float32 or float16")
        if want is not None and img.dtype != want:
            raise CorruptFileError(f"'{path}': channel {name} holds {img.dtype} pixels, but the header says "
                                   f"{tf.meta['pixel_type']}")
        if not np.isfinite(img).all():
            bad = int(np.size(img) - np.count_nonzero(np.isfinite(img)))
            raise CorruptFileError(f"'{path}': channel {name} holds {bad} non-finite values (NaN or infinity)")
    if factored:
        from fibertab.loaders.factored import assemble_factored

        table: TableBase = assemble_factored(tf.meta, tf.axes, tf.channels["factors"], tf.path)
    else:
        table = _assemble(tf.meta, tf.axes, tf.channels, tf.path)
    return table.energy_conserving() if conserve_energy else table


__all__ = ["Table", "TableBase", "load", "from_tabulated", "multilinear", "locate", "storage_to_canonical", "unfold",
           "unfolded_cells", "ANGLE_AXES", "CHANNELS", "MAX_LOAD_CELLS"]
