"""Parameter sweeps: many tables, or one very large one, on a Dask cluster.

A *plan* names the tables (a TOML file, or ``NAME=V1,V2,...`` items): settings and parameters
that hold for every table at the top level, a ``[product]`` of value lists whose Cartesian
product is taken, and an explicit ``[[tables]]`` list (each crossed with the product)::

    model = "hast2006"          # any `fibertab export` setting or model parameter
    resolution = 16
    heights = 9
    [product]
    exponent = [10, 20, 40]
    lobe = ["phong", "blinn"]

Each table is built from the same :func:`fibertab.tabulate.make_spec` arguments as
``fibertab export`` takes and written by the same :func:`fibertab.io.exrio.write_table`, so a sweep's
table is the export's file: byte for byte, except the second it was written
(``generator.created``), which ``SOURCE_DATE_EPOCH`` fixes for both (:func:`fibertab.io.schema.created`).

The engine is ``dask.distributed`` (the ``sweep`` extra): an embedded ``LocalCluster`` or an
existing scheduler. Every task tabulates on its worker's own OpenCL runtime. Where the workers
see the output folder (a probe file in it tells them), they write the files and return only the
manifest row; elsewhere they return the arrays and the client writes. A table with more cells
than ``slab_cells`` is cut into slabs of whole H slices (H is the slowest storage axis), computed
as separate tasks and streamed into the file in storage order by the client, a bounded window of
slabs at a time (:func:`fibertab.io.exrio.stream_table`). A worker that dies has its tasks rerun by
Dask elsewhere (the scheduler's ``allowed-failures``); a task that raises something other than a
fibertab error is retried ``retries`` times (``Client.submit(retries=)``). Bad parameters fail their
own table only. ``DIR/manifest.jsonl`` gets one JSON line per finished table; a rerun skips every
table whose file is present and whose SHA-256 matches its manifest row.

The package, by job: :mod:`~fibertab.tabulate.sweep.plan` (plans, rows, specs and file names),
:mod:`~fibertab.tabulate.sweep.manifest` (the manifest and checksums),
:mod:`~fibertab.tabulate.sweep.tasks` (what the workers run) and
:mod:`~fibertab.tabulate.sweep.client` (the engine and the run).
"""

from __future__ import annotations

from fibertab.tabulate.sweep.client import (DEFAULT_RETRIES, Engine, Result, Status, folder_lock, remove_partials,
                                           run_sweep, start_engine, survey)
from fibertab.tabulate.sweep.manifest import MANIFEST, append_row, read_manifest, same_table, sha256_file, verified
from fibertab.tabulate.sweep.plan import (SETTINGS, Job, expand, parse_item, parse_value, plan_jobs, read_plan,
                                         slab_ranges, slab_spec, spec_from_row, table_name)
from fibertab.tabulate.sweep.tasks import run_slab, run_table

__all__ = [
    "DEFAULT_RETRIES", "Engine", "Result", "Status", "folder_lock", "remove_partials", "run_sweep", "start_engine",
    "survey", "MANIFEST", "append_row", "read_manifest", "same_table", "sha256_file", "verified", "SETTINGS", "Job",
    "expand", "parse_item", "parse_value", "plan_jobs", "read_plan", "slab_ranges", "slab_spec", "spec_from_row",
    "table_name", "run_slab", "run_table",
]
