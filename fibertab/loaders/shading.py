"""Shading with a table: the one convention, directional albedo, and importance sampling.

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

Importance sampling. :class:`LobeSampler` draws ω_i in proportion to the specular channel's
integrand ``f_s(L, V)·(N·ω_i)``: for every sample node of (ω_o[, H]) the cells of the other
direction's (θ, φ) grid (the clamped borders out to ±π/2 included) get the mass
(mean of the integrand at the 4 corners) × (the cell's solid angle); a direction is drawn by
choosing one of the 2^k nodes around (ω_o, H) with probability w_c·T_c (w_c the interpolation
weight, T_c the node's total mass), a cell of that node in proportion to its mass, and a point
of the cell with the density bilinear in (sin θ, φ) (in which dω is uniform) between the
node's integrand values g_c at the cell's corners. The density is exact and continuous:

    p_lobe(ω) = Σ_c w_c g_c(ω) / Σ_c w_c T_c          [sr⁻¹],  g_c bilinear in the cell of ω

It is > 0 wherever the interpolated specular lobe is > 0. :func:`mixture_fraction` and
:func:`cosine_pdf` complete the one-sample MIS (balance heuristic) of lobe and cosine sampling:
``pdf = α p_lobe + (1 − α) cos θ_N / π`` with α the specular share of the albedo.
Memory: one float32 per cell of the sampled grid and node, about half of the table's.
"""

from __future__ import annotations

import bisect
import math
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from fibertab.axes import locate
from fibertab.errors import ParameterError

INV_PI = 1.0 / math.pi
HALF_PI = 0.5 * math.pi
TRANSPORT_MODES = ("radiance", "importance")
#: how the other direction is drawn: MIS of the tabulated lobe and the cosine, or the cosine only
STRATEGIES = ("mis", "cosine")
#: Gauss–Legendre points per interval between samples in the albedo quadrature
_GL_POINTS = 16


def check_mode(mode: str) -> str:
    if mode not in TRANSPORT_MODES:
        raise ParameterError(f"unknown transport mode {mode!r}; choose one of: {', '.join(TRANSPORT_MODES)}")
    return mode


def check_strategy(strategy: str) -> str:
    if strategy not in STRATEGIES:
        raise ParameterError(f"unknown sampling strategy {strategy!r}; choose one of: {', '.join(STRATEGIES)}")
    return strategy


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


