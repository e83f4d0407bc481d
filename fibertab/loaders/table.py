"""Loading a table and looking values up in it: the Python loader.

>>> import fibertab
>>> table = fibertab.load("silk.exr")                                       # doctest: +SKIP
>>> diffuse, specular = table.eval(L, V, H=0.8).T                          # L, V in (T, B, N)
>>> d_s = table.eval_world(L_world, V_world, tangent, normal, H=0.8)       # doctest: +SKIP
>>> d_s = table.eval(L, V, H=H_math, topology=b)      # a topology-map texel b ∈ [0, 1] (MODEL.md §6.1)

Every lookup interpolates multilinearly in the table's own axis samples and clamps outside the
outermost samples, as docs/FORMAT.md prescribes for every loader (the GLSL include and the
Mitsuba plugin do the same). Lookups are vectorised: arrays of directions and heights of any
broadcastable shapes go in, ``[..., 2]`` (diffuse, specular) comes out.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from fibertab.axes import ANGLE_AXES, FOLD_PARTNERS, HEIGHT_AXIS, Axis, locate
from fibertab.errors import CorruptFileError, TableFileError
from fibertab.loaders.base import CHANNELS, FIXED_HEIGHT_ATOL, TableBase, _as_angles  # noqa: F401 - re-exported
from fibertab.loaders.dense import Table
from fibertab.loaders.interpolate import multilinear  # noqa: F401 - re-exported

#: refuse to load tables with more cells than this (unfolded), before reading any pixel: two
#: float32 channels of 2**28 cells take 2 GiB. ``load(..., max_cells=...)`` raises or lowers it.
MAX_LOAD_CELLS = 1 << 28


def storage_to_canonical(image: NDArray, axes: Sequence[Axis]) -> NDArray:
    """A channel image (rows × columns) as the N-D array in canonical axis order (a view)."""
    n = {a.name: a.count for a in axes}
    if HEIGHT_AXIS in n:
        arr = image.reshape(n["H"], n["theta_l"], n["theta_v"], n["phi_l"], n["phi_e"])
        return arr.transpose(1, 3, 2, 4, 0)
    arr = image.reshape(n["theta_l"], n["theta_v"], n["phi_l"], n["phi_e"])
    return arr.transpose(0, 2, 1, 3)


def _mirror(axis: Axis) -> Axis:
    s = axis.samples
    return Axis(axis.name, np.concatenate([-s[::-1], s]), axis.sampling, axis.domain, False)


def unfold(data: NDArray, axes: list[Axis]) -> tuple[NDArray, list[Axis]]:
    """Undo the symmetry folding (MODEL.md §8.1) of canonical-order data ``[..., channel]``."""
    axes = list(axes)
    names = [a.name for a in axes]
    for name, partner in FOLD_PARTNERS.items():
        i = names.index(name)
        if not axes[i].folded:
            continue
        j = names.index(partner)
        if not axes[j].symmetric:
            raise CorruptFileError(f"a table folded in {name} needs {partner} samples symmetric about 0")
        mirrored = np.flip(np.flip(data, axis=i), axis=j)
        data = np.concatenate([mirrored, data], axis=i)
        axes[i] = _mirror(axes[i])
    return data, axes




def from_tabulated(tab: Any) -> TableBase:
    """A :class:`Table` straight from a :class:`~fibertab.tabulate.Tabulated` (no file), or a
    :class:`~fibertab.loaders.factored.FactoredTable` from a factored one."""
    if getattr(tab.spec, "kind", "dense") == "factored":
        from fibertab.loaders.factored import from_factored

        return from_factored(tab)
    from fibertab._version import __version__
    from fibertab.io.schema import build

    spec = tab.spec
    height, width = spec.image_shape
    meta = build(spec, tab.device, __version__, spec.precision, width, height)
    return _assemble(meta, list(spec.axes), tab.channels, None)


def _assemble(meta: dict[str, Any], axes: list[Axis], channels: dict[str, NDArray], path: Path | None) -> Table:
    stacked = np.stack([storage_to_canonical(channels[c], axes) for c in CHANNELS], axis=-1)
    data, full_axes = unfold(stacked.astype(np.float32, copy=False), axes)
    return Table(meta, full_axes, np.ascontiguousarray(data), path)


def unfolded_cells(axes: Sequence[Axis]) -> int:
    """The number of cells of a table once unfolded (a folded axis doubles)."""
    return math.prod(a.count * (2 if a.folded else 1) for a in axes)


def _memory_bytes() -> int | None:
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        return None


DTYPES = {"float32": np.float32, "float16": np.float16}  # of schema.PIXEL_TYPES


def load(path: str | os.PathLike[str], *, max_cells: int = MAX_LOAD_CELLS, conserve_energy: bool = False) -> TableBase:
    """Read a fibertab table file: a dense :class:`Table` or a
    :class:`~fibertab.loaders.factored.FactoredTable` (docs/FORMAT.md §13), with the same API.

    ``conserve_energy`` returns :meth:`Table.energy_conserving` of the table: the lobes scaled
    down where an albedo exceeds 1, so that k_d + k_s ≤ 1 conserves energy (docs/FORMAT.md §12);
    by default the values are the file's (the poster's unnormalised lobe).

    Foreign or damaged files raise a clear :class:`~fibertab.errors.TableFileError`: not an EXR,
    an EXR without fibertab's schema (:class:`~fibertab.errors.ForeignFileError`), another
    format version (:class:`~fibertab.errors.FormatVersionError`), and a header or pixels that
    are damaged or inconsistent (:class:`~fibertab.errors.CorruptFileError`). The header is
    checked before any pixel is read: a table larger than ``max_cells`` (unfolded) or than half
    the machine's memory is refused before memory is allocated for it.
    """
    from fibertab.io.exrio import read_header, read_table

    doc = read_header(path)
    axes = doc["_axes"]
    factored = doc.get("kind") == "factored"
    if factored:
        from fibertab.io.factored_schema import factored_cells

        cells = factored_cells(axes)
        need = cells * 4  # one float32 per stored value
    else:
        cells = unfolded_cells(axes)
        need = cells * 2 * 4  # two float32 channels in memory
    shape = "x".join(str(a.count) for a in axes)
    if cells > max_cells:
        raise TableFileError(f"'{path}': its axes ({shape}) describe {cells} cells, more than the {max_cells} "
                             "this loader accepts; pass max_cells=... to load larger tables")
    mem = _memory_bytes()
    if mem is not None and need > mem // 2:
        raise TableFileError(f"'{path}': the table ({shape}, {need / 2**30:.1f} GiB) needs more than half "
                             f"of this machine's {mem / 2**30:.1f} GiB of memory")
    tf = read_table(path)
    want = DTYPES.get(str(tf.meta.get("pixel_type")))
    for name, img in tf.channels.items():
        if img.dtype not in (np.float32, np.float16):
            raise CorruptFileError(f"'{path}': channel {name} holds {img.dtype} pixels; tables hold float32 or float16")
        if want is not None and img.dtype != want:
            raise CorruptFileError(f"'{path}': channel {name} holds {img.dtype} pixels, but the header says "
                                   f"{tf.meta['pixel_type']}")
        if not np.isfinite(img).all():
            bad = int(np.size(img) - np.count_nonzero(np.isfinite(img)))
            raise CorruptFileError(f"'{path}': channel {name} holds {bad} non-finite values (NaN or infinity)")
    if factored:
        from fibertab.loaders.factored import assemble_factored

        table: TableBase = assemble_factored(tf.meta, tf.axes, tf.channels["factors"], tf.path)
    else:
        table = _assemble(tf.meta, tf.axes, tf.channels, tf.path)
    return table.energy_conserving() if conserve_energy else table


__all__ = ["Table", "TableBase", "load", "from_tabulated", "multilinear", "locate", "storage_to_canonical", "unfold",
           "unfolded_cells", "ANGLE_AXES", "CHANNELS", "MAX_LOAD_CELLS"]
