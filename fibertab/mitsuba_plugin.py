"""A Mitsuba 3 BSDF that shades with a fibertab table: the plugin ``fibertab``.

>>> import mitsuba as mi
>>> mi.set_variant("scalar_rgb")                      # or llvm_ad_rgb, cuda_ad_rgb  # doctest: +SKIP
>>> import fibertab.mitsuba_plugin
>>> fibertab.mitsuba_plugin.register()                                              # doctest: +SKIP
>>> bsdf = mi.load_dict({"type": "fibertab", "filename": "silk.exr", "height": 0.8,
...                      "diffuse_reflectance": {"type": "rgb", "value": [0.7, 0.1, 0.1]},
...                      "specular_reflectance": 0.3})                              # doctest: +SKIP

Properties: ``filename`` (the table), ``diffuse_reflectance`` k_d and ``specular_reflectance``
k_s (colours or textures; 0.5 and 0.5), ``height`` (H in [0, √3] for a 5-D hast2006 table; 0 by
default), and ``topology``, a texture whose value b ∈ [0, 1] is a topology-map texel:
H_eff = clamp(height + 0.5·b − 0.25, 0, √3) (MODEL.md §6.1).

The fibre frame is the shading frame: T = ``si.sh_frame.s`` (the surface's ∂p/∂u direction, made
orthogonal to the shading normal), N = ``si.sh_frame.n``, B = N × T = ``si.sh_frame.t``; so the
fibres run along the u direction of the shape's parameterisation (around a sphere's axis, along
a rectangle's x axis).

``eval`` returns f·cos θ_o, Mitsuba's convention, with L = ``wo`` (towards the light) and
V = ``si.wi`` (towards the viewer) in radiance transport:

    eval = k_d/π · I_d(L, V; H) + k_s · I_s(L, V; H),

where (I_d, I_s) is the table's value for an intensity table, I = f·(N·L), and the stored BRDF
times N·L for a BRDF table, both interpolated exactly as :meth:`fibertab.table.Table.eval` does.
The 1/π makes k_d the albedo of the fibres' Lambertian surface (MODEL.md §7). Importance
transport evaluates the adjoint f(L = wi, V = wo)·cos θ_o. ``sample`` draws wo from the cosine
distribution over the upper hemisphere (pdf cos θ_o / π) and returns eval / pdf.

JIT variants look the table up with Dr.Jit gathers (a binary search per axis, then the 2^k
corners), scalar variants with NumPy through :meth:`~fibertab.table.Table.eval_angles`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from fibertab.errors import FibertabError, ParameterError
from fibertab.models.base import SQRT3

PLUGIN = "fibertab"
DEFAULT_DIFFUSE = 0.5
DEFAULT_SPECULAR = 0.5

_classes: dict[str, type] = {}
_tables: dict[tuple[str, int, int], Any] = {}


def _mitsuba() -> Any:
    try:
        import mitsuba as mi
    except ImportError as exc:  # pragma: no cover - an optional extra
        raise FibertabError(f"Mitsuba 3 is not installed ({exc}); install fibertab[mitsuba]") from None
    if mi.variant() is None:
        raise ParameterError("choose a Mitsuba variant first, e.g. mi.set_variant('scalar_rgb')")
    return mi


def load_table(path: str | os.PathLike[str]) -> Any:
    """The :class:`~fibertab.table.Table` at ``path``, loaded once per file version."""
    from fibertab.table import load

    p = Path(path).resolve()
    try:
        st = p.stat()
    except OSError:
        return load(p)  # raises the loader's clear error
    key = (str(p), st.st_mtime_ns, st.st_size)
    if key not in _tables:
        _tables.clear()  # keep one table: they are large
        _tables[key] = load(p)
    return _tables[key]


def register(name: str = PLUGIN) -> None:
    """Register the BSDF under ``name`` for the current Mitsuba variant (set one first)."""
    mi = _mitsuba()
    cls = bsdf_class()
    mi.register_bsdf(name, lambda props: cls(props))


def bsdf_class() -> type:
    """The plugin's class for the current Mitsuba variant (each variant has its own mi.BSDF)."""
    mi = _mitsuba()
    variant = mi.variant()
    if variant not in _classes:
        _classes[variant] = _make_class(mi)
    return _classes[variant]


