"""The close-up level of detail: explicit fibres, shaded per sample by a 2-D ray cast (float64 NumPy).

This is the reference the viewer's shader (``shaders/closeup.glsl``) follows line by line. A
sample is a position ``x`` across the local tile of the profile (MODEL.md §4–§5: the low and the
high fibre of Hast's tile at height H, or one Poulin–Fournier cylinder on its floor), in units of
the fibre radius. The macro surface lies just above the top of the profile, at ``y0``; from (x, y0) the
viewing ray runs down along −û_V in the cross-section (MODEL.md §1.3: the cylinders are infinite
along T, so the 2-D ray test is exact), the first circle or floor it meets is the visible point,
and a shadow ray from there along û_L decides whether that point is lit. There the fibre normal is
n(φ) = cos φ N + sin φ B (the floor: N), and the sample's intensities are

    i_d = max(0, n·L) · lit,        i_s = S(n; L, V) · lit,

S the model's lobe (Phong R·V, Blinn n·h, times n·L with ``spec_cos``), exactly the integrands of
MODEL.md (3.1) and (3.6). Why the levels agree: x uniform over one period puts a visible point's
arc element dφ at weight cos(φ − φ_E) dφ / (P cos φ_E) (the projected width, identity (3.2)), so
the average of (i_d, i_s) over x is (I_d, I_s), the table's value (MODEL.md §14). :func:`footprint_average` checks it against the models' references in the tests.

Banks' fast method has no cross-section geometry (MODEL.md §2: one normal per direction), so it
has no close-up level: the viewer shades it from its table at every distance.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import ParameterError
from fibertab.models.base import SQRT3

__all__ = ["Profile", "profile", "CLOSEUP_MODELS", "cast", "intensities", "footprint_average", "tile_shift"]

Array = NDArray[np.float64]

#: the models that have a cross-section (Banks' fast method has none)
CLOSEUP_MODELS = ("poulin1990", "hast2006")
_EPS = 1e-6
#: the viewing rays start this far (radii) above the profile's top
LIFT = 1e-3
#: rays are followed across at most this many tiles (grazing rays: ~ tan φ · depth / P)
_MAX_TILES = 32


@dataclass(frozen=True)
class Profile:
    """One period of a fibre profile: unit circles at ``centres`` (x, y), repeated every ``period``
    along x, and (Poulin–Fournier) a floor y = 0 under them. The centres and the period may be
    arrays (one profile per sample, e.g. a height per pixel), broadcast against the samples."""

    centres: tuple[tuple[Any, Any], ...]
    period: Any
    floor: bool

    @property
    def y0(self) -> Any:
        """Where the viewing rays start: just above the profile's top (by ``LIFT``, strictly above every circle)."""
        return functools.reduce(np.maximum, [np.asarray(c[1], dtype=np.float64) for c in self.centres]) + 1.0 + LIFT

    @property
    def bottom(self) -> Any:
        if self.floor:
            return 0.0
        return functools.reduce(np.minimum, [np.asarray(c[1], dtype=np.float64) for c in self.centres]) - 1.0


def profile(model: str, H: ArrayLike = 0.0, *, d: float = 2.0, h: float = 1.0) -> Profile:
    """The tile of ``model``: hast2006 at height ``H`` (§5.2; a number or an array), poulin1990 with
    spacing ``d`` and axis height ``h`` (§4.1)."""
    if model == "hast2006":
        H = np.clip(np.asarray(H, dtype=np.float64), 0.0, SQRT3)
        a = 2.0 * np.cos(np.arcsin(0.5 * H))
        if a.ndim == 0:
            H, a = float(H), float(a)
        return Profile(((0.0, 0.0), (a, H)), 2.0 * a, False)
    if model == "poulin1990":
        if not (d >= 2.0 and -1.0 < h <= 1.0):
            raise ParameterError(f"poulin1990 needs d ≥ 2 and h in (-1, 1]; got d = {d}, h = {h}")
        return Profile(((0.0, h),), float(d), True)
    raise ParameterError(f"{model!r} has no close-up level; the models with a cross-section are: "
                         f"{', '.join(CLOSEUP_MODELS)}")


def tile_shift(k: int) -> float:
    """The phase δ_k (in tiles) of the climb-k tiles on the torus, so that the top layer at the end of
    climb k (H = √3) lies where the fibres of climb k + 1 start (H = 0): δ_0 = 0, δ_{k+1} = (δ_k − ½)/2 mod ½."""
    delta = 0.0
    for _ in range(int(k)):
        delta = ((delta - 0.5) / 2.0) % 0.5
    return delta


def _circle_hits(ox: Array, oy: Array, dx: Array, dy: Array, prof: Profile, span: Array) -> tuple[Array, Array, Array]:
    """Nearest t > ε of rays (ox, oy) + t (dx, dy) with the periodic circles within ``span`` of x, and the centre hit."""
    P = prof.period
    best = np.full(ox.shape, np.inf)
    cx_hit = np.zeros(ox.shape)
    cy_hit = np.zeros(ox.shape)
    lo = np.floor((np.minimum(ox, ox + span * np.sign(dx)) - 1.0 - P) / P).astype(np.int64)
    hi = np.ceil((np.maximum(ox, ox + span * np.sign(dx)) + 1.0) / P).astype(np.int64)
    for k in range(int(lo.min()), int(hi.max()) + 1):
        inside = (k >= lo) & (k <= hi)
        for cx0, cy in prof.centres:
            cx = cx0 + k * P
            qx, qy = ox - cx, oy - cy
            b = qx * dx + qy * dy
            disc = b * b - (qx * qx + qy * qy - 1.0)
            t = -b - np.sqrt(np.maximum(disc, 0.0))
            ok = inside & (disc > 0.0) & (t > _EPS) & (t < best)
            best = np.where(ok, t, best)
            cx_hit = np.where(ok, cx, cx_hit)
            cy_hit = np.where(ok, cy, cy_hit)
    return best, cx_hit, cy_hit


