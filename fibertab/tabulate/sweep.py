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
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import itertools
import json
import os
import re
import secrets
import socket
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from fibertab.errors import FibertabError, ParameterError, PlanError, SweepError

MANIFEST = "manifest.jsonl"
LOCK = ".fibertab-sweep.lock"
PROBE_PREFIX = ".fibertab-sweep-probe-"

#: the `fibertab export` settings a plan may give, with their types; every other key is a model
#: parameter
SETTINGS: dict[str, type] = {
    "model": str, "resolution": int, "theta_l": int, "phi_l": int, "theta_v": int, "phi_e": int,
    "heights": int, "height": float, "quantity": str, "precision": str, "sampling": str, "fold": bool,
}
#: tasks retried after an exception that is not a fibertab error (Client.submit(retries=))
DEFAULT_RETRIES = 2
#: slabs of one table in flight (computing, or computed and not yet written) per worker
SLAB_WINDOW_PER_WORKER = 2
#: bytes of worker memory per table cell that a whole-table task may use before the table is
#: split: two float32 channels (8 B) and the same again while the file is compressed, ×2 headroom
BYTES_PER_CELL_BUDGET = 32


# ---------------------------------------------------------------- the plan


def _all_parameters() -> set[str]:
    from fibertab.models import MODELS

    return {n for m in MODELS.values() for n in m.params_type.names()}


def _check_keys(keys: Iterable[str], where: str) -> None:
    allowed = set(SETTINGS) | _all_parameters()
    unknown = sorted(set(keys) - allowed)
    if unknown:
        raise PlanError(f"{where}: unknown key {', '.join(map(repr, unknown))}; a plan takes the settings "
                        f"{', '.join(SETTINGS)} and the model parameters {', '.join(sorted(_all_parameters()))}")


def parse_value(raw: str) -> Any:
    """A command-line value as TOML would type it: integer, float, true/false, else the text."""
    text = raw.strip()
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_item(item: str) -> tuple[str, list[Any]]:
    """``NAME=V1,V2,...`` or ``NAME=START:STOP:COUNT`` (COUNT equal steps, both ends included)."""
    if "=" not in item:
        raise PlanError(f"-p takes NAME=V1,V2,... or NAME=START:STOP:COUNT; got {item!r}")
    name, raw = (s.strip() for s in item.split("=", 1))
    _check_keys([name], f"-p {item}")
    parts = raw.split(":")
    if len(parts) == 3 and all(isinstance(parse_value(p), (int, float)) and not isinstance(parse_value(p), bool)
                               for p in parts):
        start, stop, count = (parse_value(p) for p in parts)
        if not isinstance(count, int) or count < 1:
            raise PlanError(f"-p {item}: COUNT must be a whole number ≥ 1; got {parts[2]!r}")
        values = [float(v) for v in np.linspace(float(start), float(stop), count)]
        return name, values
    values = [parse_value(v) for v in raw.split(",") if v.strip()]
    if not values:
        raise PlanError(f"-p {item}: no values")
    return name, values


def _toml_loads(text: str, where: str) -> dict[str, Any]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PlanError(f"{where} is not valid TOML: {exc}") from None


