"""``fibertab export``: tabulate a model into an EXR table, with the memory check before any
work and no partial file under the output name if interrupted."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Any

import click

import fibertab
from fibertab.errors import FibertabError, ParameterError
from fibertab.tabulate.settings import shape_label

from fibertab_cli.common import CONTEXT, any_suffix_option, check_output, check_size, gib
from fibertab_cli.common import fail as _fail
from fibertab_cli.common import parse_param as _parse_param



class _Terminated(BaseException):
    """SIGTERM during an export: unwinds like Ctrl-C so that partial files are removed."""


@click.command("export", context_settings=CONTEXT)
@click.argument("model", required=False, default=fibertab.DEFAULT_MODEL, metavar="[MODEL]")
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path), metavar="FILE",
              help="The EXR table to write (a name ending in .exr).")
@click.option("-n", "--exponent", type=float, help="Specular exponent n ≥ 0.  [default: 20]")
@click.option("--lobe", type=click.Choice(["phong", "blinn"]), help="Specular lobe.  [default: phong]")
@click.option("--spec-cos/--no-spec-cos", default=None,
              help="Multiply the lobe by n·L (reciprocal specular).  [default: no-spec-cos]")
@click.option("-p", "--param", "params", multiple=True, metavar="NAME=VALUE",
              help="Any model parameter, e.g. -p d=4 -p h=0.5 for poulin1990 (see `fibertab models`).")
@click.option("-r", "--resolution", type=int,
              help="Samples on every angle axis (θ_L, φ_L, θ_V, φ_E).  [default: 24, 56, 18, 64]")
@click.option("--theta-l-samples", "theta_l", type=int, metavar="N", help="Samples of θ_L (overrides --resolution).")
@click.option("--phi-l-samples", "phi_l", type=int, metavar="N", help="Samples of φ_L (overrides --resolution).")
@click.option("--theta-v-samples", "theta_v", type=int, metavar="N", help="Samples of θ_V (overrides --resolution).")
@click.option("--phi-e-samples", "phi_e", type=int, metavar="N", help="Samples of φ_E (overrides --resolution).")
@click.option("--heights", type=int,
              help="Samples of H on [0, √3], both ends included (hast2006).  [default: 23]")
@click.option("-H", "--height", type=float, help="Fix H in [0, √3]: a 4-D table (hast2006).")
@click.option("--sampling", type=click.Choice(["adapted", "uniform"]), default="adapted", show_default=True,
              help="adapted: θ evenly to 0.001 rad of the poles (at cell centres for --quantity brdf), φ at "
                   "Chebyshev points (dense towards the horizon); uniform: cell centres on every angle axis.")
@click.option("--quantity", type=click.Choice(["intensity", "brdf"]), default="intensity", show_default=True,
              help="intensity: I = f·cos θ_i (in [0, 1]); brdf: f = I / (N·L).")
@click.option("--precision", type=click.Choice(["float", "half"]), default="float", show_default=True,
              help="Pixel type of the EXR channels.")
@click.option("--fold/--no-fold", default=False, show_default=True,
              help="Store only θ_L ≥ 0 and φ_L ≥ 0 (exact mirror symmetries; needs even resolutions).")
@click.option("--factored", is_flag=True,
              help="Write a factored table (docs/FORMAT.md §13): the exact θ factorisation of a Phong model, D(φ_L, "
                   "φ_E, H) and G(φ_L, φ_E, H, r); about 44x smaller and more accurate than the dense default. "
                   "Not for --lobe blinn.")
@click.option("--r-samples", "r_samples", type=int, metavar="N",
              help="Samples of r of a factored table.  [default: 14]")
@click.option("--device", metavar="SPEC", help="OpenCL device: P:D, cpu, gpu, or part of its name.  [default: PoCL]")
@click.option("--kernel", type=click.Choice(["fast", "direct"]), default="fast", show_default=True,
              help="fast: what depends on (H, φ) and (H, φ_L, φ_E) computed once; direct: every cell from "
                   "scratch (slower, an independent check).")
@click.option("--chunk", type=click.IntRange(1, 1 << 26), metavar="CELLS",
              help="Cells per kernel launch (the fast kernel rounds it to whole (H, φ_L) rows).  [default: "
                   "fast: 16384 × N(θ_L) × N(θ_V) cells, those of 16384 (H, φ_L, φ_E) triples; direct: 1048576 "
                   "cells]")
@click.option("--compression", type=click.Choice(["zip", "piz", "none"]), default="zip", show_default=True,
              help="EXR compression: zip is the smallest file; none writes fastest.")
@click.option("-f", "--force", is_flag=True, help="Overwrite an existing output file.")
@any_suffix_option
@click.option("--force-size", is_flag=True, help="Export even if the table needs more memory than is available.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def command(model: str, output: Path, exponent: float | None, lobe: str | None, spec_cos: bool | None,
           params: tuple[str, ...], resolution: int | None, theta_l: int | None, phi_l: int | None,
           theta_v: int | None, phi_e: int | None, heights: int | None, height: float | None, sampling: str,
           quantity: str,
           precision: str, fold: bool, factored: bool, r_samples: int | None, device: str | None, kernel: str, chunk: int | None,
           compression: str, force: bool, any_suffix: bool, force_size: bool, quiet: bool) -> None:
    """Tabulate MODEL (default hast2006) into the EXR table OUTPUT.

    The table samples θ_L, θ_V (equally spaced; at cell centres for --quantity brdf) and φ_L, φ_E
    (Chebyshev points, dense towards the horizon) in (−90°, 90°) and, for hast2006, the
    height H (nodes of [0, √3]); its header describes it completely (see `fibertab info`).
    With --factored it holds instead the θ-free factors D and G of a Phong model on
    (φ_L, φ_E[, H], r), 56 x 64 [x 30] x 14 by default (6.5 MB), from which every lookup
    rebuilds the exact θ dependence.
    The written path is printed on stdout. Before any work, the output is checked (writable,
    not an existing file without --force) and so is the memory the export needs: about the
    table itself plus one chunk (--force-size goes on anyway).
    """
    from fibertab import tabulate as tb
    from fibertab.io import exrio
    from fibertab.tabulate.opencl import Runtime

    try:
        m = fibertab.get_model(model)
        values: dict[str, Any] = dict(_parse_param(m, p) for p in params)
        for name, value in (("exponent", exponent), ("lobe", lobe), ("spec_cos", spec_cos)):
            if value is None:
                continue
            if name not in m.params_type.names():
                raise ParameterError(f"model {m.name} has no parameter {name!r}; "
                                     f"its parameters are: {', '.join(m.params_type.names())}")
            if name in values:
                raise ParameterError(f"{name} is given twice (--{name.replace('_', '-')} and --param)")
            values[name] = value
        if height is not None and not m.has_height:
            raise ParameterError(f"model {m.name} has no topology height; --height applies to hast2006")
        if factored:
            for flag, given in (("--theta-l-samples", theta_l), ("--theta-v-samples", theta_v),
                                ("--sampling uniform", sampling != "adapted"), ("--fold", fold),
                                ("--kernel direct", kernel != "fast"), ("--chunk", chunk)):
                if given:
                    raise click.UsageError(f"{flag} does not apply to a factored table (no θ axes, Chebyshev φ "
                                           "samples, nothing folded, its own kernel)")
        elif r_samples is not None:
            raise click.UsageError("--r-samples applies to factored tables only (add --factored)")
        # the same settings → spec as a sweep plan's rows (fibertab.tabulate.settings)
        if factored:
            settings = {"model": m.name, "resolution": resolution, "phi_l_samples": phi_l, "phi_e_samples": phi_e,
                        "heights": heights, "height": height, "quantity": quantity, "precision": precision,
                        "factored": True, "r_samples": r_samples}
        else:
            settings = {"model": m.name, "resolution": resolution, "theta_l_samples": theta_l,
                        "phi_l_samples": phi_l, "theta_v_samples": theta_v, "phi_e_samples": phi_e,
                        "heights": heights, "height": height, "quantity": quantity, "precision": precision,
                        "fold": fold, "sampling": sampling}
        spec = tb.spec_from_settings(settings, values).spec
    except FibertabError as exc:
        raise _fail(exc) from None
    check_output(output, force, suffixes=(".exr",), what="a table", any_suffix=any_suffix)
    check_size(export_memory(spec, kernel, chunk), f"this {m.name} table ({spec.cells:.3g} cells, {gib(table_bytes(spec))})",
               "try --fold (a quarter of θ_L, φ_L stored), --precision half (half the bytes) or a smaller "
               "--resolution / --heights", force_size)
    try:
        runtime = Runtime(device)
    except FibertabError as exc:
        raise _fail(exc) from None

    shape = shape_label(spec)
    previous = signal.getsignal(signal.SIGTERM)

    def on_term(signum: int, frame: Any) -> None:
        raise _Terminated()

    signal.signal(signal.SIGTERM, on_term)
    try:
        with _progress(spec.cells, f"{m.name} {shape} on {runtime.info.name}", quiet) as step:
            tab = tb.tabulate(spec, runtime, chunk=chunk, progress=step, kernel=kernel)
        path = exrio.write_any(output, tab, overwrite=force, compression=compression)
    except FibertabError as exc:
        raise _fail(exc) from None
    except KeyboardInterrupt:
        click.echo(f"Error: interrupted; nothing was written to {output}", err=True)
        sys.exit(130)
    except _Terminated:
        click.echo(f"Error: terminated; nothing was written to {output}", err=True)
        sys.exit(143)
    finally:
        signal.signal(signal.SIGTERM, previous)
    click.echo(str(path))


def table_bytes(spec: Any) -> int:
    """The bytes of a table's channels in memory (what the file holds, uncompressed)."""
    import numpy as np

    if getattr(spec, "kind", "dense") == "factored":
        return int(spec.nbytes)
    return spec.cells * len(spec.channels) * np.dtype(spec.dtype).itemsize


