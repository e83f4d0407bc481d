"""Lobes: interactive 3-D plots of fibre BRDFs (pyvista) and their polar slices (matplotlib).

A lobe is one channel of a table or of a model — diffuse, specular, or their weighted sum — drawn
as a surface over the view directions V for one light direction L and one height H: the point in
direction V lies at a distance proportional to the value, and is coloured by it. The scene shows
the fibre frame of MODEL.md §1 with T along x, B along y and N along z: the fibre patch (its
fibres climb with H), the tangent T drawn as a fibre, N and B, the light direction L and the
specular cone θ_V = −θ_L on which the Banks highlight lies (MODEL.md §2.1). Another source, the
model evaluated directly with its float64 reference, can be overlaid as a wireframe, so that
interpolation error shows. Beside the 3-D view, the polar slices across the fibres (the N-B
plane) and along them (the N-T plane).

>>> from fibertab.figures import lobes as plot
>>> view = plot.lobe_view("silk.exr", theta_l=30, H=0.8)             # doctest: +SKIP
>>> view.show()                                  # a window; in Jupyter: view.show(jupyter_backend="server")
>>> plot.screenshot("lobe.png", "silk.exr", channel="specular", log=True)   # doctest: +SKIP

Angles are in **degrees** here, as on the sliders and the command line (the table and the models
take radians). Every pyvista and matplotlib import of fibertab happens in this module, inside the
functions that need them, so that ``import fibertab`` (and this module) stays light.
"""

from __future__ import annotations

import abc
import math
import os
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import FibertabError, ParameterError
from fibertab.frame import direction
from fibertab.models import get_model
from fibertab.models.base import SQRT3, Params, check_height

if TYPE_CHECKING:  # pragma: no cover
    from fibertab.loaders.table import Table

__all__ = [
    "CHANNELS", "PlotError", "LobeSettings", "LobeSource", "TableSource", "ModelSource", "LobeView",
    "make_sources", "lobe_view", "plot", "screenshot", "polar_slices", "PolarSlices", "lobe_values", "lobe_points",
    "fibre_profile", "view_grid",
]

#: what a lobe can show: one stored channel, or k_d·diffuse + k_s·specular
CHANNELS = ("diffuse", "specular", "sum")
#: the sliders' range for θ_L and φ_L, in degrees: the light stays above the horizon
LIGHT_LIMIT = 89.0
#: the outermost view direction of the lobe grid and the slices, in degrees
VIEW_EDGE = 89.5

Array = NDArray[np.float64]


class PlotError(FibertabError, RuntimeError):
    """A plot that cannot be made here: pyvista or matplotlib missing, or no display for a window."""


# --- what is plotted: settings, values ------------------------------------------------------------

@dataclass(frozen=True)
class LobeSettings:
    """One lobe: the light (θ_L, φ_L in degrees), the height H, the channel and the scale.

    ``H = None`` means the source's own choice: the fixed H of a 4-D table, else 0 (flat).
    ``weights`` are (k_d, k_s) of the ``"sum"`` channel; ``log`` shows log10(1 + x).
    """

    theta_l: float = 30.0
    phi_l: float = 0.0
    H: float | None = None
    channel: str = "sum"
    weights: tuple[float, float] = (1.0, 1.0)
    log: bool = False

    def __post_init__(self) -> None:
        for name in ("theta_l", "phi_l"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and abs(v) < 90.0):
                symbol = "θ_L" if name == "theta_l" else "φ_L"
                raise ParameterError(f"{symbol} ({name}) must lie in (−90°, 90°), the light above the surface; "
                                     f"got {v:g}°")
            object.__setattr__(self, name, v)
        if self.H is not None:
            object.__setattr__(self, "H", check_height(self.H))
        if self.channel not in CHANNELS:
            raise ParameterError(f"unknown channel {self.channel!r}; choose one of: {', '.join(CHANNELS)}")
        try:
            kd, ks = (float(w) for w in self.weights)
        except (TypeError, ValueError):
            raise ParameterError(f"weights are two numbers (k_d, k_s); got {self.weights!r}") from None
        if not all(math.isfinite(w) and w >= 0.0 for w in (kd, ks)) or kd + ks == 0.0:
            raise ParameterError(f"the weights k_d, k_s must be finite, ≥ 0 and not both 0; got {kd}, {ks}")
        object.__setattr__(self, "weights", (kd, ks))
        object.__setattr__(self, "log", bool(self.log))


