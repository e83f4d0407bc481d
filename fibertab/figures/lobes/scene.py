"""The interactive lobe view: a pyvista plotter with the lobe, the fibre frame, the widgets
(:mod:`fibertab.figures.lobes.widgets`) and the polar slices (:mod:`fibertab.figures.lobes.slices`),
and the entry points :func:`lobe_view`, :func:`plot` and :func:`screenshot`."""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from numpy.typing import NDArray

from fibertab.errors import ParameterError
from fibertab.figures.lobes.backend import COLOUR_BAR_TITLE_GAP, COLOURS, _font_file, _prefer_egl, _require, _use_font
from fibertab.figures.lobes.geometry import (FIBRE_RADIUS, PATCH_HALF, _flat, _normals, _quads, fibre_centres,
                                             lobe_points, patch_top, view_grid)
from fibertab.figures.lobes.slices import PolarSlices
from fibertab.figures.lobes.sources import (Array, LobeSettings, LobeSource, PlotError, TableSource, channel_title,
                                            lobe_values, make_sources, resolve_height, takes_height, transform)
from fibertab.figures.lobes.widgets import LobeWidgets
from fibertab.frame import direction
from fibertab.models.base import Params

if TYPE_CHECKING:  # pragma: no cover
    from fibertab.loaders.table import Table


