"""Tables on the GPU: upload a :class:`~fibertab.loaders.table.Table` to moderngl textures and look it up
in GLSL with the shipped include ``fibertab/loaders/glsl/fibertab.glsl``.

>>> import moderngl, fibertab, fibertab.loaders.gl
>>> ctx = moderngl.create_standalone_context(backend="egl")                 # doctest: +SKIP
>>> prog = ctx.program(vertex_shader=vs, fragment_shader=fibertab.loaders.gl.expand_includes(fs))  # doctest: +SKIP
>>> gpu = fibertab.loaders.gl.upload(ctx, fibertab.load("silk.exr"))                # doctest: +SKIP
>>> gpu.bind(prog)       # textures on units 0 and 1, the ft_* uniforms set  # doctest: +SKIP

The include interpolates exactly as the Python loader does (multilinear in the axes' own
samples, clamped), reading texels with ``texelFetch``: no hardware filtering, so any sample
spacing works and the result does not depend on the driver's filtering precision.

Texture layout. GL limits a 2-D texture to ``GL_MAX_TEXTURE_SIZE`` texels a side (16384 on
Mesa and current desktop GPUs; 4.5 core guarantees 16384) and an array texture to
``GL_MAX_ARRAY_TEXTURE_LAYERS`` layers (≥ 2048), while a 3-D texture is limited to
``GL_MAX_3D_TEXTURE_SIZE`` a side (often only 2048). A 5-D table does not fit one 3-D texture of
its own shape, so the cells, flattened in canonical order, fill the rows of an RG32F 2-D array
texture: ``width`` texels a row (8192 unless the limit is smaller), as many rows per layer as
the limit allows, then the next layer. The default table (35.6 M cells) is one 8192 × 4347
layer, 285 MB. The sample positions go to a small R32F texture, one row per axis.

Factored tables (docs/FORMAT.md §13) upload as two 3-D textures with hardware (trilinear)
filtering: ``ft_D`` (φ_E, φ_L, H) holding D, and ``ft_G`` (φ_E, φ_L, H·n_r + j) holding Ĝ
(one slab of n_r planes per height; the two heights around H are two fetches and a mix). Each
axis maps to its texel coordinate in closed form (its sampling's warp, three uniforms), so a
lookup is 3 filtered fetches and no search; the factored default (56 × 64 × 30 heights, 14 r
samples) is 6.5 MB. Filtering runs at the GPU's sub-texel weight precision: many GPUs quantise
the weights to 8 bits, so a lookup may differ from the Python loader by up to 1/256 of the step
between neighbouring texels along each filtered axis (:func:`filter_error_bound`); Mesa's
llvmpipe filters float textures in float32.

The include serves both kinds. By default the uniform ``ft_kind``, which :meth:`GLTable.bind`
sets, picks the path at run time, so a program compiled once shades with either kind; then the
samplers of the other kind are pointed at the context's last two texture units (which nothing
else should use), since GL forbids samplers of different types on one unit. A program compiled
from ``glsl_source(kind)`` or ``expand_includes(source, kind)`` has the kind as a constant
(``#define FT_FACTORED 1`` or ``0``) and only that path.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fibertab.errors import FibertabError, ParameterError

#: texels per row of the data texture (unless GL_MAX_TEXTURE_SIZE is smaller)
DEFAULT_WIDTH = 8192
INCLUDE = "fibertab.glsl"
# the include line, optionally followed by a // or /* */ comment (as the README prints it)
_INCLUDE_LINE = re.compile(r'^[ \t]*#[ \t]*include[ \t]+["<]fibertab\.glsl[">][ \t]*(//[^\n]*|/\*.*?\*/[ \t]*)?$',
                           re.MULTILINE)
#: texel types of the data texture: 32-bit floats, or half floats (half the memory; lossless for
#: tables exported with --precision half)
DTYPES = {"f4": np.float32, "f2": np.float16}


class GLError(FibertabError, RuntimeError):
    """A table that does not fit the OpenGL context's limits."""


def glsl_path() -> Path:
    """The include's path (inside the installed package)."""
    return Path(str(resources.files("fibertab.loaders") / "glsl" / INCLUDE))


KINDS = ("dense", "factored")


