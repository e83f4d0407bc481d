"""``fibertab sweep``: a family of tables from a plan, on a Dask cluster (fibertab.tabulate.sweep)."""

from __future__ import annotations

import signal
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import click

from fibertab.errors import FibertabError, PlanError
from fibertab_cli.common import CONTEXT
from fibertab_cli.common import fail as _fail
from fibertab_cli.common import plural

#: the exit status counts failed tables up to this
MAX_FAILED_STATUS = 100


class _Terminated(BaseException):
    """SIGTERM during a sweep: unwinds like Ctrl-C."""


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"  # pragma: no cover


class _Progress:
    """One bar over the sweep's cells, labelled with the tables done; a line per table in a log."""

    def __init__(self, total_cells: int, total_tables: int, quiet: bool) -> None:
        self.cells, self.tables, self.quiet = total_cells, total_tables, quiet
        self.done = 0
        self.bar: Any = None
        self.tty = sys.stderr.isatty()

    def __enter__(self) -> "_Progress":
        if not self.quiet and self.tty and self.cells:
            self.bar = click.progressbar(length=self.cells, label=self._label(), file=sys.stderr,
                                         show_eta=True, show_percent=True)
            self.bar.__enter__()
        return self

    def _label(self) -> str:
        return f"tables {self.done}/{self.tables}"

    def row(self, row: dict[str, Any]) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.label = self._label()
            self.bar.render_progress()
            if row.get("status") != "ok":
                click.echo(f"\nfailed: {row['name']}: {row.get('error')}", err=True)
        elif not self.quiet:
            what = "ok    " if row.get("status") == "ok" else "FAILED"
            extra = f"{row['cells']} cells" if row.get("status") == "ok" else str(row.get("error"))
            click.echo(f"[{self.done}/{self.tables}] {what} {row['name']}: {extra}", err=True)

    def step(self, cells: int) -> None:
        if self.bar is not None:
            self.bar.update(cells)

    def __exit__(self, *exc: Any) -> None:
        if self.bar is not None:
            self.bar.__exit__(*exc)


def _summary(result: Any, wall: float) -> None:
    rows = result.rows
    ok = [r for r in rows if r.get("status") == "ok"]
    if rows:
        width = max(len(r["name"]) for r in rows)
        click.echo(f"{'table':<{width}}  {'status':<7} {'cells':>11} {'file':>10} {'time':>8} {'cells/s':>9}")
        for r in rows:
            t = r.get("timings", {})
            busy = t.get("tabulate_s", 0.0) + t.get("write_s", 0.0) or t.get("task_s", 0.0)
            if r.get("status") == "ok":  # time: tabulating and writing; the rate: tabulating
                rate = f"{r['cells'] / t['tabulate_s']:9.3g}" if t.get("tabulate_s") else f"{'-':>9}"
                click.echo(f"{r['name']:<{width}}  {'reused' if r.get('reused') else 'ok':<7} {r['cells']:>11} "
                           f"{_size(r.get('bytes', 0)):>10} {busy:7.2f}s {rate}")
            else:
                click.echo(f"{r['name']:<{width}}  {'FAILED':<7} {r.get('error')}")
    cells = sum(r["cells"] for r in ok)
    size = sum(r.get("bytes", 0) for r in ok)
    build = sum(r.get("timings", {}).get("build_s", 0.0) for r in rows)
    click.echo(f"{len(ok)} written, {len(result.skipped)} already done, {result.failed} failed; "
               f"{cells} cells, {_size(size)} in {wall:.1f} s "
               f"({len(ok) / max(wall, 1e-9):.2f} tables/s, {cells / max(wall, 1e-9) / 1e6:.2f} M cells/s); "
               f"kernel builds {build:.1f} s, summed over the workers")