def read_plan(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The TOML document of a plan file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanError(f"the plan '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(f"cannot read the plan '{path}': {exc}") from None
    return _toml_loads(text, f"the plan '{path}'")


def expand(doc: Mapping[str, Any], items: Sequence[str] = (), where: str = "the plan") -> list[dict[str, Any]]:
    """The rows (one mapping of settings and parameters per table) of a plan document, with
    ``-p`` ``items`` added to its product (an item replaces the plan's list or value of that name)."""
    doc = dict(doc)
    product = doc.pop("product", {})
    tables = doc.pop("tables", None)
    if not isinstance(product, dict):
        raise PlanError(f"{where}: [product] must be a table of value lists")
    if tables is not None and not (isinstance(tables, list) and all(isinstance(t, dict) for t in tables)):
        raise PlanError(f"{where}: tables must be an array of tables ([[tables]])")
    base = {k: v for k, v in doc.items()}
    for k, v in base.items():
        if isinstance(v, (dict, list)):
            raise PlanError(f"{where}: {k!r} must be a single value here; put lists under [product]")
    _check_keys(base, where)
    _check_keys(product, f"{where}, [product]")
    product = dict(product)
    for item in items:
        name, values = parse_item(item)
        product[name] = values
        base.pop(name, None)
    for k, v in product.items():
        if not isinstance(v, list) or not v:
            raise PlanError(f"{where}, [product]: {k!r} must be a non-empty list of values")
    explicit = tables if tables else [{}]
    for i, t in enumerate(explicit):
        _check_keys(t, f"{where}, tables[{i}]")
        both = sorted(set(t) & set(product))
        if both:
            raise PlanError(f"{where}, tables[{i}]: {', '.join(both)} also in the product; give each in one place")
    names = list(product)
    rows = []
    for t in explicit:
        for combo in itertools.product(*(product[n] for n in names)):
            rows.append({**base, **t, **dict(zip(names, combo))})
    return rows


# ---------------------------------------------------------------- one table of the plan


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        text = repr(v)
        return text[:-2] if text.endswith(".0") else text
    return str(v)


_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]+")


def _safe(text: str) -> str:
    return _UNSAFE.sub("-", text)


def _coerce(name: str, value: Any, want: type, what: str) -> Any:
    if want is bool:
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
    elif want is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
    elif want is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif isinstance(value, str):
        return value
    raise ParameterError(f"{what} {name!r}: {value!r} is not a valid {want.__name__}")


@dataclass
class Job:
    """One table of a sweep: its row, and the spec or the error that the row gives."""

    index: int
    row: dict[str, Any]
    name: str
    spec: Any = None
    error: str | None = None
    model: str | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.spec is not None

    @property
    def cells(self) -> int:
        return int(self.spec.cells) if self.spec is not None else 0

    @property
    def nbytes(self) -> int:
        """The pixels' size (uncompressed)."""
        if self.spec is None:
            return 0
        return self.cells * len(self.spec.channels) * np.dtype(self.spec.dtype).itemsize


def spec_from_row(row: Mapping[str, Any]) -> tuple[Any, str, dict[str, Any], dict[str, Any]]:
    """(spec, model, parameters, settings) of a row: the same ``make_spec`` call as ``fibertab export``."""
    from fibertab import tabulate as tb
    from fibertab.models import DEFAULT_MODEL, get_model

    settings = {k: _coerce(k, v, SETTINGS[k], "setting") for k, v in row.items() if k in SETTINGS}
    model = get_model(settings.get("model", DEFAULT_MODEL))
    names = model.params_type.names()
    values = {}
    for k, v in row.items():
        if k in SETTINGS:
            continue
        if k not in names:
            raise ParameterError(f"model {model.name} has no parameter {k!r}; its parameters are: {', '.join(names)}")
        default = getattr(model.params_type(), k)
        values[k] = _coerce(k, v, type(default), f"parameter of {model.name}")
    if "height" in settings and not model.has_height:
        raise ParameterError(f"model {model.name} has no topology height; height applies to hast2006")
    r = settings.get("resolution")
    spec = tb.make_spec(
        model.name, model.params_type.from_mapping(values, model.name),
        theta_l=settings.get("theta_l") or r, phi_l=settings.get("phi_l") or r,
        theta_v=settings.get("theta_v") or r, phi_e=settings.get("phi_e") or r,
        heights=settings.get("heights"), height=settings.get("height"),
        quantity=settings.get("quantity", "intensity"), precision=settings.get("precision", "float"),
        fold=settings.get("fold", False), sampling=settings.get("sampling", tb.DEFAULT_SAMPLING))
    resolved = {"quantity": spec.quantity, "precision": spec.precision,
                "sampling": settings.get("sampling", tb.DEFAULT_SAMPLING), "fold": bool(spec.folded)}
    resolved.update({a.name: a.count * (2 if a.folded else 1) for a in spec.axes})
    if spec.fixed_height is not None:
        resolved["height"] = spec.fixed_height
    return spec, model.name, spec.params.as_dict(), resolved


def table_name(spec: Any, settings: Mapping[str, Any]) -> str:
    """The file name of a table, from everything that defines it (stable across runs and plans:
    the same table gets the same name however the plan spells it)."""
    parts = [spec.model] + [f"{k}={_fmt(v)}" for k, v in spec.params.as_dict().items()]
    parts.append("x".join(str(a.count * (2 if a.folded else 1)) for a in spec.axes))
    if spec.fixed_height is not None:
        parts.append(f"H={_fmt(float(spec.fixed_height))}")
    parts += [spec.quantity, spec.precision, str(settings["sampling"])]
    if spec.folded:
        parts.append("fold")
    return _safe("_".join(parts)) + ".exr"


def plan_jobs(rows: Sequence[Mapping[str, Any]]) -> list[Job]:
    """A :class:`Job` for every row; a row whose parameters are bad gets its error, and a row
    that gives the same table as an earlier one is dropped."""
    jobs: list[Job] = []
    seen: set[str] = set()
    for i, row in enumerate(rows):
        try:
            spec, model, params, settings = spec_from_row(row)
        except FibertabError as exc:
            ident = "invalid_" + _safe("_".join(f"{k}={_fmt(v)}" for k, v in sorted(row.items())) or "row")
            jobs.append(Job(i, dict(row), ident, error=str(exc)))
            continue
        name = table_name(spec, settings)
        if name in seen:
            continue
        seen.add(name)
        jobs.append(Job(i, dict(row), name, spec, None, model, params, settings))
    return jobs


def slab_ranges(spec: Any, slab_cells: int | None) -> list[tuple[int, int]]:
    """[(h0, h1), ...]: the H slices of each slab of a table, or one range for the whole table."""
    nh = spec.storage_shape[0]
    if slab_cells is None or spec.cells <= slab_cells or not spec.has_height_axis or nh < 2:
        return [(0, nh)]
    per_h = spec.cells // nh
    step = max(1, int(slab_cells) // per_h)
    return [(h, min(h + step, nh)) for h in range(0, nh, step)]


def slab_spec(spec: Any, h0: int, h1: int) -> Any:
    """The spec of the H slices h0 ≤ i < h1 of ``spec``: a contiguous block of its image rows."""
    from fibertab.axes import HEIGHT_AXIS, Axis
    from fibertab.tabulate import TableSpec

    axes = tuple(Axis(a.name, a.samples[h0:h1], a.sampling, a.domain, a.folded) if a.name == HEIGHT_AXIS else a
                 for a in spec.axes)
    return TableSpec(spec.model, spec.params, axes, spec.quantity, spec.precision, spec.fixed_height,
                     spec.channels)


# ---------------------------------------------------------------- manifest


def sha256_file(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(folder: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """The latest manifest row of every table name (lines cut short by a killed client are skipped)."""
    path = Path(folder) / MANIFEST
    rows: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return rows
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict) and isinstance(row.get("name"), str):
                rows[row["name"]] = row
    return rows


def append_row(folder: str | os.PathLike[str], row: Mapping[str, Any]) -> None:
    """Append one JSON line to the manifest and make it durable."""
    line = json.dumps(row, ensure_ascii=False, allow_nan=False, separators=(",", ":")) + "\n"
    with open(Path(folder) / MANIFEST, "a", encoding="utf-8") as fh:
        fh.write(line)
        fh.flush()
        os.fsync(fh.fileno())


def verified(folder: str | os.PathLike[str], row: Mapping[str, Any] | None) -> bool:
    """Whether a manifest row is a finished table whose file is present with its checksum."""
    if not row or row.get("status") != "ok" or not row.get("path"):
        return False
    path = Path(folder) / row["path"]
    try:
        if path.stat().st_size != row.get("bytes"):
            return False
    except OSError:
        return False
    return sha256_file(path) == row.get("sha256")


def same_table(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two table files hold the same pixels, bit for bit, and the same JSON document and
    header apart from ``generator.created`` (the second each was written)."""
    import OpenEXR

    from fibertab.io import exrio
    from fibertab.io.schema import JSON_ATTRIBUTE

    ta, tb_ = exrio.read_table(a), exrio.read_table(b)
    if ta.channels.keys() != tb_.channels.keys():
        return False
    for c in ta.channels:
        x, y = ta.channels[c], tb_.channels[c]
        if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
            return False
    ha = OpenEXR.File(str(a), header_only=True).header()
    hb = OpenEXR.File(str(b), header_only=True).header()
    da, db = json.loads(ha.pop(JSON_ATTRIBUTE)), json.loads(hb.pop(JSON_ATTRIBUTE))
    da["generator"].pop("created", None)
    db["generator"].pop("created", None)
    return da == db and {k: str(v) for k, v in ha.items()} == {k: str(v) for k, v in hb.items()}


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
    want = json.loads(json.dumps(build(spec, doc["generator"].get("device", ""), doc["generator"].get("version", ""),
                                       spec.precision, width, height)))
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
        tab = tabulate(spec, rt, chunk=chunk)
        t1 = time.perf_counter()
        row["device"] = tab.device
        timings = {"tabulate_s": t1 - t0}
        if shared:
            exrio.write_table(target, tab, overwrite=True)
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
        tab = tabulate(slab_spec(spec, h0, h1), get_runtime(device), chunk=chunk)
        row.update(status="ok", channels=tab.channels, device=tab.device)
    except FibertabError as exc:
        row.update(status="failed", error=str(exc))
    row["tabulate_s"] = time.perf_counter() - t0
    return row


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

    def close(self) -> None:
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
    cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", host="127.0.0.1")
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
    workers: set[str] = field(default_factory=set)
    device: str = ""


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
    from fibertab.tabulate import Tabulated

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
                                   "timings": {"tabulate_s": tab.tabulate_s, "write_s": tab.write_s,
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
                            exrio.write_table(folder / job.name, Tabulated(job.spec, res["channels"], res["device"]),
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