class LobeView(LobeWidgets):
    """The interactive lobe view: a pyvista plotter with the lobe, the fibre frame and widgets.

    The setters (:meth:`set_theta_l`, :meth:`set_phi_l`, :meth:`set_height`, :meth:`set_channel`,
    :meth:`set_log`, :meth:`set_overlay_visible`) are the widgets' callbacks, and can be called
    directly, as can :meth:`update` with several settings at once.

    The lobe's radius is value / :attr:`scale`. With ``scale="global"`` (the default) the scale is
    the channel's largest value over the whole source, so that a lobe's size means the same for
    every light and H; ``"lobe"`` scales every lobe to its own maximum (its shape always fills the
    view, the colours still compare); a number fixes the scale. The colour bar shows the values.
    """

    def __init__(self, source: LobeSource, overlay: LobeSource | None = None,
                 settings: LobeSettings | None = None, *, resolution: int = 48, overlay_resolution: int = 25,
                 slices: bool = True, widgets: bool = True, off_screen: bool | None = None,
                 window_size: tuple[int, int] = (1280, 720), scale: float | str = "global",
                 notebook: bool | None = None) -> None:
        pv = _require()
        self.source, self.overlay = source, overlay
        settings = settings or LobeSettings()
        self.H = resolve_height(settings, source, overlay)
        self._takes_height = takes_height(source, overlay)
        self.settings = replace(settings, H=self.H if self._takes_height else None)
        if scale not in ("global", "lobe"):
            try:
                number = float(scale)
            except (TypeError, ValueError):
                number = -1.0
            if not (math.isfinite(number) and number > 0):
                raise ParameterError(f"the scale is 'global', 'lobe' or a positive number; got {scale!r}")
            scale = number
        self._scale: float | str = scale
        self._lobe_max = 0.0
        self.font = _font_file()
        self.window_size = (int(window_size[0]), int(window_size[1]))
        self._grid = view_grid(resolution)
        self._overlay_grid = view_grid(overlay_resolution)

        if off_screen:
            _prefer_egl()
        kwargs: dict[str, Any] = {}
        if slices:
            kwargs = {"shape": (1, 2), "col_weights": [0.62, 0.38], "border": False}
        self.plotter = pv.Plotter(off_screen=off_screen, window_size=list(self.window_size),
                                  theme=pv.themes.DocumentTheme(), notebook=notebook, **kwargs)
        self.plotter.subplot(0, 0)
        self.scene = self.plotter.renderer
        self._build_lobe(pv)
        self._build_frame(pv)
        self._text = self.plotter.add_text(self._caption(), position=(10, self.window_size[1] - 72),
                                           font_size=8, font_file=self.font)
        self.widgets: dict[str, Any] = {}
        self.chart: Any = None
        self.slices: PolarSlices | None = None
        if widgets:
            self._build_widgets()
        self.plotter.camera_position = [(2.6, -4.8, 3.1), (0.0, 0.0, 0.2), (0.0, 0.0, 1.0)]
        self.plotter.camera.view_angle = 30.0
        if slices:
            from matplotlib.figure import Figure

            self.plotter.subplot(0, 1)
            fig = Figure()
            self.slices = PolarSlices(fig, source, overlay)
            self.chart = pv.ChartMPL(fig, redraw_on_render=False)
            self.plotter.add_chart(self.chart)
            self.plotter.subplot(0, 0)
            self._draw_slices()

    # the scale: value ↦ radius and colour ------------------------------------------------------
    @property
    def colour_range(self) -> float:
        """The top of the colour bar: the channel's largest value over the source, or the fixed scale."""
        if isinstance(self._scale, float):
            top = float(transform(self._scale, self.settings.log))
        else:
            top = float(transform(self.source.peak(self.settings.channel, self.settings.weights),
                                  self.settings.log))
        return top if top > 0.0 else 1.0

    @property
    def scale(self) -> float:
        """The shown value that reaches radius 1: the colour range, or the current lobe's maximum."""
        if self._scale == "lobe":
            return self._lobe_max if self._lobe_max > 0.0 else 1.0
        return self.colour_range

    # the lobe and the overlay -------------------------------------------------------------------
    def _values(self) -> tuple[Array, Array | None]:
        v = lobe_values(self.source, self.settings, *self._grid, self.H)
        self._lobe_max = float(np.max(v))
        vo = None if self.overlay is None else lobe_values(self.overlay, self.settings, *self._overlay_grid, self.H)
        return v, vo

    def _build_lobe(self, pv: Any) -> None:
        v, vo = self._values()
        n0, n1 = v.shape
        self.lobe = pv.PolyData(np.zeros((n0 * n1, 3)), faces=_quads(n0, n1))
        self.overlay_mesh = self.overlay_actor = None
        if vo is not None:
            self.overlay_mesh = pv.PolyData(np.zeros((vo.size, 3)), faces=_quads(*vo.shape))
        self._set_lobe(v, vo)
        title = channel_title(self.settings, lines=True)
        self.lobe_actor = self.plotter.add_mesh(
            self.lobe, scalars="value", cmap="viridis", clim=(0.0, self.colour_range), name="lobe",
            specular=0.3, scalar_bar_args={
                "title": title, "vertical": True, "position_x": 0.86, "position_y": 0.46,
                "height": 0.36, "width": 0.05, "fmt": "%.3g", "title_font_size": 12, "label_font_size": 11})
        self.scalar_bar = self.plotter.scalar_bars[title]
        for prop in (self.scalar_bar.GetTitleTextProperty(), self.scalar_bar.GetLabelTextProperty()):
            _use_font(prop, self.font)
        # VTK puts the title right on the bar, where the top label's upper half reaches: keep them apart
        self.scalar_bar.SetVerticalTitleSeparation(COLOUR_BAR_TITLE_GAP)
        if self.overlay_mesh is not None:
            self.overlay_actor = self.plotter.add_mesh(
                self.overlay_mesh, style="wireframe", color=COLOURS["overlay"], line_width=1.0,
                lighting=False, name="overlay")

    def _set_lobe(self, v: Array, vo: Array | None) -> None:
        scale = self.scale
        pts = lobe_points(*self._grid, v / scale)
        self.lobe.points = _flat(pts)
        self.lobe.point_data["value"] = _flat(v)
        self.lobe.point_data["Normals"] = _flat(_normals(pts))
        self.lobe.point_data.active_normals_name = "Normals"
        if vo is not None:
            self.overlay_mesh.points = _flat(lobe_points(*self._overlay_grid, vo / scale))

    def _update_lobe(self) -> None:
        self._set_lobe(*self._values())
        self.lobe_actor.mapper.scalar_range = (0.0, self.colour_range)
        self.scalar_bar.SetTitle(channel_title(self.settings, lines=True))

    # the fibre frame -------------------------------------------------------------------------------
    def _fibres(self, pv: Any) -> Any:
        r = FIBRE_RADIUS
        centres, floor = fibre_centres(self.source.model, self.source.params, self.H, PATCH_HALF / r)
        # the patch hangs below the origin at a depth that does not change with H: the low fibres
        # (and the floor) stay where they are and the high ones climb, at most to the origin
        top = patch_top(self.source.model, self.source.params)
        parts = [pv.Cylinder(center=(0.0, r * y, r * (z - top)), direction=(1.0, 0.0, 0.0), radius=r,
                             height=2.0 * PATCH_HALF, resolution=20) for y, z in centres]
        bottom = r * ((floor if floor is not None else float(np.min(centres[:, 1])) - 1.0) - top)
        parts.append(pv.Plane(center=(0.0, 0.0, bottom), direction=(0.0, 0.0, 1.0),
                              i_size=2.0 * PATCH_HALF, j_size=2.0 * PATCH_HALF + 2 * r))
        fibres = pv.merge(parts[:-1])
        return fibres, parts[-1]

    def _light(self) -> Array:
        return direction(math.radians(self.settings.theta_l), math.radians(self.settings.phi_l))

    def _cone(self, pv: Any) -> tuple[Any, Any]:
        phi = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 73)
        arc = direction(np.full_like(phi, -math.radians(self.settings.theta_l)), phi)
        line = pv.lines_from_points(arc)
        pts = np.vstack([[0.0, 0.0, 0.0], arc])
        fan = np.stack([np.full(len(arc) - 1, 3), np.zeros(len(arc) - 1, dtype=int),
                        np.arange(1, len(arc)), np.arange(2, len(arc) + 1)], axis=1).ravel()
        return line, pv.PolyData(pts, faces=fan)

    def _build_frame(self, pv: Any) -> None:
        p = self.plotter
        r = FIBRE_RADIUS
        self.fibres, self.floor = self._fibres(pv)
        p.add_mesh(self.fibres, color=COLOURS["fibre"], name="fibres", smooth_shading=True)
        p.add_mesh(self.floor, color=COLOURS["floor"], name="floor")
        span = PATCH_HALF + 0.25
        tangent = pv.Arrow(start=(-span, 0.0, 0.0), direction=(1.0, 0.0, 0.0), scale=2.0 * span,
                           shaft_radius=r / (2.0 * span), tip_radius=2.2 * r / (2.0 * span),
                           tip_length=0.06, shaft_resolution=24)
        p.add_mesh(tangent, color=COLOURS["T"], name="T", smooth_shading=True)
        for name, d in (("N", (0.0, 0.0, 1.0)), ("B", (0.0, 1.0, 0.0))):
            p.add_mesh(pv.Arrow(start=(0, 0, 0), direction=d, scale=1.25, shaft_radius=0.008, tip_radius=0.03,
                                tip_length=0.08), color=COLOURS[name], name=name)
        p.add_point_labels(np.array([[span + 0.05, 0, 0], [0, 1.3, 0], [0, 0, 1.3]]), ["T", "B", "N"],
                           font_size=18, bold=True, shape=None, show_points=False, always_visible=True,
                           text_color="black", name="axis labels")
        self.light_arrow = pv.Arrow(start=(0, 0, 0), direction=self._light(), scale=1.3, shaft_radius=0.012,
                                    tip_radius=0.04, tip_length=0.08)
        p.add_mesh(self.light_arrow, color=COLOURS["L"], name="L")
        self._light_label()
        self.cone_line, self.cone_fan = self._cone(pv)
        p.add_mesh(self.cone_line, color=COLOURS["cone"], line_width=3, name="cone")
        p.add_mesh(self.cone_fan, color=COLOURS["cone"], opacity=0.12, name="cone fan")

    def _light_label(self) -> None:
        self.plotter.add_point_labels(self._light()[None, :] * 1.4, ["L"], font_size=18, bold=True, shape=None,
                                      show_points=False, always_visible=True, text_color="black",
                                      name="light label")

    def _update_light(self) -> None:
        pv = _require()
        self.light_arrow.copy_from(pv.Arrow(start=(0, 0, 0), direction=self._light(), scale=1.3,
                                            shaft_radius=0.012, tip_radius=0.04, tip_length=0.08))
        self._light_label()
        line, fan = self._cone(pv)
        self.cone_line.copy_from(line)
        self.cone_fan.copy_from(fan)

    def _update_fibres(self) -> None:
        fibres, floor = self._fibres(_require())
        self.fibres.copy_from(fibres)
        self.floor.copy_from(floor)

    # text and slices (the widgets: fibertab.figures.lobes.widgets) ------------------------------------------------------------------------
    def _caption(self) -> str:
        s, src = self.settings, self.source
        params = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                           for k, v in src.params.as_dict().items())
        scale = f"radius = value / {self.scale:.3g}" + (" (this lobe's maximum)" if self._scale == "lobe" else "")
        if self.overlay is not None:
            scale += f" · wireframe: {self.overlay.label}"
        what = f"{src.label}: {src.model} ({params})" if isinstance(src, TableSource) else f"{src.label} ({params})"
        return "\n".join([
            what,
            f"{src.quantity} · θ_L = {s.theta_l:.1f}° · φ_L = {s.phi_l:.1f}° · H = {self.H:.3f}",
            scale,
            "purple arc: the specular cone θ_V = −θ_L"])

    def _draw_slices(self) -> None:
        if self.slices is None:
            return
        self.slices.update(self.settings, self.H, self.scale)
        self.chart.figure.canvas.draw()

    # the callbacks -----------------------------------------------------------------------------------
    def update(self, **changes: Any) -> None:
        """Change any of the settings (θ_L, φ_L, H, channel, weights, log) and redraw what depends on them."""
        settings = replace(self.settings, **changes)
        H = resolve_height(settings, self.source, self.overlay)
        if replace(settings, H=H if self._takes_height else None) == self.settings:
            return  # the widgets report their value when they are made, and while held still
        settings = replace(settings, H=H if self._takes_height else None)
        old, self.settings, old_h = self.settings, settings, self.H
        self.H = H
        self._update_lobe()
        if (old.theta_l, old.phi_l) != (settings.theta_l, settings.phi_l):
            self._update_light()
        if H != old_h:
            self._update_fibres()
        self._text.SetInput(self._caption())
        self._sync_widgets()
        self._draw_slices()
        self.plotter.render()

    def set_theta_l(self, degrees: float) -> None:
        self.update(theta_l=float(degrees))

    def set_phi_l(self, degrees: float) -> None:
        self.update(phi_l=float(degrees))

    def set_height(self, H: float) -> None:
        self.update(H=float(H))

    def set_channel(self, channel: str) -> None:
        self.update(channel=channel)

    def set_log(self, log: bool) -> None:
        self.update(log=bool(log))

    def set_weights(self, kd: float, ks: float) -> None:
        self.update(weights=(kd, ks))

    def set_overlay_visible(self, visible: bool) -> None:
        if self.overlay_actor is not None:
            self.overlay_actor.SetVisibility(bool(visible))
            self.plotter.render()

    # output ------------------------------------------------------------------------------------------
    def screenshot(self, path: str | os.PathLike[str] | None = None) -> NDArray[np.uint8]:
        """The picture as an array (rows, columns, RGB); also written to ``path`` (PNG) if given."""
        self.plotter.render()  # what changed since the last picture (pyvista renders only the first)
        return self.plotter.screenshot(None if path is None else str(path), return_img=True)

    def show(self, **kwargs: Any) -> Any:
        """Open the window (blocks until it is closed), or display in Jupyter (``jupyter_backend=...``)."""
        return self.plotter.show(**kwargs)

    def close(self) -> None:
        if self.chart is not None:
            import matplotlib.pyplot as plt

            plt.close(self.chart.figure)
        self.plotter.close()