def _stop(sw: Any, engine: Any, output: Path) -> None:
    """After Ctrl-C or SIGTERM: close the cluster without Dask's log lines, then remove the
    temporary files of the writes it cut short (the folder's own sweep is this one: it holds the
    lock). Returns None, the engine that is left to close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C does not cut the cleaning short
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends the process
    if engine is not None:
        engine.close(quiet=True)
    if output.is_dir():
        sw.remove_partials(output)
    return None


def _what_is_kept(sw: Any, output: Path) -> str:
    """Where the finished tables are listed, or that there are none yet."""
    done = [r for r in sw.read_manifest(output).values() if r.get("status") == "ok"] if output.is_dir() else []
    if not done:
        return f"no table was recorded as finished in {output / sw.MANIFEST}; rerun the same command to start"
    return (f"{output / sw.MANIFEST} lists the {plural(len(done), 'finished table')}; "
            "rerun the same command to go on")


@click.command("sweep", context_settings=CONTEXT)
@click.argument("plan", required=False, type=click.Path(path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path), metavar="FOLDER",
              help="The folder of the tables and of manifest.jsonl (created if missing).")
@click.option("-p", "--param", "params", multiple=True, metavar="NAME=V1,V2,...",
              help="Add NAME's values to the product (or START:STOP:COUNT); any setting (model, resolution, "
                   "theta_l_samples, ..., phi_e_samples, heights, height, quantity, precision, sampling, fold, factored, r_samples) "
                   "or model parameter.")
@click.option("--scheduler", metavar="tcp://HOST:PORT",
              help="Run on this Dask scheduler instead of an embedded local cluster.")
@click.option("--workers", type=click.IntRange(1, 1024), help="Workers of the embedded cluster [default: half the cores, at least 2].")
@click.option("--device", metavar="SPEC", help="OpenCL device on every worker (default: each worker's "
                                               "FIBERTAB_DEVICE, else PoCL).")
@click.option("--writer", type=click.Choice(["auto", "client"]), default="auto", show_default=True,
              help="auto: workers that see the output folder write their tables, the client writes the "
                   "others; client: all files pass through the client.")
@click.option("--slab-cells", type=click.IntRange(1, None),
              help="Split tables with more cells into slabs of whole H slices [default: 1/32 of the "
                   "smallest worker memory limit in bytes].")
@click.option("--retries", type=click.IntRange(0, 100), default=2, show_default=True,
              help="Reruns of a task that raised an unexpected error (Dask's retries; a worker that dies is "
                   "handled by the scheduler's allowed-failures).")
@click.option("--chunk", type=click.IntRange(1, 1 << 26), metavar="CELLS",
              help="Cells per kernel launch on the workers.  [default: as fibertab export]")
@click.option("--connect-timeout", type=click.FloatRange(0.1, None), default=30.0, show_default=True,
              help="Seconds to wait for the scheduler, and for its first worker.")
@click.option("--dry-run", is_flag=True, help="List the tables and their total size; compute nothing.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def command(plan: Path | None, output: Path, params: tuple[str, ...], scheduler: str | None, workers: int | None,
            device: str | None, writer: str, slab_cells: int | None, retries: int, chunk: int,
            connect_timeout: float, dry_run: bool, quiet: bool) -> None:
    """Tabulate every table of PLAN (a TOML file) and of the -p ranges into the folder OUTPUT.

    \b
    PLAN holds settings and parameters for every table at the top level, a [product] of value
    lists (their Cartesian product) and an optional [[tables]] list, each crossed with the
    product; see the README's "Sweeps". The files get names from their parameters; OUTPUT/
    manifest.jsonl gets a row per table (parameters, cells, SHA-256, timings, or its error).
    Rerunning the same command skips the tables whose file matches its manifest row.

    \b
    fibertab sweep plan.toml -o tables/
    fibertab sweep -p exponent=10,20,40 -p lobe=phong,blinn -p resolution=16 -o tables/
    fibertab sweep plan.toml -o /shared/tables --scheduler tcp://10.0.0.5:8786

    Exit status: 0 when every table is done, else the number of failed tables (at most 100);
    130 after Ctrl-C, 143 after SIGTERM (no partial file is left under a final name).
    """
    from fibertab.tabulate import sweep as sw

    try:
        if plan is None and not params:
            raise PlanError("give a PLAN file or at least one -p NAME=V1,V2,...")
        with warnings.catch_warnings(record=True) as said:  # old plan keys: one line each, on stderr
            warnings.simplefilter("always", FutureWarning)
            doc = sw.read_plan(plan) if plan is not None else {}
            rows = sw.expand(doc, params, f"the plan '{plan}'" if plan is not None else "the -p ranges")
            jobs = sw.plan_jobs(rows)
    except FibertabError as exc:
        raise _fail(exc) from None
    for message in dict.fromkeys(str(w.message) for w in said if issubclass(w.category, FutureWarning)):
        click.echo(f"Warning: {message}", err=True)
    if output.exists() and not output.is_dir():  # what the file system holds: exit 1, as for every output
        raise click.ClickException(f"cannot write tables into '{output}': it is a file, not a folder")
    if scheduler and workers:
        raise click.UsageError("--workers sizes the embedded cluster; with --scheduler, start `dask worker`s instead")

    statuses = sw.survey(jobs, output)
    todo = [s for s in statuses if s.state in ("todo", "redo")]
    if dry_run:
        width = max((len(s.job.name) for s in statuses), default=5)
        for s in statuses:
            what = s.job.error if s.state == "invalid" else f"{s.job.cells:>11} cells {_size(s.job.nbytes):>10}"
            click.echo(f"{s.state:<8} {s.job.name:<{width}}  {what}")
        cells = sum(s.job.cells for s in todo)
        size = sum(s.job.nbytes for s in todo)
        n_bad = sum(s.state == "invalid" for s in statuses)
        click.echo(f"{plural(len(statuses), 'table')}: {len(todo)} to compute ({cells} cells, {_size(size)} of pixels), "
                   f"{len(statuses) - len(todo) - n_bad} already done, {n_bad} invalid")
        return

    previous = signal.getsignal(signal.SIGTERM)

    def on_term(signum: int, frame: Any) -> None:
        raise _Terminated()

    engine = None
    t0 = time.perf_counter()
    signal.signal(signal.SIGTERM, on_term)
    try:
        try:
            engine = sw.start_engine(scheduler, workers, n_tasks=max(1, len(todo)), wait_s=connect_timeout)
        except FibertabError as exc:
            raise _fail(exc) from None
        where = scheduler or f"a local cluster of {engine.n_workers} worker{'s' if engine.n_workers != 1 else ''}"
        if not quiet:
            click.echo(f"sweep: {plural(len(jobs), 'table')}, {len(todo)} to compute, on {where}", err=True)
            if engine.dashboard:
                click.echo(f"Dask dashboard: {engine.dashboard}", err=True)
        with _Progress(sum(s.job.cells for s in todo), len(todo) + sum(s.state == "invalid" for s in statuses),
                       quiet) as progress:
            result = sw.run_sweep(jobs, output, engine, device=device, chunk=chunk, writer=writer,
                                  slab_cells=slab_cells, retries=retries, on_row=progress.row,
                                  on_cells=progress.step)
    except FibertabError as exc:
        raise _fail(exc) from None
    except KeyboardInterrupt:
        engine = _stop(sw, engine, output)
        click.echo(f"Error: interrupted; {_what_is_kept(sw, output)}", err=True)
        sys.exit(130)
    except _Terminated:
        engine = _stop(sw, engine, output)
        click.echo(f"Error: terminated; {_what_is_kept(sw, output)}", err=True)
        sys.exit(143)
    finally:
        signal.signal(signal.SIGTERM, previous)
        if engine is not None:
            engine.close()
    _summary(result, time.perf_counter() - t0)
    if result.failed:
        click.echo(f"Error: {result.failed} of {plural(len(result.rows), 'table')} failed (see {output / sw.MANIFEST})",
                   err=True)
        sys.exit(min(result.failed, MAX_FAILED_STATUS))
