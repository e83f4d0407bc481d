"""Multilinear interpolation in a table's own axis samples, clamped outside the outermost ones
(docs/FORMAT.md): the lookup core of every table kind, both channels at once."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import locate
from fibertab.errors import ParameterError

#: lookups are evaluated this many points at a time (bounds the temporaries, keeps them in cache)
LOOKUP_BLOCK = 1 << 16


def _as_pairs(data: NDArray) -> NDArray:
    """The cells of ``data[..., 2]`` as one complex number each (diffuse + i·specular), so that
    one gather fetches both channels."""
    flat = np.ascontiguousarray(data, dtype=np.float32).reshape(-1, 2)
    return flat.view(np.complex64)[:, 0]


def _interpolate(pairs: NDArray, dims: tuple[int, ...], axes: Sequence[NDArray[np.float64]],
                 flat: Sequence[NDArray[np.float64]]) -> NDArray[np.complex128]:
    # the 2^k corners of each point's cell, built axis by axis: flat offsets and weights
    strides = np.cumprod((1,) + dims[:0:-1])[::-1]
    offset: list[NDArray[np.intp]] = [np.zeros(flat[0].size, dtype=np.intp)]
    weight: list[NDArray[np.float64]] = [np.ones(flat[0].size)]
    for s, x, stride in zip(axes, flat, strides):
        i, t = locate(s, x)
        base = i * int(stride)
        offset = [o + base for o in offset]
        offset = offset + [o + int(stride) for o in offset]
        weight = [w * (1.0 - t) for w in weight] + [w * t for w in weight]
    out = np.zeros(flat[0].size, dtype=np.complex128)
    for o, w in zip(offset, weight):
        out += w * pairs[o]
    return out


def multilinear(data: NDArray, axes: Sequence[NDArray[np.float64]], coords: Sequence[ArrayLike]) -> NDArray:
    """Interpolate ``data[*axes, channel]`` at ``coords`` (one array per axis), clamping.

    Any number of channels; two (the tables' diffuse and specular) take a faster path that
    gathers both at once.
    """
    shape = np.broadcast_shapes(*(np.shape(c) for c in coords))
    flat = [np.broadcast_to(np.asarray(c, dtype=np.float64), shape).ravel() for c in coords]
    if len(flat) != data.ndim - 1:
        raise ParameterError(f"a table with {data.ndim - 1} axes takes {data.ndim - 1} coordinates; got {len(flat)}")
    dims = data.shape[:-1]
    n = flat[0].size
    nch = data.shape[-1]
    out = np.empty((n, nch), dtype=np.float64)
    if nch == 2:
        pairs = _as_pairs(data)
        for s in range(0, n, LOOKUP_BLOCK):
            block = _interpolate(pairs, dims, axes, [f[s:s + LOOKUP_BLOCK] for f in flat])
            out[s:s + LOOKUP_BLOCK, 0] = block.real
            out[s:s + LOOKUP_BLOCK, 1] = block.imag
    else:
        table = np.asarray(data).reshape(-1, nch)
        for c in range(nch):
            pairs = table[:, c].astype(np.complex128)
            for s in range(0, n, LOOKUP_BLOCK):
                out[s:s + LOOKUP_BLOCK, c] = _interpolate(pairs, dims, axes, [f[s:s + LOOKUP_BLOCK] for f in flat]).real
    return out.reshape(shape + (nch,))


__all__ = ["multilinear", "LOOKUP_BLOCK"]
