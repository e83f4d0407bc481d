"""The tabulator: table specs and their OpenCL tabulation, the checks against the references, sweeps.

* :mod:`fibertab.tabulate.engine`: :class:`TableSpec`, :func:`make_spec`, :func:`tabulate` (the
  chunked OpenCL tabulation), :func:`tabulate_reference` (the float64 one) and :func:`evaluate_cl`;
  its public names are re-exported here, so ``from fibertab.tabulate import make_spec, tabulate``
  is the way to use it;
* :mod:`fibertab.tabulate.opencl`: devices, contexts, program builds and the quadrature rules;
* :mod:`fibertab.tabulate.validate`: a table file against its model's reference;
* :mod:`fibertab.tabulate.sweep`: families of tables on a Dask cluster.

Importing this package loads NumPy only: pyopencl loads when a runtime is first made.
"""

from __future__ import annotations

from typing import Any

from fibertab.tabulate import engine
from fibertab.tabulate.engine import (DEFAULT_CHUNK, DEFAULT_HEIGHTS, DEFAULT_PHI_E, DEFAULT_PHI_L,
                                      DEFAULT_RECIPROCAL_PHI, DEFAULT_RECIPROCAL_THETA, DEFAULT_SAMPLING,
                                      DEFAULT_THETA_L, DEFAULT_THETA_V, KERNELS, PRECISIONS, QUANTITIES,
                                      SAMPLINGS, SHARED_NODES, SQUARING_MAX, SharedNodes, TableSpec, Tabulated,
                                      can_mirror, evaluate_cl, fast_kernel_defines, kernel_defines, make_spec,
                                      quarter_spec, storage_grid, tabulate, tabulate_reference, workspace_bytes)

__all__ = [
    "TableSpec", "Tabulated", "make_spec", "tabulate", "tabulate_reference", "evaluate_cl", "storage_grid",
    "can_mirror", "quarter_spec", "workspace_bytes", "kernel_defines", "fast_kernel_defines", "SharedNodes",
    "SHARED_NODES", "QUANTITIES", "PRECISIONS", "SAMPLINGS", "KERNELS", "SQUARING_MAX", "DEFAULT_CHUNK",
    "DEFAULT_SAMPLING", "DEFAULT_THETA_L", "DEFAULT_PHI_L", "DEFAULT_THETA_V", "DEFAULT_PHI_E",
    "DEFAULT_RECIPROCAL_THETA", "DEFAULT_RECIPROCAL_PHI", "DEFAULT_HEIGHTS",
]


def __getattr__(name: str) -> Any:
    # the engine's other names (its helpers, names added to it later) through the package too
    try:
        return getattr(engine, name)
    except AttributeError:
        raise AttributeError(f"module 'fibertab.tabulate' has no attribute {name!r}") from None
