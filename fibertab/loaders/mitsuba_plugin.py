"""A Mitsuba 3 BSDF that shades with a fibertab table: the plugin ``fibertab``.

>>> import mitsuba as mi
>>> mi.set_variant("scalar_rgb")                      # any variant: mono, RGB, spectral, polarised  # doctest: +SKIP
>>> import fibertab.loaders.mitsuba_plugin
>>> fibertab.loaders.mitsuba_plugin.register()                                              # doctest: +SKIP
>>> bsdf = mi.load_dict({"type": "fibertab", "filename": "silk.exr", "height": 0.8,
...                      "diffuse_reflectance": {"type": "rgb", "value": [0.7, 0.1, 0.1]},
...                      "specular_reflectance": 0.3})                              # doctest: +SKIP

Properties:

* ``filename``: the table, found through Mitsuba's file resolver (a scene file's folder and the
  folders given with ``-a``, as for any Mitsuba resource). Every instance that names the same
  file (and the same ``conserve_energy``) shares one table in memory, and in JIT variants one
  copy of its arrays.
* ``diffuse_reflectance`` k_d (the albedo of the fibres' Lambertian surface) and
  ``specular_reflectance`` k_s: colours or textures (0.5 and 0.5).
* ``height``: H in [0, √3] of a 5-D hast2006 table (0 by default); ``topology``: a texture of
  topology-map texels b ∈ [0, 1], H_eff = clamp(height + 0.5·b − 0.25, 0, √3) (MODEL.md §6.1).
  A texture whose stored values (a bitmap's data, a constant's or checkerboard's values) hold a
  texel outside [0, 1] or NaN is refused when the scene loads (FORMAT.md §9); what a lookup
  still meets outside [0, 1] (another texture's values) is saturated, and NaN taken as ½.
* The fibre tangent, in the shading frame (s = ∂p/∂u made orthogonal to the shading normal,
  t = n × s, n): ``tangent`` = ``"dpdu"`` (the default: fibres along u) or ``"dpdv"``; then
  turned about n by ``rotation`` (degrees; a number or a texture); or, instead of both,
  ``tangent_map``: a texture whose RGB c gives the tangent 2c − 1 in (s, t, n) coordinates
  (projected onto the surface), as a normal map gives a normal; or ``tangent_axis``: a
  world-space direction projected onto the surface at each point (smooth on meshes without UVs,
  whose ∂p/∂u is per triangle).
* ``sampling``: ``"mis"`` (the default: the tabulated lobe and the cosine by MIS) or ``"cosine"``
  (cosine sampling only, for comparisons).
* ``conserve_energy`` (false): shade with :meth:`fibertab.loaders.table.Table.energy_conserving`, so that
  k_d + k_s ≤ 1 keeps every albedo ≤ 1; by default the poster's unnormalised lobe.

Variants: the colours are the variant's own spectrum, as in Mitsuba's own BSDFs (an RGB colour
upsampled in spectral variants, its luminance in mono ones); a polarised variant gets the
depolariser, as Mitsuba's ``diffuse`` does; the sampler mixes its lobes by the colours' means.
``mi.traverse`` lists ``diffuse_reflectance``, ``specular_reflectance``, ``topology``,
``height`` and ``rotation`` (the numbers are Dr.Jit values in JIT variants, differentiable
through the lookup; read-only in scalar variants); an update checks them as loading does.
Errors while a scene loads: Mitsuba shows the message on the last line, after the Python stack
that nanobind appends to any error a Python plugin raises (a one-line error needs a C++ plugin).

Shading (docs/FORMAT.md §12): ``eval`` returns f_r·cos θ_o with L = ``wo`` (towards the light) and
V = ``si.wi`` in radiance transport,

    eval = k_d/π · I_d(L, V; H) + k_s · I_s(L, V; H),

(I_d, I_s) the table's intensities (a brdf table's values times N·L), interpolated exactly as
:meth:`fibertab.loaders.table.Table.eval` does; importance transport evaluates the adjoint
f_r(L = wi, V = wo)·cos θ_o. Two components, flagged and selectable through ``ctx.type_mask``
and ``ctx.component``: 0 = the diffuse (``DiffuseReflection``), 1 = the specular
(``GlossyReflection``). ``sample`` draws wo by one-sample MIS of the tabulated specular lobe and
the cosine distribution (:mod:`fibertab.loaders.shading`), ``pdf`` is that mixture's exact density.

Factored tables (docs/FORMAT.md §13) shade the same way: in JIT variants their lookup runs
from the factors D and Ĝ by the axes' closed-form index maps
(:class:`~fibertab.loaders.mitsuba_jit.FactoredJitTable`), and they are importance-sampled by
the same machinery as dense tables on the dense grid that
:meth:`FactoredTable.sampling_table <fibertab.loaders.factored.FactoredTable.sampling_table>`
fills from the factors, of :data:`FACTORED_SAMPLING_GRID` counts (so that a factored default
table's scene holds tens of MB, not the dense default's 0.8 GB; ``conserve_energy`` bounds the
albedo on that grid too).

JIT variants run the lookup and the sampler with Dr.Jit gathers (bench/bench_mitsuba.py, the
renders waited for and timed in turn: 1.5 to 2x the time of ``roughconductor`` on a 192 x 192,
32 spp sphere in llvm_ad_rgb, a factored table the least); scalar variants call the Python loader's one-point paths
(:meth:`~fibertab.loaders.table.Table.lookup`, :meth:`~fibertab.loaders.table.Table.pdf_one`,
:meth:`~fibertab.loaders.table.Table.draw_one`), tens of microseconds per call, far slower than a
built-in plugin: render with a JIT variant where speed matters.
"""