def _kind_define(kind: Any) -> str:
    if kind is None:
        return ""
    name = getattr(kind, "kind", kind)  # a table, or its kind's name
    if name not in KINDS:
        raise ParameterError(f"unknown table kind {name!r}; choose one of: {', '.join(KINDS)}")
    text = f"#define FT_FACTORED {int(name == 'factored')}\n"
    table = getattr(kind, "table", kind)  # a GLFactoredTable's table, or the table itself
    if name == "factored" and not isinstance(table, str):
        from fibertab.axes import HEIGHT_AXIS

        by_name = {a.name: a for a in table.axes}
        warps = [WARP_CODES[by_name[n].sampling] if n in by_name else 0 for n in ("phi_l", "phi_e", HEIGHT_AXIS)]
        warps.append(WARP_CODES[table.r_axis.sampling])
        text += (f"#define FT_WARPS int[4]({', '.join(map(str, warps))})\n"
                 f"#define FT_POW_D {float(table.power_d)!r}\n#define FT_POW_S {float(table.power_s)!r}\n"
                 f"#define FT_BRDF {int(table.quantity == 'brdf')}\n")
    return text


def glsl_source(kind: Any = None) -> str:
    """The text of ``fibertab.glsl``: paste it after your shader's ``#version`` line.

    ``kind`` (``"dense"``, ``"factored"`` or a table) compiles only that kind's path (a
    ``#define FT_FACTORED`` line first); None (the default) keeps both, chosen at run time. A
    factored table (or its upload) also fixes its axes' warps, its powers a and b and its quantity
    as constants (a program compiled so shades tables that share them)."""
    return _kind_define(kind) + (resources.files("fibertab.loaders") / "glsl" / INCLUDE).read_text(encoding="utf-8")


def expand_includes(source: str, kind: Any = None) -> str:
    """``source`` with a line ``#include "fibertab.glsl"`` replaced by the include's text
    (:func:`glsl_source` of ``kind``).

    GLSL has no ``#include`` of its own; this is the one substitution fibertab's shaders need.
    """
    if not _INCLUDE_LINE.search(source):
        raise ParameterError('the shader has no line #include "fibertab.glsl" to expand')
    text = glsl_source(kind)
    return _INCLUDE_LINE.sub(lambda m: text, source, count=1)


def register_include(ctx: Any, kind: Any = None) -> None:
    """Let moderngl resolve ``#include "fibertab.glsl"`` itself in ``ctx``'s programs."""
    ctx.includes[INCLUDE] = glsl_source(kind)


def limits(ctx: Any) -> dict[str, int]:
    """The context's texture limits that decide the layout."""
    info = ctx.info
    return {"max_texture_size": int(info["GL_MAX_TEXTURE_SIZE"]),
            "max_array_texture_layers": int(info["GL_MAX_ARRAY_TEXTURE_LAYERS"]),
            "max_3d_texture_size": int(info.get("GL_MAX_3D_TEXTURE_SIZE", 256)),
            "max_texture_units": int(info.get("GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS", 48))}


def _texel_dtype(table: Any, dtype: str) -> str:
    """The texel type of an upload: ``dtype``, or with "auto" the table's own pixel type."""
    if dtype == "auto":
        dtype = "f2" if table.meta.get("pixel_type") == "float16" else "f4"
    if dtype not in DTYPES:
        raise ParameterError(f"unknown texel type {dtype!r}; choose one of: auto, {', '.join(DTYPES)}")
    return dtype


def _spare_units(ctx: Any) -> tuple[int, int]:
    """The two texture units that the other kind's samplers point at (the context's last two)."""
    n = limits(ctx)["max_texture_units"]
    return n - 1, n - 2


def _set_uniforms(program: Any, values: dict[str, Any]) -> None:
    for name, v in values.items():
        if name not in program:  # a uniform the shader does not use is optimised away
            continue
        if isinstance(v, (list, tuple)):
            arr = np.asarray(v)
            program[name].write(arr.astype(np.int32 if arr.dtype.kind in "iub" else np.float32).tobytes())
        else:
            program[name].value = v