def combine(diffuse: ArrayLike, specular: ArrayLike, channel: str, weights: tuple[float, float]) -> Array:
    """The plotted quantity before scaling: one channel, or k_d·diffuse + k_s·specular."""
    if channel == "diffuse":
        return np.asarray(diffuse, dtype=np.float64)
    if channel == "specular":
        return np.asarray(specular, dtype=np.float64)
    return weights[0] * np.asarray(diffuse, dtype=np.float64) + weights[1] * np.asarray(specular, dtype=np.float64)


def transform(v: ArrayLike, log: bool) -> Array:
    """The value shown: v itself or log10(1 + v), as BRDF Explorer does. Negative values show as 0."""
    v = np.maximum(np.asarray(v, dtype=np.float64), 0.0)
    return np.log10(1.0 + v) if log else v


def channel_title(settings: LobeSettings, lines: bool = False) -> str:
    """What the lobe shows, e.g. ``log₁₀(1 + specular)``; ``lines`` breaks it for a colour bar."""
    if settings.channel == "sum":
        kd, ks = settings.weights
        name = f"{kd:g}·diffuse +{chr(10) if lines else ' '}{ks:g}·specular"
    else:
        name = settings.channel
    if not settings.log:
        return name
    return f"log₁₀(1 + x),\nx = {name}" if lines else f"log₁₀(1 + {name})"


class LobeSource(abc.ABC):
    """Diffuse and specular values at fibre-frame angles (radians): a table or a model."""

    #: shown in titles and legends
    label: str
    #: the model whose fibres the scene draws, and its parameters
    model: str
    params: Params
    quantity: str
    #: the range of the height slider, or None when H is no input of this source
    height_range: tuple[float, float] | None = None
    #: the only H of a 4-D table of a model with a height
    fixed_height: float | None = None

    @abc.abstractmethod
    def values(self, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_e: ArrayLike,
               H: float) -> tuple[Array, Array]:
        """(diffuse, specular) at the angles (broadcast together) and the height H."""

    @abc.abstractmethod
    def peak(self, channel: str, weights: tuple[float, float]) -> float:
        """The largest value of the channel over the source's domain (sets the lobes' scale)."""


class TableSource(LobeSource):
    """A table's channels, interpolated multilinearly as :meth:`Table.eval_angles` does."""

    def __init__(self, table: "Table") -> None:
        self.table = table
        m = get_model(table.model)
        self.model = m.name
        self.params = m.params_type.from_mapping(table.parameters, m.name)
        self.quantity = table.quantity
        self.fixed_height = table.fixed_height
        if table.has_height:
            h = table.axis("H").samples
            self.height_range = (float(h[0]), float(h[-1]))
        self.label = f"table {table.path.name}" if table.path is not None else f"table of {m.name}"
        self._peaks: dict[tuple[str, tuple[float, float]], float] = {}

    def values(self, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_e: ArrayLike,
               H: float) -> tuple[Array, Array]:
        out = self.table.eval_angles(theta_l, phi_l, theta_v, phi_e, H if self.table.has_height else None)
        return out[..., 0], out[..., 1]

    def peak(self, channel: str, weights: tuple[float, float]) -> float:
        key = (channel, weights)
        if key not in self._peaks:
            data = self.table.data
            self._peaks[key] = float(np.max(combine(data[..., 0], data[..., 1], channel, weights)))
        return self._peaks[key]