from __future__ import annotations

import math
import os
import weakref
from pathlib import Path
from typing import Any


from fibertab.errors import FibertabError, ParameterError
from fibertab.models.base import SQRT3

PLUGIN = "fibertab"
#: the dense grid (θ_L, φ_L, θ_V, φ_E counts, and the table's heights up to 23) on which the plugin
#: samples a factored table (FactoredTable.sampling_grid): the grid and the samplers of both
#: transport modes, with their Dr.Jit copies, take about 40 MB for a 5-D table (the dense default's
#: axes: 0.5 GB). θ matters most to the lobe: at n = 20 this grid's sampling has 1.75x the pixel
#: variance of the dense default's axes (and 1/140 of cosine sampling's)
FACTORED_SAMPLING_GRID = (20, 12, 20, 12)
DEFAULT_DIFFUSE = 0.5
DEFAULT_SPECULAR = 0.5
TANGENTS = ("dpdu", "dpdv")

_classes: dict[str, type] = {}
#: the tables in memory, shared by every instance that names the same file version
_tables: "weakref.WeakValueDictionary[tuple, Any]" = weakref.WeakValueDictionary()
#: per table and variant, the arrays uploaded for the JIT lookup and sampler
_uploads: "weakref.WeakKeyDictionary[Any, dict[str, Any]]" = weakref.WeakKeyDictionary()


def _mitsuba() -> Any:
    try:
        import mitsuba as mi
    except ImportError as exc:  # pragma: no cover - an optional extra
        raise FibertabError(f"Mitsuba 3 is not installed ({exc}); install fibertab[mitsuba]") from None
    if mi.variant() is None:
        raise ParameterError("choose a Mitsuba variant first, e.g. mi.set_variant('scalar_rgb')")
    return mi


def resolve(filename: str) -> Path:
    """``filename`` as Mitsuba's file resolver finds it (the scene's folder, ``-a`` paths)."""
    mi = _mitsuba()
    resolver = mi.file_resolver() if hasattr(mi, "file_resolver") else mi.Thread.thread().file_resolver()
    return Path(str(resolver.resolve(mi.filesystem.path(filename))))


def load_table(path: str | os.PathLike[str], conserve_energy: bool = False) -> Any:
    """The :class:`~fibertab.loaders.table.Table` at ``path``, loaded once per file version and kept while
    any instance uses it."""
    from fibertab.loaders.table import load

    p = Path(path).resolve()
    try:
        st = p.stat()
    except OSError:
        return load(p)  # raises the loader's clear error
    key = (str(p), st.st_mtime_ns, st.st_size, bool(conserve_energy))
    table = _tables.get(key)
    if table is None:
        table = load(p)
        if table.kind == "factored":  # sample on a grid whose sampler fits FACTORED_SAMPLING_MB
            table.sampling_grid = FACTORED_SAMPLING_GRID
        if conserve_energy:
            table = table.energy_conserving()
        _tables[key] = table
    return table


