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

from fibertab.axes import ANGLE_AXES, HEIGHT_AXIS, Axis, locate
from fibertab.errors import CorruptFileError, ParameterError, TableFileError
from fibertab.frame import angles, direction, tbn_from_tangent_normal, to_fibre_frame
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


@dataclass(eq=False)  # compared and hashed by identity (the plugin keys its uploads by table)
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
        self._samplers: dict[str, Any] = {}
        self._albedo: dict[str, NDArray] = {}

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

    def albedo(self, mode: str = "radiance") -> NDArray[np.float64]:
        """Directional albedo per channel with k_d = k_s = 1 at every node of the fixed direction,
        ``(n_θ, n_φ[, n_H], 2)``: in ``radiance`` transport a(V) = ∫ f_r (N·L) dω_L (the camera
        side), in ``importance`` transport a(L) = ∫ f_r (N·V) dω_V (the adjoint). Exact for the
        table's interpolant; computed once per mode."""
        from fibertab.loaders.shading import albedo, check_mode

        if check_mode(mode) not in self._albedo:
            self._albedo[mode] = albedo(self, mode)
        return self._albedo[mode]

    def max_albedo(self) -> dict[str, dict[str, float]]:
        """The largest directional albedo of each channel in each transport mode."""
        return {mode: {c: float(self.albedo(mode)[..., k].max()) for k, c in enumerate(CHANNELS)}
                for mode in ("radiance", "importance")}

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

    @property
    def energy_scale(self) -> tuple[float, float]:
        """The smallest factors :meth:`energy_conserving` applied to (diffuse, specular); (1, 1) if none."""
        s = self.meta.get("energy_scale", {})
        return float(s.get("diffuse", 1.0)), float(s.get("specular", 1.0))

    def sampler(self, mode: str = "radiance") -> Any:
        """The :class:`~fibertab.loaders.shading.LobeSampler` of the specular lobe for ``mode``, built on
        first use from the table's data."""
        from fibertab.loaders.shading import LobeSampler, check_mode

        if check_mode(mode) not in self._samplers:
            self._samplers[mode] = LobeSampler(self, mode)
        return self._samplers[mode]

    def scalar_sampler(self, mode: str = "radiance") -> Any:
        """The :class:`~fibertab.loaders.shading.ScalarSampler` of :meth:`sampler` (one point at a time)."""
        from fibertab.loaders.shading import ScalarSampler, raw_albedo

        key = "scalar_" + mode
        if key not in self._samplers:
            raw_key = "raw_" + mode
            if raw_key not in self._albedo:
                self._albedo[raw_key] = raw_albedo(self, mode)
            self._samplers[key] = ScalarSampler(self.sampler(mode), self._albedo[raw_key])
        return self._samplers[key]

    def _fixed_one(self, out: Sequence[float], H: float | None) -> list[float]:
        t = math.asin(min(max(out[0], -1.0), 1.0))
        p = math.atan2(out[1], out[2])
        return [t, p] if not self.has_height else [t, p, float(H if H is not None else 0.0)]

    def pdf_one(self, out: Sequence[float], other: Sequence[float], kd: float, ks: float, H: float | None,
                mode: str = "radiance", strategy: str = "mis") -> float:
        """:meth:`pdf` for one pair of fibre-frame directions given as floats (k_d, k_s the mean
        of the colours; H the effective height): the same value, in plain Python."""
        if not (out[2] > 0.0 and other[2] > 0.0):
            return 0.0
        cos = other[2] / math.pi
        if strategy == "cosine":
            return cos
        ss = self.scalar_sampler(mode)
        corners = ss.corners(self._fixed_one(out, H))
        alpha = ss.alpha(corners, kd, ks)
        return alpha * ss.pdf(corners, other) + (1.0 - alpha) * cos if alpha > 0.0 else cos

    def draw_one(self, out: Sequence[float], u: Sequence[float], kd: float, ks: float, H: float | None,
                 mode: str = "radiance", strategy: str = "mis") -> tuple[tuple[float, float, float], bool]:
        """:meth:`sample`'s direction for one point (floats), and whether the lobe drew it."""
        from fibertab.loaders.shading import cosine_hemisphere1

        if strategy != "cosine":
            ss = self.scalar_sampler(mode)
            corners = ss.corners(self._fixed_one(out, H))
            alpha = ss.alpha(corners, kd, ks)
            if u[0] < alpha:
                w = ss.sample(corners, u[0] / alpha, u[1], u[2])
                if w is not None:
                    return w, True
        return cosine_hemisphere1(u[1], u[2]), False

    def _fixed(self, out: Any, H: ArrayLike | None, topology: ArrayLike | None, shape: tuple[int, ...]) -> list:
        t, p = angles(np.broadcast_to(np.asarray(out, dtype=np.float64), shape + (3,)))
        coords = [t.ravel(), p.ravel()]
        h = self._heights(H, topology)
        if h is not None:
            coords.append(np.broadcast_to(h, shape).ravel())
        return coords

    def _alpha(self, coords: list, kd: NDArray, ks: NDArray, mode: str, strategy: str = "mis") -> NDArray[np.float64]:
        from fibertab.loaders.shading import INV_PI, check_strategy, mixture_fraction, raw_albedo

        if check_strategy(strategy) == "cosine":
            return np.zeros(coords[0].size)

        key = "raw_" + mode
        if key not in self._albedo:
            self._albedo[key] = raw_albedo(self, mode)
        outer = self.sampler(mode).outer_samples
        a = multilinear(self._albedo[key], outer, coords)
        return mixture_fraction(kd, ks, a[:, 0] * INV_PI, a[:, 1])

    def _value(self, out: NDArray, other: NDArray, kd: Any, ks: Any, H: Any, topology: Any, mode: str) -> NDArray:
        if mode == "radiance":
            return self.shade(other, out, kd, ks, H, topology=topology)
        # importance transport: f(L = out, V = other)·(N·V)
        v = self.shade(out, other, kd, ks, H, topology=topology)
        cos_l = self.clamped_cos_light(out) if self.quantity == "intensity" else out[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(out[..., 2] > 0, other[..., 2] / np.where(out[..., 2] > 0, cos_l, 1.0), 0.0)
        return v * ratio[..., None]

    def clamped_cos_light(self, light: ArrayLike) -> NDArray[np.float64]:
        """N·L at the light's angles clamped to the table's outermost samples, at least the true
        N·L: dividing an intensity by it gives the BRDF, constant (not growing like 1/N·L) where the
        lookup clamps near the horizon, which keeps the adjoint's albedo that of the samples."""
        w = np.asarray(light, dtype=np.float64)
        t, p = angles(w)
        st, sp = self.axes[0].samples, self.axes[1].samples
        c = np.cos(np.clip(t, st[0], st[-1])) * np.cos(np.clip(p, sp[0], sp[-1]))
        return np.maximum(c, w[..., 2])

    @staticmethod
    def _colours(kd: ArrayLike, ks: ArrayLike, shape: tuple[int, ...]) -> tuple[NDArray, NDArray]:
        # colours' last axis is the colour channel; a number is one channel
        kd = np.asarray(kd, dtype=np.float64)
        ks = np.asarray(ks, dtype=np.float64)
        kd, ks = (x[None] if x.ndim == 0 else x for x in (kd, ks))
        c = max(kd.shape[-1], ks.shape[-1])
        return np.broadcast_to(kd, shape + (c,)), np.broadcast_to(ks, shape + (c,))

    def pdf(self, out: ArrayLike, other: ArrayLike, kd: ArrayLike = 0.5, ks: ArrayLike = 0.5,
            H: ArrayLike | None = None, *, topology: ArrayLike | None = None, mode: str = "radiance",
            strategy: str = "mis") -> NDArray:
        """The solid-angle density [sr⁻¹] with which :meth:`sample` draws ``other`` given ``out``
        (fibre-frame unit vectors ``[..., 3]``): α·p_lobe + (1 − α)·(N·ω)/π (α = 0 with
        ``strategy="cosine"``)."""
        from fibertab.loaders.shading import cosine_pdf

        out = np.asarray(out, dtype=np.float64)
        other = np.asarray(other, dtype=np.float64)
        shape = np.broadcast_shapes(out.shape, other.shape)[:-1]
        n = math.prod(shape)
        coords = self._fixed(out, H, topology, shape)
        kd_, ks_ = self._colours(kd, ks, shape)
        alpha = self._alpha(coords, kd_.reshape(n, -1), ks_.reshape(n, -1), mode, strategy)
        w = np.broadcast_to(other, shape + (3,)).reshape(-1, 3)
        t, p = angles(w)
        lobe = self.sampler(mode).pdf(coords, t, p)
        pdf = alpha * lobe + (1.0 - alpha) * cosine_pdf(w)
        up = (w[:, 2] > 0) & (np.broadcast_to(out, shape + (3,)).reshape(-1, 3)[:, 2] > 0)
        return np.where(up, pdf, 0.0).reshape(shape)

    def _draw(self, out: ArrayLike, u: ArrayLike, kd: ArrayLike, ks: ArrayLike, H: ArrayLike | None,
              topology: ArrayLike | None, mode: str, strategy: str = "mis") -> tuple[NDArray, NDArray[np.bool_]]:
        """The drawn directions (flat ``[n, 3]``) and whether each came from the lobe sampler."""
        from fibertab.loaders.shading import square_to_cosine_hemisphere

        out = np.asarray(out, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        if u.shape[-1:] != (3,):
            raise ParameterError("sample() takes uniform numbers u[..., 3]")
        shape = np.broadcast_shapes(out.shape[:-1], u.shape[:-1])
        n = math.prod(shape)
        coords = self._fixed(out, H, topology, shape)
        kd_, ks_ = self._colours(kd, ks, shape)
        alpha = self._alpha(coords, kd_.reshape(n, -1), ks_.reshape(n, -1), mode, strategy)
        uu = np.broadcast_to(u, shape + (3,)).reshape(-1, 3)
        lobe = uu[:, 0] < alpha
        u0 = np.where(lobe, uu[:, 0] / np.where(alpha > 0, alpha, 1.0), 0.0)
        t, p, ok = self.sampler(mode).sample(coords, u0, uu[:, 1], uu[:, 2])
        used = lobe & ok
        return np.where(used[:, None], direction(t, p), square_to_cosine_hemisphere(uu[:, 1], uu[:, 2])), used

    def sample(self, out: ArrayLike, u: ArrayLike, kd: ArrayLike = 0.5, ks: ArrayLike = 0.5,
               H: ArrayLike | None = None, *, topology: ArrayLike | None = None,
               mode: str = "radiance", strategy: str = "mis") -> tuple[NDArray, NDArray, NDArray]:
        """Importance-sample the other direction for ``out`` (fibre-frame unit vectors ``[..., 3]``:
        V in ``radiance`` transport, which draws L; L in ``importance`` transport, which draws V)
        from uniform numbers ``u[..., 3]``.

        One-sample MIS of the specular lobe (:class:`~fibertab.loaders.shading.LobeSampler`) and cosine
        sampling, chosen with probability α = k_s·a_s / (k_d·a_d + k_s·a_s) from the channels'
        albedos (``strategy="cosine"``: cosine sampling only, the strategy before tables had a
        sampler). Returns ``(direction [..., 3], pdf [...], weight [..., C])`` with
        weight = f_r·(N·ω_drawn) / pdf (0 where nothing can be drawn: ``out`` below the surface).
        """
        out = np.asarray(out, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        shape = np.broadcast_shapes(out.shape[:-1], u.shape[:-1])
        w, _ = self._draw(out, u, kd, ks, H, topology, mode, strategy)
        w = w.reshape(shape + (3,))
        o = np.broadcast_to(out, shape + (3,))
        kd_, ks_ = self._colours(kd, ks, shape)
        pdf = self.pdf(o, w, kd_, ks_, H, topology=topology, mode=mode, strategy=strategy)
        value = self._value(o, w, kd_, ks_, H, topology, mode)
        with np.errstate(divide="ignore", invalid="ignore"):
            weight = np.where((pdf > 0)[..., None], value / np.where(pdf > 0, pdf, 1.0)[..., None], 0.0)
        return w, pdf, weight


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


PIXEL_TYPES = {"float32": np.float32, "float16": np.float16}


def load(path: str | os.PathLike[str], *, max_cells: int = MAX_LOAD_CELLS, conserve_energy: bool = False) -> Table:
    """Read a fibertab table file.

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
    from fibertab.io.exrio import check_chunks, inspect

    head = inspect(path, chunks=False)
    doc, axes = head.doc, head.doc.pop("_axes")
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
    check_chunks(path, head.layout)  # every chunk in the file (R49), before the table is allocated
    for name in CHANNELS:
        kind = head.types[name]
        if kind not in PIXEL_TYPES:
            raise CorruptFileError(f"'{path}': channel {name} holds {kind} pixels; tables hold float32 or float16")
        if kind != doc["pixel_type"]:
            raise CorruptFileError(f"'{path}': channel {name} holds {kind} pixels, but the header says "
                                   f"{doc['pixel_type']}")
    data, full_axes = _read_cells(path, head, axes)
    table = Table(doc, full_axes, data, Path(path))
    return table.energy_conserving() if conserve_energy else table


def _read_cells(path: str | os.PathLike[str], head: Any, axes: list[Axis]) -> tuple[NDArray, list[Axis]]:
    """The table's cells, unfolded, in canonical order ``[..., 2]``, read a block of rows at a
    time straight into place: the peak memory is the table itself plus one block (FORMAT.md
    R48), not the several copies that reading whole channel images and then stacking,
    transposing and unfolding them would take."""
    from fibertab.io.exrio import read_rows

    n = {a.name: a.count for a in axes}
    fold = {a.name: a.folded for a in axes}
    five = HEIGHT_AXIS in n
    full = [a.count * (2 if a.folded else 1) for a in axes]
    data = np.empty(full + [2], dtype=np.float32)
    ot = n["theta_l"] if fold["theta_l"] else 0  # where the stored (positive) half starts
    op = n["phi_l"] if fold["phi_l"] else 0
    ntl, ntv, npl, npe = n["theta_l"], n["theta_v"], n["phi_l"], n["phi_e"]
    bad = {c: 0 for c in CHANNELS}
    for y0, block in read_rows(path, head, round_to=ntv):
        g0 = y0 // ntv  # row group g = i_H * n_theta_l + i_theta_l, each n_theta_v rows
        groups = block["diffuse"].shape[0] // ntv
        for ch, name in enumerate(CHANNELS):
            img = block[name]
            bad[name] += int(img.size - np.count_nonzero(np.isfinite(img)))
            tiles = img.reshape(groups, ntv, npl, npe)
            g = 0
            while g < groups:
                iH, it = divmod(g0 + g, ntl)
                k = min(groups - g, ntl - it)  # the groups left at this height
                part = tiles[g:g + k].transpose(0, 2, 1, 3)  # (theta_l, phi_l, theta_v, phi_e)
                if five:
                    data[ot + it:ot + it + k, op:, :, :, iH, ch] = part
                else:
                    data[ot + it:ot + it + k, op:, :, :, ch] = part
                g += k
    for name in CHANNELS:
        if bad[name]:
            raise CorruptFileError(f"'{path}': channel {name} holds {bad[name]} non-finite values (NaN or infinity)")
    # unfold in place (FORMAT.md §8), a theta_l slice at a time, so no temporary holds half a table:
    # phi_l first (with phi_e mirrored), then theta_l (with theta_v mirrored), as unfold() does
    if fold["phi_l"]:
        for i in range(ot, data.shape[0]):
            data[i, :op] = data[i, op:, :, ::-1][::-1]
    if fold["theta_l"]:
        for i in range(ot):
            data[ot - 1 - i] = data[ot + i][:, ::-1]
    full_axes = [_mirror(a) if a.folded else a for a in axes]
    return data, full_axes


__all__ = ["Table", "load", "from_tabulated", "multilinear", "locate", "storage_to_canonical", "unfold",
           "unfolded_cells", "ANGLE_AXES", "CHANNELS", "MAX_LOAD_CELLS"]