@dataclass(frozen=True)
class Layout:
    """Where cell c lies: texel (c mod width, (c div width) mod rows, c div (width·rows))."""

    cells: int
    width: int
    rows: int
    layers: int

    @classmethod
    def plan(cls, cells: int, max_size: int, max_layers: int, width: int | None = None,
             rows: int | None = None) -> "Layout":
        w = min(width if width is not None else DEFAULT_WIDTH, max_size, max(cells, 1))
        total_rows = math.ceil(cells / w)
        r = min(rows if rows is not None else max_size, max_size, total_rows)
        layers = math.ceil(total_rows / r)
        if w < 1 or r < 1:
            raise ParameterError(f"a texture needs width and rows ≥ 1; got {w} and {r}")
        if layers > max_layers:
            raise GLError(f"a table of {cells} cells needs {layers} texture layers of {w} x {r} texels; "
                          f"this OpenGL context allows {max_layers} (GL_MAX_ARRAY_TEXTURE_LAYERS)")
        if cells >= 2**31:
            raise GLError(f"a table of {cells} cells does not fit the shader's 32-bit cell index")
        return cls(cells, w, r, layers)


class GLTable:
    """A table uploaded to moderngl textures; :meth:`bind` makes it the one a program looks up."""

    kind = "dense"

    def __init__(self, ctx: Any, table: Any, *, width: int | None = None, rows: int | None = None,
                 dtype: str = "auto") -> None:
        lim = limits(ctx)
        self.ctx = ctx
        self.dtype = dtype = _texel_dtype(table, dtype)
        data = np.ascontiguousarray(table.data, dtype=np.float32)
        dims = data.shape[:-1]
        if len(dims) not in (4, 5):
            raise ParameterError(f"a fibertab table has 4 or 5 axes; got {len(dims)}")
        n_max = max(dims)
        if n_max > lim["max_texture_size"]:
            raise GLError(f"an axis of {n_max} samples exceeds GL_MAX_TEXTURE_SIZE = {lim['max_texture_size']}")
        self.layout = Layout.plan(math.prod(dims), lim["max_texture_size"], lim["max_array_texture_layers"],
                                  width, rows)
        lay = self.layout
        texels = np.zeros((lay.width * lay.rows * lay.layers, 2), dtype=DTYPES[dtype])
        texels[:lay.cells] = data.reshape(-1, 2)
        self.data = ctx.texture_array((lay.width, lay.rows, lay.layers), 2, texels.tobytes(), dtype=dtype)
        axes = np.zeros((len(dims), n_max), dtype=np.float32)
        for k, a in enumerate(table.axes):
            axes[k, :a.count] = a.samples
        self.axes = ctx.texture((n_max, len(dims)), 1, axes.tobytes(), dtype="f4")
        for tex in (self.data, self.axes):
            tex.filter = (ctx.NEAREST, ctx.NEAREST)
            tex.repeat_x = tex.repeat_y = False
        self.dims = len(dims)
        self.first = [float(a.samples[0]) for a in table.axes] + [0.0] * (5 - len(dims))
        self.last = [float(a.samples[-1]) for a in table.axes] + [0.0] * (5 - len(dims))
        self.count = list(dims) + [1] * (5 - len(dims))
        strides = np.cumprod((1,) + dims[:0:-1])[::-1]
        self.stride = [int(s) for s in strides] + [0] * (5 - len(dims))
        self.table = table

    @property
    def nbytes(self) -> int:
        lay = self.layout
        texel = 2 * np.dtype(DTYPES[self.dtype]).itemsize
        return lay.width * lay.rows * lay.layers * texel + self.axes.width * self.axes.height * 4

    def bind(self, program: Any, data_unit: int = 0, axes_unit: int = 1) -> None:
        """Bind the textures to the given units and set the ``ft_*`` uniforms of ``program``."""
        self.data.use(location=data_unit)
        self.axes.use(location=axes_unit)
        spare, _ = _spare_units(self.ctx)
        values: dict[str, Any] = {"ft_data": data_unit, "ft_axes": axes_unit, "ft_dims": self.dims,
                                  "ft_width": self.layout.width, "ft_rows": self.layout.rows,
                                  "ft_count": self.count, "ft_stride": self.stride, "ft_first": self.first,
                                  "ft_last": self.last,
                                  "ft_brdf": int(self.table.quantity == "brdf"), "ft_kind": 0,
                                  "ft_D": spare, "ft_G": spare}
        _set_uniforms(program, values)

    def release(self) -> None:
        self.data.release()
        self.axes.release()