def light_clamp(table: Any) -> list[tuple[float, float]]:
    """The ranges a lookup clamps θ_L and φ_L to (what N·L is taken at in importance transport,
    as :meth:`~fibertab.loaders.table.Table.clamped_cos_light`): a dense table's θ_L and φ_L axes'
    outermost samples; a factored table's |θ_L| ≤ π/2 − 0.001 and its φ_L axis (docs/FORMAT.md §13.1)."""
    if getattr(table, "kind", "dense") == "factored":
        from fibertab.loaders.factored import BRDF_THETA_EDGE

        pa = table.axis("phi_l").samples
        return [(-BRDF_THETA_EDGE, BRDF_THETA_EDGE), (float(pa[0]), float(pa[-1]))]
    return [(float(a.samples[0]), float(a.samples[-1])) for a in table.axes[:2]]


def tables_in_memory() -> int:
    """How many tables the plugin holds now."""
    return len(_tables)


def _check_topology(mi: Any, texture: Any) -> None:
    """Refuse a topology texture whose stored values hold a texel outside [0, 1] or NaN (FORMAT.md
    §9), as the other loaders refuse such texels; a lookup cannot raise per pixel."""
    import numpy as np

    from fibertab.topology import check_texels

    for key, value in mi.traverse(texture).items():
        if key.split(".")[-1] in ("data", "value"):
            try:
                check_texels(np.asarray(value, dtype=np.float64))
            except ParameterError as exc:
                raise ParameterError(f"the 'topology' texture ({key}): {exc}") from None


def register(name: str = PLUGIN) -> None:
    """Register the BSDF under ``name`` for the current Mitsuba variant (set one first)."""
    mi = _mitsuba()
    cls = bsdf_class()

    def construct(props: Any) -> Any:
        try:
            return cls(props)
        except (FibertabError, ValueError, KeyError, TypeError) as exc:
            # one line for the scene's author, not the plugin's traceback
            raise FibertabError(f"fibertab BSDF: {exc}").with_traceback(None) from None

    mi.register_bsdf(name, construct)


def bsdf_class() -> type:
    """The plugin's class for the current Mitsuba variant (each variant has its own mi.BSDF)."""
    mi = _mitsuba()
    variant = mi.variant()
    if variant not in _classes:
        _classes[variant] = _make_class(mi)
    return _classes[variant]


