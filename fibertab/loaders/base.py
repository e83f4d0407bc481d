"""What every kind of table in memory offers (:class:`TableBase`): its description, the height
rules of docs/FORMAT.md §9, ``eval``/``eval_world``/``shade*`` and, from
:class:`~fibertab.loaders.sampling.Sampling`, importance sampling. The kinds are the dense
:class:`~fibertab.loaders.dense.Table` and the factored
:class:`~fibertab.loaders.factored.FactoredTable`; :mod:`fibertab.loaders.table` loads either."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import HEIGHT_AXIS, Axis
from fibertab.errors import ParameterError
from fibertab.frame import angles, tbn_from_tangent_normal, to_fibre_frame
from fibertab.loaders.sampling import Sampling
from fibertab.topology import effective_height

CHANNELS = ("diffuse", "specular")
#: a 4-D table accepts a lookup's H within this of its fixed height (the 32-bit header mirror is)
FIXED_HEIGHT_ATOL = 1e-6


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


def _as_angles(w: Any) -> tuple[tuple[NDArray, NDArray], NDArray[np.bool_]]:
    if isinstance(w, tuple) and len(w) == 2:
        t, p = (np.asarray(x, dtype=np.float64) for x in w)
        return (t, p), np.zeros(np.broadcast_shapes(t.shape, p.shape), dtype=bool)
    arr = np.asarray(w, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ParameterError("directions are unit vectors [..., 3] in (T, B, N) or (theta, phi) pairs")
    return angles(arr), ~(arr[..., 2] > 0.0)