def cosine_pdf(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """The cosine-weighted hemisphere density (N·ω)/π of fibre-frame directions, 0 below."""
    return np.where(w[..., 2] > 0.0, w[..., 2] * INV_PI, 0.0)


def square_to_cosine_hemisphere(u1: NDArray[np.float64], u2: NDArray[np.float64]) -> NDArray[np.float64]:
    """A cosine-distributed direction about N = (0, 0, 1) from two uniform numbers (Malley's
    method on Shirley's concentric disk mapping)."""
    a, b = 2.0 * u1 - 1.0, 2.0 * u2 - 1.0
    first = np.abs(a) > np.abs(b)
    r = np.where(first, a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        ang = np.where(first, 0.25 * np.pi * (b / np.where(a == 0, 1, a)),
                       0.5 * np.pi - 0.25 * np.pi * (a / np.where(b == 0, 1, b)))
    x, y = r * np.cos(ang), r * np.sin(ang)
    z = np.sqrt(np.clip(1.0 - x * x - y * y, 0.0, None))
    return np.stack([x, y, z], axis=-1)


def mixture_fraction(kd: Any, ks: Any, a_d: Any, a_s: Any) -> Any:
    """α = k_s·a_s / (k_d·a_d + k_s·a_s), the share of lobe sampling (0 where both vanish);
    k_d, k_s averaged over their colour channels (the last axis), a_d, a_s the channels' albedos."""
    kd = np.asarray(kd, dtype=np.float64)
    ks = np.asarray(ks, dtype=np.float64)
    kd = kd.mean(axis=-1) if kd.ndim else kd
    ks = ks.mean(axis=-1) if ks.ndim else ks
    spec = ks * a_s
    tot = kd * a_d + spec
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(tot > 0.0, spec / np.where(tot > 0.0, tot, 1.0), 0.0)


def sample_linear(u: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """x ∈ [0, 1) with density ∝ (1 − x)·a + x·b (a, b ≥ 0, not both 0), by inversion."""
    with np.errstate(divide="ignore", invalid="ignore"):
        x = u * (a + b) / (a + np.sqrt((1.0 - u) * a * a + u * b * b))
    return np.clip(np.where(np.isfinite(x), x, u), 0.0, np.nextafter(1.0, 0.0))


class LobeSampler:
    """Importance sampling of one channel's lobe (see the module's docstring), for one
    transport mode. ``cdf`` is ``(nodes, cells)`` float32 (the cells' masses, cumulated and
    normalised per node), ``total`` the nodes' masses.

    Within a cell the density is bilinear in (sin θ, φ), the coordinates in which dω is uniform,
    between the integrand's values at the cell's corners: continuous over the whole hemisphere.
    """

    def __init__(self, table: Any, mode: str = "radiance", channel: int = 1) -> None:
        self.mode = check_mode(mode)
        outer, inner = _layout(table, mode)
        self.outer_samples = [table.axes[k].samples for k in outer]
        self.outer_dims = tuple(table.axes[k].count for k in outer)
        self.outer_strides = [int(s) for s in np.cumprod((1,) + self.outer_dims[:0:-1])[::-1]]
        dims = table.data.shape[:-1]
        cstrides = [int(s) for s in np.cumprod((1,) + dims[:0:-1])[::-1]]
        self.data_strides = [cstrides[k] for k in outer]  # canonical cell strides of the outer axes
        self.inner_strides = (cstrides[inner[0]], cstrides[inner[1]])
        self.values = table.data.reshape(-1, 2)[:, channel]  # a view of the channel, canonical order
        a_s, b_s = table.axes[inner[0]].samples, table.axes[inner[1]].samples
        self.nodes_a, self.nodes_b = extended_nodes(a_s), extended_nodes(b_s)
        na, nb = self.nodes_a.size - 1, self.nodes_b.size - 1  # cells per axis
        self.cells = (na, nb)
        pad_a = (int(a_s[0] > -HALF_PI), int(a_s[-1] < HALF_PI))
        pad_b = (int(b_s[0] > -HALF_PI), int(b_s[-1] < HALF_PI))
        # extended node -> sample index (the clamped ends repeat the outermost samples)
        self.sample_a = np.clip(np.arange(na + 1) - pad_a[0], 0, a_s.size - 1)
        self.sample_b = np.clip(np.arange(nb + 1) - pad_b[0], 0, b_s.size - 1)
        # the integrand's factor at the extended nodes: N·ω_i, or 1 for intensity/radiance
        if mode == "importance" or table.quantity == "brdf":
            self.factor_a, self.factor_b = np.cos(self.nodes_a), np.cos(self.nodes_b)
        else:
            self.factor_a, self.factor_b = np.ones(na + 1), np.ones(nb + 1)
        factor = self.factor_a[:, None] * self.factor_b[None, :]
        self.sin_a = np.sin(self.nodes_a)
        self.solid_angle = (np.diff(self.sin_a)[:, None] * np.diff(self.nodes_b)[None, :]).ravel()  # A of each cell
        x = _outer_data(table, mode, channel)
        x = x.reshape((-1,) + x.shape[-2:])
        n_nodes = x.shape[0]
        self.cdf = np.empty((n_nodes, na * nb), dtype=np.float32)
        self.total = np.empty(n_nodes, dtype=np.float64)
        block = max(1, (1 << 22) // (na * nb))
        for s in range(0, n_nodes, block):
            g = np.pad(x[s:s + block].astype(np.float64), ((0, 0), pad_a, pad_b), mode="edge") * factor
            m = 0.25 * (g[:, :-1, :-1] + g[:, 1:, :-1] + g[:, :-1, 1:] + g[:, 1:, 1:])  # ∫ bilinear / A
            m = m.reshape(m.shape[0], -1) * self.solid_angle
            c = np.cumsum(m, axis=1)
            tot = c[:, -1].copy()
            self.total[s:s + block] = tot
            with np.errstate(divide="ignore", invalid="ignore"):
                self.cdf[s:s + block] = np.where(tot[:, None] > 0, c / np.where(tot > 0, tot, 1.0)[:, None], 0.0)

    @property
    def nbytes(self) -> int:
        return int(self.cdf.nbytes + self.total.nbytes)

    def corners(self, coords: Sequence[NDArray[np.float64]]) -> tuple[NDArray[np.intp], NDArray[np.intp],
                                                                      NDArray[np.float64]]:
        """Node indices ``[n, 2^k]`` (of ``cdf``), their first cells in the table's data, and the
        interpolation weights of the nodes around each point of the fixed direction's
        coordinates (clamped, as a lookup does)."""
        n = coords[0].size
        idx = np.zeros((n, 1), dtype=np.intp)
        off = np.zeros((n, 1), dtype=np.intp)
        w = np.ones((n, 1))
        for s, x, stride, dstride in zip(self.outer_samples, coords, self.outer_strides, self.data_strides):
            i, t = locate(s, np.asarray(x, dtype=np.float64).ravel())
            idx = np.concatenate([idx + (i * stride)[:, None], idx + ((i + 1) * stride)[:, None]], axis=1)
            off = np.concatenate([off + (i * dstride)[:, None], off + ((i + 1) * dstride)[:, None]], axis=1)
            w = np.concatenate([w * (1.0 - t)[:, None], w * t[:, None]], axis=1)
        return idx, off, w

    def _cell(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        na, nb = self.cells
        i = np.clip(np.searchsorted(self.nodes_a, a, side="right") - 1, 0, na - 1)
        j = np.clip(np.searchsorted(self.nodes_b, b, side="right") - 1, 0, nb - 1)
        return i, j

    def _g(self, off: NDArray[np.intp], i: NDArray[np.intp], j: NDArray[np.intp]) -> NDArray[np.float64]:
        # the integrand at extended node (i, j) of the node whose data starts at off
        cell = off + self.sample_a[i] * self.inner_strides[0] + self.sample_b[j] * self.inner_strides[1]
        return self.values[cell].astype(np.float64) * self.factor_a[i] * self.factor_b[j]

    def _corner_values(self, off: NDArray[np.intp], i: NDArray[np.intp], j: NDArray[np.intp]) -> tuple:
        return (self._g(off, i, j), self._g(off, i + 1, j), self._g(off, i, j + 1), self._g(off, i + 1, j + 1))

    def _local(self, i: NDArray[np.intp], j: NDArray[np.intp], a: NDArray[np.float64],
               b: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        s0, s1 = self.sin_a[i], self.sin_a[i + 1]
        b0, b1 = self.nodes_b[j], self.nodes_b[j + 1]
        x = np.clip((np.sin(a) - s0) / (s1 - s0), 0.0, 1.0)
        y = np.clip((b - b0) / (b1 - b0), 0.0, 1.0)
        return x, y

    def pdf(self, coords: Sequence[NDArray[np.float64]], a: NDArray[np.float64],
            b: NDArray[np.float64]) -> NDArray[np.float64]:
        """p_lobe [sr⁻¹] of sampled angles (a, b) = (θ, φ) given the fixed coordinates (flat)."""
        idx, off, w = self.corners(coords)
        a, b = np.ravel(a), np.ravel(b)
        i, j = self._cell(a, b)
        x, y = self._local(i, j, a, b)
        tot = (w * self.total[idx]).sum(axis=1)
        num = np.zeros(a.size)
        for c in range(idx.shape[1]):
            g00, g10, g01, g11 = self._corner_values(off[:, c], i, j)
            num += w[:, c] * ((1 - x) * (1 - y) * g00 + x * (1 - y) * g10 + (1 - x) * y * g01 + x * y * g11)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(tot > 0, num / np.where(tot > 0, tot, 1.0), 0.0)

    def sample(self, coords: Sequence[NDArray[np.float64]], u0: NDArray[np.float64], u1: NDArray[np.float64],
               u2: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Angles (θ, φ) drawn from p_lobe, and whether a draw was possible (a lobe there)."""
        idx, off, w = self.corners(coords)
        u0 = np.ravel(u0).astype(np.float64)
        beta = w * self.total[idx]
        tot = beta.sum(axis=1)
        ok = tot > 0
        cum = np.cumsum(beta, axis=1) / np.where(ok, tot, 1.0)[:, None]
        # the first node whose cumulated probability exceeds u0 (it has a positive one)
        c = np.minimum((cum <= u0[:, None]).sum(axis=1), idx.shape[1] - 1)
        prev = np.where(c > 0, np.take_along_axis(cum, np.maximum(c - 1, 0)[:, None], 1)[:, 0], 0.0)
        here = np.take_along_axis(cum, c[:, None], 1)[:, 0]
        v = np.clip((u0 - prev) / np.where(here > prev, here - prev, 1.0), 0.0, np.nextafter(1.0, 0.0))
        node = np.take_along_axis(idx, c[:, None], 1)[:, 0]
        base = np.take_along_axis(off, c[:, None], 1)[:, 0]
        k = self._search(node, v)
        na, nb = self.cells
        i, j = k // nb, k % nb
        # a point of the cell, bilinear in (sin θ, φ) between the node's corner values
        g00, g10, g01, g11 = self._corner_values(base, i, j)
        x = sample_linear(np.ravel(u1), g00 + g01, g10 + g11)
        y = sample_linear(np.ravel(u2), (1 - x) * g00 + x * g10, (1 - x) * g01 + x * g11)
        s0, s1 = self.sin_a[i], self.sin_a[i + 1]
        a = np.arcsin(np.clip(s0 + x * (s1 - s0), -1.0, 1.0))
        b = self.nodes_b[j] + y * (self.nodes_b[j + 1] - self.nodes_b[j])
        return a, b, ok

    def _search(self, node: NDArray[np.intp], v: NDArray[np.float64]) -> NDArray[np.intp]:
        # the first cell k of each row with cdf[k] > v: a binary search over the row
        n = self.cdf.shape[1]
        lo = np.zeros(node.size, dtype=np.intp)
        hi = np.full(node.size, n - 1, dtype=np.intp)
        for _ in range(max(1, math.ceil(math.log2(n)) + 1)):
            mid = (lo + hi) >> 1
            go = self.cdf[node, mid] <= v
            lo = np.where(go & (lo < hi), mid + 1, lo)
            hi = np.where(~go & (lo < hi), mid, hi)
        return lo


class ScalarSampler:
    """:class:`LobeSampler`'s density and draws for one point at a time in plain Python (for
    renderers that shade point by point, such as Mitsuba's scalar variants): the same numbers as
    the vectorised path, without NumPy's per-call overhead. ``raw`` is :func:`raw_albedo`."""

    def __init__(self, ls: LobeSampler, raw: NDArray[np.float64]) -> None:
        self.outer = [s.tolist() for s in ls.outer_samples]
        self.strides = list(ls.outer_strides)
        self.dstrides = list(ls.data_strides)
        self.sa, self.sb = ls.inner_strides
        self.values = memoryview(np.ascontiguousarray(ls.values, dtype=np.float32))
        self.cdf = memoryview(ls.cdf.reshape(-1))
        self.total = ls.total.tolist()
        flat = raw.reshape(-1, 2)
        self.a_d = (flat[:, 0] * INV_PI).tolist()
        self.a_s = flat[:, 1].tolist()
        self.nodes_a, self.nodes_b = ls.nodes_a.tolist(), ls.nodes_b.tolist()
        self.sin_a = ls.sin_a.tolist()
        self.map_a, self.map_b = ls.sample_a.tolist(), ls.sample_b.tolist()
        self.fa, self.fb = ls.factor_a.tolist(), ls.factor_b.tolist()
        self.na, self.nb = ls.cells
        self.K = self.na * self.nb

    def corners(self, coords: Sequence[float]) -> list[tuple[int, int, float]]:
        """(node, first data cell, weight) of the nodes around the fixed coordinates."""
        out = [(0, 0, 1.0)]
        for s, x, st, ds in zip(self.outer, coords, self.strides, self.dstrides):
            x = min(max(x, s[0]), s[-1])
            i = min(max(bisect.bisect_right(s, x) - 1, 0), len(s) - 2)
            t = (x - s[i]) / (s[i + 1] - s[i])
            out = [(n + i * st, o + i * ds, w * (1.0 - t)) for n, o, w in out] + \
                  [(n + (i + 1) * st, o + (i + 1) * ds, w * t) for n, o, w in out]
        return out

    def alpha(self, corners: list[tuple[int, int, float]], kd: float, ks: float) -> float:
        a_d = sum(w * self.a_d[n] for n, _, w in corners)
        a_s = sum(w * self.a_s[n] for n, _, w in corners)
        tot = kd * a_d + ks * a_s
        return ks * a_s / tot if tot > 0.0 else 0.0

    def _g(self, off: int, i: int, j: int) -> float:
        return self.values[off + self.map_a[i] * self.sa + self.map_b[j] * self.sb] * self.fa[i] * self.fb[j]

    def _cell(self, a: float, b: float) -> tuple[int, int]:
        i = min(max(bisect.bisect_right(self.nodes_a, a) - 1, 0), self.na - 1)
        j = min(max(bisect.bisect_right(self.nodes_b, b) - 1, 0), self.nb - 1)
        return i, j

    def pdf(self, corners: list[tuple[int, int, float]], w: Sequence[float]) -> float:
        """p_lobe [sr⁻¹] of the fibre-frame unit vector w."""
        sin_t = min(max(w[0], -1.0), 1.0)
        b = math.atan2(w[1], w[2])
        i, j = self._cell(math.asin(sin_t), b)
        s0, s1 = self.sin_a[i], self.sin_a[i + 1]
        b0, b1 = self.nodes_b[j], self.nodes_b[j + 1]
        x = min(max((sin_t - s0) / (s1 - s0), 0.0), 1.0)
        y = min(max((b - b0) / (b1 - b0), 0.0), 1.0)
        num = tot = 0.0
        for n, o, c in corners:
            g = (1 - x) * (1 - y) * self._g(o, i, j) + x * (1 - y) * self._g(o, i + 1, j) \
                + (1 - x) * y * self._g(o, i, j + 1) + x * y * self._g(o, i + 1, j + 1)
            num += c * g
            tot += c * self.total[n]
        return num / tot if tot > 0.0 else 0.0

    def sample(self, corners: list[tuple[int, int, float]], u0: float, u1: float,
               u2: float) -> tuple[float, float, float] | None:
        """A fibre-frame unit vector drawn from p_lobe, or None where there is no lobe."""
        betas = [c * self.total[n] for n, _, c in corners]
        tot = sum(betas)
        if not tot > 0.0:
            return None
        target = u0 * tot
        cum = 0.0
        pick = len(corners) - 1
        lo_c = 0.0
        for k, bk in enumerate(betas):
            if bk > 0.0 and target < cum + bk:
                pick, lo_c = k, cum
                break
            cum += bk
        node, off, _ = corners[pick]
        v = min(max((target - lo_c) / betas[pick], 0.0), 0.9999999999999999) if betas[pick] > 0 else 0.0
        # the first cell with cdf > v in the node's row
        base = node * self.K
        lo, hi = 0, self.K - 1
        cdf = self.cdf
        while lo < hi:
            mid = (lo + hi) >> 1
            if cdf[base + mid] <= v:
                lo = mid + 1
            else:
                hi = mid
        i, j = divmod(lo, self.nb)
        g00, g10, g01, g11 = self._g(off, i, j), self._g(off, i + 1, j), self._g(off, i, j + 1), self._g(off, i + 1, j + 1)
        x = _linear1(u1, g00 + g01, g10 + g11)
        y = _linear1(u2, (1 - x) * g00 + x * g10, (1 - x) * g01 + x * g11)
        s0, s1 = self.sin_a[i], self.sin_a[i + 1]
        st = min(max(s0 + x * (s1 - s0), -1.0), 1.0)
        b = self.nodes_b[j] + y * (self.nodes_b[j + 1] - self.nodes_b[j])
        ct = math.sqrt(max(1.0 - st * st, 0.0))
        return st, ct * math.sin(b), ct * math.cos(b)


def _linear1(u: float, a: float, b: float) -> float:
    den = a + math.sqrt(max((1.0 - u) * a * a + u * b * b, 0.0))
    x = u * (a + b) / den if den > 0.0 else u
    return min(max(x, 0.0), 0.9999999999999999)


def cosine_hemisphere1(u1: float, u2: float) -> tuple[float, float, float]:
    """:func:`square_to_cosine_hemisphere` for one point."""
    a, b = 2.0 * u1 - 1.0, 2.0 * u2 - 1.0
    if a == 0.0 and b == 0.0:
        return 0.0, 0.0, 1.0
    if abs(a) > abs(b):
        r, ang = a, 0.25 * math.pi * (b / a)
    else:
        r, ang = b, 0.5 * math.pi - 0.25 * math.pi * (a / b)
    x, y = r * math.cos(ang), r * math.sin(ang)
    return x, y, math.sqrt(max(1.0 - x * x - y * y, 0.0))


__all__ = ["ScalarSampler", "cosine_hemisphere1", "check_strategy", "STRATEGIES", "shade", "albedo", "raw_albedo", "hat_weights", "LobeSampler", "cosine_pdf", "mixture_fraction",
           "square_to_cosine_hemisphere", "TRANSPORT_MODES", "INV_PI"]