#: the warps of docs/FORMAT.md §13.3 as the include's ft_fwarp codes
WARP_CODES = {"cell_centres": 0, "inset_nodes": 0, "nodes": 0, "chebyshev": 1, "sqrt_nodes": 2}
#: sub-texel weight precision assumed by :func:`filter_error_bound`: 8 bits
FILTER_BITS = 8


def filter_error_bound(table: Any, bits: int = FILTER_BITS) -> NDArray[np.float64]:
    """The most a factored lookup of (I_d, I_s) can move when the GPU quantises its filter weights
    to ``bits`` bits: 2^-bits of the largest step between neighbouring texels, summed over the
    filtered axes (φ_E, φ_L and H for D; φ_E, φ_L and r for Ĝ). A step of Ĝ between r_j and
    r_{j+1} (or at r_j) reaches I_s times c^n ρ_L^b / √(1 + κ r) ≤ 1/√(1 + κ r_j); ρ_L^a ≤ 1.
    A brdf lookup divides both by N·L'."""
    v = np.asarray(table.values, dtype=np.float64)
    d, g = v[..., 0], v[..., 1:]
    r = np.asarray(table.r_axis.samples, dtype=np.float64)
    # a plane j's Ĝ is used for r in (r_{j-1}, r_{j+1}): at most 1/√(1 + κ r_{j-1}) reaches I_s
    g = g / np.sqrt(1.0 + table.kappa * np.concatenate([r[:1], r[:-1]]))
    steps_d = sum(float(np.abs(np.diff(d, axis=k)).max()) for k in range(d.ndim) if d.shape[k] > 1)
    steps_g = sum(float(np.abs(np.diff(g, axis=k)).max()) for k in (0, 1) if g.shape[k] > 1)
    if g.shape[-1] > 1:  # along r: the step times the factor at its lower end
        step = np.abs(np.diff(np.asarray(table.values, dtype=np.float64)[..., 1:], axis=-1))
        steps_g += float((step / np.sqrt(1.0 + table.kappa * r[:-1])).max())
    return np.array([steps_d, steps_g]) * 2.0 ** -bits


#: where the include skips the specular (:func:`specular_cut`): below this fraction of its peak
SPECULAR_CUT = 2.0 ** -24


def specular_cut(table: Any) -> float:
    """The c = cos(θ_L + θ_V) at or below which the include takes I_s = 0 without fetching Ĝ:
    there I_s = c^n ρ_L^b G ≤ c^n · max G ≤ 2^-24 of the specular peak, below float32's
    resolution of it (G = Ĝ/√(1 + κ r) at the r samples; its largest value is the largest
    specular at c = 1, the peak itself); 0 when n = 0."""
    r = table.r_axis.samples
    g = np.asarray(table.G_hat, dtype=np.float64) / np.sqrt(1.0 + table.kappa * r)
    top = float(g.max()) if g.size else 0.0
    if not (table.exponent > 0.0 and top > 0.0):
        return 0.0
    return float(SPECULAR_CUT ** (1.0 / table.exponent))


