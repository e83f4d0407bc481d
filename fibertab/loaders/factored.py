"""Factored tables in memory (docs/FORMAT.md §13): the same API as the dense
:class:`~fibertab.loaders.table.Table`, from the θ-free factors D and Ĝ.

>>> table = fibertab.load("silk-factored.exr")                             # doctest: +SKIP
>>> table.eval(L, V, H=0.8)            # (I_d, I_s) = (ρ_L^a D, c^n ρ_L^b Ĝ/√(1 + κ r)), [..., 2]

A lookup interpolates D(φ_L, φ_E[, H]) and Ĝ(φ_L, φ_E[, H], r) multilinearly in the axes' sample
indices u, which each axis' sampling gives in closed form (:func:`fibertab.axes.index_coordinate`),
and multiplies the analytic factors in (docs/FORMAT.md §13.4). Albedo, energy bounding and
importance sampling work on a dense grid of (θ_L, φ_L, θ_V, φ_E[, H]) filled from the factors
(:meth:`FactoredTable.sampling_table`, the dense default's angle axes and the table's heights), with
exactly the machinery of dense tables, so they are as good as a dense default table's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import HEIGHT_AXIS, R_AXIS, THETA_INSET, Axis, index_coordinate, warp
from fibertab.errors import ParameterError
from fibertab.loaders.base import CHANNELS, TableBase
from fibertab.loaders.dense import Table
from fibertab.loaders.interpolate import LOOKUP_BLOCK, multilinear

HALF_PI = 0.5 * math.pi
#: a brdf lookup divides by cos θ_L' cos φ_L', θ_L' clamped to |θ_L'| ≤ π/2 − this (docs/FORMAT.md §13.4)
BRDF_THETA_EDGE = 0.5 * math.pi - THETA_INSET


def storage_to_canonical_factors(image: NDArray, axes: list[Axis]) -> NDArray:
    """The factors' image (rows (H, φ_L) × columns (plane, φ_E)) as an array
    (n_φL, n_φE[, n_H], n_planes) (a view)."""
    n = {a.name: a.count for a in axes}
    planes = 1 + n[R_AXIS]
    if HEIGHT_AXIS in n:
        return image.reshape(n[HEIGHT_AXIS], n["phi_l"], planes, n["phi_e"]).transpose(1, 3, 0, 2)
    return image.reshape(n["phi_l"], planes, n["phi_e"]).transpose(0, 2, 1)


@dataclass(eq=False, repr=False)  # compared by identity, like the dense Table; TableBase's repr
class FactoredTable(TableBase):
    """A factored table in memory.

    ``values`` has the shape ``(n_φL, n_φE[, n_H], n_planes)``: plane 0 is D, plane 1 + j is
    Ĝ at the r axis' sample j; ``axes`` are the factors' axes (φ_L, φ_E[, H], r).
    ``energy`` holds the energy bound's scales (see :meth:`energy_conserving`), or None.
    """

    meta: dict[str, Any]
    axes: list[Axis]
    values: NDArray[np.float32]
    path: Path | None = None
    energy: tuple[list[NDArray], NDArray, list[NDArray], NDArray] | None = field(default=None, repr=False)
    kind = "factored"
    #: the dense grid of :meth:`sampling_table`: (θ_L, φ_L, θ_V, φ_E) counts, or None for the dense
    #: default's axes of the model (set before first use to trade sampling quality for memory)
    sampling_grid: tuple[int, int, int, int] | None = None

    def __post_init__(self) -> None:
        fac = self.meta["factors"]
        self.power_d = float(fac["diffuse"]["cos_theta_l_power"])
        self.power_s = float(fac["specular"]["cos_theta_l_power"])
        self.exponent = float(fac["specular"]["exponent"])
        self.kappa = float(fac["specular"]["kappa"])
        self._flat = np.ascontiguousarray(self.values, dtype=np.float32).reshape(-1)
        self._angle_axes = [a for a in self.axes if a.name != R_AXIS]
        self._r_axis = self.axes[-1]
        self._samplers: dict[str, Any] = {}
        self._albedo: dict[str, NDArray] = {}
        self._proxy: Table | None = None
        self._scalar: tuple[Any, ...] | None = None

    # --- what is stored ------------------------------------------------------------------

    @property
    def D(self) -> NDArray[np.float32]:
        """The diffuse factor, ``(n_φL, n_φE[, n_H])``."""
        return self.values[..., 0]

    @property
    def G_hat(self) -> NDArray[np.float32]:
        """Ĝ = G·√(1 + κ r) at the r samples, ``(n_φL, n_φE[, n_H], n_r)``."""
        return self.values[..., 1:]

    @property
    def r_axis(self) -> Axis:
        return self._r_axis

    @property
    def nbytes(self) -> int:
        return int(self.values.nbytes)

    @property
    def peaks(self) -> NDArray[np.float64]:
        """The largest value of each channel, (diffuse, specular): of an intensity table the largest
        D and the largest Ĝ at r = 0 (the specular's supremum, on the cone θ_V = −θ_L towards grazing
        θ); of a brdf table, which grows towards the poles, the largest on :meth:`sampling_table`
        (its θ samples at cell centres, as a dense brdf table's)."""
        if self.quantity == "brdf":
            return self.sampling_table().peaks
        return np.array([float(self.values[..., 0].max()), float(self.values[..., 1].max())])

    # --- lookups -------------------------------------------------------------------------

    def _factors(self, us: list[NDArray[np.float64]], u_r: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """(D, Ĝ) interpolated at sample indices ``us`` (φ_L, φ_E[, H]) and ``u_r``."""
        dims = self.values.shape
        strides = np.cumprod((1,) + dims[:0:-1])[::-1]
        n = u_r.size
        offset = [np.zeros(n, dtype=np.intp)]
        weight = [np.ones(n)]
        for u, size, stride in zip(us, dims, strides):
            i = np.minimum(np.floor(u), size - 2).astype(np.intp)
            t = u - i
            base = i * int(stride)
            offset = [o + base for o in offset]
            offset = offset + [o + int(stride) for o in offset]
            weight = [w * (1.0 - t) for w in weight] + [w * t for w in weight]
        n_r = dims[-1] - 1
        j = np.minimum(np.floor(u_r), n_r - 2).astype(np.intp) if n_r > 1 else np.zeros(n, dtype=np.intp)
        tr = u_r - j
        flat = self._flat
        d = np.zeros(n)
        g = np.zeros(n)
        for o, w in zip(offset, weight):
            d += w * flat[o]
            if n_r > 1:
                g += w * ((1.0 - tr) * flat[o + 1 + j] + tr * flat[o + 2 + j])
            else:
                g += w * flat[o + 1]
        return d, g

    def _evaluate(self, tl: NDArray, pl: NDArray, tv: NDArray, pe: NDArray, h: NDArray | None) -> NDArray:
        coords = [pl, pe] + ([] if h is None else [h])
        bad = np.zeros(tl.size, dtype=bool)
        for x in (tl, tv, *coords):
            bad |= np.isnan(x)
        if bad.any():
            tl, tv, *coords = (np.where(bad, 0.0, x) for x in (tl, tv, *coords))
        us = [index_coordinate(a, x) for a, x in zip(self._angle_axes, coords)]
        rho_l = np.maximum(np.cos(tl), 0.0)
        rho_v = np.maximum(np.cos(tv), 0.0)
        c = np.cos(tl + tv)
        lit = c > 0.0
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            r = np.where(lit, 2.0 * rho_l * rho_v / np.where(lit, c, 1.0), 0.0)
            r = np.where(np.isfinite(r), r, self._r_axis.samples[-1])
            d, g_hat = self._factors(us, index_coordinate(self._r_axis, r))
            i_d = rho_l ** self.power_d * d if self.power_d != 1.0 else rho_l * d
            cn = np.where(lit, np.exp(self.exponent * np.log(np.where(lit, c, 1.0))), 0.0)
            i_s = cn * (rho_l ** self.power_s if self.power_s else 1.0) * g_hat / np.sqrt(1.0 + self.kappa * r)
        out = np.stack([i_d, i_s], axis=-1)
        if self.energy is not None:
            rad_axes, s_rad, imp_axes, s_imp = self.energy
            hh = [] if h is None else [h]
            out = out * np.minimum(multilinear(s_rad, rad_axes, [tv, pe] + hh),
                                   multilinear(s_imp, imp_axes, [tl, pl] + hh))
        if self.quantity == "brdf":
            pa = self.axis("phi_l").samples
            n_dot_l = (np.cos(np.clip(tl, -BRDF_THETA_EDGE, BRDF_THETA_EDGE))
                       * np.cos(np.clip(pl, pa[0], pa[-1])))
            out = out / n_dot_l[:, None]
        if bad.any():
            out[bad] = np.nan
        return out

    def eval_angles(self, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_e: ArrayLike,
                    H: ArrayLike | None = None, *, topology: ArrayLike | None = None) -> NDArray[np.float64]:
        """Interpolated (diffuse, specular) at fibre-frame angles, shape ``(..., 2)`` (as the dense
        :meth:`Table.eval_angles <fibertab.loaders.table.Table.eval_angles>`)."""
        h = self._heights(H, topology)
        args = [np.asarray(c, dtype=np.float64) for c in (theta_l, phi_l, theta_v, phi_e)]
        if h is not None:
            args.append(np.asarray(h, dtype=np.float64))
        shape = np.broadcast_shapes(*(c.shape for c in args))
        flat = [np.broadcast_to(c, shape).ravel() for c in args]
        n = flat[0].size
        out = np.empty((n, 2))
        for s in range(0, n, LOOKUP_BLOCK):
            part = [f[s:s + LOOKUP_BLOCK] for f in flat]
            out[s:s + LOOKUP_BLOCK] = self._evaluate(part[0], part[1], part[2], part[3],
                                                     part[4] if h is not None else None)
        return out.reshape(shape + (2,))

    def lookup(self, *x: float) -> tuple[float, float]:
        """(diffuse, specular) at one point given as floats (θ_L, φ_L, θ_V, φ_E[, H])."""
        want = 5 if self.has_height else 4
        if len(x) != want:
            raise ParameterError(f"this table has {want} coordinates; got {len(x)}")
        if self.has_height:
            tl, pl, tv, pe, h = x
            H = np.array([h])
        else:
            tl, pl, tv, pe = x
            H = None
        v = self._evaluate(np.array([tl]), np.array([pl]), np.array([tv]), np.array([pe]), H)[0]
        return float(v[0]), float(v[1])

    # --- albedo, energy and sampling on a dense grid filled from the factors ----------------

    def sampling_table(self) -> Table:
        """The dense :class:`Table` of this table's values on the dense default's angle axes of
        its model (or :attr:`sampling_grid`) and its own heights, built once: what
        :meth:`albedo`, :meth:`energy_conserving` and the samplers work on. Its values at its
        samples are exactly this table's lookups there."""
        if self._proxy is None:
            self._proxy = self._build_proxy()
        return self._proxy

    def _build_proxy(self) -> Table:
        from fibertab.io.schema import build
        from fibertab.tabulate.spec import TableSpec, make_spec

        from fibertab.axes import height_axis
        from fibertab.tabulate.spec import DEFAULT_HEIGHTS

        params = self.meta["model"]["parameters"]
        counts = {} if self.sampling_grid is None else dict(zip(("theta_l", "phi_l", "theta_v", "phi_e"),
                                                                self.sampling_grid))
        spec = make_spec(self.model, dict(params), quantity=self.quantity, height=self.fixed_height,
                         heights=2 if self.has_height else None, **counts)
        axes = list(spec.axes[:4])
        if self.sampling_grid is None:
            # φ at the table's own samples: there the grid holds the stored factors themselves, not
            # values interpolated in the last cell before the horizon (where D falls like cos φ_L,
            # and an albedo, which divides by N·L, would see the interpolation's relative error)
            axes[1], axes[3] = self.axis("phi_l"), self.axis("phi_e")
        if self.has_height:
            h = self.axis(HEIGHT_AXIS)
            axes.append(h if h.count <= DEFAULT_HEIGHTS else height_axis(DEFAULT_HEIGHTS))
        spec = TableSpec(spec.model, spec.params, tuple(axes), spec.quantity, spec.precision, spec.fixed_height)
        tl, pl, tv, pe = (a.samples for a in axes[:4])
        # the factors at the grid's (φ_L, φ_E[, H]): linear in u along each axis, separably
        vals = self.values.astype(np.float64)
        for k, (ax, x) in enumerate(zip(self._angle_axes, [pl, pe] + ([axes[4].samples] if self.has_height else []))):
            if ax.count == x.size and np.array_equal(ax.samples, x):
                continue  # the table's own samples: the stored values
            vals = np.moveaxis(np.tensordot(_hat_matrix(ax, x), vals, axes=([1], [k])), 0, k)
        d = vals[..., 0]
        g_hat = vals[..., 1:]
        n_r = g_hat.shape[-1]
        shape = (tl.size, pl.size, tv.size, pe.size) + ((axes[4].count,) if self.has_height else ())
        data = np.empty(shape + (2,), dtype=np.float32)
        n_dot_l = np.cos(np.clip(tl, -BRDF_THETA_EDGE, BRDF_THETA_EDGE))[:, None] * np.cos(pl)[None, :]
        for i, t_l in enumerate(tl):
            rho_l = max(math.cos(t_l), 0.0)
            for k, t_v in enumerate(tv):
                c = math.cos(t_l + t_v)
                data[i, :, k, ..., 0] = (rho_l ** self.power_d) * d
                if c <= 0.0:
                    data[i, :, k, ..., 1] = 0.0
                    continue
                r = 2.0 * rho_l * max(math.cos(t_v), 0.0) / c
                u = float(index_coordinate(self._r_axis, np.array([r]))[0])
                j = min(int(math.floor(u)), n_r - 2) if n_r > 1 else 0
                t = u - j
                g = g_hat[..., j] if n_r == 1 else (1.0 - t) * g_hat[..., j] + t * g_hat[..., j + 1]
                data[i, :, k, ..., 1] = (c ** self.exponent) * (rho_l ** self.power_s) * g / math.sqrt(1.0 + self.kappa * r)
        if self.quantity == "brdf":
            data /= n_dot_l.reshape(n_dot_l.shape[0], n_dot_l.shape[1], 1, 1, *((1,) * self.has_height), 1)
        if self.energy is not None:
            _, s_rad, _, s_imp = self.energy
            h = (slice(None),) * self.has_height
            data *= np.minimum(s_rad[(None, None) + (slice(None),) * 2 + h],
                               s_imp[(slice(None),) * 2 + (None, None) + h]).astype(np.float32)
        height, width = spec.image_shape
        meta = build(spec, str(self.meta.get("generator", {}).get("device", "")), "", spec.precision, width, height)
        return Table(meta, axes, np.ascontiguousarray(data), None)

    def albedo(self, mode: str = "radiance") -> NDArray[np.float64]:
        """Directional albedo per channel (k_d = k_s = 1) at every node of the fixed direction of
        :meth:`sampling_table`, ``(n_θ, n_φ[, n_H], 2)`` (as the dense table's)."""
        return self.sampling_table().albedo(mode)

    def energy_conserving(self) -> "FactoredTable":
        """This table with its energy bounded, as the dense :meth:`Table.energy_conserving
        <fibertab.loaders.table.Table.energy_conserving>`: each lookup (L, V, H) of each channel
        scaled by min(1, 1/a_radiance(V, H), 1/a_importance(L, H)), the albedos of
        :meth:`sampling_table` interpolated at V and L. The factors stay as stored."""
        grid = self.sampling_table()
        s = {}
        for mode in ("radiance", "importance"):
            a = grid.albedo(mode)
            s[mode] = np.where(a > 1.0, (1.0 - 1e-6) / np.maximum(a, 1.0), 1.0)
        if all(np.all(v == 1.0) for v in s.values()):
            return self
        h = [grid.axis(HEIGHT_AXIS).samples] if self.has_height else []
        energy = ([grid.axes[2].samples, grid.axes[3].samples] + h, s["radiance"],
                  [grid.axes[0].samples, grid.axes[1].samples] + h, s["importance"])
        meta = dict(self.meta)
        low = np.minimum(s["radiance"].reshape(-1, 2).min(axis=0), s["importance"].reshape(-1, 2).min(axis=0))
        meta["energy_scale"] = {c: float(low[k]) for k, c in enumerate(CHANNELS)}
        out = FactoredTable(meta, list(self.axes), self.values, self.path, energy)
        out.sampling_grid = self.sampling_grid
        return out

    def sampler(self, mode: str = "radiance") -> Any:
        return self.sampling_table().sampler(mode)

    def scalar_sampler(self, mode: str = "radiance") -> Any:
        return self.sampling_table().scalar_sampler(mode)

    def _alpha(self, coords: list, kd: NDArray, ks: NDArray, mode: str, strategy: str = "mis") -> NDArray[np.float64]:
        return self.sampling_table()._alpha(coords, kd, ks, mode, strategy)

    def clamped_cos_light(self, light: ArrayLike) -> NDArray[np.float64]:
        """N·L at the light's angles clamped as a brdf lookup clamps them (docs/FORMAT.md §13.4), at
        least the true N·L: dividing an intensity by it gives this table's brdf value."""
        from fibertab.frame import angles

        w = np.asarray(light, dtype=np.float64)
        t, p = angles(w)
        pa = self.axis("phi_l").samples
        c = np.cos(np.clip(t, -BRDF_THETA_EDGE, BRDF_THETA_EDGE)) * np.cos(np.clip(p, pa[0], pa[-1]))
        return np.maximum(c, w[..., 2])


def _hat_matrix(axis: Axis, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The weights of linear interpolation in sample index u, ``(len(x), n)``: row k picks the
    two samples around x_k (the lookup's own rule)."""
    u = index_coordinate(axis, np.asarray(x, dtype=np.float64))
    n = axis.count
    i = np.minimum(np.floor(u), n - 2).astype(np.intp)
    t = u - i
    m = np.zeros((u.size, n))
    m[np.arange(u.size), i] += 1.0 - t
    m[np.arange(u.size), i + 1] += t
    return m


def from_factored(tab: Any) -> FactoredTable:
    """A :class:`FactoredTable` straight from a :class:`~fibertab.tabulate.factored.FactoredTabulated`."""
    from fibertab._version import __version__
    from fibertab.io.factored_schema import build_factored

    meta = build_factored(tab.spec, tab.device, __version__)
    return assemble_factored(meta, list(tab.spec.axes), tab.image, None)


def assemble_factored(meta: dict[str, Any], axes: list[Axis], image: NDArray, path: Path | None) -> FactoredTable:
    values = storage_to_canonical_factors(np.asarray(image, dtype=np.float32), axes)
    return FactoredTable(meta, axes, np.ascontiguousarray(values), path)


__all__ = ["FactoredTable", "from_factored", "assemble_factored", "storage_to_canonical_factors", "warp"]
