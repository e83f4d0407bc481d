"""The interactive window of ``fibertab view`` (glfw + moderngl).

glfw rather than moderngl-window: the viewer needs one window, its input callbacks and a swap,
which glfw (a maintained binding of the GLFW C library, wheels with the library inside for
Linux, macOS and Windows) gives directly; moderngl-window's resource system, timers and
camera classes would sit unused. The frame time (GPU work included: the loop finishes each
frame before timing it) is drawn on the frame's top-left corner, and shown in the window's title
bar with the mode, the level of detail and the distance.

Controls (also in ``fibertab view -h``):

==================  ==========================================================================
1, 2, 3, 4          mode: Banks, Poulin–Fournier, varying topology, + topology map
S                   split view: the next mode on the right half (again: the one after; then off)
L                   level of detail: auto → fibres → table
M                   topology map on/off (varying topology ↔ + map)
[ ]                 map strength down / up
- =                 exposure down / up
F G                 fewer / more fibres (×√2)
5 6                 light 1 / light 2 on or off
left drag           orbit the camera
right drag          move light 1 (with Shift: light 2)
wheel               zoom
Esc, Q              quit
==================  ==========================================================================
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from fibertab.view.renderer import Renderer, ViewError
from fibertab.view.scene import LODS, MODES, Camera, Mesh, ViewSettings

__all__ = ["App", "run", "text_bitmap"]

_ORDER = tuple(MODES)


#: a 5 x 7 pixel font for the frame-time overlay: each glyph's rows, top first, '#' lit
_GLYPHS = {
    "0": (".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###."),
    "1": ("..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."),
    "2": (".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####"),
    "3": ("#####", "...#.", "..#..", "...#.", "....#", "#...#", ".###."),
    "4": ("...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#."),
    "5": ("#####", "#....", "####.", "....#", "....#", "#...#", ".###."),
    "6": ("..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###."),
    "7": ("#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#..."),
    "8": (".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###."),
    "9": (".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##.."),
    ".": (".....", ".....", ".....", ".....", ".....", ".##..", ".##.."),
    "m": (".....", ".....", "##.#.", "#.#.#", "#.#.#", "#...#", "#...#"),
    "s": (".....", ".....", ".####", "#....", ".###.", "....#", "####."),
    " ": (".....",) * 7,
}


def text_bitmap(text: str, scale: int = 2) -> NDArray[np.uint8]:
    """``text`` (digits, '.', 'm', 's', ' ') as an 8-bit mask ``[rows, columns]``, top row first, ``scale`` x."""
    cells = [np.array([[c == "#" for c in row] for row in _GLYPHS[ch]], dtype=np.uint8) for ch in text]
    gap = np.zeros((7, 1), dtype=np.uint8)
    img = np.concatenate([x for c in cells for x in (c, gap)][:-1], axis=1) * 255
    img = np.pad(img, 2)
    return np.kron(img, np.ones((scale, scale), dtype=np.uint8))


class _Hud:
    """The frame time drawn on the frame, at its top-left corner (white text on a dark box)."""

    VS = """#version 330 core
in vec2 in_pos;
out vec2 v_uv;
uniform vec4 u_box;   // x0, y0, x1, y1 in NDC
void main() {
    v_uv = vec2(in_pos.x, 1.0 - in_pos.y);
    gl_Position = vec4(mix(u_box.xy, u_box.zw, in_pos), 0.0, 1.0);
}"""
    FS = """#version 330 core
