"""A table in Dr.Jit arrays for the Mitsuba plugin (:mod:`fibertab.loaders.mitsuba_plugin`): its
multilinear lookup, albedo and lobe sampler, vectorised over a variant's arrays."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class JitTable:
    """A table's lookup, albedo and lobe-sampler arrays as Dr.Jit arrays of one variant."""

    def __init__(self, mi: Any, dr: Any, table: Any) -> None:
        self.mi, self.dr, self.table = mi, dr, table
        flat = np.ascontiguousarray(table.data, dtype=np.float32).reshape(-1, 2)
        self.d = mi.Float(np.ascontiguousarray(flat[:, 0]))
        self.s = mi.Float(np.ascontiguousarray(flat[:, 1]))
        self.axes = [self._axis(a.samples) for a in table.axes]
        dims = table.data.shape[:-1]
        self.strides = [int(s) for s in np.cumprod((1,) + dims[:0:-1])[::-1]]
        self.samplers: dict[str, dict[str, Any]] = {}

    def _axis(self, samples: np.ndarray) -> tuple[Any, int, float, float]:
        s = np.asarray(samples, dtype=np.float32)
        return self.mi.Float(s), int(s.size), float(s[0]), float(s[-1])

    def locate(self, axis: tuple[Any, int, float, float], x: Any) -> tuple[Any, Any]:
        # largest i ≤ n − 2 with s[i] ≤ x (x clamped to the samples), by binary search
        dr, mi = self.dr, self.mi
        s, n, x0, x1 = axis
        x = dr.clip(x, x0, x1)
        lo, hi = self.search(s, 0, n, x)
        lo = dr.minimum(dr.maximum(lo, 1), n - 1) - 1
        s0 = dr.gather(mi.Float, s, lo)
        s1 = dr.gather(mi.Float, s, lo + 1)
        return lo, (x - s0) / (s1 - s0)

    def search(self, arr: Any, offset: Any, n: int, x: Any) -> tuple[Any, Any]:
        """The first k ∈ [0, n] with arr[offset + k] > x (n if none), by binary search."""
        dr, mi = self.dr, self.mi
        lo = dr.zeros(mi.UInt32, dr.width(x))
        hi = lo + n
        for _ in range(max(1, math.ceil(math.log2(n + 1)))):
            mid = (lo + hi) >> 1
            go = dr.gather(mi.Float, arr, offset + dr.minimum(mid, n - 1)) <= x
            open_ = lo < hi
            lo = dr.select(open_ & go, mid + 1, lo)
            hi = dr.select(open_ & ~go, mid, hi)
        return lo, hi

    def lookup(self, coords: list[Any], active: Any) -> tuple[Any, Any]:
        dr, mi = self.dr, self.mi
        located = [self.locate(a, x) for a, x in zip(self.axes, coords)]
        n = dr.width(coords[0])
        d = dr.zeros(mi.Float, n)
        s = dr.zeros(mi.Float, n)
        for corner in range(1 << len(located)):
            w = mi.Float(1.0)
            idx = dr.zeros(mi.UInt32, n)
            for k, (i, t) in enumerate(located):
                up = (corner >> k) & 1
                w = w * (t if up else 1.0 - t)
                idx = idx + (i + up) * self.strides[k]
            d += w * dr.gather(mi.Float, self.d, idx, active)
            s += w * dr.gather(mi.Float, self.s, idx, active)
        return d, s

    # --- the sampler ---------------------------------------------------------------------

    @property
    def sampling_table(self) -> Any:
        """The table whose sampler and albedo the JIT sampler uploads (a factored table's dense grid)."""
        return self.table

    def sampler(self, mode: str) -> dict[str, Any]:
        if mode not in self.samplers:
            from fibertab.loaders.shading import INV_PI, raw_albedo

            mi = self.mi
            ls = self.sampling_table.sampler(mode)
            raw = raw_albedo(self.sampling_table, mode).reshape(-1, 2)
            f32 = np.float32
            self.samplers[mode] = {
                "cdf": mi.Float(ls.cdf.ravel()), "total": mi.Float(ls.total.astype(f32)),
                "a_d": mi.Float((raw[:, 0] * INV_PI).astype(f32)), "a_s": mi.Float(raw[:, 1].astype(f32)),
                "outer": [self._axis(s) for s in ls.outer_samples], "strides": ls.outer_strides,
                "data_strides": ls.data_strides, "inner_strides": ls.inner_strides,
                "nodes_a": mi.Float(ls.nodes_a.astype(f32)), "nodes_b": mi.Float(ls.nodes_b.astype(f32)),
                "sin_a": mi.Float(ls.sin_a.astype(f32)),
                "sample_a": mi.UInt32(ls.sample_a.astype(np.uint32)), "sample_b": mi.UInt32(ls.sample_b.astype(np.uint32)),
                "factor_a": mi.Float(ls.factor_a.astype(f32)), "factor_b": mi.Float(ls.factor_b.astype(f32)),
                "na": ls.cells[0], "nb": ls.cells[1],
            }
        return self.samplers[mode]

    def _corners(self, sp: dict[str, Any], out: Any, H: Any) -> tuple[list[Any], list[Any], list[Any]]:
        dr, mi = self.dr, self.mi
        t, p = dr.asin(dr.clip(out.x, -1.0, 1.0)), dr.atan2(out.y, out.z)
        coords = [t, p] + ([mi.Float(H) + dr.zeros(mi.Float, dr.width(t))] if self.table.has_height else [])
        idx = [dr.zeros(mi.UInt32, dr.width(t))]
        off = [dr.zeros(mi.UInt32, dr.width(t))]
        w = [mi.Float(1.0) + dr.zeros(mi.Float, dr.width(t))]
        for axis, x, stride, dstride in zip(sp["outer"], coords, sp["strides"], sp["data_strides"]):
            i, f = self.locate(axis, x)
            idx = [o + i * stride for o in idx] + [o + (i + 1) * stride for o in idx]
            off = [o + i * dstride for o in off] + [o + (i + 1) * dstride for o in off]
            w = [v * (1.0 - f) for v in w] + [v * f for v in w]
        return idx, off, w

    def _alpha(self, sp: dict[str, Any], idx: list[Any], w: list[Any], kd: Any, ks: Any) -> Any:
        """The probability of the lobe: k_s a_s / (k_d a_d + k_s a_s), the albedos a at (out, H)."""
        dr, mi = self.dr, self.mi
        a_d = sum(wc * dr.gather(mi.Float, sp["a_d"], ic) for ic, wc in zip(idx, w))
        a_s = sum(wc * dr.gather(mi.Float, sp["a_s"], ic) for ic, wc in zip(idx, w))
        # kd, ks: the colours' means over their channels (the plugin's _colours)
        spec = ks * a_s
        tot = kd * a_d + spec
        return dr.select(tot > 0.0, spec / dr.select(tot > 0.0, tot, 1.0), 0.0)

    def _cell(self, sp: dict[str, Any], a: Any, b: Any) -> tuple[Any, Any]:
        dr = self.dr
        na, nb = sp["na"], sp["nb"]
        i, _ = self.search(sp["nodes_a"], 0, na + 1, a)
        j, _ = self.search(sp["nodes_b"], 0, nb + 1, b)
        return dr.minimum(dr.maximum(i, 1), na) - 1, dr.minimum(dr.maximum(j, 1), nb) - 1

    def _g(self, sp: dict[str, Any], off: Any, i: Any, j: Any) -> Any:
        dr, mi = self.dr, self.mi
        sa, sb = sp["inner_strides"]
        cell = off + dr.gather(mi.UInt32, sp["sample_a"], i) * sa + dr.gather(mi.UInt32, sp["sample_b"], j) * sb
        return dr.gather(mi.Float, self.s, cell) * dr.gather(mi.Float, sp["factor_a"], i) \
            * dr.gather(mi.Float, sp["factor_b"], j)

    def _corner_values(self, sp: dict[str, Any], off: Any, i: Any, j: Any) -> tuple[Any, Any, Any, Any]:
        return (self._g(sp, off, i, j), self._g(sp, off, i + 1, j), self._g(sp, off, i, j + 1),
                self._g(sp, off, i + 1, j + 1))

    def _lobe_pdf(self, sp: dict[str, Any], idx: list[Any], off: list[Any], w: list[Any], other: Any) -> Any:
        dr, mi = self.dr, self.mi
        a, b = dr.asin(dr.clip(other.x, -1.0, 1.0)), dr.atan2(other.y, other.z)
        i, j = self._cell(sp, a, b)
        s0, s1 = dr.gather(mi.Float, sp["sin_a"], i), dr.gather(mi.Float, sp["sin_a"], i + 1)
        b0, b1 = dr.gather(mi.Float, sp["nodes_b"], j), dr.gather(mi.Float, sp["nodes_b"], j + 1)
        x = dr.clip((dr.clip(other.x, -1.0, 1.0) - s0) / (s1 - s0), 0.0, 1.0)
        y = dr.clip((b - b0) / (b1 - b0), 0.0, 1.0)
        num = mi.Float(0.0)
        tot = mi.Float(0.0)
        for ic, oc, wc in zip(idx, off, w):
            g00, g10, g01, g11 = self._corner_values(sp, oc, i, j)
            num += wc * ((1.0 - x) * (1.0 - y) * g00 + x * (1.0 - y) * g10 + (1.0 - x) * y * g01 + x * y * g11)
            tot += wc * dr.gather(mi.Float, sp["total"], ic)
        ok = tot > 0.0
        return dr.select(ok, num / dr.select(ok, tot, 1.0), 0.0)

    def pdf(self, mode: str, out: Any, other: Any, kd: Any, ks: Any, H: Any, active: Any,
            strategy: str = "mis") -> Any:
        dr = self.dr
        cos = dr.maximum(other.z, 0.0) * (1.0 / math.pi)
        if strategy == "cosine":
            return cos
        sp = self.sampler(mode)
        idx, off, w = self._corners(sp, out, H)
        alpha = self._alpha(sp, idx, w, kd, ks)
        lobe = self._lobe_pdf(sp, idx, off, w, other)
        return alpha * lobe + (1.0 - alpha) * cos

    def _linear(self, u: Any, a: Any, b: Any) -> Any:
        # x ∈ [0, 1) with density ∝ (1 − x) a + x b (sampling.sample_linear)
        dr = self.dr
        den = a + dr.sqrt(dr.maximum((1.0 - u) * a * a + u * b * b, 0.0))
        x = dr.select(den > 0.0, u * (a + b) / dr.select(den > 0.0, den, 1.0), u)
        return dr.clip(x, 0.0, 0.99999994)

    def sample(self, mode: str, out: Any, kd: Any, ks: Any, H: Any, u0: Any, u12: Any, active: Any,
               strategy: str = "mis") -> tuple[Any, Any]:
        dr, mi = self.dr, self.mi
        if strategy == "cosine":
            return mi.warp.square_to_cosine_hemisphere(u12), dr.zeros(mi.Bool, dr.width(u0))
        sp = self.sampler(mode)
        idx, off, w = self._corners(sp, out, H)
        alpha = self._alpha(sp, idx, w, kd, ks)
        lobe = u0 < alpha
        v = dr.select(lobe, u0 / dr.select(alpha > 0.0, alpha, 1.0), 0.0)
        # pick a node around (out, H) with probability w_c T_c
        betas = [wc * dr.gather(mi.Float, sp["total"], ic) for ic, wc in zip(idx, w)]
        tot = sum(betas)
        ok = tot > 0.0
        target = v * tot
        node, base = idx[-1], off[-1]
        prev = mi.Float(0.0)
        lo_c = mi.Float(0.0)
        hi_c = tot
        chosen = mi.Bool(False)
        for ic, oc, bc in zip(idx, off, betas):
            cum = prev + bc
            pick = ~chosen & (target < cum) & (bc > 0.0)
            node = dr.select(pick, ic, node)
            base = dr.select(pick, oc, base)
            lo_c = dr.select(pick, prev, lo_c)
            hi_c = dr.select(pick, cum, hi_c)
            chosen = chosen | pick
            prev = cum
        r = dr.clip((target - lo_c) / dr.select(hi_c > lo_c, hi_c - lo_c, 1.0), 0.0, 0.99999994)
        K = sp["na"] * sp["nb"]
        k, _ = self.search(sp["cdf"], node * K, K, r)
        k = dr.minimum(k, K - 1)
        i, j = k // sp["nb"], k % sp["nb"]
        g00, g10, g01, g11 = self._corner_values(sp, base, i, j)
        x = self._linear(u12.x, g00 + g01, g10 + g11)
        y = self._linear(u12.y, (1.0 - x) * g00 + x * g10, (1.0 - x) * g01 + x * g11)
        s0, s1 = dr.gather(mi.Float, sp["sin_a"], i), dr.gather(mi.Float, sp["sin_a"], i + 1)
        b0, b1 = dr.gather(mi.Float, sp["nodes_b"], j), dr.gather(mi.Float, sp["nodes_b"], j + 1)
        st = dr.clip(s0 + x * (s1 - s0), -1.0, 1.0)
        b = b0 + y * (b1 - b0)
        ca = dr.sqrt(dr.maximum(1.0 - st * st, 0.0))
        w_lobe = mi.Vector3f(st, ca * dr.sin(b), ca * dr.cos(b))
        w_cos = mi.warp.square_to_cosine_hemisphere(u12)
        use = lobe & ok
        return dr.select(use, w_lobe, w_cos), use