def cast(x: ArrayLike, phi_e: ArrayLike, prof: Profile) -> tuple[Array, Array, Array]:
    """The visible point of samples ``x`` seen along φ_E: (px, py, φ), φ the normal's angle (0 on the floor)."""
    x = np.asarray(x, dtype=np.float64)
    phi_e = np.broadcast_to(np.asarray(phi_e, dtype=np.float64), x.shape)
    dx, dy = -np.sin(phi_e), -np.cos(phi_e)  # down the viewing ray: −û_V
    oy = np.broadcast_to(np.asarray(prof.y0, dtype=np.float64), x.shape).copy()
    depth = prof.y0 - prof.bottom
    span = np.minimum(depth * np.abs(np.tan(phi_e)), _MAX_TILES * prof.period)
    t, cx, cy = _circle_hits(x, oy, dx, dy, prof, span)
    px, py = x + t * dx, oy + t * dy
    phi = np.where(np.isfinite(t), np.arctan2(px - cx, py - cy), 0.0)
    if prof.floor:
        tf = prof.y0 / np.maximum(-dy, 1e-12)
        on_floor = ~(t < tf)  # the floor first (a cylinder sunk below it, h < 1, is hidden there)
        px = np.where(on_floor, x + tf * dx, px)
        py = np.where(on_floor, 0.0, py)
        phi = np.where(on_floor, 0.0, phi)
    return px, py, phi


def lit(px: ArrayLike, py: ArrayLike, phi: ArrayLike, phi_l: ArrayLike, prof: Profile) -> NDArray[np.bool_]:
    """Whether visible points (px, py) with normal angle φ face û_L and their shadow ray misses every circle."""
    px, py = np.asarray(px, dtype=np.float64), np.asarray(py, dtype=np.float64)
    phi_l = np.broadcast_to(np.asarray(phi_l, dtype=np.float64), px.shape)
    facing = np.cos(np.asarray(phi) - phi_l) > 0.0
    dx, dy = np.sin(phi_l), np.cos(phi_l)
    seen = np.isfinite(px)  # a viewing ray through a contact point (measure zero) sees nothing
    px, py = np.where(seen, px, 0.0), np.where(seen, py, 0.0)
    span = np.minimum(np.maximum(prof.y0 - py, 0.0) * np.abs(np.tan(phi_l)), _MAX_TILES * prof.period)
    t, _, _ = _circle_hits(px, py, dx, dy, prof, span)
    return seen & facing & ~np.isfinite(t)


def _lobe(nb: Array, nn: Array, L: Array, V: Array, exponent: float, lobe: str, spec_cos: bool) -> Array:
    """S at the normal (0, nb, nn) of the fibre frame (MODEL.md §1.4, §3.5)."""
    nl = nb * L[..., 1] + nn * L[..., 2]
    nv = nb * V[..., 1] + nn * V[..., 2]
    if lobe == "phong":
        base = 2.0 * nl * nv - np.sum(L * V, axis=-1)  # R·V (1.2)
    elif lobe == "blinn":
        h = L + V
        h = h / np.linalg.norm(h, axis=-1, keepdims=True)
        base = nb * h[..., 1] + nn * h[..., 2]
    else:
        raise ParameterError(f"unknown lobe {lobe!r}; choose phong or blinn")
    S = np.where(base > 0.0, np.maximum(base, 0.0) ** exponent, 0.0) if exponent > 0 else (base > 0.0) * 1.0
    return S * np.maximum(nl, 0.0) if spec_cos else S


def intensities(x: ArrayLike, L: ArrayLike, V: ArrayLike, prof: Profile, *, exponent: float = 20.0,
                lobe: str = "phong", spec_cos: bool = False) -> Array:
    """(i_d, i_s) ``[..., 2]`` of close-up samples at tile positions ``x`` for fibre-frame unit L, V ``[..., 3]``."""
    L, V = np.asarray(L, dtype=np.float64), np.asarray(V, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    shape = np.broadcast_shapes(x.shape, L.shape[:-1], V.shape[:-1])
    x = np.broadcast_to(x, shape)
    L, V = np.broadcast_to(L, shape + (3,)), np.broadcast_to(V, shape + (3,))
    phi_l = np.arctan2(L[..., 1], L[..., 2])
    phi_e = np.arctan2(V[..., 1], V[..., 2])
    px, py, phi = cast(x, phi_e, prof)
    on = lit(px, py, phi, phi_l, prof)
    nb, nn = np.sin(phi), np.cos(phi)
    i_d = np.maximum(nb * L[..., 1] + nn * L[..., 2], 0.0)
    i_s = _lobe(nb, nn, L, V, exponent, lobe, spec_cos)
    up = (L[..., 2] > 0.0) & (V[..., 2] > 0.0)
    return np.stack([np.where(on & up, i_d, 0.0), np.where(on & up, i_s, 0.0)], axis=-1)


def footprint_average(L: ArrayLike, V: ArrayLike, prof: Profile, samples: int = 4096, **lobe: object) -> Array:
    """The average of :func:`intensities` over one period (stratified midpoints): the table's (I_d, I_s)."""
    x = (np.arange(samples) + 0.5) / samples * prof.period
    L, V = np.asarray(L, dtype=np.float64), np.asarray(V, dtype=np.float64)
    vals = intensities(x.reshape((-1,) + (1,) * (L.ndim - 1)), L[None], V[None], prof, **lobe)  # type: ignore[arg-type]
    return vals.mean(axis=0)