class ModelSource(LobeSource):
    """A model evaluated directly with its float64 NumPy reference (MODEL.md, executable)."""

    #: cell-centred samples per angle for the peak estimate (symmetric, so θ_V = −θ_L occurs)
    PEAK_SAMPLES = 7
    PEAK_HEIGHTS = (0.0, 0.9, 1.4)

    def __init__(self, model: str, params: Params | Mapping[str, Any] | None = None,
                 quantity: str = "intensity", fixed_height: float | None = None) -> None:
        m = get_model(model)
        self._model = m
        self.model = m.name
        if params is None:
            params = m.params_type()
        elif not isinstance(params, Params):
            params = m.params_type.from_mapping(params, m.name)
        if not isinstance(params, m.params_type):
            raise ParameterError(f"{m.name} takes {m.params_type.__name__}, got {type(params).__name__}")
        self.params = params
        if quantity not in ("intensity", "brdf"):
            raise ParameterError(f"unknown quantity {quantity!r}; choose 'intensity' or 'brdf'")
        self.quantity = quantity
        if m.has_height:
            if fixed_height is None:
                self.height_range = (0.0, SQRT3)
            else:
                self.fixed_height = check_height(fixed_height)
        elif fixed_height is not None:
            raise ParameterError(f"model {m.name} has no topology height H to fix")
        self.label = f"model {m.name}"
        self._samples: tuple[Array, Array] | None = None

    def values(self, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_e: ArrayLike,
               H: float) -> tuple[Array, Array]:
        return self._model.evaluate(theta_l, phi_l, theta_v, phi_e, H, params=self.params, quantity=self.quantity)

    def peak(self, channel: str, weights: tuple[float, float]) -> float:
        if self._samples is None:
            k = self.PEAK_SAMPLES
            a = -0.5 * math.pi + (np.arange(k) + 0.5) * (math.pi / k)
            if self.fixed_height is not None:
                heights: tuple[float, ...] = (self.fixed_height,)
            elif self.height_range is not None:
                heights = self.PEAK_HEIGHTS
            else:
                heights = (0.0,)
            grids = np.meshgrid(a, a, a, a, np.asarray(heights), indexing="ij")
            self._samples = self.values(*grids)
        return float(np.max(combine(*self._samples, channel, weights)))


def make_sources(table: "str | os.PathLike[str] | Table | None" = None, *, model: str | None = None,
                 params: Params | Mapping[str, Any] | None = None, quantity: str | None = None,
                 overlay: bool = True) -> tuple[LobeSource, LobeSource | None]:
    """The plotted source and the overlaid one from what a user names.

    * a table alone: the table, with its own model (and parameters, and quantity) overlaid;
    * a table and ``model``: the table, with that model (``params``) overlaid;
    * ``model`` alone: the model, nothing overlaid.

    ``params`` given without ``model`` change the table's model's parameters for the overlay.
    """
    from fibertab.loaders.table import Table, load

    if table is None:
        if model is None:
            raise ParameterError("give a table or a model to plot")
        return ModelSource(model, params, quantity or "intensity"), None
    tab = table if isinstance(table, Table) else load(table)
    main = TableSource(tab)
    if quantity is not None and quantity != main.quantity:
        raise ParameterError(f"the table stores the {main.quantity}; the overlay must show the same "
                             f"quantity, not {quantity!r}")
    if not overlay:
        if model is not None or params:
            raise ParameterError("a model and its parameters name the overlay; without an overlay they have no use")
        return main, None
    name = model if model is not None else main.model
    m = get_model(name)
    if model is None:  # the table's own model, its parameters changed by any given
        values = main.params.as_dict()
        values.update(params.as_dict() if isinstance(params, Params) else dict(params or {}))
        params = values
    fixed = main.fixed_height if m.has_height else None
    return main, ModelSource(m.name, params, main.quantity, fixed_height=fixed)


