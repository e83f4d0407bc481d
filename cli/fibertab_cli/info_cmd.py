"""``fibertab info``, ``fibertab models`` and ``fibertab devices``: what a table holds, the models
and their parameters, the OpenCL devices."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterator

import click

import fibertab
from fibertab.errors import FibertabError

from fibertab_cli.common import CONTEXT
from fibertab_cli.common import fail as _fail



def _deg(x: float) -> str:
    return f"{math.degrees(x):.3f}°"


def describe(doc: dict[str, Any], path: Path) -> Iterator[str]:
    """Human-readable lines about a table's JSON document."""
    m = doc["model"]
    axes = doc["axes"]
    factored = doc.get("kind") == "factored"
    cells = math.prod(a["count"] for a in axes)
    if factored:  # every plane (D and Ĝ at each r) of every (φ_L, φ_E[, H])
        cells = cells // axes[-1]["count"] * doc["layout"]["planes"]
    kind = "factored table (docs/FORMAT.md §13)" if factored else "table"
    yield f"{path}: fibertab {kind}, format version {doc['format_version']}"
    yield f"  model       {m['name']}: {m.get('title', '')}"
    if m.get("reference"):
        yield f"              {m['reference']}"
    yield "  parameters  " + ", ".join(f"{k}={json.dumps(v)}" for k, v in m["parameters"].items())
    for k, v in doc.get("fixed", {}).items():
        yield f"  fixed       {k} = {v!r}"
    yield f"  quantity    {doc['quantity']}: {doc.get('quantity_definition', '')}"
    yield "  channels    " + ", ".join(c["name"] for c in doc["channels"]) + f" ({doc.get('pixel_type', '?')})"
    if factored:
        f = doc["factors"]
        a, sp = f["diffuse"]["cos_theta_l_power"], f["specular"]
        yield (f"  factors     I_d = cos^{a:g} θ_L · D(φ_L, φ_E{', H' if len(axes) == 4 else ''}); "
               f"I_s = c^{sp['exponent']:g} cos^{sp['cos_theta_l_power']:g} θ_L · Ĝ(…, r)/√(1 + {sp['kappa']:g} r), "
               "c = cos(θ_L + θ_V), r = 2 cos θ_L cos θ_V / c")
        yield (f"  axes        {len(axes)}-D, " + " x ".join(str(a["count"]) for a in axes)
               + f"; {doc['layout']['planes']} planes (D, Ĝ at each r) = {cells} values")
    else:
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
    if not factored:
        folded = doc["symmetry"].get("folded", [])
        yield "  symmetry    " + ("folded: " + "; ".join(doc["symmetry"]["rules"][n] for n in folded)
                                  if folded else "none folded (the full domain is stored)")
    g = doc.get("generator", {})
    yield f"  generator   fibertab {g.get('version', '?')} on {g.get('device', '?')}, {g.get('created', '?')}"


@click.command(context_settings=CONTEXT)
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


@click.command(context_settings=CONTEXT)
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


@click.command(context_settings=CONTEXT)
@click.option("--warm", is_flag=True,
              help="Also build and compile every model's kernels on the device (default: PoCL's) into the "
                   "OpenCL driver's cache, so that later exports and sweeps start without compiling "
                   "(e.g. in a Dockerfile or at a worker's start).")
@click.option("--device", metavar="SPEC", help="The device --warm builds for: P:D, cpu, gpu, or part of its name.")
def devices(warm: bool, device: str | None) -> None:
    """List the OpenCL devices; the default one is marked with *."""
    from fibertab.tabulate.opencl import list_devices, select_device

    try:
        found = list_devices()
        default = select_device(None)[0]
    except FibertabError as exc:
        raise _fail(exc) from None
    for info in found:
        click.echo(("* " if info.index == default.index else "  ") + info.describe())
    if not warm:
        if device is not None:
            raise click.UsageError("--device applies with --warm")
        return
    from fibertab.tabulate import warm_up
    from fibertab.tabulate.opencl import Runtime

    try:
        rt = Runtime(device)
        n, seconds = warm_up(rt)
    except FibertabError as exc:
        raise _fail(exc) from None
    click.echo(f"{n} kernels of {len(fibertab.MODELS)} models ready on {rt.info.name} in {seconds:.1f} s "
               f"(building and compiling: {rt.build_seconds:.1f} s)")
