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
    from fibertab.io.exrio import check_chunks, inspect

    head = inspect(path, chunks=False)
    doc, axes = head.doc, head.doc.pop("_axes")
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
    check_chunks(path, head.layout)  # every chunk in the file (R49), before the table is allocated
    if factored:
        return _load_factored(path, head, axes, conserve_energy)
    for name in CHANNELS:
        kind = head.types[name]
        if kind not in DTYPES:
            raise CorruptFileError(f"'{path}': channel {name} holds {kind} pixels; tables hold float32 or float16")
        if kind != doc["pixel_type"]:
            raise CorruptFileError(f"'{path}': channel {name} holds {kind} pixels, but the header says "
                                   f"{doc['pixel_type']}")
    data, full_axes = _read_cells(path, head, axes)
    table = Table(doc, full_axes, data, Path(path))
    return table.energy_conserving() if conserve_energy else table


def _read_cells(path: str | os.PathLike[str], head: Any, axes: list[Axis]) -> tuple[NDArray, list[Axis]]:
    """The table's cells, unfolded, in canonical order ``[..., 2]``, read a block of rows at a
    time straight into place: the peak memory is the table itself plus one block (FORMAT.md
    R48), not the several copies that reading whole channel images and then stacking,
    transposing and unfolding them would take."""
    from fibertab.io.exrio import read_rows

    n = {a.name: a.count for a in axes}
    fold = {a.name: a.folded for a in axes}
    five = HEIGHT_AXIS in n
    full = [a.count * (2 if a.folded else 1) for a in axes]
    data = np.empty(full + [2], dtype=np.float32)
    ot = n["theta_l"] if fold["theta_l"] else 0  # where the stored (positive) half starts
    op = n["phi_l"] if fold["phi_l"] else 0
    ntl, ntv, npl, npe = n["theta_l"], n["theta_v"], n["phi_l"], n["phi_e"]
    bad = {c: 0 for c in CHANNELS}
    for y0, block in read_rows(path, head, round_to=ntv):
        g0 = y0 // ntv  # row group g = i_H * n_theta_l + i_theta_l, each n_theta_v rows
        groups = block["diffuse"].shape[0] // ntv
        for ch, name in enumerate(CHANNELS):
            img = block[name]
            bad[name] += int(img.size - np.count_nonzero(np.isfinite(img)))
            tiles = img.reshape(groups, ntv, npl, npe)
            g = 0
            while g < groups:
                iH, it = divmod(g0 + g, ntl)
                k = min(groups - g, ntl - it)  # the groups left at this height
                part = tiles[g:g + k].transpose(0, 2, 1, 3)  # (theta_l, phi_l, theta_v, phi_e)
                if five:
                    data[ot + it:ot + it + k, op:, :, :, iH, ch] = part
                else:
                    data[ot + it:ot + it + k, op:, :, :, ch] = part
                g += k
    for name in CHANNELS:
        if bad[name]:
            raise CorruptFileError(f"'{path}': channel {name} holds {bad[name]} non-finite values (NaN or infinity)")
    # unfold in place (FORMAT.md §8), a theta_l slice at a time, so no temporary holds half a table:
    # phi_l first (with phi_e mirrored), then theta_l (with theta_v mirrored), as unfold() does
    if fold["phi_l"]:
        for i in range(ot, data.shape[0]):
            data[i, :op] = data[i, op:, :, ::-1][::-1]
    if fold["theta_l"]:
        for i in range(ot):
            data[ot - 1 - i] = data[ot + i][:, ::-1]
    full_axes = [_mirror(a) if a.folded else a for a in axes]
    return data, full_axes


def _load_factored(path: str | os.PathLike[str], head: Any, axes: list[Axis], conserve_energy: bool) -> TableBase:
    """A factored table's one channel (docs/FORMAT.md §13.5), checked as a dense table's are (R50–R52)."""
    from fibertab.io.exrio import read_table
    from fibertab.loaders.factored import assemble_factored

    doc = head.doc
    kind = head.types["factors"]
    if kind not in DTYPES:
        raise CorruptFileError(f"'{path}': channel factors holds {kind} pixels; tables hold float32 or float16")
    if kind != doc["pixel_type"]:
        raise CorruptFileError(f"'{path}': channel factors holds {kind} pixels, but the header says {doc['pixel_type']}")
    img = read_table(path).channels["factors"]
    if not np.isfinite(img).all():
        bad = int(np.size(img) - np.count_nonzero(np.isfinite(img)))
        raise CorruptFileError(f"'{path}': channel factors holds {bad} non-finite values (NaN or infinity)")
    table = assemble_factored(doc, axes, img, Path(path))
    return table.energy_conserving() if conserve_energy else table


__all__ = ["Table", "TableBase", "load", "from_tabulated", "multilinear", "locate", "storage_to_canonical", "unfold",
           "unfolded_cells", "ANGLE_AXES", "CHANNELS", "MAX_LOAD_CELLS"]
