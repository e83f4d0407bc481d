"""The polar slices of a lobe across and along the fibres (matplotlib, imported on use)."""

from __future__ import annotations

import math
import os
from dataclasses import replace
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from fibertab.figures.lobes.backend import COLOURS
from fibertab.figures.lobes.sources import (VIEW_EDGE, Array, LobeSettings, LobeSource, PlotError, channel_title,
                                            lobe_values, make_sources, resolve_height)
from fibertab.frame import direction
from fibertab.models.base import Params

if TYPE_CHECKING:  # pragma: no cover
    from fibertab.loaders.table import Table


def slice_angles(n: int = 181) -> Array:
    e = math.radians(VIEW_EDGE)
    return np.linspace(-e, e, n)


class PolarSlices:
    """The two polar slices of a lobe in a matplotlib figure, redrawn in place by :meth:`update`.

    Across the fibres: along the specular cone θ_V = −θ_L, where the highlight lies (MODEL.md
    §2.1; the angle is φ_E, from N towards B; for θ_L = 0 this is the N-B plane). Along the
    fibres: the N-T plane (φ_E = 0; the angle is θ_V, from N towards T). Each shows the plotted
    source (solid) and the overlaid one (dashed), with the light's direction (its φ_L across,
    its projection into the N-T plane along); the N-T plane also shows the mirror direction
    θ_V = −θ_L, where it crosses the cone.
    """

    PLANES = ("across the fibres, on the cone θ_V = −θ_L: angle φ_E",
              "along the fibres: N–T plane (φ_E = 0), angle θ_V")

    def __init__(self, fig: Any, source: LobeSource, overlay: LobeSource | None = None, n: int = 181) -> None:
        self.fig, self.source, self.overlay = fig, source, overlay
        self.angles = slice_angles(n)
        self.axes, self.lines = [], []
        for k, title in enumerate(self.PLANES):
            ax = fig.add_axes((0.08, 0.53 - 0.47 * k, 0.84, 0.36), projection="polar")
            ax.set_theta_zero_location("N")
            ax.set_theta_direction(-1)
            ax.set_thetamin(-90)
            ax.set_thetamax(90)
            ax.set_title(title, fontsize=9, pad=2)
            ax.tick_params(labelsize=7, pad=1)
            ax.set_thetagrids(range(-90, 91, 30))
            lines = {"source": ax.plot([], [], color="#386cb0", lw=2, label=source.label)[0]}
            if overlay is not None:
                lines["overlay"] = ax.plot([], [], color="black", lw=1, ls="--", label=overlay.label)[0]
            lines["light"] = ax.plot([], [], color=COLOURS["L"], lw=2, label="light L")[0]
            if k == 1:
                lines["mirror"] = ax.plot([], [], color=COLOURS["cone"], lw=1.5, ls=":", label="θ_V = −θ_L")[0]
            self.axes.append(ax)
            self.lines.append(lines)
        handles = [h for lines in self.lines for h in lines.values()]
        unique = {h.get_label(): h for h in handles}
        fig.legend(list(unique.values()), list(unique), loc="center", bbox_to_anchor=(0.5, 0.5), ncol=2,
                   fontsize=7, frameon=False)
        self.title = fig.suptitle("", fontsize=8, y=0.995)

    def update(self, settings: LobeSettings, H: float, scale: float | None = None) -> None:
        a = self.angles
        zero = np.zeros_like(a)
        tl, pl = math.radians(settings.theta_l), math.radians(settings.phi_l)
        light = direction(tl, pl)
        marks = ((math.atan2(light[1], light[2]), None), (math.atan2(light[0], light[2]), -tl))
        top = 0.0
        for (tv, pe), lines, (light_angle, mirror) in zip(((zero - tl, a), (a, zero)), self.lines, marks):
            v = lobe_values(self.source, settings, tv, pe, H)
            lines["source"].set_data(a, v)
            top = max(top, float(np.max(v)))
            if self.overlay is not None:
                vo = lobe_values(self.overlay, settings, tv, pe, H)
                lines["overlay"].set_data(a, vo)
                top = max(top, float(np.max(vo)))
        rmax = scale if scale is not None else top
        rmax = 1.05 * (rmax if rmax > 0 else 1.0)
        ticks = np.linspace(0.0, rmax / 1.05, 4)[1:]
        for ax, lines, (light_angle, mirror) in zip(self.axes, self.lines, marks):
            ax.set_rlim(0.0, rmax)
            ax.set_rticks(ticks, [f"{t:.2g}" for t in ticks])
            lines["light"].set_data([light_angle, light_angle], [0.0, rmax])
            if mirror is not None:
                lines["mirror"].set_data([mirror, mirror], [0.0, rmax])
        self.title.set_text(f"{channel_title(settings)} at θ_L = {settings.theta_l:.1f}°, "
                            f"φ_L = {settings.phi_l:.1f}°, H = {H:.3f}")


def polar_slices(table: "str | os.PathLike[str] | Table | None" = None, *, model: str | None = None,
                 params: Params | Mapping[str, Any] | None = None, quantity: str | None = None,
                 overlay: bool = True, theta_l: float = 30.0, phi_l: float = 0.0, H: float | None = None,
                 channel: str = "sum", weights: tuple[float, float] = (1.0, 1.0), log: bool = False,
                 figsize: tuple[float, float] = (5.0, 7.0)) -> Any:
    """The polar slices across and along the fibres as a matplotlib figure (no pyvista needed)."""
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise PlotError("polar slices need matplotlib: pip install 'fibertab[plot]'") from None
    source, over = make_sources(table, model=model, params=params, quantity=quantity, overlay=overlay)
    settings = LobeSettings(theta_l, phi_l, H, channel, weights, log)
    h = resolve_height(settings, source, over)
    fig = Figure(figsize=figsize)
    PolarSlices(fig, source, over).update(replace(settings, H=h), h)
    return fig
