"""The cross-section profiles of docs/MODEL.md §4–§5, drawn from the models' own geometry.

    python docs/figures/profile.py                      # writes docs/figures/profile.png
    python docs/figures/profile.py -o /tmp/profile.png

Each panel is the plane across the fibres (x along B, y along N; lengths in fibre radii). The
circles, their exposed arcs and the visible and lit intervals come from the code, not from a
drawing: ``fibertab.models.hast2006.profile`` and ``poulin1990.profile`` give the tile, and
``fibertab.models._ft.ft_visible_arc`` / ``ft_visible_floor`` (the closed-form intervals of
MODEL.md §3.3) give, for one view and one light direction, the part of each tile that the
viewer sees (blue) and the part the light reaches (orange). The tile is periodic, so every
copy has the same intervals, shifted by the period P.

Needs matplotlib (the ``plot`` extra).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fibertab.models import hast2006, poulin1990
from fibertab.models._ft import Arc, Floor, ft_visible_arc, ft_visible_floor

DEFAULT_OUT = Path(__file__).resolve().parent / "profile.png"

#: the example directions of every panel: azimuths around the fibre, from N towards B (§1.2)
PHI_E = math.radians(35.0)
PHI_L = math.radians(-55.0)

#: the Hast heights shown; √3 closes the climb (the same surface as H = 0)
HEIGHTS = (0.0, 0.8, 1.4, math.sqrt(3.0))
#: the Poulin–Fournier example: spaced cylinders, half buried, so that the floor shows
PF_D, PF_H = 4.0, 0.5

X_RANGE = (-4.6, 4.6)
Y_RANGE = (-1.25, 3.95)
COLOURS = {"exposed": "black", "enclosed": "0.78", "tile": "#f6d5d5", "view": "#1f5fbf",
           "light": "#e07b00", "floor": "0.45"}
#: radial offsets of the visible (blue) and lit (orange) marks outside the arcs
R_VIEW, R_LIGHT = 1.09, 1.19


def _f(x: Any) -> float:
    return float(np.asarray(x, dtype=np.float64).reshape(-1)[0])


def _interval(arc: Arc, phi_w: float) -> tuple[float, float]:
    a, b = ft_visible_arc(arc, np.array([phi_w]))
    return _f(a), _f(b)


def _floor_interval(floor: Floor, phi_w: float) -> tuple[float, float]:
    a, b = ft_visible_floor(floor, np.array([phi_w]))
    return _f(a), _f(b)


def _arc_xy(cx: float, cy: float, lo: float, hi: float, r: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    # φ is measured from the top (towards N) towards +B: p(φ) = c + r (sin φ, cos φ)
    phi = np.linspace(lo, hi, max(2, int(90 * (hi - lo) / math.pi) + 2))
    return cx + r * np.sin(phi), cy + r * np.cos(phi)


def _copies(period: float) -> range:
    k = int(math.ceil((X_RANGE[1] - X_RANGE[0]) / period)) + 2
    return range(-k, k + 1)


def _draw_arcs(ax: Any, arcs: Sequence[Arc], period: float) -> None:
    spans = [(_f(arc.cx), _f(arc.cy), _f(arc.lo), _f(arc.hi)) for arc in arcs]
    seen = [_interval(arc, PHI_E) for arc in arcs]
    lit = [_interval(arc, PHI_L) for arc in arcs]
    for k in _copies(period):
        dx = k * period
        for (cx, cy, lo, hi), (va, vb), (la, lb) in zip(spans, seen, lit):
            ax.plot(*_arc_xy(cx + dx, cy, -math.pi, math.pi), color=COLOURS["enclosed"], lw=0.8, zorder=1)
            ax.plot(*_arc_xy(cx + dx, cy, lo, hi), color=COLOURS["exposed"], lw=1.6, zorder=3)
            if vb > va:
                ax.plot(*_arc_xy(cx + dx, cy, va, vb, R_VIEW), color=COLOURS["view"], lw=2.2, zorder=4)
            if lb > la:
                ax.plot(*_arc_xy(cx + dx, cy, la, lb, R_LIGHT), color=COLOURS["light"], lw=2.2, zorder=4)


def _draw_floor(ax: Any, floors: Sequence[Floor], period: float) -> None:
    ax.axhspan(Y_RANGE[0], 0.0, color="0.93", zorder=0)
    ax.axhline(0.0, color=COLOURS["floor"], lw=0.8, zorder=1)
    for floor in floors:
        x0, x1 = _f(floor.x0), _f(floor.x1)
        (va, vb), (la, lb) = _floor_interval(floor, PHI_E), _floor_interval(floor, PHI_L)
        for k in _copies(period):
            dx = k * period
            ax.plot([x0 + dx, x1 + dx], [0.0, 0.0], color=COLOURS["exposed"], lw=1.6, zorder=3)
            if vb > va:
                ax.plot([va + dx, vb + dx], [-0.09, -0.09], color=COLOURS["view"], lw=2.2, zorder=4)
            if lb > la:
                ax.plot([la + dx, lb + dx], [-0.19, -0.19], color=COLOURS["light"], lw=2.2, zorder=4)


def _draw_directions(ax: Any) -> None:
    # the 2-D directions û = (sin φ, cos φ) of V and L, from a corner of the panel
    for phi, colour, label, x in ((PHI_E, COLOURS["view"], "V", 3.3), (PHI_L, COLOURS["light"], "L", -3.3)):
        u = np.array([math.sin(phi), math.cos(phi)])
        start = np.array([x, 3.25]) - 0.4 * u
        ax.annotate("", xy=start + 0.8 * u, xytext=start,
                    arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.6), zorder=5)
        ax.text(*(start + 1.1 * u), label, color=colour, ha="center", va="center", fontsize=11)


def _setup(ax: Any, title: str) -> None:
    ax.set_xlim(*X_RANGE)
    ax.set_ylim(*Y_RANGE)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.tick_params(labelsize=8)


def hast_panel(ax: Any, H: float) -> None:
    arcs, period_arr = hast2006.profile(np.array([H]))
    period = _f(period_arr)
    a = 0.5 * period
    beta = math.degrees(math.asin(0.5 * H))
    ax.axvspan(-a, a, color=COLOURS["tile"], zorder=0)  # the poster's red tile: x ∈ [−a, a]
    _draw_arcs(ax, arcs, period)
    _draw_directions(ax)
    name = "√3" if abs(H - math.sqrt(3.0)) < 1e-12 else f"{H:g}"
    note = {0.0: "\none flat layer: poulin1990 with d = 2, h = 1",
            math.sqrt(3.0): "\ntwo layers: the same surface as H = 0"}.get(H, "\nlow and high fibres alternate")
    _setup(ax, f"hast2006, H = {name} (β = {beta:.1f}°, P = 2a = {period:.3f}){note}")


def poulin_panel(ax: Any, d: float = PF_D, h: float = PF_H) -> None:
    arcs, floors = poulin1990.profile(d, h)
    ax.axvspan(-0.5 * d, 0.5 * d, color=COLOURS["tile"], zorder=0)
    _draw_floor(ax, floors, d)
    _draw_arcs(ax, arcs, d)
    _draw_directions(ax)
    _setup(ax, f"poulin1990, d = {d:g}, h = {h:g} (P = d)\ncylinders partly buried in a floor, which shows between them")


def legend_panel(ax: Any) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    ax.axis("off")
    handles = [
        Line2D([], [], color=COLOURS["exposed"], lw=1.6, label="exposed surface (arcs, floor)"),
        Line2D([], [], color=COLOURS["enclosed"], lw=0.8, label="enclosed: never seen, never lit"),
        Line2D([], [], color=COLOURS["view"], lw=2.2,
               label=f"visible from V (φ_E = {math.degrees(PHI_E):.0f}°): the set $\\mathcal{{V}}$"),
        Line2D([], [], color=COLOURS["light"], lw=2.2,
               label=f"lit from L (φ_L = {math.degrees(PHI_L):.0f}°): the set $\\mathcal{{L}}$"),
        Patch(color=COLOURS["tile"], label="one period (tile) of width P"),
    ]
    ax.legend(handles=handles, loc="center", fontsize=10, frameon=False)
    ax.text(0.5, 0.08, "x along B (across the fibres), y along N; unit fibre radius.\n"
            "Marks drawn just outside each arc (below the floor) show $\\mathcal{V}$ and $\\mathcal{L}$.",
            transform=ax.transAxes, ha="center", va="bottom", fontsize=9)


def figure() -> Any:
    """The whole figure: four Hast heights, the Poulin–Fournier floor case and a legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(12.0, 9.6), dpi=100, layout="constrained")
    flat = axes.ravel()
    for ax, H in zip(flat[:4], HEIGHTS):
        hast_panel(ax, H)
    poulin_panel(flat[4])
    legend_panel(flat[5])
    return fig


def write(out: Path = DEFAULT_OUT) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig = figure()
    tmp = out.with_name(out.name + ".tmp.png")
    try:
        fig.savefig(tmp)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
        import matplotlib.pyplot as plt

        plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, default=DEFAULT_OUT,
                        help=f"PNG to write [default: {DEFAULT_OUT}]")
    args = parser.parse_args(argv)
    print(write(args.output))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