def export_memory(spec: Any, kernel: str = "fast", chunk: int | None = None) -> int:
    """The peak memory an export adds: its output arrays, the kernel's workspace
    (fibertab.tabulate.workspace_bytes) and 64 MiB for the rest."""
    from fibertab.tabulate import workspace_bytes

    return table_bytes(spec) + workspace_bytes(spec, kernel, chunk) + (64 << 20)


class _progress:
    """A click progress bar on stderr, or nothing with --quiet."""

    def __init__(self, total: int, label: str, quiet: bool) -> None:
        self.total, self.label, self.quiet = total, label, quiet
        self.bar: Any = None

    def __enter__(self) -> Any:
        if self.quiet:
            return lambda n: None
        self.start = time.perf_counter()
        if not sys.stderr.isatty():  # a log, not a terminal: one line at the start and the end
            click.echo(f"{self.label}: {self.total} cells", err=True)
            return lambda n: None
        self.bar = click.progressbar(length=self.total, label=self.label, file=sys.stderr,
                                     show_eta=True, show_percent=True)
        self.bar.__enter__()
        return self.bar.update

    def __exit__(self, exc_type: Any, *rest: Any) -> None:
        if self.bar is not None:
            self.bar.__exit__(exc_type, *rest)
        if not self.quiet and exc_type is None:
            dt = time.perf_counter() - self.start
            click.echo(f"tabulated {self.total} cells in {dt:.2f} s ({self.total / max(dt, 1e-9) / 1e6:.2f} M cells/s)",
                       err=True)
