"""Importance sampling with a table: the samplers of its specular lobe and the one-sample MIS of
lobe and cosine sampling that every table kind offers through :class:`Sampling`.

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
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import locate
from fibertab.errors import ParameterError
from fibertab.frame import angles, direction
from fibertab.loaders.interpolate import multilinear
from fibertab.loaders.shading import (HALF_PI, INV_PI, _layout, _outer_data, check_mode, extended_nodes,
                                      raw_albedo)

#: how the other direction is drawn: MIS of the tabulated lobe and the cosine, or the cosine only
STRATEGIES = ("mis", "cosine")


def check_strategy(strategy: str) -> str:
    if strategy not in STRATEGIES:
        raise ParameterError(f"unknown sampling strategy {strategy!r}; choose one of: {', '.join(STRATEGIES)}")
    return strategy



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


__all__ = ["Sampling", "LobeSampler", "ScalarSampler", "STRATEGIES", "check_strategy", "cosine_pdf",
           "square_to_cosine_hemisphere", "mixture_fraction", "sample_linear", "cosine_hemisphere1"]


class Sampling:
    """Importance sampling of a table (mixed into every table kind): :meth:`sample`, :meth:`pdf`
    and their one-point forms; the table provides ``eval``/``shade``, ``axes``, ``has_height``,
    ``quantity``, ``data`` for the samplers, and the caches ``_samplers`` and ``_albedo``."""

    def sampler(self, mode: str = "radiance") -> Any:
        """The :class:`LobeSampler` of the specular lobe for ``mode``, built on
        first use from the table's data."""
        if check_mode(mode) not in self._samplers:
            self._samplers[mode] = LobeSampler(self, mode)
        return self._samplers[mode]

    def scalar_sampler(self, mode: str = "radiance") -> Any:
        """The :class:`ScalarSampler` of :meth:`sampler` (one point at a time)."""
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

        One-sample MIS of the specular lobe (:class:`LobeSampler`) and cosine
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
