"""What a lobe plot shows: the settings, the sources (a table or a model) and their values.

NumPy only; the scene (:mod:`fibertab.figures.lobes.scene`) and the slices
(:mod:`fibertab.figures.lobes.slices`) draw what this module computes.
"""

from __future__ import annotations

import abc
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import FibertabError, ParameterError
from fibertab.models import get_model
from fibertab.models.base import SQRT3, Params, check_height

if TYPE_CHECKING:  # pragma: no cover
    from fibertab.loaders.table import Table, TableBase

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

    def __init__(self, table: "TableBase") -> None:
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
            # a dense table's cells; a factored one's values on its dense sampling grid
            data = self.table.data if self.table.kind == "dense" else self.table.sampling_table().data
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
    from fibertab.loaders.table import TableBase, load

    if table is None:
        if model is None:
            raise ParameterError("give a table or a model to plot")
        return ModelSource(model, params, quantity or "intensity"), None
    tab = table if isinstance(table, TableBase) else load(table)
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
    return _checked_height(settings.H, first.label, first.model, fixed, ranged)


def _checked_height(H: float, label: str, model: str, fixed: float | None,
                    ranged: tuple[float, float] | None) -> float:
    if fixed is not None:
        if not math.isclose(H, fixed, abs_tol=1e-9):
            raise ParameterError(f"this {label} holds H = {fixed:g} only; got H = {H:g}")
        return fixed
    if ranged is None:
        raise ParameterError(f"{label} ({model}) has no topology height H")
    lo, hi = ranged
    if not lo - 1e-12 <= H <= hi + 1e-12:
        raise ParameterError(f"H must lie in [{lo:g}, {hi:g}] for {label}; got {H:g}")
    return H


def check_table_height(doc: dict[str, Any], path: Any, H: float) -> float:
    """:func:`resolve_height` for a table shown with its own model, from its checked header alone
    (``exrio.read_header``): a height the table cannot show is refused before its pixels are read."""
    axes = doc["_axes"]
    ranged = (float(axes[-1].samples[0]), float(axes[-1].samples[-1])) if axes[-1].name == "H" else None
    fixed = doc.get("fixed", {}).get("H")
    label = f"table {Path(path).name}"
    return _checked_height(H, label, str(doc["model"]["name"]), None if fixed is None else float(fixed), ranged)


def lobe_values(source: LobeSource, settings: LobeSettings, theta_v: ArrayLike, phi_e: ArrayLike,
                H: float) -> Array:
    """The shown value (channel, weights, log) of ``source`` at the view angles (radians)."""
    d, s = source.values(math.radians(settings.theta_l), math.radians(settings.phi_l), theta_v, phi_e, H)
    return transform(combine(d, s, settings.channel, settings.weights), settings.log)