class GLFactoredTable:
    """A factored table (docs/FORMAT.md §13) uploaded to two filtered 3-D textures; :meth:`bind`
    makes it the one a program looks up (the same include, the same ``ft_*`` functions)."""

    kind = "factored"

    def __init__(self, ctx: Any, table: Any, *, dtype: str = "auto") -> None:
        from fibertab.axes import HEIGHT_AXIS, warp

        if table.energy is not None:
            raise ParameterError("an energy-conserving factored table scales its lookups by albedo grids the "
                                 "include does not hold; upload the table as loaded")
        lim = limits(ctx)
        self.ctx = ctx
        self.dtype = dtype = _texel_dtype(table, dtype)
        vals = np.asarray(table.values, dtype=np.float32)
        if vals.ndim == 3:  # a 4-D table: one height
            vals = vals[:, :, None, :]
        n_l, n_e, n_h, planes = vals.shape
        n_r = planes - 1
        depth = n_h * n_r
        top = lim["max_3d_texture_size"]
        if max(n_l, n_e, depth) > top:
            raise GLError(f"a factored table of {n_e} x {n_l} x {depth} texels (phi_e, phi_l, H x r) exceeds "
                          f"GL_MAX_3D_TEXTURE_SIZE = {top}")
        # texel (x, y, z) = (i_phi_e, i_phi_l, i_H [* n_r + j]): arrays (z, y, x)
        d = np.ascontiguousarray(vals[..., 0].transpose(2, 0, 1), dtype=DTYPES[dtype])
        g = np.ascontiguousarray(vals[..., 1:].transpose(2, 3, 0, 1).reshape(depth, n_l, n_e), dtype=DTYPES[dtype])
        self.D = ctx.texture3d((n_e, n_l, n_h), 1, d.tobytes(), dtype=dtype)
        self.G = ctx.texture3d((n_e, n_l, depth), 1, g.tobytes(), dtype=dtype)
        for tex in (self.D, self.G):
            tex.filter = (ctx.LINEAR, ctx.LINEAR)
            tex.repeat_x = tex.repeat_y = tex.repeat_z = False
        by_name = {a.name: a for a in table.axes}
        axes = [by_name["phi_l"], by_name["phi_e"], by_name.get(HEIGHT_AXIS), table.r_axis]
        self.warp, self.w0, self.scale, self.count = [], [], [], []
        for a in axes:
            if a is None:  # no H axis: one texel, index 0
                self.warp.append(0)
                self.w0.append(0.0)
                self.scale.append(0.0)
                self.count.append(1)
                continue
            w0, w1 = (float(x) for x in warp(a.sampling, np.array([a.samples[0], a.samples[-1]])))
            self.warp.append(WARP_CODES[a.sampling])
            self.w0.append(w0)
            self.scale.append((a.count - 1) / (w1 - w0))
            self.count.append(a.count)
        pl = by_name["phi_l"].samples
        self.phi_l_ends = (float(pl[0]), float(pl[-1]))
        self.powers = (table.power_d, table.power_s, table.exponent, table.kappa)
        self.cut = specular_cut(table)
        self.table = table

    @property
    def nbytes(self) -> int:
        texel = np.dtype(DTYPES[self.dtype]).itemsize
        return texel * (self.D.width * self.D.height * self.D.depth + self.G.width * self.G.height * self.G.depth)

    def bind(self, program: Any, data_unit: int = 0, axes_unit: int = 1) -> None:
        """Bind ``ft_D`` and ``ft_G`` to the given units and set the ``ft_*`` uniforms of ``program``
        (a dense table's samplers, if the program has them, to the context's last two units)."""
        self.D.use(location=data_unit)
        self.G.use(location=axes_unit)
        spare_a, spare_b = _spare_units(self.ctx)
        _set_uniforms(program, {
            "ft_D": data_unit, "ft_G": axes_unit, "ft_data": spare_a, "ft_axes": spare_b, "ft_kind": 1,
            "ft_brdf": int(self.table.quantity == "brdf"), "ft_fwarp": self.warp, "ft_fw0": self.w0,
            "ft_fscale": self.scale, "ft_fcount": self.count, "ft_fpow": self.powers,
            "ft_fphi_l": self.phi_l_ends, "ft_fcut": self.cut})

    def release(self) -> None:
        self.D.release()
        self.G.release()


def upload(ctx: Any, table: Any, *, width: int | None = None, rows: int | None = None,
           dtype: str = "auto") -> "GLTable | GLFactoredTable":
    """Upload ``table`` (a :class:`~fibertab.loaders.table.Table` or a
    :class:`~fibertab.loaders.factored.FactoredTable`) to textures of the moderngl context ``ctx``.

    ``width`` and ``rows`` override the texels per row and rows per layer of the data texture
    (within the context's limits, :func:`limits`). ``dtype`` is the data texels' type: ``"f4"``
    (RG32F), ``"f2"`` (RG16F, half the memory, values rounded to half precision: 2^-11 relative)
    or ``"auto"`` (the default: ``"f2"`` for a table stored in half floats, which loses nothing,
    else ``"f4"``).
    """
    if getattr(table, "kind", "dense") == "factored":
        if width is not None or rows is not None:
            raise ParameterError("width and rows lay out a dense table's texture; a factored table is two 3-D textures")
        return GLFactoredTable(ctx, table, dtype=dtype)
    return GLTable(ctx, table, width=width, rows=rows, dtype=dtype)


__all__ = ["DTYPES", "KINDS", "upload", "GLTable", "GLFactoredTable", "filter_error_bound", "Layout", "GLError", "limits", "glsl_source", "glsl_path", "expand_includes",
           "register_include"]