def _make_class(mi: Any) -> type:
    import drjit as dr

    jit = not variant_is_scalar(mi.variant())
    flags = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.Anisotropic

    class FibertabBSDF(mi.BSDF):  # type: ignore[misc, valid-type]
        """Shading with a fibertab table (see :mod:`fibertab.mitsuba_plugin`)."""

        def __init__(self, props: Any) -> None:
            mi.BSDF.__init__(self, props)
            if "filename" not in props:
                raise ParameterError("the fibertab BSDF needs a 'filename': the table to shade with")
            self.filename = str(props["filename"])
            self.table = load_table(self.filename)
            self.kd = props.get_texture("diffuse_reflectance", DEFAULT_DIFFUSE)
            self.ks = props.get_texture("specular_reflectance", DEFAULT_SPECULAR)
            self.topology = props.get_texture("topology") if "topology" in props else None
            self.height = float(props.get("height", self.table.fixed_height or 0.0))
            if not 0.0 <= self.height <= SQRT3 + 1e-9:
                raise ParameterError(f"height must lie in [0, √3]; got {self.height}")
            if not self.table.has_height:
                if self.topology is not None:
                    raise ParameterError(f"'{self.filename}' is a 4-D table without an H axis: no topology map")
                if "height" in props and self.table.fixed_height is not None \
                        and abs(self.height - self.table.fixed_height) > 1e-6:
                    raise ParameterError(f"'{self.filename}' holds H = {self.table.fixed_height} only")
            self.brdf = self.table.quantity == "brdf"
            if jit:
                self._upload()
            self.m_flags = flags
            self.m_components = [flags]

        # --- the table lookup --------------------------------------------------------------

        def _upload(self) -> None:
            t = self.table
            flat = np.ascontiguousarray(t.data, dtype=np.float32).reshape(-1, 2)
            self.jd = mi.Float(np.ascontiguousarray(flat[:, 0]))
            self.js = mi.Float(np.ascontiguousarray(flat[:, 1]))
            self.jaxes = [mi.Float(a.samples.astype(np.float32)) for a in t.axes]
            self.jcounts = [a.count for a in t.axes]
            self.jends = [(float(np.float32(a.samples[0])), float(np.float32(a.samples[-1]))) for a in t.axes]
            dims = t.data.shape[:-1]
            self.jstrides = [int(s) for s in np.cumprod((1,) + dims[:0:-1])[::-1]]

        def _locate(self, k: int, x: Any) -> tuple[Any, Any]:
            # largest i ≤ n − 2 with s[i] ≤ x (x clamped to the samples), by binary search
            s, n = self.jaxes[k], self.jcounts[k]
            x = dr.clip(x, self.jends[k][0], self.jends[k][1])
            lo = dr.zeros(mi.UInt32, dr.width(x))
            hi = lo + (n - 1)
            for _ in range(max(1, math.ceil(math.log2(n - 1)) if n > 2 else 1)):
                mid = (lo + hi) >> 1
                right = dr.gather(mi.Float, s, mid) <= x
                open_ = (hi - lo) > 1
                lo = dr.select(open_ & right, mid, lo)
                hi = dr.select(open_ & ~right, mid, hi)
            s0 = dr.gather(mi.Float, s, lo)
            s1 = dr.gather(mi.Float, s, lo + 1)
            return lo, (x - s0) / (s1 - s0)

        def _lookup_jit(self, coords: list[Any], active: Any) -> tuple[Any, Any]:
            located = [self._locate(k, x) for k, x in enumerate(coords)]
            d = dr.zeros(mi.Float, dr.width(coords[0]))
            s = dr.zeros(mi.Float, dr.width(coords[0]))
            for corner in range(1 << len(located)):
                w = mi.Float(1.0)
                idx = dr.zeros(mi.UInt32, dr.width(coords[0]))
                for k, (i, t) in enumerate(located):
                    up = (corner >> k) & 1
                    w = w * (t if up else 1.0 - t)
                    idx = idx + (i + up) * self.jstrides[k]
                d += w * dr.gather(mi.Float, self.jd, idx, active)
                s += w * dr.gather(mi.Float, self.js, idx, active)
            return d, s

        def _intensities(self, si: Any, L: Any, V: Any, active: Any) -> tuple[Any, Any]:
            """(I_d, I_s) for local-frame L, V: the stored values, times N·L for a BRDF table."""
            H: Any = self.height
            if self.topology is not None:
                b = self.topology.eval_1(si, active)
                H = dr.clip(self.height + 0.5 * b - 0.25, 0.0, SQRT3)
            tl, pl = dr.asin(dr.clip(L.x, -1.0, 1.0)), dr.atan2(L.y, L.z)
            tv, pe = dr.asin(dr.clip(V.x, -1.0, 1.0)), dr.atan2(V.y, V.z)
            if jit:
                coords = [tl, pl, tv, pe] + ([mi.Float(H) + dr.zeros(mi.Float, dr.width(tl))]
                                             if self.table.has_height else [])
                d, s = self._lookup_jit(coords, active)
            else:
                ds = self.table.eval_angles(float(tl), float(pl), float(tv), float(pe),
                                            float(H) if self.table.has_height else None)
                d, s = float(ds[0]), float(ds[1])
            if self.brdf:
                d, s = d * L.z, s * L.z
            return d, s

        # --- the BSDF interface ------------------------------------------------------------

        def eval(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> Any:
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            active = active & (cos_i > 0.0) & (cos_o > 0.0)
            importance = ctx.mode == mi.TransportMode.Importance
            L, V = (si.wi, wo) if importance else (wo, si.wi)
            i_d, i_s = self._intensities(si, L, V, active)
            value = self.kd.eval(si, active) * (i_d / math.pi) + self.ks.eval(si, active) * i_s
            if importance:  # f(L = wi, V = wo)·cos θ_o = I·cos θ_o / cos θ_i
                value = value * dr.select(active, cos_o / cos_i, 0.0)
            return dr.select(active, value, 0.0)

        def pdf(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> Any:
            cos_i = mi.Frame3f.cos_theta(si.wi)
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            return dr.select(active & (cos_i > 0.0) & (mi.Frame3f.cos_theta(wo) > 0.0), pdf, 0.0)

        def eval_pdf(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> tuple[Any, Any]:
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def sample(self, ctx: Any, si: Any, sample1: Any, sample2: Any, active: Any = True) -> tuple[Any, Any]:
            cos_i = mi.Frame3f.cos_theta(si.wi)
            active = active & (cos_i > 0.0)
            bs = mi.BSDFSample3f()
            bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
            bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection)
            bs.sampled_component = mi.UInt32(0)
            active = active & (bs.pdf > 0.0)
            value = self.eval(ctx, si, bs.wo, active)
            weight = dr.select(active, value / dr.select(active, bs.pdf, 1.0), 0.0)
            bs.pdf = dr.select(active, bs.pdf, 0.0)
            return bs, weight

        def to_string(self) -> str:
            return (f"FibertabBSDF[filename={self.filename!r}, model={self.table.model}, "
                    f"quantity={self.table.quantity}, height={self.height}, "
                    f"topology={'yes' if self.topology is not None else 'no'}]")

    return FibertabBSDF


def variant_is_scalar(variant: str) -> bool:
    return variant.startswith("scalar")


__all__ = ["register", "bsdf_class", "load_table", "PLUGIN", "variant_is_scalar"]
