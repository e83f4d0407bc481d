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
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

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


def glsl_source() -> str:
    """The text of ``fibertab.glsl``: paste it after your shader's ``#version`` line."""
    return (resources.files("fibertab.loaders") / "glsl" / INCLUDE).read_text(encoding="utf-8")


def expand_includes(source: str) -> str:
    """``source`` with a line ``#include "fibertab.glsl"`` replaced by the include's text.

    GLSL has no ``#include`` of its own; this is the one substitution fibertab's shaders need.
    """
    if not _INCLUDE_LINE.search(source):
        raise ParameterError('the shader has no line #include "fibertab.glsl" to expand')
    return _INCLUDE_LINE.sub(lambda m: glsl_source(), source, count=1)


def register_include(ctx: Any) -> None:
    """Let moderngl resolve ``#include "fibertab.glsl"`` itself in ``ctx``'s programs."""
    ctx.includes[INCLUDE] = glsl_source()


def limits(ctx: Any) -> dict[str, int]:
    """The context's texture limits that decide the layout."""
    info = ctx.info
    return {"max_texture_size": int(info["GL_MAX_TEXTURE_SIZE"]),
            "max_array_texture_layers": int(info["GL_MAX_ARRAY_TEXTURE_LAYERS"])}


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

    def __init__(self, ctx: Any, table: Any, *, width: int | None = None, rows: int | None = None,
                 dtype: str = "auto") -> None:
        lim = limits(ctx)
        if dtype == "auto":
            dtype = "f2" if table.meta.get("pixel_type") == "float16" else "f4"
        if dtype not in DTYPES:
            raise ParameterError(f"unknown texel type {dtype!r}; choose one of: auto, {', '.join(DTYPES)}")
        self.dtype = dtype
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
        values: dict[str, Any] = {"ft_data": data_unit, "ft_axes": axes_unit, "ft_dims": self.dims,
                                  "ft_width": self.layout.width, "ft_rows": self.layout.rows,
                                  "ft_count": self.count, "ft_stride": self.stride,
                                  "ft_brdf": int(self.table.quantity == "brdf")}
        for name, v in values.items():
            if name not in program:  # a uniform the shader does not use is optimised away
                continue
            if isinstance(v, list):
                program[name].write(np.asarray(v, dtype=np.int32).tobytes())
            else:
                program[name].value = v

    def release(self) -> None:
        self.data.release()
        self.axes.release()


def upload(ctx: Any, table: Any, *, width: int | None = None, rows: int | None = None,
           dtype: str = "auto") -> GLTable:
    """Upload ``table`` (a :class:`~fibertab.loaders.table.Table`) to textures of the moderngl context ``ctx``.

    ``width`` and ``rows`` override the texels per row and rows per layer of the data texture
    (within the context's limits, :func:`limits`). ``dtype`` is the data texels' type: ``"f4"``
    (RG32F), ``"f2"`` (RG16F, half the memory, values rounded to half precision: 2^-11 relative)
    or ``"auto"`` (the default: ``"f2"`` for a table stored in half floats, which loses nothing,
    else ``"f4"``).
    """
    return GLTable(ctx, table, width=width, rows=rows, dtype=dtype)


__all__ = ["DTYPES", "upload", "GLTable", "Layout", "GLError", "limits", "glsl_source", "glsl_path", "expand_includes",
           "register_include"]
