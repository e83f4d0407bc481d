"""``fibertab view``: the poster's fibre-wound torus (or a mesh) shaded from tables in real time."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

import click

from fibertab.errors import FibertabError, ParameterError
from fibertab_cli.common import CONTEXT, Phases, any_suffix_option, check_output, check_size, fail, require

#: the tables exported in memory by default: small enough to start in a few seconds on two cores
DEFAULT_RESOLUTION = 24
DEFAULT_HEIGHTS = 17
_MODE_NAMES = ("banks1994", "poulin1990", "hast2006", "hast2006+map")


def _numbers(text: str, count: int, what: str) -> tuple[float, ...]:
    parts = [p for p in text.replace(" ", ",").split(",") if p]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ParameterError(f"{what} takes {count} comma-separated numbers; got {text!r}")
    return values


def parse_size(text: str) -> tuple[int, int]:
    """``WxH`` (or one number for a square) in pixels, each in [1, 16384]."""
    w, sep, h = text.lower().partition("x")
    try:
        size = (int(w), int(h) if sep else int(w))
    except ValueError:
        raise ParameterError(f"--size takes WIDTHxHEIGHT in pixels, e.g. 1920x1080; got {text!r}") from None
    if not all(1 <= n <= 16384 for n in size):
        raise ParameterError(f"--size: width and height must each lie in [1, 16384] pixels; got {text!r}")
    return size


def parse_exposure(text: str) -> float | None:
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


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


@click.command("view", context_settings=CONTEXT)
@click.option("--offscreen", is_flag=True, help="Render without a window (EGL): write -o FILE, or --benchmark.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), metavar="FILE",
              help="With --offscreen: the image, .png (exposed, sRGB) or .exr (linear radiance, float32).")
@click.option("--size", default=None, metavar="WxH",
              help="Image or window size in pixels.  [default: 1280x720; --benchmark: 1920x1080]")
@click.option("--mode", type=click.Choice(_MODE_NAMES), default="hast2006+map", show_default=True,
              help="The method: Banks' fast method, Poulin–Fournier, varying topology, or + topology map.")
@click.option("--split", type=click.Choice(_MODE_NAMES), default=None, help="A second method on the right half.")
@click.option("--lod", type=click.Choice(["auto", "fibres", "table"]), default="auto", show_default=True,
              help="Level of detail: explicit fibres near and the table far (auto), or one of them everywhere.")
@click.option("--distance", "distances", type=float, multiple=True, default=(11.0,), show_default=True,
              help="Camera distance from the centre, in the torus' tube radii.  With -o, several give a row "
                   "of panels, one per distance.")
@click.option("--elevation", type=float, default=55.0, show_default=True, help="Camera elevation, degrees.")
@click.option("--azimuth", type=float, default=0.0, show_default=True, help="Camera azimuth around the axis, degrees.")
@click.option("--fibres", type=float, default=256.0, show_default=True,
              help="Fibres around the torus' outer equator (a mesh: across its v range).")
@click.option("-t", "--table", "table_paths", multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              metavar="FILE", help="A table to shade with (any table fibertab.load reads: banks1994, poulin1990, "
                                   "5-D hast2006); the models not given are exported in memory.")
@click.option("-n", "--exponent", type=float, default=20.0, show_default=True,
              help="Specular exponent of the tables exported in memory.")
@click.option("--kind", type=click.Choice(["factored", "dense"]), default="factored", show_default=True,
              help="The kind of the tables exported in memory: factored (FORMAT.md §13, 6.5 MB and three "
                   "filtered fetches a lookup, at their default axes) or dense.")
@click.option("-r", "--resolution", type=click.IntRange(2, 128), default=DEFAULT_RESOLUTION, show_default=True,
              help="Samples per angle axis of the dense tables exported in memory (--kind dense).")
@click.option("--heights", type=click.IntRange(2, 257), default=DEFAULT_HEIGHTS, show_default=True,
              help="Samples of H of the dense hast2006 table exported in memory (--kind dense).")
@click.option("--mesh", "mesh_path", type=click.Path(dir_okay=False, path_type=Path), metavar="FILE",
              help="Show this mesh (OBJ, PLY or STL, with vertex normals) instead of the torus.")
@click.option("--tangent-axis", metavar="X,Y,Z",
              help="The mesh's fibre direction as a world axis projected onto it.  [default: ∂p/∂u from its UVs]")
@click.option("-H", "--height", type=float, default=0.8, show_default=True,
              help="The mesh's H_math in [0, √3] (the torus takes its own, MODEL.md §6.2).")
@click.option("--topology", type=click.Choice(["geometric", "linear"]), default="geometric", show_default=True,
              help="H_math on the torus: geometric (cos β = 2^k c) or linear (β = 60°·s).")
@click.option("--map", "map_image", type=click.Path(dir_okay=False, path_type=Path), metavar="IMAGE",
              help="A greyscale topology map.  [default: the built-in fibrous map]")
@click.option("--map-seed", type=click.IntRange(0), help="Seed of the built-in map.  [default: 2006]")
@click.option("--map-strength", type=float, default=1.0, show_default=True,
              help="Scale of the map's offset: H + strength·(0.5 b − 0.25), clamped to [0, √3].")
@click.option("-l", "--light", "lights", multiple=True, metavar="X,Y,Z",
              help="A light direction in view space (x right, y up, z towards the viewer); at most two.")
@click.option("--exposure", default="2", show_default=True, metavar="auto|NUMBER",
              help="Scale of the displayed radiance (PNG, window; not the EXR); auto: the brightest pixel of the "
                   "image just below white (in a window: 2).")
@click.option("--benchmark", is_flag=True, help="With --offscreen: frame times of every mode against a Blinn–Phong pass.")
@click.option("--frames", type=click.IntRange(1, 1000), default=5, show_default=True, help="Frames per benchmark row.")
@click.option("--device", metavar="SPEC", help="OpenCL device for the tables exported in memory.")
@click.option("-f", "--force", is_flag=True, help="Overwrite an existing output file.")
@any_suffix_option
@click.option("--force-size", is_flag=True, help="Render even if the image needs more memory than is available.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
def command(offscreen: bool, output: Path | None, size: str | None, mode: str, split: str | None, lod: str,
            distances: tuple[float, ...], elevation: float, azimuth: float, fibres: float, table_paths: tuple[Path, ...],
            exponent: float, kind: str, resolution: int, heights: int, mesh_path: Path | None, tangent_axis: str | None,
            height: float, topology: str, map_image: Path | None, map_seed: int | None, map_strength: float,
            lights: tuple[str, ...], exposure: str, benchmark: bool, frames: int, device: str | None,
            force: bool, any_suffix: bool, force_size: bool, quiet: bool) -> None:
    """Show the poster's fibre-wound torus (or a mesh) shaded from tables, in real time.

    The four methods of the poster switch live, two of them side by side with --split; close up
    the fibres are drawn one by one (a 2-D ray cast in each tile's cross-section), far away the
    table shades the surface, and in between the two blend by the fibre period in pixels (the
    table is the footprint average of the close-up, so nothing pops). Tables not given with
    --table are exported in memory: factored at their default axes (--kind dense: 24 samples per
    angle, 17 of H), in about a second.

    \b
    Keys: 1-4 mode, S split (next mode on the right), L level of detail, M map on/off,
    [ ] map strength, - = exposure, F/G fibres, 5/6 lights on/off, Esc quit.
    Mouse: left drag orbit, right drag light 1 (shift: light 2), wheel zoom.

    \b
    fibertab view
    fibertab view --split hast2006 --mode hast2006+map
    fibertab view --offscreen -o torus.png --distance 20 --lod auto
    fibertab view --offscreen -o lod.png --distance 5 --distance 11 --distance 40
    fibertab view --offscreen --benchmark
    """
    from fibertab.view.scene import DEFAULT_LIGHTS, Camera, ViewSettings

    try:
        if benchmark and not offscreen:
            raise ParameterError("--benchmark needs --offscreen")
        if offscreen and output is None and not benchmark:
            raise ParameterError("--offscreen needs -o FILE (a .png or .exr image) or --benchmark")
        if output is not None and not offscreen:
            raise ParameterError("-o is for --offscreen images")
        if len(distances) > 1 and output is None:
            raise ParameterError("several --distance values make a row of panels: give --offscreen -o FILE")
        cameras = [Camera(d, azimuth, elevation) for d in distances]
        if map_image is not None and map_seed is not None:
            raise ParameterError("--map-seed is for the built-in map; it cannot go with --map IMAGE")
        if len(lights) > 2:
            raise ParameterError(f"the viewer has two lights; got {len(lights)} --light options")
        w, h = parse_size(size) if size is not None else ((1920, 1080) if benchmark else (1280, 720))
        scale = parse_exposure(exposure)
        axis = _numbers(tangent_axis, 3, "--tangent-axis") if tangent_axis is not None else None
        light_dirs = [_numbers(l, 3, "--light") for l in lights]
        light_dirs += list(DEFAULT_LIGHTS[len(light_dirs):])
        settings = ViewSettings(width=w, height=h, camera=Camera(distances[0], azimuth, elevation), mode=mode,
                                split=split, lights=tuple(light_dirs), exposure=2.0 if scale is None else scale, lod=lod, fibres=fibres,
                                topology=topology, map_strength=map_strength, height_math=height)
    except FibertabError as exc:
        raise fail(exc) from None
    if offscreen and output is not None:
        check_output(output, force, "-o", suffixes=(".png", ".exr"), what="the image", any_suffix=any_suffix)
        # per pixel: the float32 RGBA target, its depth, the read-back copy and the RGB image (and its PNG)
        check_size(len(cameras) * w * h * 56 + (256 << 20), f"an image of {len(cameras)} x {w}x{h} pixels",
                   "try a smaller --size", force_size)
    if not offscreen and not has_display():
        raise click.ClickException("no display to open a window on (DISPLAY is not set); use --offscreen -o FILE "
                                   "to render an image, or --offscreen --benchmark")
    require("view", [("moderngl", "moderngl")] + ([] if offscreen else [("glfw", "glfw")]))
    phases = Phases(quiet)
    try:
        mesh, tables, texels = _inputs(mesh_path, axis, table_paths, exponent, kind, resolution, heights, device,
                                       map_image, map_seed, phases)
        if offscreen:
            _offscreen(settings, cameras, mesh, tables, texels, output, benchmark, frames, force, phases, scale is None)
        else:
            from fibertab.view.app import run

            phases.close()
            run(settings, mesh, tables, texels)
    except FibertabError as exc:
        phases.close(failed=True)
        raise fail(exc) from None
    except KeyboardInterrupt:
        phases.close(failed=True)
        click.echo("Error: interrupted", err=True)
        sys.exit(130)


def _inputs(mesh_path: Path | None, axis: Any, table_paths: tuple[Path, ...], exponent: float, kind: str, resolution: int,
            heights: int, device: str | None, map_image: Path | None, map_seed: int | None,
            phases: Phases) -> tuple[Any, dict[str, Any], Any]:
    """The mesh, the tables ``{model: Table}`` (given, then exported in memory) and the map's texels."""
    from fibertab.figures import render as rd
    from fibertab.figures.bumpmap import DEFAULT_SEED, fibrous_map, load_map
    from fibertab.loaders.table import from_tabulated, load
    from fibertab.view.scene import load_mesh, torus_mesh

    mesh = torus_mesh() if mesh_path is None else load_mesh(mesh_path, axis)
    texels = load_map(map_image) if map_image is not None else fibrous_map(DEFAULT_SEED if map_seed is None else map_seed)
    given = rd.check_tables([load(p) for p in table_paths])
    tables = dict(given)
    missing = [m for m in rd.MODELS_NEEDED if m not in given]
    if missing:
        from fibertab.tabulate.opencl import Runtime

        runtime = Runtime(device)
        tabs = rd.export_tables(exponent, resolution=resolution, heights=heights, models=missing, runtime=runtime,
                                factored=kind == "factored",
                                progress=lambda label, cells: phases.start(f"exporting {label}", cells))
        phases.close()
        tables.update({m: from_tabulated(t) for m, t in tabs.items()})
    return mesh, tables, texels


def _offscreen(settings: Any, cameras: list[Any], mesh: Any, tables: dict[str, Any], texels: Any, output: Path | None, benchmark: bool,
               frames: int, force: bool, phases: Phases, auto_exposure: bool = False) -> None:
    from fibertab.view import renderer as vr

    ctx = vr.offscreen_context()
    r = phases.run("uploading the tables", lambda: vr.Renderer(ctx, mesh, tables, texels))
    if benchmark:
        rows = phases.run(f"benchmark at {settings.width}x{settings.height}", lambda: vr.benchmark(r, settings, frames=frames))
        click.echo(f"# fibertab view --benchmark: {settings.width}x{settings.height}, {ctx.info['GL_RENDERER']}, "
                   f"median of {frames} frames")
        click.echo(f"{'pass':<32} {'distance':>8} {'ms/frame':>10} {'x Blinn-Phong':>14}")
        for row in rows:
            click.echo(f"{row.name:<32} {row.distance:>8.2f} {row.ms:>10.2f} {row.ratio:>14.2f}")
    if output is not None:
        from fibertab.figures.figure import to_srgb8
        from fibertab.io.image import write_exr, write_png

        img = phases.run("rendering", lambda: _panels(vr, r, settings, cameras))
        if output.suffix.lower() == ".exr":
            path = write_exr(output, img, attributes={"fibertab:view": _describe(settings, cameras)}, overwrite=force)
        else:
            from PIL import Image

            scale = settings.exposure
            if auto_exposure:  # the brightest pixel just below white, as render's auto
                peak = float(img.max())
                scale = 0.95 / peak if peak > 0.0 else 1.0
            path = write_png(output, Image.fromarray(to_srgb8(img, scale)), overwrite=force)
        click.echo(str(path))
    r.release()


def _panels(vr: Any, r: Any, settings: Any, cameras: list[Any], gap: int = 4) -> Any:
    """One image per camera, side by side with ``gap`` pixels of background between them."""
    import numpy as np

    images = [vr.render_image(r, settings.with_(camera=c)) for c in cameras]
    if len(images) == 1:
        return images[0]
    h, w = images[0].shape[:2]
    out = np.empty((h, len(images) * w + (len(images) - 1) * gap, 3), dtype=np.float32)
    out[...] = settings.background
    for i, img in enumerate(images):
        out[:, i * (w + gap):i * (w + gap) + w] = img
    return out


def _describe(s: Any, cameras: list[Any]) -> str:
    import json

    return json.dumps({"mode": s.mode, "split": s.split, "lod": s.lod, "distances": [c.distance for c in cameras],
                       "elevation": s.camera.elevation, "azimuth": s.camera.azimuth, "fibres": s.fibres,
                       "lights_view_space": [list(l) for l in s.lights]})
