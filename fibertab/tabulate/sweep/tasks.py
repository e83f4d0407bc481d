"""What the Dask workers run: one whole table (written where the worker sees the folder) or one slab of H slices."""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path
from typing import Any


from fibertab.errors import FibertabError
from fibertab.tabulate.sweep.manifest import sha256_file
from fibertab.tabulate.sweep.plan import slab_spec

# ---------------------------------------------------------------- what the workers run


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"local:{socket.gethostname()}:{os.getpid()}"


def _same_document(path: Path, spec: Any) -> bool:
    from fibertab.io import exrio
    from fibertab.io.schema import build

    try:
        doc = exrio.read_header(path)
    except FibertabError:
        return False
    doc.pop("_axes", None)
    height, width = spec.image_shape
    if getattr(spec, "kind", "dense") == "factored":
        from fibertab.io.factored_schema import build_factored

        want = json.loads(json.dumps(build_factored(spec, doc["generator"].get("device", ""),
                                                    doc["generator"].get("version", ""))))
    else:
        want = json.loads(json.dumps(build(spec, doc["generator"].get("device", ""),
                                           doc["generator"].get("version", ""), spec.precision, width, height)))
    for d in (doc, want):
        d["generator"].pop("created", None)
    return bool(doc == want)


def run_table(name: str, spec: Any, folder: str, probe: str | None, device: str | None, chunk: int,
              reuse: bool) -> dict[str, Any]:
    """Tabulate one whole table on this worker (a Dask task).

    If this worker sees the sweep's probe file in ``folder``, it writes ``folder/name`` itself
    and returns the manifest row; otherwise the row carries ``channels`` for the client to write.
    With ``reuse``, a file of this table already there (written by an attempt of this same task
    whose result was lost with its worker) is taken as it is, checked against the spec.
    A fibertab error becomes a failed row; any other exception propagates, for Dask to retry.
    """
    from fibertab.io import exrio
    from fibertab.tabulate.opencl import get_runtime
    from fibertab.tabulate import tabulate

    t0 = time.perf_counter()
    row: dict[str, Any] = {"worker": _worker_address()}
    target = Path(folder) / name
    shared = probe is not None and (Path(folder) / probe).is_file()
    try:
        if shared and reuse and target.is_file() and _same_document(target, spec):
            row.update(status="ok", reused=True, written_by="worker", bytes=target.stat().st_size,
                       sha256=sha256_file(target), timings={"task_s": time.perf_counter() - t0})
            return row
        rt = get_runtime(device)
        b0 = rt.build_seconds
        tab = tabulate(spec, rt, chunk=chunk)
        t1 = time.perf_counter()
        row["device"] = tab.device
        build = rt.build_seconds - b0  # this worker's first table of a kernel builds it
        timings = {"build_s": build, "tabulate_s": t1 - t0 - build}
        if shared:
            exrio.write_any(target, tab, overwrite=True)
            row.update(status="ok", written_by="worker", bytes=target.stat().st_size, sha256=sha256_file(target))
            timings["write_s"] = time.perf_counter() - t1
        else:
            row.update(status="ok", written_by="client", channels=tab.channels)
        timings["task_s"] = time.perf_counter() - t0
        row["timings"] = timings
    except FibertabError as exc:
        row.update(status="failed", error=str(exc), timings={"task_s": time.perf_counter() - t0})
    return row


def run_slab(spec: Any, h0: int, h1: int, device: str | None, chunk: int) -> dict[str, Any]:
    """Tabulate the H slices h0 ≤ i < h1 of ``spec`` (a Dask task); return their image rows."""
    from fibertab.tabulate.opencl import get_runtime
    from fibertab.tabulate import tabulate

    t0 = time.perf_counter()
    row: dict[str, Any] = {"worker": _worker_address(), "h": [h0, h1]}
    try:
        rt = get_runtime(device)
        b0 = rt.build_seconds
        tab = tabulate(slab_spec(spec, h0, h1), rt, chunk=chunk)
        row.update(status="ok", channels=tab.channels, device=tab.device, build_s=rt.build_seconds - b0)
    except FibertabError as exc:
        row.update(status="failed", error=str(exc))
    row["tabulate_s"] = time.perf_counter() - t0 - row.get("build_s", 0.0)
    return row
