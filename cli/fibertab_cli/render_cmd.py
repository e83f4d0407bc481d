"""``fibertab render``: the poster's comparison figure (a fibre-wound torus, four models, several lights)."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import click

from fibertab.errors import FibertabError, ParameterError
from fibertab.figures.render import DEFAULT_LIGHTS, Settings
from fibertab.tabulate.settings import shape_label
from fibertab_cli.common import CONTEXT, Phases, any_suffix_option, check_output, check_size, fail, plural, require
#: the library's defaults, shown in the help (fibertab.figures.render holds no heavy imports)
_DEFAULTS = Settings()


def _triple(values: Any) -> str:
    return ",".join(f"{v:g}" for v in values)


def _numbers(text: str, count: int, what: str, kind: type = float) -> tuple:
    """``count`` comma-separated numbers of type ``kind`` (float or int), or a ParameterError."""
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    try:
        values = tuple(kind(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        noun = "whole numbers" if kind is int else "numbers"
        raise ParameterError(f"{what} takes {count} comma-separated {noun}; got {text!r}")
    return values


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w), int(h) if sep else int(w))
    except ValueError:
        raise ParameterError(f"--panel-size takes WIDTHxHEIGHT in pixels (or one number for a square); got {text!r}") from None
    return size


@click.command("render", context_settings=CONTEXT)
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path), metavar="FILE",
              help="The labelled figure, a PNG file.")
@click.option("--exr", "exr_path", type=click.Path(path_type=Path), metavar="FILE",
              help="Also write the linear image of the rows of shading (R, G, B float32, no labels) to FILE.")
@click.option("--panel-size", "size", default=f"{_DEFAULTS.width}x{_DEFAULTS.height}", show_default=True,
              metavar="WxH", help="Size of each of the panels in pixels.")
@click.option("--rays", "samples", type=click.IntRange(1, 8), default=_DEFAULTS.samples, show_default=True,
              help="Rays per pixel along each axis (antialiasing).")
@click.option("--elevation", type=float, default=_DEFAULTS.elevation, show_default=True,
              help="Camera elevation above the torus' plane, degrees (orthographic camera).")
@click.option("-l", "--light", "lights", multiple=True, metavar="X,Y,Z",
              help="A light direction in view space (x right, y up, z towards the viewer); one column each.  "
                   f"[default: {' and '.join(_triple(l) for l in DEFAULT_LIGHTS)}]")
@click.option("-n", "--exponent", type=float,
              help="Specular exponent of every model.  [default: the given tables', else 20]")
@click.option("--diffuse", default=_triple(_DEFAULTS.diffuse), show_default=True, metavar="R,G,B",
              help="Diffuse colour k_d (linear): the fibres' albedo, shaded as k_d/π (FORMAT.md §12).")
@click.option("--specular", default=_triple(_DEFAULTS.specular), show_default=True, metavar="R,G,B",
              help="Specular colour k_s (linear).")
@click.option("--ambient", type=float, default=_DEFAULTS.ambient, show_default=True, help="Ambient light, times k_d.")
@click.option("--exposure", default="auto", show_default=True, metavar="auto|NUMBER",
              help="Scale of the PNG's shading rows (not the EXR); auto: the brightest pixel of all rows just "
                   "below white.")
@click.option("--topology", type=click.Choice(["geometric", "linear"]), default=_DEFAULTS.topology, show_default=True,
              help="H_math on the torus: geometric (cos β = 2^k c, MODEL.md §6.2) or linear (β = 60°·s).")
@click.option("--map", "map_image", type=click.Path(path_type=Path), metavar="IMAGE",
              help="A greyscale topology map (texel b in [0, 1] → H + 0.5 b − 0.25, clamped to [0, √3]); "
                   "x runs around the ring, y along the fibres.  [default: the built-in fibrous map]")
@click.option("--map-seed", type=click.IntRange(0), help="Seed of the built-in map.  [default: 2006]")
@click.option("--map-repeat", default=_triple(_DEFAULTS.map_repeat), show_default=True, metavar="U,V",
              help="Map tiles around the ring and around the tube.")
@click.option("-t", "--table", "table_paths", multiple=True, type=click.Path(path_type=Path),
              metavar="FILE",
              help="A table to shade with (banks1994, poulin1990 or 5-D hast2006, by its header); "
                   "the models not given are exported in memory.")
@click.option("-r", "--resolution", type=click.IntRange(2, 256), default=32, show_default=True,
              help="Samples per angle axis of the tables exported in memory.")
@click.option("--heights", type=click.IntRange(2, 257), default=9, show_default=True,
              help="Samples of H of the hast2006 table exported in memory.")
@click.option("--save-tables", type=click.Path(path_type=Path), metavar="DIR",
              help="Also write the tables exported in memory to DIR/<model>.exr.")
@click.option("--direct", type=click.Choice(["opencl", "numpy"]), is_flag=False, flag_value="opencl",
              default=None, help="Shade from the models themselves (OpenCL kernel, or the slow NumPy reference) "
                                 "instead of the tables, and report how the two renders differ.")
@click.option("--closeup", is_flag=True,
              help="Draw the fibres one by one where a tile (two fibres) spans more than 2 pixels, blended to the "
                   "table between 4 and 2 pixels (the viewer's level of detail, MODEL.md §14); Banks' row keeps its table.")
@click.option("--fibres", type=float, default=128.0, show_default=True,
              help="With --closeup: fibres around the torus' outer equator.")
@click.option("--device", metavar="SPEC", help="OpenCL device: P:D, cpu, gpu, or part of its name.  [default: PoCL]")
@click.option("-f", "--force", is_flag=True, help="Overwrite existing output files.")
@any_suffix_option
@click.option("--force-size", is_flag=True, help="Render even if the work needs more memory than is available.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bars.")
def command(output: Path, exr_path: Path | None, size: str, samples: int, elevation: float,
           lights: tuple[str, ...], exponent: float | None, diffuse: str, specular: str, ambient: float,
           exposure: str, topology: str, map_image: Path | None, map_seed: int | None, map_repeat: str,
           table_paths: tuple[Path, ...], resolution: int, heights: int, save_tables: Path | None,
           direct: str | None, closeup: bool, fibres: float, device: str | None, force: bool, any_suffix: bool,
           force_size: bool, quiet: bool) -> None:
    """Render the poster's comparison: a fibre-wound torus shaded four ways under each light.

    Rows, top to bottom: Banks' fast method, Poulin–Fournier, Hast's varying topology, and
    varying topology with a topology map (A. Hast, Topology maps for anisotropic shading, Fig. 6/7),
    then two false-coloured difference rows with their scale: varying topology minus
    Poulin–Fournier (where the fibres climb) and map minus no map. One exposure for all rows.
    The torus' outer circumference is 4x its inner one; its fibres are wound around the tube.
    Shading goes through the tables and the loader (Table.eval), as a user's renderer does;
    tables not given with --table are exported in memory and not kept (see --save-tables).
    Prints the written paths on stdout.

    \b
    fibertab render -o torus.png
    fibertab render -o torus.png -t silk.exr -l 0,1,1 -l 1,0,0.3 --map weave.png
    fibertab render -o torus.png --direct         # also report table vs model
    fibertab render -o torus.png --exr torus.exr  # also the linear image
    fibertab render -o torus.png --closeup --fibres 96   # fibres drawn one by one where they are large
    """
    from fibertab.figures import figure as fig
    from fibertab.figures import render as rd
    from fibertab.io import image
    from fibertab.io import exrio
    from fibertab.figures.bumpmap import DEFAULT_SEED, fibrous_map, load_map
    from fibertab.tabulate.opencl import Runtime
    from fibertab.loaders.table import from_tabulated, load
    _fail = fail
    require("render", [("PIL", "Pillow")])
    try:
        if exr_path is not None and exr_path.resolve() == output.resolve():
            raise ParameterError("the figure (-o) and the linear image (--exr) need different file names")
        if map_image is not None and map_seed is not None:
            raise ParameterError("--map-seed is for the built-in map; it cannot go with --map IMAGE")
        if closeup and direct is not None:
            raise ParameterError("--closeup and --direct cannot go together: --direct compares the tables with the models")
        if not (math.isfinite(fibres) and fibres >= 2.0):
            raise ParameterError(f"--fibres takes a number ≥ 2; got {fibres:g}")
        w, h = _size(size)
        settings = rd.Settings(
            width=w, height=h, samples=samples, elevation=elevation,
            lights=tuple(_numbers(l, 3, "--light") for l in lights) or DEFAULT_LIGHTS,
            diffuse=_numbers(diffuse, 3, "--diffuse"), specular=_numbers(specular, 3, "--specular"),
            ambient=ambient, topology=topology,
            map_repeat=_numbers(map_repeat, 2, "--map-repeat", int))
        scale = _exposure(exposure)
        given = rd.check_tables([load(p) for p in table_paths])
        exponent = _exponent(exponent, given)
        missing = [m for m in rd.MODELS_NEEDED if m not in given]
        if save_tables is not None and not save_tables.is_dir():  # the file system's state: exit 1
            raise FibertabError(f"--save-tables: '{save_tables}' is a file, not a folder" if save_tables.exists()
                                else f"--save-tables: the folder '{save_tables}' does not exist")
    except FibertabError as exc:
        raise _fail(exc) from None
    check_output(output, force, "-o", suffixes=(".png",), what="the figure", any_suffix=any_suffix)
    if exr_path is not None:
        check_output(exr_path, force, "--exr", suffixes=(".exr",), what="the linear image", any_suffix=any_suffix)
    for m in missing if save_tables is not None else ():
        check_output(save_tables / f"{m}.exr", force, "--save-tables")
    check_size(render_memory(settings, resolution, heights, missing, direct is not None),
               f"this render (tables of {resolution} samples per angle, {plural(len(settings.lights), 'light')} of "
               f"{settings.width}x{settings.height} pixels x {settings.samples}^2 rays)",
               "try a smaller --resolution, --heights, --panel-size or --rays", force_size)
    try:
        if map_image is not None:
            texels, map_name = load_map(map_image), f"map: {map_image.name}"
        else:
            seed = DEFAULT_SEED if map_seed is None else map_seed
            texels, map_name = fibrous_map(seed), f"built-in map, seed {seed}"
        runtime = Runtime(device) if (missing or direct == "opencl") else None
    except FibertabError as exc:
        raise _fail(exc) from None

    phases = Phases(quiet)
    try:
        sources = {m: f"table {t.path}" for m, t in given.items()}
        tables = dict(given)
        if missing:
            tabs = rd.export_tables(exponent, resolution=resolution, heights=heights, models=missing, runtime=runtime,
                                    progress=lambda label, cells: phases.start(f"exporting {label}", cells))
            phases.close()
            for m, tab in tabs.items():
                tables[m] = from_tabulated(tab)
                sources[m] = f"exported in memory, {shape_label(tab.spec)}"
                if save_tables is not None:
                    path = exrio.write_table(save_tables / f"{m}.exr", tab, overwrite=force)
                    sources[m] += f", saved to {path}"
                    click.echo(str(path))
        scene = rd.Scene(settings, texels)
        shaders: dict[str, Any] = {m: rd.TableShader(t) for m, t in tables.items()}
        if closeup:
            from fibertab.view.offline import CloseupShader, torus_tiles

            for m in ("poulin1990", "hast2006"):
                shaders[m] = CloseupShader(shaders[m], *torus_tiles(scene.hits, fibres, m))
                sources[m] += f"; close-up level with {fibres:g} fibres"
        result = rd.render(scene, shaders, progress=phases.start("shading through the tables", scene.work()))
        phases.close()
        report: list[str] = []
        if direct is not None:
            twins = {m: rd.DirectShader.like(s, direct, runtime) for m, s in shaders.items()}
            direct_result = rd.render(scene, twins, progress=phases.start(f"shading from the models ({direct})",
                                                                          scene.work()))
            phases.close()
            report = _report(rd, result, direct_result, tables, direct)
            shown = direct_result
        else:
            shown = result
        params = {m: t.parameters for m, t in tables.items()}
        notes = rd.row_notes(params, settings, map_name)
        png = fig.figure(shown, exposure=scale, row_notes=notes)
        exr_written = None
        if exr_path is not None:
            attrs = rd.exr_attributes(shown, {r.key: ("direct: " + direct) if direct else sources[r.model]
                                              for r in shown.rows},
                                      {"parameters": params, "map": map_name,
                                       "exposure_of_png": fig.figure_exposure(shown, scale)})
            exr_written = image.write_exr(exr_path, shown.grid(), attributes=attrs, overwrite=force)
        png_written = image.write_png(output, png, overwrite=force)
    except FibertabError as exc:
        phases.close(failed=True)
        raise _fail(exc) from None
    except KeyboardInterrupt:
        phases.close(failed=True)
        click.echo("Error: interrupted; the figure was not written", err=True)
        sys.exit(130)
    click.echo(str(png_written))
    if exr_written is not None:
        click.echo(str(exr_written))
    for line in report:
        click.echo(line)


def _exposure(text: str) -> float | None:
    """--exposure: None for auto, else a number > 0."""
    if text.strip().lower() == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value > 0.0):
        raise ParameterError(f"--exposure takes 'auto' or a number > 0; got {text!r}")
    return value


def render_memory(settings: Settings, resolution: int, heights: int, models: list[str], direct: bool) -> int:
    """Peak memory of a render: the tables exported in memory (their arrays, and the loader's copy;
    the interpolation-error tables too with --direct), and about 0.5 KiB per ray for the hits'
    frames, directions, heights and shaded values."""
    from fibertab.models import get_model

    cells = sum(resolution ** 4 * (heights if get_model(m).has_height else 1) for m in models)
    per_cell = 2 * 4 * (2 + (2 if direct else 0))
    rays = settings.width * settings.height * settings.samples ** 2
    return cells * per_cell + rays * 512 * (2 if direct else 1) + (64 << 20)


def _exponent(exponent: float | None, tables: dict[str, Any]) -> float:
    """The one specular exponent of the figure: --exponent, else the given tables' common one, else 20."""
    found = {m: float(t.parameters["exponent"]) for m, t in tables.items() if "exponent" in t.parameters}
    values = sorted(set(found.values()))
    if exponent is not None:
        wrong = [f"{m} (n = {e:g})" for m, e in found.items() if e != exponent]
        if wrong:
            raise ParameterError(f"--exponent {exponent:g} differs from the given table(s) {', '.join(wrong)}; "
                                 "the rows compare models at one exponent")
        return float(exponent)
    if len(values) > 1:
        raise ParameterError("the given tables have different exponents (" +
                             ", ".join(f"{m}: {e:g}" for m, e in found.items()) + "); the rows compare models "
                             "at one exponent")
    if values:
        return values[0]
    from fibertab.models import DEFAULT_MODEL, get_model

    return float(get_model(DEFAULT_MODEL).params_type().exponent)


def _report(rd: Any, table_result: Any, direct_result: Any, tables: dict[str, Any], backend: str) -> list[str]:
    """Lines comparing the table render with the direct one, row by row, against the tables' error bound."""
    diffs = rd.compare(table_result, direct_result)
    bound = rd.error_bound(table_result, tables)
    covered = table_result.scene.hits.mask.any(axis=-1)
    lines = [f"table vs direct ({backend}) render, linear radiance over the torus' pixels:"]
    for i, d in enumerate(diffs):
        delta = abs(table_result.image[i] - direct_result.image[i])[:, covered]
        b = bound[i][:, covered]
        within = float((delta <= b + 1e-5).mean())
        lines.append(f"  {d.describe()}; within the tables' interpolation bound at {100 * within:.2f} % "
                     f"of pixel values (bound: mean {b.mean():.2e}, max {b.max():.2e})")
    return lines
