"""Sampling a spec on an OpenCL device: :func:`tabulate` hands it to the fast kernel
(:mod:`fibertab.tabulate.fast`) or the direct one (:mod:`fibertab.tabulate.direct`), and
:func:`workspace_bytes` says what either needs beyond its output."""

from __future__ import annotations

from fibertab.errors import ParameterError
from fibertab.tabulate.direct import DEFAULT_CHUNK, _tabulate_direct
from fibertab.tabulate import layout
from fibertab.tabulate.fast import _MAX_TRIPLES, _tabulate_fast, fast_plan
from fibertab.tabulate.opencl import Runtime, get_runtime
from fibertab.tabulate.spec import Progress, TableSpec, Tabulated

#: the tabulation kernels: "fast" (kernels/ft_tab.h, the default) and "direct" (ft_entry.h)
KERNELS = ("fast", "direct")



def tabulate(
    spec: TableSpec, runtime: Runtime | None = None, *, chunk: int | None = None,
    progress: Progress | None = None, mirror: bool = True, kernel: str = "fast",
) -> Tabulated:
    """Sample ``spec`` on an OpenCL device.

    ``kernel`` is ``"fast"`` (the default: kernels/ft_tab.h, which computes what depends on
    (H, φ) and on (H, φ_L, φ_E) once and then only the θ-dependent part per cell, writing
    straight into the output) or ``"direct"`` (kernels/ft_entry.h: every cell from scratch,
    kept as an independent check). Both run over about ``chunk`` cells per launch (by default
    :data:`DEFAULT_CHUNK` for the direct kernel, up to 16384 (H, φ_L, φ_E) triples for the fast
    one) and call ``progress(cells_done)`` after each. With ``mirror`` (the default) the exact mirror
    symmetries of every model (MODEL.md §8.1) let the kernels compute only θ_L > 0 and φ_L > 0
    where the axes are symmetric with even θ_L and φ_L counts: a quarter of the work, and
    tables exactly symmetric.
    """
    if kernel not in KERNELS:
        raise ParameterError(f"unknown kernel {kernel!r}; choose one of: {', '.join(KERNELS)}")
    rt = runtime if runtime is not None else get_runtime()
    if kernel == "fast":
        return _tabulate_fast(spec, rt, chunk, progress, mirror)
    return _tabulate_direct(spec, rt, DEFAULT_CHUNK if chunk is None else chunk, progress, mirror)


def workspace_bytes(spec: TableSpec, kernel: str = "fast", chunk: int | None = None) -> int:
    """Memory a tabulation needs beyond its output arrays (an upper bound): the direct kernel's
    two float32 staging chunks per channel, or the fast kernel's nodes and headers of one batch
    of triples plus its per-(H, φ) intervals and pair data."""
    if kernel == "direct":
        c = max(1, min(int(DEFAULT_CHUNK if chunk is None else chunk), spec.cells))
        return 2 * 2 * len(spec.channels) * 4 * c
    model = spec.model_obj
    k_max = fast_plan(model, spec.params, spec.quantity).k_max
    nh, ntl, ntv, npl, npe = spec.storage_shape
    n_tri = nh * npl * npe
    batch = min(n_tri, max(npe, (_MAX_TRIPLES // npe) * npe))
    return (batch * (k_max * 8 + 14 * 4) + n_tri * 20 + nh * (npl + npe) * 16
            + ntl * ntv * (layout.PAIR.size * 4 + 16))