class FactoredJitTable(JitTable):
    """A factored table (docs/FORMAT.md §13) in Dr.Jit arrays: its lookup from D and Ĝ by the
    axes' closed-form index maps (no search), exactly as
    :meth:`FactoredTable.eval_angles <fibertab.loaders.factored.FactoredTable.eval_angles>`; the
    albedo and the lobe sampler are :class:`JitTable`'s on the table's
    :meth:`~fibertab.loaders.factored.FactoredTable.sampling_table`, the grid that the Python
    loader samples on too (uploaded when first sampled)."""

    def __init__(self, mi: Any, dr: Any, table: Any) -> None:
        from fibertab.axes import warp

        self.mi, self.dr, self.table = mi, dr, table
        self.values = mi.Float(np.ascontiguousarray(table.values, dtype=np.float32).reshape(-1))
        dims = table.values.shape
        self.dims = dims[:-1]
        self.planes = dims[-1]
        self.vstrides = [int(s) for s in np.cumprod((1,) + dims[:0:-1])[::-1]][:-1]
        self.maps = []
        for a in table.axes:  # (φ_L, φ_E[, H], r): the warp's name, w(s_0) and (n − 1)/(w(s_{n−1}) − w(s_0))
            w0, w1 = (float(v) for v in warp(a.sampling, np.array([a.samples[0], a.samples[-1]])))
            self.maps.append((a.sampling, w0, (a.count - 1) / (w1 - w0), a.count))
        self.r_last = float(table.r_axis.samples[-1])
        pa = table.axis("phi_l").samples
        self.phi_l_ends = (float(pa[0]), float(pa[-1]))
        self.energy = None
        if table.energy is not None:
            rad_axes, s_rad, imp_axes, s_imp = table.energy
            self.energy = [([self._axis(s) for s in rad_axes], self._grid(s_rad)),
                           ([self._axis(s) for s in imp_axes], self._grid(s_imp))]
        self.samplers: dict[str, dict[str, Any]] = {}
        self._grid_table: Any = None
        self._s: Any = None

    def _grid(self, scale: np.ndarray) -> tuple[Any, Any, list[int]]:
        flat = np.ascontiguousarray(scale, dtype=np.float32).reshape(-1, 2)
        dims = scale.shape[:-1]
        return (self.mi.Float(np.ascontiguousarray(flat[:, 0])), self.mi.Float(np.ascontiguousarray(flat[:, 1])),
                [int(s) for s in np.cumprod((1,) + dims[:0:-1])[::-1]])

    # the dense grid the sampler works on, and its specular channel (JitTable._g gathers from s)
    @property
    def grid(self) -> Any:
        if self._grid_table is None:
            self._grid_table = self.table.sampling_table()
        return self._grid_table

    @property
    def sampling_table(self) -> Any:
        return self.grid

    @property
    def s(self) -> Any:  # type: ignore[override]
        if self._s is None:
            flat = np.ascontiguousarray(self.grid.data, dtype=np.float32).reshape(-1, 2)
            self._s = self.mi.Float(np.ascontiguousarray(flat[:, 1]))
        return self._s

    def _index(self, k: int, x: Any) -> Any:
        dr = self.dr
        sampling, w0, scale, n = self.maps[k]
        if sampling == "chebyshev":
            w = dr.acos(dr.clip(x * (-2.0 / math.pi), -1.0, 1.0))
        elif sampling == "sqrt_nodes":
            w = dr.sqrt(dr.maximum(x, 0.0))
        else:
            w = x
        return dr.clip((w - w0) * scale, 0.0, float(n - 1))

    def _slot(self, u: Any, n: int) -> tuple[Any, Any]:
        dr, mi = self.dr, self.mi
        i = mi.UInt32(dr.minimum(dr.floor(u), float(n - 2)))
        return i, u - mi.Float(i)

    def _scale(self, which: int, coords: list[Any]) -> tuple[Any, Any]:
        # the energy bound's scales at the point (multilinear on their grid, as the Python loader)
        dr, mi = self.dr, self.mi
        axes, (s_d, s_s, strides) = self.energy[which]
        located = [self.locate(a, x) for a, x in zip(axes, coords)]
        d = mi.Float(0.0)
        s = mi.Float(0.0)
        for corner in range(1 << len(located)):
            w = mi.Float(1.0)
            idx = mi.UInt32(0)
            for k, (i, t) in enumerate(located):
                up = (corner >> k) & 1
                w = w * (t if up else 1.0 - t)
                idx = idx + (i + up) * strides[k]
            d += w * dr.gather(mi.Float, s_d, idx)
            s += w * dr.gather(mi.Float, s_s, idx)
        return d, s

    def lookup(self, coords: list[Any], active: Any) -> tuple[Any, Any]:
        dr, mi = self.dr, self.mi
        tl, pl, tv, pe = coords[:4]
        hh = coords[4:5]
        cells = [self._slot(self._index(k, x), self.maps[k][3]) for k, x in enumerate([pl, pe] + hh)]
        rho_l = dr.maximum(dr.cos(tl), 0.0)
        rho_v = dr.maximum(dr.cos(tv), 0.0)
        c = dr.cos(tl + tv)
        lit = c > 0.0
        r = dr.select(lit, 2.0 * rho_l * rho_v / dr.select(lit, c, 1.0), 0.0)
        r = dr.select(dr.isfinite(r), r, self.r_last)
        n_r = self.planes - 1
        j, tr = self._slot(self._index(len(self.maps) - 1, r), n_r)
        n = dr.width(tl)
        d = dr.zeros(mi.Float, n)
        g = dr.zeros(mi.Float, n)
        for corner in range(1 << len(cells)):
            w = mi.Float(1.0)
            o = dr.zeros(mi.UInt32, n)
            for k, (i, t) in enumerate(cells):
                up = (corner >> k) & 1
                w = w * (t if up else 1.0 - t)
                o = o + (i + up) * self.vstrides[k]
            d += w * dr.gather(mi.Float, self.values, o, active)
            g += w * ((1.0 - tr) * dr.gather(mi.Float, self.values, o + 1 + j, active)
                      + tr * dr.gather(mi.Float, self.values, o + 2 + j, active))
        t = self.table
        i_d = rho_l * d if t.power_d == 1.0 else dr.power(rho_l, t.power_d) * d
        cn = dr.select(lit, dr.exp(t.exponent * dr.log(dr.select(lit, c, 1.0))), 0.0)
        if t.power_s:
            cn = cn * dr.power(rho_l, t.power_s)
        i_s = cn * g / dr.sqrt(1.0 + t.kappa * r)
        if self.energy is not None:
            rd, rs = self._scale(0, [tv, pe] + hh)
            id_, is_ = self._scale(1, [tl, pl] + hh)
            i_d = i_d * dr.minimum(rd, id_)
            i_s = i_s * dr.minimum(rs, is_)
        if t.quantity == "brdf":
            from fibertab.loaders.factored import BRDF_THETA_EDGE

            a0, a1 = self.phi_l_ends
            n_dot_l = dr.cos(dr.clip(tl, -BRDF_THETA_EDGE, BRDF_THETA_EDGE)) * dr.cos(dr.clip(pl, a0, a1))
            i_d, i_s = i_d / n_dot_l, i_s / n_dot_l
        return i_d, i_s


def jit_table(mi: Any, dr: Any, table: Any) -> JitTable:
    """The Dr.Jit arrays of ``table``, dense or factored."""
    if getattr(table, "kind", "dense") == "factored":
        return FactoredJitTable(mi, dr, table)
    return JitTable(mi, dr, table)

__all__ = ["JitTable", "FactoredJitTable", "jit_table"]