def _make_class(mi: Any) -> type:
    import drjit as dr

    from fibertab.loaders.shading import INV_PI

    jit = not variant_is_scalar(mi.variant())
    polarized = bool(mi.is_polarized)
    F = mi.BSDFFlags

    def black() -> Any:
        return mi.UnpolarizedSpectrum(0.0)

    def radiance(value: Any) -> Any:
        # the variant's Spectrum: a polarised one gets the depolariser, as Mitsuba's diffuse does
        return mi.depolarizer(value) if polarized else value

    def mean(colour: Any) -> Any:
        # the mean over the colour channels (1 in mono, 3 in RGB, the wavelengths in spectral)
        n = len(colour)
        return sum(colour[k] for k in range(n)) / n
    diffuse_flags = F.DiffuseReflection | F.FrontSide
    glossy_flags = F.GlossyReflection | F.FrontSide | F.Anisotropic

    class FibertabBSDF(mi.BSDF):  # type: ignore[misc, valid-type]
        """Shading with a fibertab table (see :mod:`fibertab.loaders.mitsuba_plugin`)."""

        def __init__(self, props: Any) -> None:
            mi.BSDF.__init__(self, props)
            if "filename" not in props:
                raise ParameterError("it needs a 'filename': the table to shade with")
            self.filename = str(props["filename"])
            self.conserve_energy = bool(props.get("conserve_energy", False))
            self.path = resolve(self.filename)
            self.table = load_table(self.path, self.conserve_energy)
            self.kd = props.get_texture("diffuse_reflectance", DEFAULT_DIFFUSE)
            self.ks = props.get_texture("specular_reflectance", DEFAULT_SPECULAR)
            self.topology = props.get_texture("topology") if "topology" in props else None
            if self.topology is not None:
                _check_topology(mi, self.topology)
            self.height = float(props.get("height", self.table.fixed_height or 0.0))
            if not 0.0 <= self.height <= SQRT3 + 1e-9:
                raise ParameterError(f"height must lie in [0, √3]; got {self.height}")
            if not self.table.has_height:
                if self.topology is not None:
                    raise ParameterError(f"'{self.filename}' is a 4-D table without an H axis: no topology map")
                if "height" in props and self.table.fixed_height is not None \
                        and abs(self.height - self.table.fixed_height) > 1e-6:
                    raise ParameterError(f"'{self.filename}' holds H = {self.table.fixed_height} only")
            self.tangent = str(props.get("tangent", "dpdu"))
            if self.tangent not in TANGENTS:
                raise ParameterError(f"tangent must be one of {', '.join(TANGENTS)}; got {self.tangent!r}")
            self.rotation = None
            if "rotation" in props:
                self.rotation = props.get_texture("rotation") if props.type("rotation") != mi.Properties.Type.Float \
                    else float(props["rotation"])
            self.tangent_map = props.get_texture("tangent_map") if "tangent_map" in props else None
            self.tangent_axis = None
            if "tangent_axis" in props:
                ax = [float(x) for x in props["tangent_axis"]]
                norm = math.sqrt(sum(x * x for x in ax))
                if len(ax) != 3 or not norm > 0.0:
                    raise ParameterError(f"tangent_axis must be a non-zero 3-D vector; got {ax}")
                self.tangent_axis = mi.Vector3f(*(x / norm for x in ax))
            given = [k for k in ("tangent_map", "tangent_axis") if k in props]
            if len(given) > 1 or (given and ("rotation" in props or "tangent" in props)):
                raise ParameterError("give one of tangent_map, tangent_axis, or tangent/rotation")
            from fibertab.loaders.sampling import check_strategy

            self.sampling = check_strategy(str(props.get("sampling", "mis")))
            self.brdf = self.table.quantity == "brdf"
            self.l_ends = light_clamp(self.table)
            if jit:
                self._upload()
            self.m_components = [diffuse_flags, glossy_flags]
            self.m_flags = diffuse_flags | glossy_flags
            if jit:  # Dr.Jit values, so that mi.traverse can set them and differentiate through them
                self.height = mi.Float(self.height)
                if isinstance(self.rotation, float):
                    self.rotation = mi.Float(self.rotation)

        # --- scene parameters (mi.traverse) -------------------------------------------------

        def traverse(self, callback: Any) -> None:
            """The colours, the topology map, the height and the rotation, differentiable in JIT
            variants (where they are Dr.Jit values; in scalar variants the numbers are read-only),
            and the height only where the table has an H axis."""
            D = +mi.ParamFlags.Differentiable
            fixed = +mi.ParamFlags.ReadOnly | +mi.ParamFlags.NonDifferentiable
            callback.put("diffuse_reflectance", self.kd, D)
            callback.put("specular_reflectance", self.ks, D)
            if self.topology is not None:
                callback.put("topology", self.topology, D)
            callback.put("height", self.height, D if jit and self.table.has_height else fixed)
            if self.rotation is not None:
                number = not isinstance(self.rotation, mi.Texture)
                callback.put("rotation", self.rotation, fixed if number and not jit else D)

        def parameters_changed(self, keys: Any = ()) -> None:
            if "topology" in keys and self.topology is not None:  # new texels: the load's check again
                _check_topology(mi, self.topology)
            if "height" in keys:
                h = dr.detach(self.height)
                if not bool(dr.all((h >= 0.0) & (h <= SQRT3 + 1e-6), axis=None)):
                    raise ParameterError(f"height must lie in [0, √3]; got {h}")

        # --- the fibre frame ---------------------------------------------------------------

        def _frame(self, si: Any, active: Any) -> tuple[Any, Any]:
            """(cos, sin) of the fibre tangent's angle from sh_frame.s about the normal."""
            if self.tangent_map is not None:
                m = self.tangent_map.eval(si, active)
                x, y = 2.0 * m[0] - 1.0, 2.0 * m[1] - 1.0
                r = dr.sqrt(x * x + y * y)
                ok = r > 1e-8
                return dr.select(ok, x / dr.select(ok, r, 1.0), 1.0), dr.select(ok, y / dr.select(ok, r, 1.0), 0.0)
            if self.tangent_axis is not None:  # a world direction projected onto the surface
                a = si.to_local(self.tangent_axis)
                r = dr.sqrt(a.x * a.x + a.y * a.y)
                ok = r > 1e-8
                return dr.select(ok, a.x / dr.select(ok, r, 1.0), 1.0), dr.select(ok, a.y / dr.select(ok, r, 1.0), 0.0)
            angle: Any = 0.5 * math.pi if self.tangent == "dpdv" else 0.0
            if self.rotation is not None:
                rot = self.rotation.eval_1(si, active) if isinstance(self.rotation, mi.Texture) else self.rotation
                angle = angle + rot * (math.pi / 180.0)
            if isinstance(angle, float):
                return math.cos(angle), math.sin(angle)
            return dr.cos(angle), dr.sin(angle)

        @staticmethod
        def _to_fibre(w: Any, c: Any, s: Any) -> Any:
            if isinstance(c, float) and c == 1.0 and s == 0.0:
                return w
            return mi.Vector3f(c * w.x + s * w.y, -s * w.x + c * w.y, w.z)

        @staticmethod
        def _from_fibre(w: Any, c: Any, s: Any) -> Any:
            if isinstance(c, float) and c == 1.0 and s == 0.0:
                return w
            return mi.Vector3f(c * w.x - s * w.y, s * w.x + c * w.y, w.z)

        def _H(self, si: Any, active: Any) -> Any:
            if self.topology is None:
                return self.height
            b = self.topology.eval_1(si, active)
            b = dr.select(dr.isnan(b), 0.5, dr.clip(b, 0.0, 1.0))  # as a shader does (FORMAT.md §9)
            return dr.clip(self.height + 0.5 * b - 0.25, 0.0, SQRT3)

        def _enabled(self, ctx: Any) -> tuple[bool, bool]:
            return bool(ctx.is_enabled(F.DiffuseReflection, 0)), bool(ctx.is_enabled(F.GlossyReflection, 1))

        # --- the table lookup (JIT) --------------------------------------------------------

        def _upload(self) -> None:
            key = mi.variant()
            per_table = _uploads.setdefault(self.table, {})
            if key not in per_table:
                from fibertab.loaders.mitsuba_jit import jit_table

                per_table[key] = jit_table(mi, dr, self.table)
            self.j = per_table[key]

        # --- values ------------------------------------------------------------------------

        def _intensities(self, H: Any, L: Any, V: Any, active: Any) -> tuple[Any, Any]:
            """(I_d, I_s) for fibre-frame L, V: the stored values, times N·L for a BRDF table."""
            tl, pl = dr.asin(dr.clip(L.x, -1.0, 1.0)), dr.atan2(L.y, L.z)
            tv, pe = dr.asin(dr.clip(V.x, -1.0, 1.0)), dr.atan2(V.y, V.z)
            if jit:
                coords = [tl, pl, tv, pe] + ([mi.Float(H) + dr.zeros(mi.Float, dr.width(tl))]
                                             if self.table.has_height else [])
                d, s = self.j.lookup(coords, active)
            else:
                if not active:
                    return 0.0, 0.0
                d, s = self.table.lookup(*((float(tl), float(pl), float(tv), float(pe))
                                           + ((float(H),) if self.table.has_height else ())))
            if self.brdf:
                d, s = d * L.z, s * L.z
            return d, s

        def _cos_light(self, L: Any) -> Any:
            # N·L at the angles a lookup clamps to (see Table.clamped_cos_light)
            if self.brdf:
                return L.z
            tl, pl = dr.asin(dr.clip(L.x, -1.0, 1.0)), dr.atan2(L.y, L.z)
            (a0, a1), (b0, b1) = self.l_ends
            return dr.maximum(dr.cos(dr.clip(tl, a0, a1)) * dr.cos(dr.clip(pl, b0, b1)), L.z)

        def eval(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> Any:
            has_d, has_s = self._enabled(ctx)
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            active = active & (cos_i > 0.0) & (cos_o > 0.0)
            if not (has_d or has_s) or (not jit and not active):
                return radiance(black())
            importance = ctx.mode == mi.TransportMode.Importance
            c, s = self._frame(si, active)
            L, V = (si.wi, wo) if importance else (wo, si.wi)
            L, V = self._to_fibre(L, c, s), self._to_fibre(V, c, s)
            i_d, i_s = self._intensities(self._H(si, active), L, V, active)
            value = black()
            if has_d:
                value = value + self.kd.eval(si, active) * (i_d * INV_PI)
            if has_s:
                value = value + self.ks.eval(si, active) * i_s
            if importance:  # f(L = wi, V = wo)·cos θ_o
                value = value * dr.select(active, cos_o / self._cos_light(L), 0.0)
            return radiance(dr.select(active, value, 0.0))

        def _colours(self, si: Any, active: Any, has_d: bool, has_s: bool) -> tuple[Any, Any]:
            kd = self.kd.eval(si, active) if has_d else black()
            ks = self.ks.eval(si, active) if has_s else black()
            return mean(kd), mean(ks)

        def pdf(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> Any:
            has_d, has_s = self._enabled(ctx)
            cos_i = mi.Frame3f.cos_theta(si.wi)
            active = active & (cos_i > 0.0) & (mi.Frame3f.cos_theta(wo) > 0.0)
            if not (has_d or has_s) or (not jit and not active):
                return mi.Float(0.0)
            c, s = self._frame(si, active)
            out, other = self._to_fibre(si.wi, c, s), self._to_fibre(wo, c, s)
            mode = "importance" if ctx.mode == mi.TransportMode.Importance else "radiance"
            kd, ks = self._colours(si, active, has_d, has_s)
            H = self._H(si, active)
            if jit:
                p = self.j.pdf(mode, out, other, kd, ks, H, active, self.sampling)
            else:
                p = self.table.pdf_one((out[0], out[1], out[2]), (other[0], other[1], other[2]),
                                       float(kd), float(ks), float(H), mode, self.sampling)
            return dr.select(active, p, 0.0)

        def eval_pdf(self, ctx: Any, si: Any, wo: Any, active: Any = True) -> tuple[Any, Any]:
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def sample(self, ctx: Any, si: Any, sample1: Any, sample2: Any, active: Any = True) -> tuple[Any, Any]:
            has_d, has_s = self._enabled(ctx)
            cos_i = mi.Frame3f.cos_theta(si.wi)
            active = active & (cos_i > 0.0)
            bs = dr.zeros(mi.BSDFSample3f)
            if not (has_d or has_s) or (not jit and not active):
                return bs, radiance(black())
            c, s = self._frame(si, active)
            out = self._to_fibre(si.wi, c, s)
            mode = "importance" if ctx.mode == mi.TransportMode.Importance else "radiance"
            kd, ks = self._colours(si, active, has_d, has_s)
            H = self._H(si, active)
            if jit:
                w, lobe = self.j.sample(mode, out, kd, ks, H, sample1, sample2, active, self.sampling)
            else:
                wf, lobe = self.table.draw_one((out[0], out[1], out[2]), (sample1, sample2[0], sample2[1]),
                                               float(kd), float(ks), float(H), mode, self.sampling)
                w = mi.Vector3f(*wf)
            bs.wo = self._from_fibre(w, c, s)
            bs.eta = 1.0
            bs.sampled_component = dr.select(lobe, mi.UInt32(1), mi.UInt32(0))
            bs.sampled_type = dr.select(lobe, mi.UInt32(+F.GlossyReflection), mi.UInt32(+F.DiffuseReflection))
            value, bs.pdf = self.eval_pdf(ctx, si, bs.wo, active)
            active = active & (bs.pdf > 0.0)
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


__all__ = ["register", "bsdf_class", "load_table", "resolve", "tables_in_memory", "light_clamp", "PLUGIN",
           "FACTORED_SAMPLING_GRID", "TANGENTS",
           "variant_is_scalar"]
