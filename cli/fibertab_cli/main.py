"""``fibertab``: export fibre BRDF tables, inspect them, list models and OpenCL devices.

Library errors become ``Error: ...`` with exit code 1; invalid options and values are usage
errors with exit code 2; an interrupted export exits with 130 (Ctrl-C) or 143 (SIGTERM) and
leaves nothing under the output name.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any, Iterator

import click

import fibertab
from fibertab.errors import FibertabError, ParameterError

from fibertab_cli.common import CONTEXT, OneLineErrors, check_output, check_size, gib
from fibertab_cli.common import fail as _fail
from fibertab_cli.common import parse_param as _parse_param


@click.group(cls=OneLineErrors, context_settings=CONTEXT)
@click.version_option(fibertab.__version__, "-V", "--version", prog_name="fibertab")
def cli() -> None:
    """Tabulate fibre shading models (Banks, Poulin–Fournier, Hast varying topology) with OpenCL
    into self-describing OpenEXR tables.

    \b
    fibertab export -o silk.exr            # the varying-topology table, on PoCL
    fibertab info silk.exr                 # what the table holds
    fibertab models                        # the models and their parameters
    fibertab devices                       # the OpenCL devices

    \b
    Options mean the same in every command:
      -o, --output FILE        the file written (export: the table; render: the figure; plot: the PNG)
      -f, --force              replace an existing output file (and write a name with an unusual suffix)
      --force-size             go on although the work needs more memory than is available
      -q, --quiet              no progress on stderr
      -p, --param NAME=VALUE   a model parameter (see `fibertab models`)
      -n, --exponent N         the specular exponent n of the models
      -H, --height H           the climbing height H in [0, √3] (hast2006)
      -r, --resolution N       samples on every angle axis of a table (export, render's tables)
      --heights N              samples of H of a table
      --theta-l, --phi-l DEG   the light direction in degrees (plot)
      --device SPEC            the OpenCL device
    Counts of an export's axes are --theta-l-samples, --phi-l-samples, --theta-v-samples and
    --phi-e-samples. Errors are one line; usage errors exit with 2, other failures with 1.
    """


class _Terminated(BaseException):
    """SIGTERM during an export: unwinds like Ctrl-C so that partial files are removed."""


@cli.command(context_settings=CONTEXT)
@click.argument("model", required=False, default=fibertab.DEFAULT_MODEL, metavar="[MODEL]")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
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
@click.option("--device", metavar="SPEC", help="OpenCL device: P:D, cpu, gpu, or part of its name.  [default: PoCL]")
@click.option("--kernel", type=click.Choice(["fast", "direct"]), default="fast", show_default=True,
              help="fast: what depends on (H, φ) and (H, φ_L, φ_E) computed once; direct: every cell from "
                   "scratch (slower, an independent check).")
@click.option("--chunk", type=click.IntRange(1, 1 << 26), metavar="CELLS",
              help="Cells per kernel launch.  [default: 16384 (H, φ_L, φ_E) triples (fast), 1048576 (direct)]")
@click.option("--compression", type=click.Choice(["zip", "piz", "none"]), default="zip", show_default=True,
              help="EXR compression: zip is the smallest file; none writes fastest.")
@click.option("-f", "--force", is_flag=True, help="Overwrite an existing output file; allow a name not ending in .exr.")
@click.option("--force-size", is_flag=True, help="Export even if the table needs more memory than is available.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def export(model: str, output: Path, exponent: float | None, lobe: str | None, spec_cos: bool | None,
           params: tuple[str, ...], resolution: int | None, theta_l: int | None, phi_l: int | None,
           theta_v: int | None, phi_e: int | None, heights: int | None, height: float | None, sampling: str,
           quantity: str,
           precision: str, fold: bool, device: str | None, kernel: str, chunk: int | None,
           compression: str, force: bool, force_size: bool, quiet: bool) -> None:
    """Tabulate MODEL (default hast2006) into the EXR table OUTPUT.

    The table samples θ_L, θ_V (equally spaced; at cell centres for --quantity brdf) and φ_L, φ_E
    (Chebyshev points, dense towards the horizon) in (−90°, 90°) and, for hast2006, the
    height H (nodes of [0, √3]); its header describes it completely (see `fibertab info`).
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
        spec = tb.make_spec(
            m.name, m.params_type.from_mapping(values, m.name),
            theta_l=theta_l or resolution, phi_l=phi_l or resolution,
            theta_v=theta_v or resolution, phi_e=phi_e or resolution,
            heights=heights, height=height, quantity=quantity, precision=precision, fold=fold,
            sampling=sampling)
    except FibertabError as exc:
        raise _fail(exc) from None
    check_output(output, force, suffixes=(".exr",), what="a table")
    check_size(export_memory(spec, kernel, chunk), f"this {m.name} table ({spec.cells:.3g} cells, {gib(table_bytes(spec))})",
               "try --fold (a quarter of θ_L, φ_L stored), --precision half (half the bytes) or a smaller "
               "--resolution / --heights", force_size)
    try:
        runtime = Runtime(device)
    except FibertabError as exc:
        raise _fail(exc) from None

    shape = "x".join(str(a.count) for a in spec.axes)
    previous = signal.getsignal(signal.SIGTERM)

    def on_term(signum: int, frame: Any) -> None:
        raise _Terminated()

    signal.signal(signal.SIGTERM, on_term)
    try:
        with _progress(spec.cells, f"{m.name} {shape} on {runtime.info.name}", quiet) as step:
            tab = tb.tabulate(spec, runtime, chunk=chunk, progress=step, kernel=kernel)
        path = exrio.write_table(output, tab, overwrite=force, compression=compression)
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


def _deg(x: float) -> str:
    return f"{math.degrees(x):.3f}°"


def describe(doc: dict[str, Any], path: Path) -> Iterator[str]:
    """Human-readable lines about a table's JSON document."""
    m = doc["model"]
    axes = doc["axes"]
    cells = math.prod(a["count"] for a in axes)
    yield f"{path}: fibertab table, format version {doc['format_version']}"
    yield f"  model       {m['name']}: {m.get('title', '')}"
    if m.get("reference"):
        yield f"              {m['reference']}"
    yield "  parameters  " + ", ".join(f"{k}={json.dumps(v)}" for k, v in m["parameters"].items())
    for k, v in doc.get("fixed", {}).items():
        yield f"  fixed       {k} = {v!r}"
    yield f"  quantity    {doc['quantity']}: {doc.get('quantity_definition', '')}"
    yield "  channels    " + ", ".join(c["name"] for c in doc["channels"]) + f" ({doc.get('pixel_type', '?')})"
    yield f"  axes        {len(axes)}-D, " + " x ".join(str(a["count"]) for a in axes) + f" = {cells} cells"
    for a in axes:
        s = a["samples"]
        if a["unit"] == "rad":
            span = f"{_deg(s[0])} … {_deg(s[-1])}"
        else:
            span = f"{s[0]:.6g} … {s[-1]:.6g}"
        sampling = a["sampling"].replace("_", " ")
        folded = ", folded (positive half)" if a.get("folded") else ""
        yield f"    {a['name']:<8} {a.get('symbol', ''):<4} {a['count']:>5} {sampling:<12} {span}  [{a['unit']}]{folded}"
    lay = doc["layout"]
    yield (f"  layout      {lay['width']} x {lay['height']} pixels; rows {', '.join(lay['rows'])}; "
           f"columns {', '.join(lay['columns'])} (last axis fastest)")
    folded = doc["symmetry"].get("folded", [])
    yield "  symmetry    " + ("folded: " + "; ".join(doc["symmetry"]["rules"][n] for n in folded)
                              if folded else "none folded (the full domain is stored)")
    g = doc.get("generator", {})
    yield f"  generator   fibertab {g.get('version', '?')} on {g.get('device', '?')}, {g.get('created', '?')}"


@cli.command(context_settings=CONTEXT)
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the stored JSON document as it is.")
@click.option("--stats", is_flag=True, help="Also read the pixels and print each channel's range and largest albedo.")
def info(file: Path, as_json: bool, stats: bool) -> None:
    """Show what the table FILE holds: model, parameters, quantity, axes and layout."""
    import numpy as np

    from fibertab.io import exrio
    from fibertab.io.schema import JSON_ATTRIBUTE

    try:
        if as_json:
            import OpenEXR

            exrio.read_header(file)  # refuses foreign or damaged files
            click.echo(OpenEXR.File(str(file), header_only=True).header()[JSON_ATTRIBUTE])
            return
        doc = exrio.read_header(file)
        for line in describe(doc, file):
            click.echo(line)
        if stats:
            from fibertab.loaders.table import load
            from fibertab.tabulate.validate import albedo_lines

            tf = exrio.read_table(file)
            for name, img in tf.channels.items():
                v = img.astype(np.float64)
                click.echo(f"  {name:<11} min {v.min():.6g}, max {v.max():.6g}, mean {v.mean():.6g}")
            for line in albedo_lines(load(file).max_albedo()):
                click.echo(line)
    except FibertabError as exc:
        raise _fail(exc) from None


@cli.command(context_settings=CONTEXT)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def models(as_json: bool) -> None:
    """List the models and their parameters with defaults."""
    out = []
    for name, m in fibertab.MODELS.items():
        defaults = m.params_type().as_dict()
        out.append({"name": name, "title": m.title, "reference": m.citation, "height_axis": m.has_height,
                    "parameters": {k: {"default": v, "help": m.parameter_help.get(k, "")}
                                   for k, v in defaults.items()}})
    if as_json:
        click.echo(json.dumps(out, indent=2, ensure_ascii=False))
        return
    for entry in out:
        mark = " (default)" if entry["name"] == fibertab.DEFAULT_MODEL else ""
        axes = "θ_L, φ_L, θ_V, φ_E, H" if entry["height_axis"] else "θ_L, φ_L, θ_V, φ_E"
        click.echo(f"{entry['name']}{mark}: {entry['title']}")
        click.echo(f"    {entry['reference']}")
        click.echo(f"    axes: {axes}")
        for k, p in entry["parameters"].items():
            click.echo(f"    {k:<13} default {json.dumps(p['default']):<8} {p['help']}")


@cli.command(context_settings=CONTEXT)
def devices() -> None:
    """List the OpenCL devices; the default one is marked with *."""
    from fibertab.tabulate.opencl import list_devices, select_device

    try:
        found = list_devices()
        default = select_device(None)[0]
    except FibertabError as exc:
        raise _fail(exc) from None
    for info in found:
        click.echo(("* " if info.index == default.index else "  ") + info.describe())


# Commands that live in modules of their own (their heavy imports stay inside the commands).
# Add one line per module here: cli.add_command(module.command).
from fibertab_cli import render_cmd  # noqa: E402
cli.add_command(render_cmd.command)
from fibertab_cli import validate_cmd  # noqa: E402
cli.add_command(validate_cmd.command)
from fibertab_cli import plot_cmd  # noqa: E402
cli.add_command(plot_cmd.command)
from fibertab_cli import sweep_cmd  # noqa: E402
cli.add_command(sweep_cmd.command)


def main() -> None:
    cli(prog_name="fibertab")


if __name__ == "__main__":  # pragma: no cover
    main()
