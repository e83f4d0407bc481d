"""The tabulator: table specs and their OpenCL tabulation, the checks against the references, sweeps.

The tabulation path, top-down:

* :mod:`fibertab.tabulate.spec`: :class:`TableSpec` and :func:`make_spec` (what to tabulate, its
  defaults and symmetries) and :class:`Tabulated` (the result), with
  :mod:`fibertab.tabulate.settings` (:func:`spec_from_settings`: the settings of ``fibertab
  export`` and of a sweep plan → a spec, one vocabulary for both);
* :mod:`fibertab.tabulate.engine`: :func:`tabulate`, which hands a spec to one of the kernels'
  host sides, and :func:`workspace_bytes`;
* :mod:`fibertab.tabulate.fast` (the default kernel, kernels/ft_tab.h) and
  :mod:`fibertab.tabulate.direct` (every cell from scratch, kernels/ft_entry.h, and
  :func:`evaluate_cl` at arbitrary points), with :mod:`fibertab.tabulate.build` (the build options
  and quadrature rule they share) and :mod:`fibertab.tabulate._pages` (their output arrays);
* :mod:`fibertab.tabulate.factored`: factored tables (docs/FORMAT.md §13): the float64 factors and
  the host side of kernels/ft_factored.h (their :class:`FactoredSpec` is in :mod:`~fibertab.tabulate.spec`);
* :mod:`fibertab.tabulate.opencl`: devices, contexts and program builds.

Beside it: :mod:`fibertab.tabulate.reference` (the float64 tabulation), :mod:`fibertab.tabulate.validate`
(a table file against its model's reference) and :mod:`fibertab.tabulate.sweep` (families of tables
on a Dask cluster). The public names are re-exported here, so ``from fibertab.tabulate import
make_spec, tabulate`` is the way to use it.

Importing this package loads NumPy only: pyopencl loads when a runtime is first made.
"""

from __future__ import annotations

from fibertab.tabulate.build import QuadratureRule, kernel_args, model_defines
from fibertab.tabulate.direct import DEFAULT_CHUNK, evaluate_cl
from fibertab.tabulate.engine import KERNELS, PROGRAM_KINDS, program_defines, tabulate, warm_up, workspace_bytes
from fibertab.tabulate.fast import SHARED_NODES, SQUARING_MAX, FastPlan, SharedNodes, fast_plan, power_mode
from fibertab.tabulate.factored import FactoredTabulated, reference_factors, tabulate_factored
from fibertab.tabulate.reference import tabulate_reference
from fibertab.tabulate.settings import SETTINGS, Resolved, spec_from_settings
from fibertab.tabulate.spec import (DEFAULT_HEIGHTS, DEFAULT_PHI_E, DEFAULT_PHI_L, DEFAULT_RECIPROCAL_PHI,
                                    DEFAULT_RECIPROCAL_THETA, DEFAULT_SAMPLING, DEFAULT_THETA_L,
                                    DEFAULT_THETA_V, PRECISIONS, QUANTITIES, SCHEMES, FactoredSpec, TableSpec,
                                    Tabulated, can_mirror, make_factored_spec, make_spec, quarter_spec,
                                    storage_grid)

__all__ = [
    "TableSpec", "Tabulated", "make_spec", "tabulate", "warm_up", "tabulate_reference", "evaluate_cl", "storage_grid",
    "can_mirror", "quarter_spec", "workspace_bytes", "kernel_args", "model_defines", "program_defines", "PROGRAM_KINDS", "fast_plan",
    "FastPlan", "power_mode", "SharedNodes",
    "SHARED_NODES", "QuadratureRule", "QUANTITIES", "PRECISIONS", "SCHEMES", "KERNELS", "SQUARING_MAX",
    "DEFAULT_CHUNK", "DEFAULT_SAMPLING", "DEFAULT_THETA_L", "DEFAULT_PHI_L", "DEFAULT_THETA_V", "DEFAULT_PHI_E",
    "DEFAULT_RECIPROCAL_THETA", "DEFAULT_RECIPROCAL_PHI", "DEFAULT_HEIGHTS", "SETTINGS", "Resolved",
    "spec_from_settings", "FactoredSpec", "FactoredTabulated", "make_factored_spec", "tabulate_factored",
    "reference_factors",
]
