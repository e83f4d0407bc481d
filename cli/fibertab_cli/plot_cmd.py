"""``fibertab plot``: the lobe of a table or a model in an interactive pyvista window, or a PNG.

pyvista and matplotlib load only when the command runs (fibertab.figures.lobes imports them on use).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import click

from fibertab.errors import FibertabError, ParameterError
from fibertab_cli.common import CONTEXT, Phases, any_suffix_option, check_output, fail, parse_param, require
CHANNELS = ("diffuse", "specular", "sum")  # fibertab.figures.lobes.CHANNELS, without importing it for --help


def _window_size(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"give WIDTHxHEIGHT in pixels, e.g. 1280x720; got {value!r}") from None
    if not (64 <= w <= 8192 and 64 <= h <= 8192):
        raise click.BadParameter(f"width and height must lie in [64, 8192] pixels; got {value!r}")
    return w, h


def _scale(ctx: click.Context, param: click.Parameter, value: str) -> float | str:
    if value in ("global", "lobe"):
        return value
    try:
        number = float(value)
    except ValueError:
        number = -1.0
    if not number > 0.0 or number == float("inf"):
        raise click.BadParameter(f"give 'global', 'lobe' or a positive number; got {value!r}")
    return number


def _has_display() -> bool:
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@click.command("plot", context_settings=CONTEXT)
@click.argument("file", required=False, type=click.Path(path_type=Path))
@click.option("-m", "--model", metavar="MODEL",
              help="Overlay this model, evaluated directly, as a wireframe; without FILE, plot it alone.  "
                   "[default: the model named in the table]")
@click.option("-p", "--param", "params", multiple=True, metavar="NAME=VALUE",
              help="A parameter of the overlaid (or plotted) model, e.g. -p exponent=50 (see `fibertab models`).")
@click.option("--quantity", type=click.Choice(["intensity", "brdf"]),
              help="What a model alone shows; a table shows its own.  [default: intensity]")
@click.option("--theta-l", type=float, default=30.0, show_default=True,
              help="Light inclination θ_L in degrees, in (−90, 90): asin(L·T).")
@click.option("--phi-l", type=float, default=0.0, show_default=True,
              help="Light azimuth φ_L in degrees, in (−90, 90), from N towards B.")
@click.option("-H", "--height", type=float,
              help="Climbing height H in [0, √3] (5-D tables, hast2006).  [default: 0, or a 4-D table's H]")
@click.option("-c", "--channel", type=click.Choice(CHANNELS), default="sum", show_default=True,
              help="The lobe: one channel, or kd·diffuse + ks·specular.")
@click.option("--kd", type=float, default=1.0, show_default=True, help="Weight of the diffuse channel in the sum.")
@click.option("--ks", type=float, default=1.0, show_default=True, help="Weight of the specular channel in the sum.")
@click.option("--log/--linear", default=False, show_default=True, help="Show log10(1 + x) instead of x.")
@click.option("--overlay/--no-overlay", default=True, show_default=True,
              help="Overlay the model's own lobe as a wireframe (with FILE).")
@click.option("--slices/--no-slices", default=True, show_default=True,
              help="The polar slices across and along the fibres beside the 3-D view.")
@click.option("--scale", default="global", show_default=True, callback=_scale, metavar="global|lobe|NUMBER",
              help="Radius 1 is: the channel's largest value (global), this lobe's maximum (lobe), or NUMBER.")
@click.option("--directions", "resolution", type=click.IntRange(3, 400), default=48, show_default=True, metavar="N",
              help="View directions per axis (θ_V, φ_E) of the lobe.")
@click.option("-o", "--output", "--screenshot", "output", type=click.Path(path_type=Path),
              metavar="FILE", help="Render off-screen to this PNG file (without the window's sliders and buttons) "
                                  "and exit, instead of opening a window.")
@click.option("--window-size", default="1280x720", show_default=True, callback=_window_size, metavar="WxH",
              help="Window (and picture) size in pixels.")
@click.option("-f", "--force", is_flag=True, help="Overwrite an existing output file.")
@any_suffix_option
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
def command(file: Path | None, model: str | None, params: tuple[str, ...], quantity: str | None,
            theta_l: float, phi_l: float, height: float | None, channel: str, kd: float, ks: float, log: bool,
            overlay: bool, slices: bool, scale: float | str, resolution: int, output: Path | None,
            window_size: tuple[int, int], force: bool, any_suffix: bool, quiet: bool) -> None:
    """Plot the lobe of the table FILE, or of a model (--model MODEL without FILE).

    The lobe is the chosen channel over all view directions for one light (θ_L, φ_L) and one
    height H, coloured by value, in the fibre frame: T (the fibre, orange), B and N, the light L
    and the specular cone θ_V = −θ_L. Sliders change θ_L, φ_L and H, buttons the channel and the
    log scale. With FILE, the model named in the table (or --model) is overlaid as a wireframe.

    \b
    fibertab plot silk.exr                         # interactive window
    fibertab plot silk.exr -H 1.2 -c specular --log --scale lobe -o lobe.png
    fibertab plot --model hast2006 -p exponent=50  # a model alone, no table
    """
    require("plot", [("pyvista", "pyvista"), ("matplotlib", "matplotlib")])
    import fibertab
    from fibertab.figures import lobes as plot
    from fibertab.io.exrio import read_header

    phases = Phases(quiet)
    try:
        if file is None and model is None:
            raise ParameterError("give a table FILE, or --model MODEL to plot a model alone")
        if file is None and not overlay:
            raise ParameterError("--no-overlay needs a table FILE: a model alone has nothing overlaid")
        if file is not None and quantity is not None:
            raise ParameterError("--quantity applies to a model alone; a table shows the quantity it stores")
        if file is not None:
            doc = read_header(file)  # a missing, foreign or damaged file is refused before any progress shows
            if height is not None and model is None:  # and a height it cannot show, before its pixels are read
                from fibertab.figures.lobes.sources import check_table_height

                check_table_height(doc, file, height)
        if output is None and not _has_display():
            raise plot.PlotError("no display for an interactive window (DISPLAY is not set); "
                                 "use -o PNG to render off-screen")
    except FibertabError as exc:
        raise fail(exc) from None
    if output is not None:
        check_output(output, force, "-o", suffixes=(".png",), what="a screenshot", any_suffix=any_suffix)
    try:
        table = phases.run(f"reading {file}", lambda: fibertab.load(file)) if file is not None else None
        target = fibertab.get_model(model) if model is not None else fibertab.get_model(table.model)
        values: dict[str, Any] = dict(parse_param(target, p) for p in params)
        options: dict[str, Any] = dict(
            model=model, params=values or None, quantity=quantity, overlay=overlay, theta_l=theta_l,
            phi_l=phi_l, H=height, channel=channel, weights=(kd, ks), log=log, slices=slices, scale=scale,
            resolution=resolution, window_size=window_size)
        if output is not None:
            path = phases.run(f"rendering the lobe off-screen ({resolution}x{resolution} view directions)",
                              lambda: plot.screenshot(output, table, overwrite=force, **options))
            click.echo(str(path))
        else:
            view = phases.run("building the lobe view", lambda: plot.lobe_view(table, **options))
            view.show()
    except FibertabError as exc:
        raise fail(exc) from None
