"""Shading with a table: the one convention and directional albedo.

The convention (docs/FORMAT.md §12), the same in every loader (Python, GLSL, Mitsuba) and in
``fibertab render``:

    f_r = k_d/π · D̃ + k_s · S̃                  [sr⁻¹]     (MODEL.md §7)
    shade(L, V) = f_r · (N·L) = k_d/π · I_d + k_s · I_s     [dimensionless]
    L_o = E · shade(L, V)     for a distant light of irradiance E ⊥ to it   [W m⁻² sr⁻¹]

with (I_d, I_s) = the stored channels of an ``intensity`` table, or the stored BRDF times N·L
of a ``brdf`` table. k_d is the albedo of the fibres' Lambertian surface, k_s the specular
colour; both are dimensionless.

Directional albedo. For a direction ω_o held fixed (V in ``radiance`` transport, where the
camera's paths gather light; L in ``importance`` transport, the adjoint), the albedo of each
channel with k_d = k_s = 1 is ``a(ω_o) = ∫ f_r(L, V) (N·ω_i) dω_i`` over the other direction
ω_i, with dω = cos θ dθ dφ in the fibre frame (MODEL.md §1.2). :func:`albedo` integrates the
table's own multilinear interpolant exactly (Gauss–Legendre on every interval between samples,
the clamped ends included), at every sample of the fixed direction's axes; between them the
albedo is the interpolation of these values (exactly so in ``radiance`` transport).

Importance sampling lives in :mod:`fibertab.loaders.sampling`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fibertab.errors import ParameterError

INV_PI = 1.0 / math.pi
HALF_PI = 0.5 * math.pi
TRANSPORT_MODES = ("radiance", "importance")
#: Gauss–Legendre points per interval between samples in the albedo quadrature
_GL_POINTS = 16


def check_mode(mode: str) -> str:
    if mode not in TRANSPORT_MODES:
        raise ParameterError(f"unknown transport mode {mode!r}; choose one of: {', '.join(TRANSPORT_MODES)}")
    return mode


def shade(i_d: Any, i_s: Any, kd: Any, ks: Any) -> Any:
    """f_r·(N·L) = k_d/π · I_d + k_s · I_s: the one shading formula (works on floats and arrays)."""
    return kd * (i_d * INV_PI) + ks * i_s


def extended_nodes(samples: NDArray[np.float64]) -> NDArray[np.float64]:
    """An angle axis' samples with ±π/2 added at the ends: the nodes of the cells a lookup
    clamps over (the values at ±π/2 are those of the outermost samples)."""
    s = np.asarray(samples, dtype=np.float64)
    lo = [-HALF_PI] if s[0] > -HALF_PI else []
    hi = [HALF_PI] if s[-1] < HALF_PI else []
    return np.concatenate([lo, s, hi])


def hat_weights(samples: NDArray[np.float64], power: int) -> NDArray[np.float64]:
    """w_i = ∫ hat_i(x) cos^power(x) dx over (−π/2, π/2), hat_i the clamped piecewise-linear
    basis of sample i: Σ w_i g_i integrates the axis' interpolant of g exactly."""
    s = np.asarray(samples, dtype=np.float64)
    x = extended_nodes(s)
    gx, gw = np.polynomial.legendre.leggauss(_GL_POINTS)
    a, b = x[:-1, None], x[1:, None]
    pts = 0.5 * (b - a) * gx + 0.5 * (b + a)
    wts = 0.5 * (b - a) * gw * np.cos(pts) ** power
    t = (pts - a) / (b - a)
    node = np.zeros(x.size)
    np.add.at(node, np.arange(x.size - 1), (wts * (1.0 - t)).sum(axis=1))
    np.add.at(node, np.arange(1, x.size), (wts * t).sum(axis=1))
    start = 1 if s[0] > -HALF_PI else 0
    w = node[start:start + s.size].copy()
    if start:
        w[0] += node[0]
    if s[-1] < HALF_PI:
        w[-1] += node[-1]
    return w


def _layout(table: Any, mode: str) -> tuple[list[int], list[int]]:
    """(outer axes, sampled axes) of the canonical data for a transport mode: ``radiance``
    samples L (θ_L, φ_L) for fixed (θ_V, φ_E[, H]); ``importance`` samples V for fixed L."""
    h = [4] if table.has_height else []
    if check_mode(mode) == "radiance":
        return [2, 3] + h, [0, 1]
    return [0, 1] + h, [2, 3]


def _outer_data(table: Any, mode: str, channel: int) -> NDArray:
    outer, inner = _layout(table, mode)
    return np.transpose(table.data[..., channel], outer + inner)


def raw_albedo(table: Any, mode: str) -> NDArray[np.float64]:
    """Per node of the fixed direction (and H) and channel, ∫ X·c dω over the other direction,
    with X the stored value and c = N·L for a ``brdf`` table in ``radiance`` transport, N·V in
    ``importance`` transport, 1 for an ``intensity`` table in ``radiance`` transport.
    Shape ``(n_θ, n_φ[, n_H], 2)``; the diffuse channel is not yet divided by π. In
    ``importance`` transport of an ``intensity`` table the albedo is this divided by N·L."""
    outer, inner = _layout(table, mode)
    a_ax, b_ax = table.axes[inner[0]].samples, table.axes[inner[1]].samples
    weights_n_dot = mode == "importance" or table.quantity == "brdf"
    wa = hat_weights(a_ax, 2 if weights_n_dot else 1)  # cos θ of dω, times cos θ of N·ω
    wb = hat_weights(b_ax, 1 if weights_n_dot else 0)
    out = []
    for ch in (0, 1):
        x = _outer_data(table, mode, ch)
        out.append(np.tensordot(np.tensordot(x, wb, axes=([-1], [0])), wa, axes=([-1], [0])))
    return np.stack(out, axis=-1)


def fixed_cosine(table: Any, mode: str) -> NDArray[np.float64] | None:
    """N·L at the fixed direction's nodes, shaped to divide :func:`raw_albedo` (importance
    transport of intensity tables only, else None)."""
    if mode != "importance" or table.quantity == "brdf":
        return None
    t, p = table.axes[0].samples, table.axes[1].samples
    c = np.cos(t)[:, None] * np.cos(p)[None, :]
    return c[:, :, None, None] if table.has_height else c[:, :, None]


def albedo(table: Any, mode: str = "radiance") -> NDArray[np.float64]:
    """The directional albedo of each channel (k_d = k_s = 1, the 1/π of the diffuse included)
    at every node of the fixed direction (θ, φ[, H]): shape ``(n_θ, n_φ[, n_H], 2)``."""
    a = raw_albedo(table, mode)
    c = fixed_cosine(table, mode)
    if c is not None:
        a = a / c
    return a * np.array([INV_PI, 1.0])


__all__ = ["shade", "albedo", "raw_albedo", "fixed_cosine", "hat_weights", "extended_nodes", "check_mode",
           "TRANSPORT_MODES", "INV_PI", "HALF_PI"]
