"""The poster's test object: a torus wound with fibres, ray-cast analytically (MODEL.md §6.2).

The torus lies in the world's x-y plane around the z axis, with major radius R and minor radius
r = 1. With R = 5/3 (:data:`~fibertab.topology.TORUS_RADIUS_RATIO`) its outer circumference
2π(R + r) is four times its inner one 2π(R − r), as in [Poster] §3. A surface point has the
major angle u (around z) and the minor angle v (around the tube; v = 0 on the outer equator,
v = π on the inner one):

    p(u, v) = ((R + r cos v) cos u, (R + r cos v) sin u, r sin v).

The fibres are wound around the tube: the fibre tangent T = ∂p/∂v / |∂p/∂v| runs along the
minor circles, the surface normal is N = (cos v cos u, cos v sin u, sin v), and B = N × T runs
around the ring, across the fibres.

The camera is orthographic (a distant viewer, as the models assume, MODEL.md §1.1), looking at
the torus' centre from ``elevation`` degrees above its equatorial plane. Each pixel's ray is
intersected with the torus' quartic exactly (the real roots of its companion matrix, polished
by Newton's method), so a render is deterministic and needs no mesh.

References
----------
A. Hast, "Topology maps for anisotropic shading", WSCG poster, §3 and Figure 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import ParameterError
from fibertab.topology import TORUS_RADIUS_RATIO

__all__ = ["Torus", "Camera", "Hits", "view_to_world"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Torus:
    """A torus around the z axis with major radius ``R`` and minor radius ``r``."""

    R: float = TORUS_RADIUS_RATIO
    r: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.R) and math.isfinite(self.r) and self.R > self.r > 0.0):
            raise ParameterError(f"a ring torus needs R > r > 0; got R = {self.R}, r = {self.r}")

    @property
    def outer_radius(self) -> float:
        return self.R + self.r

    def point(self, u: ArrayLike, v: ArrayLike) -> Array:
        """p(u, v), shape ``(..., 3)``."""
        u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
        rho = self.R + self.r * np.cos(v)
        return np.stack([rho * np.cos(u), rho * np.sin(u), self.r * np.sin(v) + 0.0 * u], axis=-1)

    def angles(self, p: ArrayLike) -> tuple[Array, Array]:
        """(u, v) of surface points ``p[..., 3]``: u ∈ (−π, π] around z, v ∈ (−π, π] around the tube."""
        p = np.asarray(p, dtype=np.float64)
        u = np.arctan2(p[..., 1], p[..., 0])
        v = np.arctan2(p[..., 2], np.hypot(p[..., 0], p[..., 1]) - self.R)
        return u, v

    def normal(self, u: ArrayLike, v: ArrayLike) -> Array:
        """The outward unit normal N(u, v)."""
        u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
        cv = np.cos(v)
        return np.stack([cv * np.cos(u), cv * np.sin(u), np.sin(v) + 0.0 * u], axis=-1)

    def fibre_tangent(self, u: ArrayLike, v: ArrayLike) -> Array:
        """The fibre direction T(u, v) = ∂p/∂v / |∂p/∂v|: along the minor circles (wound around the tube)."""
        u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
        sv = np.sin(v)
        return np.stack([-sv * np.cos(u), -sv * np.sin(u), np.cos(v) + 0.0 * u], axis=-1)

    def intersect(self, origins: ArrayLike, directions: ArrayLike) -> tuple[Array, NDArray[np.bool_]]:
        """Nearest hit distance t > 0 of rays o + t·d (unit d) with the torus, and a hit mask.

        The quartic (|p|² + R² − r²)² = 4R²(p_x² + p_y²) along the ray is solved through the
        eigenvalues of its companion matrix; the smallest real positive root is polished with
        Newton's method. Rays should start outside the torus' bounding sphere (they then hit it
        within a distance of a few radii, which keeps the quartic well conditioned).
        """
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        d = np.broadcast_to(d, o.shape)
        R2 = self.R * self.R
        # along the ray: |p|² = t² + 2bt + |o|², p_x² + p_y² = q2 t² + 2 q1 t + q0
        b = np.sum(o * d, axis=-1)
        k = np.sum(o * o, axis=-1) + R2 - self.r * self.r
        q2 = d[:, 0] ** 2 + d[:, 1] ** 2
        q1 = o[:, 0] * d[:, 0] + o[:, 1] * d[:, 1]
        q0 = o[:, 0] ** 2 + o[:, 1] ** 2
        # t⁴ + c3 t³ + c2 t² + c1 t + c0
        c3 = 4.0 * b
        c2 = 4.0 * b * b + 2.0 * k - 4.0 * R2 * q2
        c1 = 4.0 * b * k - 8.0 * R2 * q1
        c0 = k * k - 4.0 * R2 * q0
        n = o.shape[0]
        companion = np.zeros((n, 4, 4))
        companion[:, 0, :] = -np.stack([c3, c2, c1, c0], axis=-1)
        companion[:, 1, 0] = companion[:, 2, 1] = companion[:, 3, 2] = 1.0
        roots = np.linalg.eigvals(companion) if n else np.zeros((0, 4), dtype=complex)
        scale = 1.0 + np.abs(roots)
        real = (np.abs(roots.imag) <= 1e-6 * scale) & (roots.real > 1e-9)
        t = np.where(real, roots.real, np.inf).min(axis=-1)
        hit = np.isfinite(t)
        t = np.where(hit, t, 0.0)
        for _ in range(3):  # Newton polish of the chosen root
            f = (((t + c3) * t + c2) * t + c1) * t + c0
            df = ((4.0 * t + 3.0 * c3) * t + 2.0 * c2) * t + c1
            step = np.where(hit & (np.abs(df) > 1e-12), f / np.where(df == 0.0, 1.0, df), 0.0)
            t = t - np.clip(step, -1e-3, 1e-3)
        return t, hit


def view_to_world(elevation_deg: float) -> Array:
    """Rows: the camera's right, up and backward (towards the viewer) axes in world coordinates.

    The camera looks at the origin from the −y side, ``elevation_deg`` above the x-y plane.
    """
    e = math.radians(float(elevation_deg))
    right = np.array([1.0, 0.0, 0.0])
    back = np.array([0.0, -math.cos(e), math.sin(e)])
    up = np.cross(back, right)
    return np.stack([right, up, back])


@dataclass(frozen=True)
class Camera:
    """An orthographic camera framing the whole torus in ``width`` × ``height`` pixels.

    ``samples`` × ``samples`` rays per pixel on a regular sub-grid (averaged: antialiasing).
    """

    width: int
    height: int
    elevation: float = 35.0
    samples: int = 2
    margin: float = 0.04

    def __post_init__(self) -> None:
        for name in ("width", "height", "samples"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ParameterError(f"the camera's {name} must be a whole number ≥ 1; got {value!r}")
        if not (self.width >= 8 and self.height >= 8):
            raise ParameterError(f"an image needs at least 8 x 8 pixels; got {self.width} x {self.height}")
        if self.width * self.height * self.samples ** 2 > 1 << 24:
            raise ParameterError("at most 2^24 rays per panel (width x height x samples^2)")
        if not 5.0 <= float(self.elevation) <= 90.0:
            raise ParameterError(f"the camera elevation must lie in [5°, 90°]; got {self.elevation}")
        if not 0.0 <= self.margin < 0.5:
            raise ParameterError(f"the margin must lie in [0, 0.5); got {self.margin}")

    @cached_property
    def basis(self) -> Array:
        return view_to_world(self.elevation)

    @property
    def view(self) -> Array:
        """V, the unit vector towards the (distant) viewer, in world coordinates."""
        return self.basis[2]

    def frame(self, torus: Torus) -> tuple[float, float, float]:
        """(x0, y1, s): the view-plane coordinates of the top-left image corner and the pixel size."""
        u, v = np.meshgrid(np.linspace(-np.pi, np.pi, 721), np.linspace(-np.pi, np.pi, 361))
        p = torus.point(u, v)
        x, y = p @ self.basis[0], p @ self.basis[1]
        cx, cy = 0.5 * (x.max() + x.min()), 0.5 * (y.max() + y.min())
        w, h = (x.max() - x.min()), (y.max() - y.min())
        s = max(w / self.width, h / self.height) / (1.0 - 2.0 * self.margin)
        return cx - 0.5 * self.width * s, cy + 0.5 * self.height * s, s

    def rays(self, torus: Torus) -> tuple[Array, Array]:
        """Ray origins ``(height, width, samples², 3)`` on a plane in front of the torus, and the direction."""
        x0, y1, s = self.frame(torus)
        sub = (np.arange(self.samples) + 0.5) / self.samples
        oy, ox = np.meshgrid(sub, sub, indexing="ij")
        j = np.arange(self.width)[None, :, None] + ox.ravel()[None, None, :]
        i = np.arange(self.height)[:, None, None] + oy.ravel()[None, None, :]
        x = x0 + j * s
        y = y1 - i * s
        right, up, back = self.basis
        dist = 2.0 * torus.outer_radius + 1.0
        origins = x[..., None] * right + y[..., None] * up + dist * back
        return origins, -back

    def cast(self, torus: Torus) -> "Hits":
        origins, direction = self.rays(torus)
        shape = origins.shape[:-1]
        t, hit = torus.intersect(origins.reshape(-1, 3), direction)
        p = origins.reshape(-1, 3)[hit] + t[hit, None] * direction
        u, v = torus.angles(p)
        return Hits(shape, hit.reshape(shape), u, v, torus, self)


@dataclass
class Hits:
    """Where the camera's rays hit the torus: the sample grid's shape, the hit mask and (u, v) per hit."""

    shape: tuple[int, ...]  # (height, width, samples²)
    mask: NDArray[np.bool_]
    u: Array  # per hit, in the order of mask's True entries
    v: Array
    torus: Torus
    camera: Camera

    @property
    def count(self) -> int:
        return int(self.u.size)

    @cached_property
    def normal(self) -> Array:
        return self.torus.normal(self.u, self.v)

    @cached_property
    def tangent(self) -> Array:
        return self.torus.fibre_tangent(self.u, self.v)

    def scatter(self, values: ArrayLike, background: ArrayLike = 0.0) -> Array:
        """Per-hit ``values[count, ...]`` as a sample grid ``(height, width, samples², ...)``."""
        values = np.asarray(values, dtype=np.float64)
        out = np.empty(self.shape + values.shape[1:])
        out[...] = background
        out[self.mask] = values
        return out

    def resolve(self, values: ArrayLike, background: ArrayLike = 0.0) -> Array:
        """Per-hit values averaged over each pixel's samples (background where a ray misses)."""
        return self.scatter(values, background).mean(axis=2)