in vec2 v_uv;
out vec4 frag;
uniform sampler2D u_text;
void main() {
    float a = texture(u_text, v_uv).r;
    frag = vec4(mix(vec3(0.0), vec3(1.0), a), 0.75 + 0.25 * a);
}"""

    def __init__(self, ctx: Any) -> None:
        self.ctx = ctx
        self.prog = ctx.program(vertex_shader=self.VS, fragment_shader=self.FS)
        quad = np.array([0, 0, 1, 0, 0, 1, 1, 1], dtype=np.float32)
        self.vbo = ctx.buffer(quad.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "2f", "in_pos")])
        self.tex: Any = None
        self.text = ""

    def draw(self, text: str, width: int, height: int) -> None:
        ctx = self.ctx
        if text != self.text:
            img = text_bitmap(text)
            if self.tex is not None:
                self.tex.release()
            self.tex = ctx.texture((img.shape[1], img.shape[0]), 1, np.ascontiguousarray(img).tobytes())
            self.tex.filter = (ctx.NEAREST, ctx.NEAREST)
            self.text = text
        h, w = self.tex.height, self.tex.width
        x0, y1 = -1.0 + 2.0 * 4 / width, 1.0 - 2.0 * 4 / height
        box = (x0, y1 - 2.0 * h / height, x0 + 2.0 * w / width, y1)
        self.prog["u_box"].value = box
        self.tex.use(location=0)
        self.prog["u_text"].value = 0
        ctx.disable(ctx.DEPTH_TEST)
        ctx.enable(ctx.BLEND)
        ctx.blend_func = ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA
        self.vao.render(mode=ctx.TRIANGLE_STRIP)
        ctx.disable(ctx.BLEND)

    def release(self) -> None:
        for x in (self.tex, self.vao, self.vbo, self.prog):
            if x is not None:
                x.release()


class App:
    """A window showing ``mesh``; :meth:`step` handles pending input and draws one frame."""

    def __init__(self, settings: ViewSettings, mesh: Mesh, tables: Mapping[str, Any], texels: NDArray[np.float64],
                 *, visible: bool = True, position: tuple[int, int] | None = None) -> None:
        import glfw
        import moderngl

        if not glfw.init():
            raise ViewError("glfw could not initialise (no display?); use fibertab view --offscreen")
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.VISIBLE, visible)
        self.window = glfw.create_window(settings.width, settings.height, "fibertab view", None, None)
        if not self.window:
            glfw.terminate()
            raise ViewError("no OpenGL 3.3 window could be opened on this display; use fibertab view --offscreen")
        if position is not None:
            glfw.set_window_pos(self.window, *position)
        glfw.make_context_current(self.window)
        glfw.swap_interval(0)
        self.glfw = glfw
        self.ctx = moderngl.create_context(require=330)
        self.renderer = Renderer(self.ctx, mesh, tables, texels)
        self.hud = _Hud(self.ctx)
        self.settings = settings
        self.frame_ms = 0.0
        self._drag: tuple[int, float, float, bool] | None = None
        glfw.set_key_callback(self.window, self._on_key)
        glfw.set_mouse_button_callback(self.window, self._on_button)
        glfw.set_cursor_pos_callback(self.window, self._on_cursor)
        glfw.set_scroll_callback(self.window, self._on_scroll)
        glfw.set_framebuffer_size_callback(self.window, self._on_resize)

    # --- input --------------------------------------------------------------------------------------

    def _on_key(self, window: Any, key: int, scancode: int, action: int, mods: int) -> None:
        glfw = self.glfw
        if action not in (glfw.PRESS, glfw.REPEAT):
            return
        s = self.settings
        if key in (glfw.KEY_ESCAPE, glfw.KEY_Q):
            glfw.set_window_should_close(window, True)
        elif glfw.KEY_1 <= key <= glfw.KEY_4:
            s = s.with_(mode=_ORDER[key - glfw.KEY_1])
        elif key == glfw.KEY_S:  # off → each other mode in turn → off
            others = [m for m in _ORDER if m != s.mode]
            i = others.index(s.split) + 1 if s.split in others else 0
            s = s.with_(split=others[i] if i < len(others) else None)
        elif key == glfw.KEY_L:
            s = s.with_(lod=LODS[(LODS.index(s.lod) + 1) % len(LODS)])
        elif key == glfw.KEY_M:
            s = s.with_(mode={"hast2006": "hast2006+map", "hast2006+map": "hast2006"}.get(s.mode, "hast2006+map"))
        elif key in (glfw.KEY_LEFT_BRACKET, glfw.KEY_RIGHT_BRACKET):
            step = 0.25 if key == glfw.KEY_RIGHT_BRACKET else -0.25
            s = s.with_(map_strength=min(4.0, max(0.0, s.map_strength + step)))
        elif key in (glfw.KEY_MINUS, glfw.KEY_EQUAL):
            s = s.with_(exposure=s.exposure * (1.25 if key == glfw.KEY_EQUAL else 0.8))
        elif key in (glfw.KEY_F, glfw.KEY_G):
            s = s.with_(fibres=min(1e7, max(2.0, s.fibres * (math.sqrt(2.0) if key == glfw.KEY_G else math.sqrt(0.5)))))
        elif key in (glfw.KEY_5, glfw.KEY_6):
            on = list(s.lights_on)
            on[key - glfw.KEY_5] = not on[key - glfw.KEY_5]
            s = s.with_(lights_on=(on[0], on[1]))
        self.settings = s

    def _on_button(self, window: Any, button: int, action: int, mods: int) -> None:
        glfw = self.glfw
        if action == glfw.PRESS:
            x, y = glfw.get_cursor_pos(window)
            self._drag = (button, x, y, bool(mods & glfw.MOD_SHIFT))
        else:
            self._drag = None

    def _on_cursor(self, window: Any, x: float, y: float) -> None:
        if self._drag is None:
            return
        button, x0, y0, shift = self._drag
        self._drag = (button, x, y, shift)
        dx, dy = x - x0, y - y0
        s = self.settings
        if button == self.glfw.MOUSE_BUTTON_LEFT:
            c = s.camera
            cam = Camera(c.distance, c.azimuth - 0.4 * dx, min(89.0, max(-89.0, c.elevation + 0.4 * dy)), c.fov)
            self.settings = s.with_(camera=cam)
        elif button == self.glfw.MOUSE_BUTTON_RIGHT:
            i = 1 if shift else 0
            self.settings = s.with_(lights=_turn_light(s.lights, i, dx, dy, s.width, s.height))

    def _on_scroll(self, window: Any, dx: float, dy: float) -> None:
        c = self.settings.camera
        d = min(1e5, max(0.2, c.distance * 0.9 ** dy))
        self.settings = self.settings.with_(camera=Camera(d, c.azimuth, c.elevation, c.fov))

    def _on_resize(self, window: Any, width: int, height: int) -> None:
        if width > 0 and height > 0:
            self.settings = self.settings.with_(width=width, height=height)

    # --- frames -------------------------------------------------------------------------------------

    def step(self) -> bool:
        """Handle the pending input, draw and show one frame; False once the window should close."""
        glfw = self.glfw
        glfw.poll_events()
        if glfw.window_should_close(self.window):
            return False
        t0 = time.perf_counter()
        self.renderer.draw(self.settings, self.ctx.screen, encode=True)
        self.ctx.finish()
        self.frame_ms = 1e3 * (time.perf_counter() - t0)
        s = self.settings
        w, h = self.ctx.screen.size
        self.hud.draw(f"{self.frame_ms:.1f} ms", w, h)  # this frame's time, on it
        modes = s.mode if s.split is None else f"{s.mode} | {s.split}"
        glfw.set_window_title(self.window, f"fibertab view: {modes}, lod {s.lod}, distance {s.camera.distance:.1f}, "
                                           f"{self.frame_ms:.1f} ms/frame")
        glfw.swap_buffers(self.window)
        return True

    def screen(self) -> NDArray[np.uint8]:
        """The last frame as 8-bit sRGB ``[height, width, 3]``, top row first."""
        w, h = self.ctx.screen.size
        raw = self.ctx.screen.read(components=3)
        return np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()

    def close(self) -> None:
        self.hud.release()
        self.renderer.release()
        self.glfw.destroy_window(self.window)
        self.glfw.terminate()


def _turn_light(lights: tuple[tuple[float, float, float], ...], i: int, dx: float, dy: float,
                width: int, height: int) -> tuple[tuple[float, float, float], ...]:
    """Light ``i`` turned by a drag of (dx, dy) pixels: about view-space y by dx, about x by dy."""
    a, b = math.pi * dx / max(width, 1), math.pi * dy / max(height, 1)
    x, y, z = lights[i]
    x, z = x * math.cos(a) + z * math.sin(a), -x * math.sin(a) + z * math.cos(a)
    y, z = y * math.cos(b) - z * math.sin(b), y * math.sin(b) + z * math.cos(b)
    out = list(lights)
    out[i] = (x, y, z)
    return tuple(out)


def run(settings: ViewSettings, mesh: Mesh, tables: Mapping[str, Any], texels: NDArray[np.float64]) -> None:
    """Open the window and draw until it is closed."""
    app = App(settings, mesh, tables, texels)
    try:
        while app.step():
            pass
    finally:
        app.close()
