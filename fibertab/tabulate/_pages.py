"""Output arrays for the kernels: page-aligned anonymous mappings whose pages are mapped up
front or batch by batch (MADV_POPULATE_WRITE) while a kernel writes the batch before."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def output_array(n: int, dtype, populate: bool = True) -> NDArray:
    """A 1-D output array of ``n`` items, page-aligned (each whole-vector store of the kernels
    fills one cache line; NumPy's own arrays start 16 bytes into a page) and, on Linux, an
    anonymous mapping whose pages are mapped up front (MAP_POPULATE; with ``populate=False`` the
    caller maps them, see :func:`_populate`): a system call instead of a page fault per 4 KiB,
    which on the machines measured here cost more than the whole tabulation (0.85 s for the
    default table's 272 MiB through np.empty, 0.1 s populated; BENCHMARKS.md)."""
    import mmap

    nbytes = max(1, n * np.dtype(dtype).itemsize)
    flag = getattr(mmap, "MAP_POPULATE", 0) if populate else 0
    if hasattr(mmap, "MAP_ANONYMOUS"):
        try:
            buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | flag)
            return np.frombuffer(buf, dtype=dtype, count=n)
        except (OSError, ValueError):
            pass
    raw = np.empty(nbytes + 4096, dtype=np.uint8)
    start = -raw.ctypes.data % 4096
    return raw[start:start + nbytes].view(dtype)[:n]


_MADV_POPULATE_WRITE = 23  # Linux 5.14: fault pages in, writable, contents unchanged


def _populate(array: NDArray, first: int, stop: int) -> bool:
    """Map the pages of ``array[first:stop]`` (MADV_POPULATE_WRITE), leaving their contents as
    they are, so that it may run while a kernel writes the neighbouring cells; False where the
    system cannot (then the caller should have populated up front)."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return False
    page = 4096
    base = array.ctypes.data
    lo = (base + first * array.itemsize) // page * page
    hi = -(-(base + stop * array.itemsize) // page) * page
    if hi <= lo:
        return True
    return libc.madvise(ctypes.c_void_p(lo), ctypes.c_size_t(hi - lo), _MADV_POPULATE_WRITE) == 0


def _can_populate_late() -> bool:
    probe = output_array(1024, np.uint8, populate=False)
    return _populate(probe, 0, probe.size)