def takes_height(*sources: LobeSource | None) -> bool:
    """Whether H is an input of any of the sources (a 5-D table, a fixed-H table, hast2006)."""
    return any(s is not None and (s.height_range is not None or s.fixed_height is not None) for s in sources)


def resolve_height(settings: LobeSettings, *sources: LobeSource | None) -> float:
    """The H at which the sources are evaluated (MODEL.md §5: H ∈ [0, √3])."""
    first = next(s for s in sources if s is not None)
    fixed = first.fixed_height
    ranged = next((s.height_range for s in sources if s is not None and s.height_range), None)
    if settings.H is None:
        return fixed if fixed is not None else (ranged[0] if ranged else 0.0)
    if fixed is not None:
        if not math.isclose(settings.H, fixed, abs_tol=1e-9):
            raise ParameterError(f"this {first.label} holds H = {fixed:g} only; got H = {settings.H:g}")
        return fixed
    if ranged is None:
        raise ParameterError(f"{first.label} ({first.model}) has no topology height H")
    lo, hi = ranged
    if not lo - 1e-12 <= settings.H <= hi + 1e-12:
        raise ParameterError(f"H must lie in [{lo:g}, {hi:g}] for {first.label}; got {settings.H:g}")
    return settings.H


# --- geometry of the scene (NumPy only) ------------------------------------------------------------

def view_grid(n_theta: int, n_phi: int | None = None, edge: float = VIEW_EDGE) -> tuple[Array, Array]:
    """View angles (θ_V, φ_E) in radians on a closed grid of nodes of [−edge°, edge°]², indexed "ij"."""
    n_phi = n_theta if n_phi is None else n_phi
    if min(n_theta, n_phi) < 3:
        raise ParameterError(f"a lobe needs at least 3 view directions per axis; got {n_theta} x {n_phi}")
    e = math.radians(edge)
    return np.meshgrid(np.linspace(-e, e, n_theta), np.linspace(-e, e, n_phi), indexing="ij")


def lobe_values(source: LobeSource, settings: LobeSettings, theta_v: ArrayLike, phi_e: ArrayLike,
                H: float) -> Array:
    """The shown value (channel, weights, log) of ``source`` at the view angles (radians)."""
    d, s = source.values(math.radians(settings.theta_l), math.radians(settings.phi_l), theta_v, phi_e, H)
    return transform(combine(d, s, settings.channel, settings.weights), settings.log)


def lobe_points(theta_v: ArrayLike, phi_e: ArrayLike, radius: ArrayLike) -> Array:
    """Points r·V of the lobe in scene coordinates (x, y, z) = (T, B, N), shape ``(..., 3)``."""
    return np.asarray(radius, dtype=np.float64)[..., None] * direction(theta_v, phi_e)


def fibre_profile(model: str, params: Params, H: float) -> tuple[Array, float | None]:
    """One period of the fibres' cross-section: centres (y, z) in fibre radii, and the floor's z.

    hast2006: the alternating low/high zig-zag of MODEL.md §5.2 (a = 2 cos β, H = 2 sin β);
    poulin1990: fibres spaced d with their axes h above a floor (§4.1); banks1994: an adjacent
    flat layer. :func:`fibre_centres` repeats the period across the patch.
    """
    if model == "hast2006":
        a = math.sqrt(max(4.0 - H * H, 0.0))
        return np.array([[0.0, 0.0], [a, H]]), None
    if model == "poulin1990":
        return np.array([[0.0, float(getattr(params, "h"))]]), 0.0
    return np.array([[0.0, 0.0]]), None


