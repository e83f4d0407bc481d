"""The sweep's client: the folder lock, the survey of what is done, the Dask engine, and the run that submits tasks, writes slabs and appends manifest rows."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import secrets
import signal
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence


from fibertab.errors import FibertabError, ParameterError, SweepError
from fibertab.tabulate.sweep.manifest import append_row, read_manifest, sha256_file, verified
from fibertab.tabulate.sweep.plan import Job, slab_ranges
from fibertab.tabulate.sweep.tasks import run_slab, run_table

LOCK = ".fibertab-sweep.lock"
PROBE_PREFIX = ".fibertab-sweep-probe-"
#: tasks retried after an exception that is not a fibertab error (Client.submit(retries=))
DEFAULT_RETRIES = 2
#: slabs of one table in flight (computing, or computed and not yet written) per worker
SLAB_WINDOW_PER_WORKER = 2
#: bytes of worker memory per table cell that a whole-table task may use before the table is
#: split: two float32 channels (8 B) and the same again while the file is compressed, ×2 headroom
BYTES_PER_CELL_BUDGET = 32



# ---------------------------------------------------------------- the client


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold ``folder/.fibertab-sweep.lock`` for the sweep: one sweep per output folder at a time
    (released by the kernel however the process ends)."""
    import fcntl

    fh = open(folder / LOCK, "a+")
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError(f"another sweep is writing to '{folder}' (it holds {folder / LOCK})") from None
        yield
    finally:
        fh.close()


def remove_partials(folder: Path) -> int:
    """Remove the temporary files that killed writers left behind (never a file under a final name)."""
    from fibertab.io.exrio import TMP_PREFIX

    n = 0
    for p in folder.glob(TMP_PREFIX + "*"):
        with contextlib.suppress(FileNotFoundError):
            p.unlink()
            n += 1
    return n


@dataclass
class Status:
    """What a sweep will do with each table: ``todo``, ``done`` (present and verified), ``redo``
    (a file without a matching manifest row: recomputed) or ``invalid`` (bad parameters)."""

    job: Job
    state: str


def survey(jobs: Sequence[Job], folder: Path) -> list[Status]:
    manifest = read_manifest(folder) if folder.is_dir() else {}
    out = []
    for job in jobs:
        if not job.ok:
            out.append(Status(job, "invalid"))
        elif verified(folder, manifest.get(job.name)):
            out.append(Status(job, "done"))
        elif (folder / job.name).exists():
            out.append(Status(job, "redo"))
        else:
            out.append(Status(job, "todo"))
    return out


@dataclass
class Engine:
    """A Dask client and, for an embedded cluster, the cluster it owns."""

    client: Any
    cluster: Any = None

    @property
    def dashboard(self) -> str | None:
        try:
            info = self.client.scheduler_info()
            if "dashboard" not in info.get("services", {}):
                return None
            return str(self.client.dashboard_link)
        except Exception:  # noqa: BLE001 - a dashboard is a convenience
            return None

    @property
    def n_workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    def min_worker_memory(self) -> int | None:
        limits = [w.get("memory_limit") for w in self.client.scheduler_info().get("workers", {}).values()]
        limits = [int(v) for v in limits if v]
        return min(limits) if limits else None

    def _kill_workers(self) -> None:
        """End an embedded cluster's worker processes at once (SIGKILL): what they were doing is
        abandoned anyway, and a graceful close would let a kernel build cut short in a worker
        print its compiler's complaint. Their nannies are told not to start new ones."""
        if self.cluster is None:
            return
        from distributed.core import Status

        for nanny in list(getattr(self.cluster, "workers", {}).values()):
            pid = getattr(getattr(nanny, "process", None), "pid", None)
            if pid is None:
                continue
            with contextlib.suppress(Exception):
                nanny.status = Status.closing_gracefully  # its worker's exit closes it, no restart
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)

    def close(self, quiet: bool = False) -> None:
        """Close the client and an embedded cluster. ``quiet`` (after an interruption, in a process
        about to exit): silence Dask's logger for the rest of the process first, so that the lines
        about the tasks and connections the closing cuts short (some logged later, from Dask's
        own thread) are not shown."""
        if quiet:
            logging.getLogger("distributed").setLevel(logging.CRITICAL + 1)
            self._kill_workers()
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise SweepError("fibertab sweep needs Dask: pip install 'fibertab[sweep]'") from None
    return distributed


