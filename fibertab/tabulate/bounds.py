"""Bounds on a table's interpolation error, from its own data: per node (:func:`error_table`) and
at any fibre-frame directions (:func:`interpolation_error`); `fibertab render --error-bound`
and the tests use them beside :mod:`fibertab.tabulate.validate`."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fibertab.frame import angles
from fibertab.loaders.interpolate import multilinear

Array = NDArray[np.float64]


def _neighbourhood_max(a: NDArray, axes: int) -> NDArray:
    """Each node's maximum over its 3^axes neighbourhood in the first ``axes`` dimensions."""
    out = a.copy()
    for ax in range(axes):
        n = a.shape[ax]
        if n < 2:
            continue
        lo = [slice(None)] * a.ndim
        hi = [slice(None)] * a.ndim
        src = out.copy()
        lo[ax], hi[ax] = slice(0, n - 1), slice(1, n)
        np.maximum(out[tuple(lo)], src[tuple(hi)], out=out[tuple(lo)])
        np.maximum(out[tuple(hi)], src[tuple(lo)], out=out[tuple(hi)])
    return out


def error_table(table: Any) -> NDArray[np.float32]:
    """Per node and channel, a bound on the multilinear interpolation error near it, from the table's data.

    Along each axis, interpolating between samples errs by h²/8·|f''| ≈ |δ²f|/8 where the data
    are smooth and by up to |δ²f|/2 where a kink (a visibility or lobe cut-off) lies between two
    samples, δ²f being the second difference of the table along that axis. Beyond the outermost
    cell centres of an angle axis (within half a spacing of the horizon) the loader clamps, which
    errs by |δ¹f|/2 (δ¹f the first difference of the last cell) if the slope stays as it is, and
    by (√½)/(√(3/2) − √½) ≈ 1.37·|δ¹f| if the value has a square-root edge at the horizon, as
    visibility does at grazing angles; 1.5·|δ¹f| is taken. The bound per node is the sum over the axes of half the larger of
    these differences, maximised over the node's neighbours, so that every corner of a cell
    holds the bound of the whole cell. Interpolate it like the table (:func:`interpolation_error`).
    """
    data = np.asarray(table.data, dtype=np.float32)
    k = data.ndim - 1
    total = np.zeros_like(data)
    for ax, axis in enumerate(table.axes):
        n = data.shape[ax]
        here = np.zeros_like(data)
        if n >= 3:
            d2 = np.abs(np.diff(data, n=2, axis=ax))
            inner = [slice(None)] * data.ndim
            inner[ax] = slice(1, n - 1)
            here[tuple(inner)] = 0.5 * d2
        if n >= 2 and axis.sampling == "cell_centres":
            d1 = np.abs(np.diff(data, n=1, axis=ax))
            for end, nb in ((0, 0), (n - 1, n - 2)):
                idx = [slice(None)] * data.ndim
                idx[ax] = end
                src = [slice(None)] * data.ndim
                src[ax] = nb
                here[tuple(idx)] = np.maximum(here[tuple(idx)], 1.5 * d1[tuple(src)])
        total += _neighbourhood_max(here, k)
    return total


def interpolation_error(table: Any, light: Array, view: Array, H: Array | None = None,
                        errors: NDArray | None = None) -> Array:
    """A local bound on |Table.eval − model| at fibre-frame L, V (and H), ``[..., 2]`` (diffuse, specular).

    ``errors`` is :func:`error_table` of ``table`` (computed if not given).
    """
    errors = error_table(table) if errors is None else errors
    tl, pl = angles(light)
    tv, pe = angles(view)
    coords = [tl, pl, tv, pe] + ([np.asarray(H, dtype=np.float64)] if table.has_height else [])
    out = multilinear(errors, [a.samples for a in table.axes], coords)
    below = (light[..., 2] <= 0.0) | (view[..., 2] <= 0.0)
    return np.where(below[..., None], 0.0, out)
