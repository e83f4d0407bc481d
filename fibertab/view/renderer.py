"""The viewer's GL side: programs, the draw of a frame, offscreen images and the frame-time benchmark.

The tables reach the shader only through the public GLSL loader: :func:`fibertab.loaders.gl.upload`
puts each table in textures and sets the ``ft_*`` uniforms, and the fragment shader
(``shaders/fibres.frag``) includes ``fibertab.glsl`` and calls its ``ft_shade_world`` (plus
``ft_tbn`` and ``ft_effective_height``). Any table kind that :func:`fibertab.load` returns and
``upload`` takes works unchanged. The close-up level (``shaders/closeup.glsl``) is the twin of
:mod:`fibertab.view.closeup`.

moderngl is imported here, never by ``import fibertab``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from importlib import resources
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from fibertab.errors import FibertabError, ParameterError
from fibertab.view.scene import MODES, Camera, Mesh, ViewSettings, ring_fibres

__all__ = ["ViewError", "Renderer", "offscreen_context", "shader_source", "render_image", "benchmark",
           "BenchRow", "MAX_SAMPLES_FIBRES"]

#: close-up samples per pixel allowed with ``--lod fibres`` (the reference level at any distance)
MAX_SAMPLES_FIBRES = 64
#: the topology map's texture unit: above the units a table's upload binds (0 and 1 for a dense table)
MAP_UNIT = 7
_MODELS = {"banks1994": 0, "poulin1990": 1, "hast2006": 2}


class ViewError(FibertabError, RuntimeError):
    """No OpenGL context, or a table or mesh the viewer cannot draw."""


def shader_source(name: str, table: Any = None) -> str:
    """A shader of ``fibertab/view/shaders`` with its includes expanded (closeup.glsl, then fibertab.glsl,
    compiled for ``table``'s kind and constants where one is given: software GL runs both sides of a
    uniform branch, so a program per table is what keeps a factored lookup at three fetches)."""
    from fibertab.loaders import gl

    folder = resources.files("fibertab.view") / "shaders"
    text = (folder / name).read_text(encoding="utf-8")
    if '#include "closeup.glsl"' in text:
        text = text.replace('#include "closeup.glsl"', (folder / "closeup.glsl").read_text(encoding="utf-8"), 1)
    if '#include "fibertab.glsl"' in text:
        text = gl.expand_includes(text, table)
    return text


def offscreen_context() -> Any:
    """A headless OpenGL 3.3 context through EGL (Mesa's llvmpipe where there is no GPU)."""
    import moderngl

    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # moderngl raises plain Exceptions
        raise ViewError(f"no headless OpenGL 3.3 context through EGL: {exc}") from None


class Renderer:
    """Draws ``mesh`` shaded from ``tables`` (``{model: Table}``) with a topology map ``texels[rows, cols]`` in [0, 1]."""

    def __init__(self, ctx: Any, mesh: Mesh, tables: Mapping[str, Any], texels: NDArray[np.float64]) -> None:
        from fibertab.loaders import gl

        self.ctx = ctx
        self.mesh = mesh
        self.tables = dict(tables)
        try:
            # one program per table, compiled for its kind (and a factored table's constants)
            self.programs = {model: ctx.program(vertex_shader=shader_source("view.vert"),
                                                fragment_shader=shader_source("fibres.frag", table))
                             for model, table in self.tables.items()}
            self.baseline = ctx.program(vertex_shader=shader_source("view.vert"),
                                        fragment_shader=shader_source("blinn.frag"))
        except Exception as exc:
            raise ViewError(f"the viewer's shaders do not compile on this OpenGL: {exc}") from None
        vbo = ctx.buffer(mesh.interleaved().tobytes())
        ibo = ctx.buffer(np.ascontiguousarray(mesh.faces, dtype=np.int32).tobytes())
        layout = [(vbo, "3f 3f 3f 2f", "in_position", "in_normal", "in_tangent", "in_uv")]
        self.vaos = {model: ctx.vertex_array(prog, layout, ibo) for model, prog in self.programs.items()}
        self.vao_baseline = ctx.vertex_array(self.baseline, [(vbo, "3f 3f 20x", "in_position", "in_normal")], ibo)
        self.gpu: dict[str, Any] = {}
        for model, table in self.tables.items():
            try:
                self.gpu[model] = gl.upload(ctx, table)
            except FibertabError as exc:
                raise ViewError(f"the {model} table does not fit this OpenGL: {exc}") from None
        tex = np.ascontiguousarray(texels, dtype=np.float32)
        self.map = ctx.texture((tex.shape[1], tex.shape[0]), 1, tex.tobytes(), dtype="f4")
        self.map.build_mipmaps()
        self.map.filter = (ctx.LINEAR_MIPMAP_LINEAR, ctx.LINEAR)
        self.map.repeat_x = self.map.repeat_y = True

    # --- uniforms ---------------------------------------------------------------------------------

    def _set(self, prog: Any, values: Mapping[str, Any]) -> None:
        for name, v in values.items():
            if name not in prog:  # optimised away
                continue
            if isinstance(v, (list, tuple, np.ndarray)):
                prog[name].write(np.asarray(v, dtype=np.float32).tobytes())
            else:
                prog[name].value = v

    def _common(self, s: ViewSettings, aspect: float, encode: bool) -> dict[str, Any]:
        return {
            "u_view_proj": s.camera.view_proj(aspect, self.mesh.radius),
            "u_eye": tuple(float(x) for x in s.camera.eye),
            "u_light_dir": np.concatenate([s.light_world(0), s.light_world(1)]),
            "u_light_on": [1.0 if on else 0.0 for on in s.lights_on],
            "u_irradiance": s.irradiance, "u_kd": s.diffuse, "u_ks": s.specular, "u_ambient": s.ambient,
            "u_exposure": s.exposure, "u_encode": int(encode),
        }

    def _mode_uniforms(self, s: ViewSettings, mode: str) -> dict[str, Any]:
        m = MODES[mode]
        if m.model not in self.gpu:
            raise ViewError(f"no {m.model} table for the mode {mode}")
        p = self.tables[m.model].parameters
        max_samples = s.max_samples if s.lod != "fibres" else MAX_SAMPLES_FIBRES
        from fibertab.topology import _max_climbs

        return {
            "u_model": _MODELS[m.model], "u_use_map": int(m.uses_map), "u_map": MAP_UNIT,
            "u_map_repeat": s.map_repeat, "u_map_strength": s.map_strength,
            "u_surface": 0 if self.mesh.kind == "torus" else 1, "u_torus_R": 5.0 / 3.0,
            "u_climbs": _max_climbs(5.0 / 3.0), "u_topology": 0 if s.topology == "geometric" else 1,
            "u_height": s.height_math, "u_fibres": ring_fibres(s.fibres) if self.mesh.kind == "torus" else s.fibres,
            "u_lod": {"auto": 0, "fibres": 1, "table": 2}[s.lod if self.mesh.has_uv else "table"],
            "u_lod_near": s.lod_near, "u_lod_far": s.lod_far, "u_samples_per_tile": s.samples_per_tile,
            "u_max_samples": max_samples, "u_exponent": float(p.get("exponent", 20.0)),
            "u_blinn": int(p.get("lobe", "phong") == "blinn"), "u_spec_cos": int(bool(p.get("spec_cos", False))),
            "u_pf_d": float(p.get("d", 2.0)), "u_pf_h": float(p.get("h", 1.0)),
        }

    # --- drawing ----------------------------------------------------------------------------------

    def draw(self, s: ViewSettings, fbo: Any, *, encode: bool = True, baseline: bool = False) -> None:
        """Draw one frame into ``fbo`` (its whole viewport): ``s.mode``, or with ``s.split`` the second mode on the right half."""
        ctx = self.ctx
        fbo.use()
        w, h = fbo.size
        ctx.viewport = (0, 0, w, h)
        ctx.enable(ctx.DEPTH_TEST)
        bg = s.background
        if encode:  # the window shows sRGB
            bg = tuple(float(x) for x in _srgb(np.asarray(bg) * s.exposure))
        fbo.clear(*bg, 1.0, depth=1.0)
        common = self._common(s, w / h, encode)
        if baseline:
            self._set(self.baseline, common | {"u_exponent": 20.0})
            self.vao_baseline.render()
            return
        self.map.use(location=MAP_UNIT)
        halves = [(0, 0, w, h)] if s.split is None else [(0, 0, w // 2, h), (w // 2, 0, w - w // 2, h)]
        for mode, box in zip(s.modes, halves):
            if s.split is not None:
                ctx.scissor = box
            uniforms = common | self._mode_uniforms(s, mode)  # refuses a mode without its table
            model = MODES[mode].model
            self.gpu[model].bind(self.programs[model])  # the table's own units and ft_* uniforms
            self._set(self.programs[model], uniforms)
            self.vaos[model].render()
        ctx.scissor = None

    def release(self) -> None:
        for g in self.gpu.values():
            g.release()
        self.map.release()
        for v in self.vaos.values():
            v.release()
        self.vao_baseline.release()
        for p in self.programs.values():
            p.release()
        self.baseline.release()


def _srgb(x: NDArray[np.float64]) -> NDArray[np.float64]:
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def framebuffer(ctx: Any, width: int, height: int, dtype: str = "f4") -> Any:
    """An offscreen framebuffer: an RGBA colour texture (float32, or 8-bit with ``dtype = "f1"``) and a depth buffer."""
    limit = int(ctx.info["GL_MAX_RENDERBUFFER_SIZE"])
    if width > limit or height > limit:
        raise ViewError(f"an image of {width} x {height} exceeds this OpenGL's limit of {limit} pixels a side")
    colour = ctx.texture((width, height), 4, dtype=dtype)
    return ctx.framebuffer(color_attachments=[colour], depth_attachment=ctx.depth_renderbuffer((width, height)))


def render_image(renderer: Renderer, s: ViewSettings, *, baseline: bool = False) -> NDArray[np.float32]:
    """Linear radiance ``[height, width, 3]`` (top row first) of one frame, drawn offscreen."""
    fbo = framebuffer(renderer.ctx, s.width, s.height)
    try:
        renderer.draw(s, fbo, encode=False, baseline=baseline)
        raw = fbo.read(components=4, dtype="f4")
    finally:
        for a in fbo.color_attachments:
            a.release()
        fbo.depth_attachment.release()
        fbo.release()
    img = np.frombuffer(raw, dtype=np.float32).reshape(s.height, s.width, 4)[::-1, :, :3]
    return np.ascontiguousarray(img)


def coverage(renderer: Renderer, s: ViewSettings) -> NDArray[np.bool_]:
    """Where the mesh covers the image (``[height, width]``): drawn with a background of −1."""
    img = render_image(renderer, s.with_(background=(0.0, 0.0, 0.0), ambient=0.0, irradiance=0.0), baseline=True)
    probe = render_image(renderer, s.with_(background=(1.0, 1.0, 1.0), ambient=0.0, irradiance=0.0), baseline=True)
    return (img[..., 0] == 0.0) & (probe[..., 0] == 0.0)


@dataclass(frozen=True)
class BenchRow:
    """One benchmark line: what was drawn, its median frame time, and its ratio to the Blinn–Phong pass."""

    name: str
    mode: str
    lod: str
    distance: float
    ms: float
    ratio: float


def _frames_ms(renderer: Renderer, passes: Sequence[tuple[ViewSettings, bool]], fbo: Any, frames: int) -> list[float]:
    """Median milliseconds per frame of each (settings, baseline) pass, timed round-robin: one frame of
    each pass per round, so that a change in the machine's load (shared cores) hits every pass alike."""
    ctx = renderer.ctx
    for s, baseline in passes:  # warm-up: compiles each draw's state
        renderer.draw(s, fbo, baseline=baseline)
    ctx.finish()
    times: list[list[float]] = [[] for _ in passes]
    for _ in range(frames):
        for k, (s, baseline) in enumerate(passes):
            t0 = time.perf_counter()
            renderer.draw(s, fbo, baseline=baseline)
            ctx.finish()
            times[k].append(time.perf_counter() - t0)
    return [1e3 * float(np.median(t)) for t in times]


def benchmark(renderer: Renderer, s: ViewSettings, *, frames: int = 5,
              modes: Sequence[str] = tuple(MODES)) -> list[BenchRow]:
    """Median frame times at ``s.width`` × ``s.height`` (8-bit sRGB target, as a window), each against a
    plain Blinn–Phong pass of the same mesh at the same distance, measured in the same run.

    At ``s.camera``'s distance: the Blinn–Phong pass, every mode from its table (``--lod table``)
    and the "+ map" mode with the automatic level. Then the "+ map" mode, table and automatic
    level, at the distances where a tile (two fibres) on the outer equator spans 8 pixels (the
    close-up level covers the torus but for its inner side) and 1 pixel (the table everywhere).
    The passes of one distance are timed round-robin (:func:`_frames_ms`).
    """
    if frames < 1:
        raise ParameterError("the benchmark needs at least one frame")
    fbo = framebuffer(renderer.ctx, s.width, s.height, dtype="f1")
    rows: list[BenchRow] = []
    c = s.camera
    places = [(c.distance, ""), (closeup_distance(s, 8.0), ", tile 8 px"), (closeup_distance(s, 1.0), ", tile 1 px")]
    for i, (distance, where) in enumerate(places):
        sd = s.with_(camera=Camera(distance, c.azimuth, c.elevation, c.fov), split=None)
        names = [(f"blinn-phong{where}", "-", "-")]
        passes = [(sd, True)]
        for mode in (modes if i == 0 else ("hast2006+map",)):
            names.append((f"{mode} (table){where}", mode, "table"))
            passes.append((sd.with_(mode=mode, lod="table"), False))
        names.append((f"hast2006+map (auto){where}", "hast2006+map", "auto"))
        passes.append((sd.with_(mode="hast2006+map", lod="auto"), False))
        ms = _frames_ms(renderer, passes, fbo, frames)
        rows += [BenchRow(n, m, lod, distance, t, t / ms[0]) for (n, m, lod), t in zip(names, ms)]
    for a in fbo.color_attachments:
        a.release()
    fbo.release()
    return rows


def closeup_distance(s: ViewSettings, pixels_per_tile: float) -> float:
    """The camera distance at which a tile on the torus' outer equator spans ``pixels_per_tile`` pixels
    at the image centre's depth (the tile: two fibres, 2π(R + 1)/(fibres/2) world units)."""
    R = 5.0 / 3.0
    tile = 2.0 * math.pi * (R + 1.0) / (0.5 * s.fibres)
    pixel = tile / pixels_per_tile
    return pixel * s.height / (2.0 * math.tan(math.radians(s.camera.fov) / 2.0))