def fibre_centres(model: str, params: Params, H: float, half_width: float) -> tuple[Array, float | None]:
    """Fibre centres (y, z), in fibre radii, covering |y| ≤ half_width, and the floor's z (or None)."""
    centres, floor = fibre_profile(model, params, H)
    if model == "hast2006":
        period = 2.0 * centres[1, 0]
    elif model == "poulin1990":
        period = float(getattr(params, "d"))
    else:
        period = 2.0
    period = max(period, 1e-6)
    k = int(math.ceil(half_width / period)) + 1
    shifts = np.arange(-k, k + 1) * period
    tiled = (centres[None, :, :] + np.stack([shifts, np.zeros_like(shifts)], axis=-1)[:, None, :]).reshape(-1, 2)
    keep = np.abs(tiled[:, 0]) <= half_width
    return tiled[keep], floor


def patch_top(model: str, params: Params) -> float:
    """The z (fibre radii) of the highest point the model's fibres reach, at any H: the patch's fixed top."""
    if model == "hast2006":
        return SQRT3 + 1.0
    return float(np.max(fibre_profile(model, params, 0.0)[0][:, 1])) + 1.0


def _quads(n0: int, n1: int) -> NDArray[np.int64]:
    """The faces of a (n0 × n1) grid of points in Fortran order, as a VTK cell array of quads."""
    i, j = np.meshgrid(np.arange(n0 - 1), np.arange(n1 - 1), indexing="ij")
    p = (i + n0 * j).ravel()
    quads = np.stack([np.full_like(p, 4), p, p + 1, p + 1 + n0, p + n0], axis=1)
    return quads.ravel()


def _normals(points: Array) -> Array:
    """Unit normals of a parametric surface ``points[i, j, :]`` (zero where it degenerates)."""
    n = np.cross(np.gradient(points, axis=0), np.gradient(points, axis=1))
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.where(norm > 1e-12, n / np.where(norm > 1e-12, norm, 1.0), 0.0)


def _flat(a: Array) -> Array:
    """Grid arrays ``[i, j, ...]`` as point arrays in VTK's order (i fastest)."""
    a = np.asarray(a)
    return a.reshape((-1,) + a.shape[2:], order="F")


# --- the pyvista scene -----------------------------------------------------------------------------

def _require() -> Any:
    try:
        import matplotlib  # noqa: F401
        import pyvista as pv
    except ImportError as exc:
        raise PlotError(f"lobe plots need pyvista and matplotlib ({exc.name} is missing): "
                        "pip install 'fibertab[plot]'") from None
    return pv


def _prefer_egl() -> None:
    """Off-screen on Linux with no X display: ask VTK for its EGL window straight away.

    VTK's wheels try X first and, with no display, print a "bad X server connection" warning
    before falling back to EGL; an explicit choice already made (the variable set) is kept.
    """
    if not sys.platform.startswith("linux") or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    import vtkmodules.vtkRenderingOpenGL2 as gl

    if hasattr(gl, "vtkEGLRenderWindow"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def _font_file() -> str | None:
    """A TrueType font with Greek letters (matplotlib's DejaVu Sans): VTK's own fonts have none."""
    import matplotlib

    path = os.path.join(matplotlib.get_data_path(), "fonts", "ttf", "DejaVuSans.ttf")
    return path if os.path.exists(path) else None


def _use_font(prop: Any, font: str | None) -> None:
    if font is not None:
        from vtkmodules.vtkCommonCore import VTK_FONT_FILE

        prop.SetFontFamily(VTK_FONT_FILE)
        prop.SetFontFile(font)


COLOURS = {
    "T": "#d95f02", "B": "#1b9e77", "N": "#386cb0", "L": "#e6ab02", "cone": "#7570b3",
    "fibre": "#d9c7a7", "floor": "#9e9e9e", "overlay": "black",
}

#: pixels between the colour bar's title and its top (the top label reaches half its height above it)
COLOUR_BAR_TITLE_GAP = 14
#: the fibres' radius in scene units, where a value equal to the scale reaches 1
FIBRE_RADIUS = 0.05
PATCH_HALF = 1.15


class LobeView:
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

    # text, widgets and slices ------------------------------------------------------------------------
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


# --- polar slices (matplotlib) ---------------------------------------------------------------------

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
    from fibertab.figures.render import write_png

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