def default_workers(n_tasks: int) -> int:
    """Workers of the embedded cluster: half the cores, at least two, no more than there are tasks.

    Each worker's PoCL already spreads a kernel over every core; a second worker overlaps one
    table's kernel build, compression, hashing and writing with another's kernel (on a shared
    2-core machine, 1.1–1.5× the tables/s of one worker for small tables and 1.2× for 0.5 M-cell
    ones, in two runs of bench/bench_sweep.py). More workers than that only share the same cores.
    """
    return max(1, min(n_tasks, max(2, (os.cpu_count() or 1) // 2)))


def start_engine(scheduler: str | None = None, n_workers: int | None = None, *, n_tasks: int = 1,
                 wait_s: float = 60.0) -> Engine:
    """A client of the scheduler at ``scheduler``, or of a new embedded ``LocalCluster``."""
    distributed = _distributed()
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=f"{wait_s}s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=wait_s)
        except (TimeoutError, asyncio.TimeoutError):
            client.close()
            raise SweepError(f"the Dask scheduler at {scheduler} has no workers (waited {wait_s:.0f} s); "
                             "start some with `dask worker " + scheduler + "`") from None
        return Engine(client)
    n = n_workers or default_workers(n_tasks)
    # The workers are this process' own: Ctrl-C is the client's to handle (it cancels, closes the
    # cluster and cleans the folder). A terminal sends SIGINT to the whole process group, so the
    # worker processes start with SIGINT ignored (a child keeps an ignored SIGINT, and Python then
    # installs no KeyboardInterrupt handler), instead of dying mid-write with tracebacks of their
    # own; and they log errors only (their cancellation warnings are not the user's business).
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=":0", host="127.0.0.1", silence_logs=logging.ERROR)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    client = distributed.Client(cluster, set_as_default=False)
    return Engine(client, cluster)


@dataclass
class Result:
    rows: list[dict[str, Any]]  # the rows this run added to the manifest
    skipped: list[Job]

    @property
    def failed(self) -> int:
        return sum(1 for r in self.rows if r.get("status") != "ok")


@dataclass
class _SlabTable:
    job: Job
    ranges: list[tuple[int, int]]
    t0: float
    writer: Any = None  # the stream_table context manager
    write: Callable[[dict[str, Any]], None] | None = None
    futures: dict[int, Any] = field(default_factory=dict)  # slab index -> future
    done: dict[int, dict[str, Any]] = field(default_factory=dict)
    next_submit: int = 0
    next_write: int = 0
    tabulate_s: float = 0.0
    write_s: float = 0.0
    build_s: float = 0.0
    workers: set[str] = field(default_factory=set)
    device: str = ""


def _tabulated(spec: Any, channels: dict[str, Any], device: str) -> Any:
    """A worker's returned channels as what the writer takes, dense or factored."""
    if getattr(spec, "kind", "dense") == "factored":
        from fibertab.tabulate.factored import FactoredTabulated

        return FactoredTabulated(spec, channels["factors"].reshape(spec.storage_shape), device)
    from fibertab.tabulate import Tabulated

    return Tabulated(spec, channels, device)


def run_sweep(jobs: Sequence[Job], folder: str | os.PathLike[str], engine: Engine, *,
              device: str | None = None, chunk: int | None = None, writer: str = "auto",
              slab_cells: int | None = None, retries: int = DEFAULT_RETRIES,
              on_row: Callable[[dict[str, Any]], None] | None = None,
              on_cells: Callable[[int], None] | None = None) -> Result:
    """Run ``jobs`` on ``engine`` into ``folder`` (created if missing); see the module docstring.

    ``writer``: ``auto`` (the workers write where they see ``folder``, else the client),
    ``client`` (always the client). ``slab_cells``: tables with more cells are split into slabs
    along H (default: from the smallest worker memory limit). ``on_row(row)`` is called with each
    manifest row as it is appended, ``on_cells(n)`` as cells are finished.
    """
    from fibertab.io import exrio

    distributed = _distributed()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    # chunk None: each kernel's own default launch size (fibertab.tabulate.tabulate)
    if writer not in ("auto", "client"):
        raise ParameterError(f"unknown writer {writer!r}; choose auto or client")
    if slab_cells is None:
        mem = engine.min_worker_memory()
        slab_cells = max(1, mem // BYTES_PER_CELL_BUDGET) if mem else None
    client = engine.client
    rows: list[dict[str, Any]] = []
    skipped: list[Job] = []
    run_id = secrets.token_hex(6)

    def emit(job: Job, row: dict[str, Any]) -> None:
        full = {"name": job.name, "path": job.name if row.get("status") == "ok" else None,
                "status": row.get("status"), "model": job.model, "parameters": job.parameters or job.row,
                "settings": job.settings, "cells": job.cells, **{k: v for k, v in row.items() if k != "channels"},
                "finished": _now(), "run": run_id}
        append_row(folder, full)
        rows.append(full)
        if on_row is not None:
            on_row(full)

    with folder_lock(folder):
        remove_partials(folder)
        statuses = survey(jobs, folder)
        probe = None
        if writer == "auto":
            probe = PROBE_PREFIX + run_id
            (folder / probe).write_text("fibertab sweep: workers that see this file write the tables here\n")
        futures: dict[Any, tuple[str, Any]] = {}  # future -> (kind, job or slab table)
        slabbed: list[_SlabTable] = []
        started: dict[str, float] = {}
        n_workers = max(1, engine.n_workers)
        try:
            pending = distributed.as_completed(loop=client.loop)
            for st in statuses:
                job = st.job
                if st.state == "invalid":
                    emit(job, {"status": "failed", "error": job.error})
                    continue
                if st.state == "done":
                    skipped.append(job)
                    continue
                ranges = slab_ranges(job.spec, slab_cells)
                if len(ranges) > 1:
                    slabbed.append(_SlabTable(job, ranges, 0.0))
                    continue
                fut = client.submit(run_table, job.name, job.spec, str(folder), probe, device, chunk,
                                    st.state == "todo", key=f"fibertab-table-{run_id}-{job.index}",
                                    retries=retries, pure=False)
                futures[fut] = ("table", job)
                started[job.name] = time.perf_counter()
                pending.add(fut)

            active: _SlabTable | None = None
            queue = list(slabbed)

            def feed() -> None:
                nonlocal active
                while active is None and queue:
                    active = queue.pop(0)
                    active.t0 = time.perf_counter()
                if active is None:
                    return
                window = SLAB_WINDOW_PER_WORKER * n_workers
                while (active.next_submit < len(active.ranges)
                       and active.next_submit - active.next_write < window):
                    k = active.next_submit
                    h0, h1 = active.ranges[k]
                    fut = client.submit(run_slab, active.job.spec, h0, h1, device, chunk,
                                        key=f"fibertab-slab-{run_id}-{active.job.index}-{k}",
                                        retries=retries, pure=False, priority=1)
                    active.futures[k] = fut
                    futures[fut] = ("slab", (active, k))
                    pending.add(fut)
                    active.next_submit += 1

            def finish_slabbed(tab: _SlabTable, error: str | None) -> None:
                nonlocal active
                for f in tab.futures.values():
                    futures.pop(f, None)
                client.cancel(list(tab.futures.values()))
                target = folder / tab.job.name
                if error is None:
                    try:
                        tab.writer.__exit__(None, None, None)
                    except FibertabError as exc:
                        error = str(exc)
                elif tab.write is not None:  # the file is open: abandon it (its temporary file goes)
                    exc = exrio.TableFileError(error)
                    with contextlib.suppress(FibertabError):
                        tab.writer.__exit__(type(exc), exc, None)
                tab.write = None
                if error is None:
                    wall = time.perf_counter() - tab.t0
                    emit(tab.job, {"status": "ok", "written_by": "client", "slabs": len(tab.ranges),
                                   "workers": sorted(tab.workers), "device": tab.device,
                                   "bytes": target.stat().st_size, "sha256": sha256_file(target),
                                   "timings": {"build_s": tab.build_s, "tabulate_s": tab.tabulate_s,
                                               "write_s": tab.write_s,
                                               "wall_s": wall}})
                else:
                    emit(tab.job, {"status": "failed", "error": error, "slabs": len(tab.ranges)})
                active = None

            def slab_done(tab: _SlabTable, k: int, res: dict[str, Any]) -> None:
                tab.done[k] = res
                while tab.next_write in tab.done:
                    r = tab.done.pop(tab.next_write)
                    f = tab.futures.pop(tab.next_write)
                    futures.pop(f, None)
                    if r.get("status") != "ok":
                        finish_slabbed(tab, r.get("error", "a slab failed"))
                        return
                    t = time.perf_counter()
                    try:
                        if tab.write is None:  # open the file with the header naming the first slab's device
                            tab.device = r["device"]
                            tab.writer = exrio.stream_table(folder / tab.job.name, tab.job.spec, tab.device,
                                                            overwrite=True)
                            tab.write = tab.writer.__enter__()
                        tab.write(r["channels"])
                    except FibertabError as exc:
                        finish_slabbed(tab, str(exc))
                        return
                    tab.write_s += time.perf_counter() - t
                    tab.tabulate_s += r["tabulate_s"]
                    tab.build_s += r.get("build_s", 0.0)
                    tab.workers.add(r["worker"])
                    h0, h1 = r["h"]
                    if on_cells is not None:
                        on_cells(tab.job.cells * (h1 - h0) // tab.job.spec.storage_shape[0])
                    tab.next_write += 1
                if tab.next_write == len(tab.ranges):
                    finish_slabbed(tab, None)

            feed()
            while futures:
                fut = next(pending)
                if fut not in futures:
                    continue
                kind, what = futures[fut]
                try:
                    res = fut.result()
                except Exception as exc:  # noqa: BLE001 - retries exhausted, or the worker died too often
                    res = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
                if kind == "table":
                    del futures[fut]
                    job = what
                    res.setdefault("timings", {})["wall_s"] = time.perf_counter() - started[job.name]
                    if res.get("status") == "ok" and "channels" in res:  # the client writes
                        t = time.perf_counter()
                        try:
                            exrio.write_any(folder / job.name, _tabulated(job.spec, res["channels"], res["device"]),
                                              overwrite=True)
                            target = folder / job.name
                            res.update(bytes=target.stat().st_size, sha256=sha256_file(target))
                            res["timings"]["write_s"] = time.perf_counter() - t
                        except FibertabError as exc:
                            res = {"status": "failed", "error": str(exc), "timings": res["timings"]}
                    fut.release()
                    emit(job, res)
                    if res.get("status") == "ok" and on_cells is not None:
                        on_cells(job.cells)
                else:
                    tab, k = what
                    if tab is not active:
                        continue
                    slab_done(tab, k, res)
                    fut.release()
                    feed()
        except BaseException as exc:
            if futures:
                client.cancel(list(futures))
            for tab in slabbed:
                if tab.write is not None:  # a file being streamed: its temporary file goes
                    with contextlib.suppress(Exception):
                        tab.writer.__exit__(type(exc), exc, exc.__traceback__)
            raise
        finally:
            if probe is not None:
                with contextlib.suppress(FileNotFoundError):
                    (folder / probe).unlink()
        remove_partials(folder)  # every task is done: what is left is from writers that died
    return Result(rows, skipped)
