"""The lobe view's widgets: the sliders (θ_L, φ_L, H), the channel buttons and the check boxes
(log, the overlay), a mixin of :class:`~fibertab.figures.lobes.scene.LobeView` whose setters they call."""

from __future__ import annotations

from typing import Any, Callable

from fibertab.figures.lobes.backend import _use_font
from fibertab.figures.lobes.sources import CHANNELS, LIGHT_LIMIT


class LobeWidgets:
    """The widgets of a :class:`~fibertab.figures.lobes.scene.LobeView` (its plotter, settings and setters)."""

    plotter: Any
    widgets: dict[str, Any]

    def _build_widgets(self) -> None:
        p = self.plotter
        s = self.settings
        w, h = self.window_size
        common = {"color": "black", "style": "modern", "interaction_event": "always", "title_height": 0.025,
                  "fmt": "%.1f"}
        sliders: list[tuple[str, Callable[[float], None], tuple[float, float], float, str]] = [
            ("theta_l", self.set_theta_l, (-LIGHT_LIMIT, LIGHT_LIMIT), s.theta_l, "θ_L [°]"),
            ("phi_l", self.set_phi_l, (-LIGHT_LIMIT, LIGHT_LIMIT), s.phi_l, "φ_L [°]")]
        ranged = self.source.height_range or (self.overlay.height_range if self.overlay else None)
        if ranged is not None and self.source.fixed_height is None:
            sliders.append(("H", self.set_height, ranged, self.H, "H [fibre radii]"))
        for k, (name, callback, rng, value, title) in enumerate(sliders):
            x0 = 0.04 + k * 0.31
            widget = p.add_slider_widget(callback, list(rng), value=value, title=title,
                                         pointa=(x0, 0.07), pointb=(x0 + 0.25, 0.07),
                                         **(common | ({"fmt": "%.3f"} if name == "H" else {})))
            rep = widget.GetRepresentation()
            _use_font(rep.GetTitleProperty(), self.font)
            self.widgets[name] = widget
        y = h - 120
        for name in CHANNELS:
            self.widgets[f"channel {name}"] = p.add_radio_button_widget(
                self._channel_callback(name), "channel", value=(name == s.channel),
                position=(10.0, float(y)), size=18, border_size=4, color_on="#386cb0", color_off="#cccccc")
            p.add_text(name, position=(36, y), font_size=9, font_file=self.font)
            y -= 26
        y -= 6
        self.widgets["log"] = p.add_checkbox_button_widget(self.set_log, value=s.log, position=(10.0, float(y)),
                                                           size=18, border_size=2, color_on="#386cb0",
                                                           color_off="white")
        p.add_text("log₁₀(1 + x)", position=(36, y), font_size=9, font_file=self.font)
        if self.overlay is not None:
            y -= 26
            self.widgets["overlay"] = p.add_checkbox_button_widget(
                self.set_overlay_visible, value=True, position=(10.0, float(y)), size=18, border_size=2,
                color_on="black", color_off="white")
            p.add_text("model wireframe", position=(36, y), font_size=9, font_file=self.font)

    def _channel_callback(self, name: str) -> Callable[[], None]:
        return lambda: self.set_channel(name)

    def _sync_widgets(self) -> None:
        """Show the settings on the widgets (when set from code; silent: no callbacks fire)."""
        w = self.widgets
        for name, value in (("theta_l", self.settings.theta_l), ("phi_l", self.settings.phi_l), ("H", self.H)):
            if name in w:
                w[name].GetRepresentation().SetValue(value)
        for name in CHANNELS:
            if f"channel {name}" in w:
                w[f"channel {name}"].GetRepresentation().SetState(int(name == self.settings.channel))
        if "log" in w:
            w["log"].GetRepresentation().SetState(int(self.settings.log))