# --- the entry points ------------------------------------------------------------------------------

def lobe_view(table: "str | os.PathLike[str] | Table | None" = None, *, model: str | None = None,
              params: Params | Mapping[str, Any] | None = None, quantity: str | None = None,
              overlay: bool = True, theta_l: float = 30.0, phi_l: float = 0.0, H: float | None = None,
              channel: str = "sum", weights: tuple[float, float] = (1.0, 1.0), log: bool = False,
              **view_options: Any) -> LobeView:
    """A :class:`LobeView` of a table (a path or a :class:`~fibertab.loaders.table.Table`) or of a model.

    See :func:`make_sources` for what is overlaid; ``view_options`` go to :class:`LobeView`
    (``resolution``, ``slices``, ``widgets``, ``off_screen``, ``window_size``, ``scale``, ``notebook``).
    """
    source, over = make_sources(table, model=model, params=params, quantity=quantity, overlay=overlay)
    settings = LobeSettings(theta_l, phi_l, H, channel, weights, log)
    return LobeView(source, over, settings, **view_options)


def plot(table: "str | os.PathLike[str] | Table | None" = None, **options: Any) -> LobeView:
    """Open the interactive lobe view (see :func:`lobe_view`) and return it once the window is closed."""
    show_options = {k: options.pop(k) for k in ("jupyter_backend", "return_viewer") if k in options}
    view = lobe_view(table, **options)
    view.show(**show_options)
    return view


def screenshot(path: str | os.PathLike[str], table: "str | os.PathLike[str] | Table | None" = None,
               *, overwrite: bool = True, **options: Any) -> Path:
    """Render the lobe view off-screen (see :func:`lobe_view`) and write it to the PNG ``path``.

    The picture has no sliders or buttons (they do nothing in a PNG) unless ``widgets=True``;
    it is written atomically (a temporary file, then renamed), replacing an existing file only
    with ``overwrite``.
    """
    from fibertab.io.image import write_png

    out = Path(path)
    if out.suffix.lower() != ".png":
        raise ParameterError(f"screenshots are PNG files: give a name ending in .png; got {out.name!r}")
    if not out.parent.is_dir():
        raise PlotError(f"cannot write {out}: the folder {out.parent} does not exist")
    options.setdefault("off_screen", True)
    options.setdefault("widgets", False)
    view = lobe_view(table, **options)
    try:
        from PIL import Image

        pixels = view.screenshot()
    finally:
        view.close()
    return write_png(out, Image.fromarray(np.ascontiguousarray(pixels[..., :3]), "RGB"), overwrite=overwrite)
