"""What to tabulate: :class:`TableSpec` and :func:`make_spec` (the axes, quantity and precision
of a table), its defaults, the mirror symmetries a spec allows, and :class:`Tabulated`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from fibertab.axes import (ANGLE_AXES, HEIGHT_AXIS, THETA_INSET, Axis, angle_axis, chebyshev_axis, height_axis, inset_axis, R_AXIS, sqrt_axis)
from fibertab.errors import ParameterError
from fibertab.models import get_model
from fibertab.models.base import Model, Params, check_height

QUANTITIES = ("intensity", "brdf")
PRECISIONS = {"float": np.float32, "half": np.float16}

#: the default axes (the adapted sampling): with the default hast2006 export these keep the
#: interpolation's RMS error, over uniform random points of the whole domain, at ≈ 0.18% of the
#: peak for the diffuse and ≈ 0.8% for the specular (`fibertab validate`); 35.6 M cells
DEFAULT_THETA_L = 24
DEFAULT_PHI_L = 56
DEFAULT_THETA_V = 18
DEFAULT_PHI_E = 64
#: the θ and φ counts of both directions for reciprocal (spec_cos) models
DEFAULT_RECIPROCAL_THETA = 22
DEFAULT_RECIPROCAL_PHI = 60
DEFAULT_HEIGHTS = 23
#: "adapted": θ axes equally spaced up to 0.001 rad short of the poles (cell centres for BRDF
#: tables, whose values grow like 1/cos θ_L there), φ axes at Chebyshev points, dense towards
#: the horizon; "uniform": every angle axis at cell centres. H is sampled at equal nodes either way
SCHEMES = ("adapted", "uniform")
DEFAULT_SAMPLING = "adapted"

Progress = Callable[[int], None]


@dataclass(frozen=True)
class TableSpec:
    """What to tabulate: a model with its parameters, the axes, the quantity and precision."""

    model: str
    params: Params
    axes: tuple[Axis, ...]  # θ_L, φ_L, θ_V, φ_E, then H for 5-D tables
    quantity: str = "intensity"
    precision: str = "float"
    #: the fixed H of a 4-D hast2006 table
    fixed_height: float | None = None
    channels: tuple[str, ...] = field(default=("diffuse", "specular"))

    def __post_init__(self) -> None:
        model = get_model(self.model)
        if not isinstance(self.params, model.params_type):
            raise ParameterError(f"{self.model} takes {model.params_type.__name__} parameters")
        if self.quantity not in QUANTITIES:
            raise ParameterError(f"unknown quantity {self.quantity!r}; choose one of: {', '.join(QUANTITIES)}")
        if self.precision not in PRECISIONS:
            raise ParameterError(f"unknown precision {self.precision!r}; choose one of: {', '.join(PRECISIONS)}")
        names = tuple(a.name for a in self.axes)
        expected = ANGLE_AXES + ((HEIGHT_AXIS,) if model.has_height and self.fixed_height is None else ())
        if names != expected:
            raise ParameterError(f"a {self.model} table has the axes {expected}; got {names}")
        if self.fixed_height is not None:
            if not model.has_height:
                raise ParameterError(f"model {self.model} has no topology height H to fix")
            object.__setattr__(self, "fixed_height", check_height(self.fixed_height))

    @property
    def model_obj(self) -> Model:
        return get_model(self.model)

    def axis(self, name: str) -> Axis:
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)

    @property
    def has_height_axis(self) -> bool:
        return any(a.name == HEIGHT_AXIS for a in self.axes)

    @property
    def heights(self) -> NDArray[np.float64]:
        """The H of each height slice (one slice for 4-D tables)."""
        if self.has_height_axis:
            return self.axis(HEIGHT_AXIS).samples
        return np.array([self.fixed_height if self.fixed_height is not None else 0.0])

    @property
    def storage_shape(self) -> tuple[int, int, int, int, int]:
        """(n_H, n_θL, n_θV, n_φL, n_φE): the cells in the order they are stored."""
        return (self.heights.size, self.axis("theta_l").count, self.axis("theta_v").count,
                self.axis("phi_l").count, self.axis("phi_e").count)

    @property
    def cells(self) -> int:
        return math.prod(self.storage_shape)

    @property
    def image_shape(self) -> tuple[int, int]:
        """(height, width) of the EXR image: rows (H, θ_L, θ_V), columns (φ_L, φ_E)."""
        nh, ntl, ntv, npl, npe = self.storage_shape
        return nh * ntl * ntv, npl * npe

    @property
    def folded(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes if a.folded)

    @property
    def dtype(self) -> type:
        return PRECISIONS[self.precision]


def make_spec(
    model: str = "hast2006", params: Params | dict | None = None, *,
    theta_l: int | None = None, phi_l: int | None = None,
    theta_v: int | None = None, phi_e: int | None = None,
    heights: int | None = None, height: float | None = None,
    quantity: str = "intensity", precision: str = "float", fold: bool = False,
    sampling: str = DEFAULT_SAMPLING, factored: bool = False, r_samples: int | None = None,
) -> TableSpec:
    """A :class:`TableSpec`; resolutions left out take the ``DEFAULT_*`` values.

    ``factored`` asks for a factored table instead (docs/FORMAT.md §13): a
    :class:`~fibertab.tabulate.factored.FactoredSpec` over (φ_L, φ_E[, H], r), with ``r_samples``
    samples of r; it has no θ axes, folds nothing and places its φ samples at Chebyshev points.

    ``sampling`` places the angle samples (see :data:`SCHEMES` and :mod:`fibertab.axes`); H
    gets ``heights`` equal nodes of [0, √3]. ``height`` fixes H (a 4-D table); ``fold`` stores
    only θ_L ≥ 0 and φ_L ≥ 0 (MODEL.md §8.1), which needs even θ_L and φ_L resolutions.
    """
    if factored:
        for name, value in (("theta_l", theta_l), ("theta_v", theta_v)):
            if value is not None:
                raise ParameterError(f"a factored table has no {name} axis (θ enters analytically); drop {name}")
        if fold:
            raise ParameterError("a factored table folds nothing (it is small already); drop fold")
        if sampling != DEFAULT_SAMPLING:
            raise ParameterError("a factored table places its φ samples at Chebyshev points; drop sampling")
        return make_factored_spec(model, params, phi_l=phi_l, phi_e=phi_e, heights=heights, height=height,
                                  r_samples=r_samples, quantity=quantity, precision=precision)  # type: ignore[return-value]
    if r_samples is not None:
        raise ParameterError("r_samples applies to factored tables only (factored=True)")
    m = get_model(model)
    if params is None:
        params = m.params_type()
    elif isinstance(params, dict):
        params = m.params_type.from_mapping(params, model)
    if sampling not in SCHEMES:
        raise ParameterError(f"unknown sampling {sampling!r}; choose one of: {', '.join(SCHEMES)}")
    # a reciprocal model (spec_cos) gets the same default axes for L and V, so that the table
    # keeps f(L, V) = f(V, L) between its samples too
    reciprocal = bool(getattr(params, "spec_cos", False))
    n_tl = (DEFAULT_RECIPROCAL_THETA if reciprocal else DEFAULT_THETA_L) if theta_l is None else theta_l
    n_pl = (DEFAULT_RECIPROCAL_PHI if reciprocal else DEFAULT_PHI_L) if phi_l is None else phi_l
    n_tv = (DEFAULT_RECIPROCAL_THETA if reciprocal else DEFAULT_THETA_V) if theta_v is None else theta_v
    n_pe = (DEFAULT_RECIPROCAL_PHI if reciprocal else DEFAULT_PHI_E) if phi_e is None else phi_e

    def theta(name: str, n: int, folded: bool = False) -> Axis:
        if sampling == "uniform" or quantity == "brdf":
            return angle_axis(name, n, folded)
        return inset_axis(name, n, THETA_INSET, folded)

    phi = angle_axis if sampling == "uniform" else chebyshev_axis
    axes = [theta("theta_l", n_tl, folded=fold), phi("phi_l", n_pl, folded=fold),
            theta("theta_v", n_tv), phi("phi_e", n_pe)]
    if m.has_height and height is None:
        axes.append(height_axis(DEFAULT_HEIGHTS if heights is None else heights))
    return TableSpec(model, params, tuple(axes), quantity, precision, height)


# --- factored tables (docs/FORMAT.md §13; host side: fibertab.tabulate.factored) -----------------

#: the default resolutions of a factored table: 56 × 64 Chebyshev points of φ_L × φ_E, 30 heights,
#: 14 samples of r (and D): 6.5 MB of float32. Chosen by bench/bench_factored.py-style runs on three
#: sets of 20 000 uniform random points: RMS ≤ 0.14 % of the peak in both channels, max ≤ 4.4 %,
#: and a fourth to a fifth of the dense default's tabulation time (its setup per (H, φ_L, φ_E) is
#: ft_tab.h's, and there are 1.3x as many triples as the dense default has). The diffuse wants heights (23 → 30
#: takes its RMS from 0.16 % to 0.13 %) and φ samples for its grazing retro-reflection kink, the
#: specular φ_E samples at grazing view (56 of them err by 7 % there), and little beyond 14 r samples
FACTORED_PHI_L = 56
FACTORED_PHI_E = 64
FACTORED_HEIGHTS = 30
FACTORED_R = 14
#: the specular below this fraction of its peak is dropped beyond r_max (see the module's docstring)
R_EPSILON = 1e-6
#: r_max for exponents so small that 1 + ε^(−1/n) is huge
R_CAP = 1e4
#: κ = this · n in Ĝ = G·√(1 + κ r)
KAPPA_PER_EXPONENT = 0.25
#: what a factored table's D and G planes are called in the file's layout (docs/FORMAT.md §13)
PLANE_D = "D"


def r_max(exponent: float) -> float:
    """The largest r sample: 1 + ε^(−1/n), at most :data:`R_CAP` (and 2, the specular cone's
    largest r, at least)."""
    if exponent <= 0.0:
        return R_CAP
    return float(min(R_CAP, max(2.0, 1.0 + R_EPSILON ** (-1.0 / exponent))))


def refuse_unfactored(model: Model, params: Params) -> None:
    """One line saying why a model's table does not factor (the Blinn lobe), or nothing."""
    if getattr(params, "lobe", "phong") == "blinn":
        raise ParameterError("a Blinn lobe does not factor: its peak φ_h moves with θ_L and θ_V "
                             "(MODEL.md §8.5); export a dense table (drop --factored) or use lobe=phong")


@dataclass(frozen=True)
class FactoredSpec:
    """What to tabulate for a factored table: a model with its parameters, the axes
    (φ_L, φ_E[, H], r), the quantity and precision, and the factors' constants."""

    model: str
    params: Params
    axes: tuple[Axis, ...]
    quantity: str = "intensity"
    precision: str = "float"
    fixed_height: float | None = None
    kappa: float = 0.0
    kind: str = field(default="factored", init=False)

    def __post_init__(self) -> None:
        model = get_model(self.model)
        if not isinstance(self.params, model.params_type):
            raise ParameterError(f"{self.model} takes {model.params_type.__name__} parameters")
        refuse_unfactored(model, self.params)
        if self.quantity not in QUANTITIES:
            raise ParameterError(f"unknown quantity {self.quantity!r}; choose one of: {', '.join(QUANTITIES)}")
        if self.precision not in PRECISIONS:
            raise ParameterError(f"unknown precision {self.precision!r}; choose one of: {', '.join(PRECISIONS)}")
        names = tuple(a.name for a in self.axes)
        expected = ("phi_l", "phi_e") + ((HEIGHT_AXIS,) if model.has_height and self.fixed_height is None
                                         else ()) + (R_AXIS,)
        if names != expected:
            raise ParameterError(f"a factored {self.model} table has the axes {expected}; got {names}")
        if self.fixed_height is not None:
            if not model.has_height:
                raise ParameterError(f"model {self.model} has no topology height H to fix")
            object.__setattr__(self, "fixed_height", check_height(self.fixed_height))

    @property
    def model_obj(self) -> Model:
        return get_model(self.model)

    def axis(self, name: str) -> Axis:
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)

    @property
    def has_height_axis(self) -> bool:
        return any(a.name == HEIGHT_AXIS for a in self.axes)

    @property
    def heights(self) -> NDArray[np.float64]:
        if self.has_height_axis:
            return self.axis(HEIGHT_AXIS).samples
        return np.array([self.fixed_height if self.fixed_height is not None else 0.0])

    @property
    def exponent(self) -> float:
        return float(getattr(self.params, "exponent"))

    @property
    def powers(self) -> tuple[float, float]:
        """(a, b): the powers of cos θ_L of the diffuse and specular factors."""
        return self.model_obj.factor_powers(self.params)

    @property
    def storage_shape(self) -> tuple[int, int, int, int]:
        """(n_H, n_φL, n_planes, n_φE) in the order the values are stored; plane 0 is D,
        plane 1 + j is Ĝ at r_j."""
        return (self.heights.size, self.axis("phi_l").count, 1 + self.axis(R_AXIS).count,
                self.axis("phi_e").count)

    @property
    def cells(self) -> int:
        return math.prod(self.storage_shape)

    @property
    def image_shape(self) -> tuple[int, int]:
        """(height, width) of the EXR image: rows (H, φ_L), columns (plane, φ_E)."""
        nh, npl, npn, npe = self.storage_shape
        return nh * npl, npn * npe

    @property
    def nbytes(self) -> int:
        return self.cells * np.dtype(self.dtype).itemsize

    @property
    def dtype(self) -> type:
        return PRECISIONS[self.precision]

    @property
    def folded(self) -> tuple[str, ...]:
        return ()


def make_factored_spec(
    model: str = "hast2006", params: Params | dict | None = None, *,
    phi_l: int | None = None, phi_e: int | None = None, heights: int | None = None,
    height: float | None = None, r_samples: int | None = None,
    quantity: str = "intensity", precision: str = "float",
) -> FactoredSpec:
    """A :class:`FactoredSpec`; resolutions left out take the ``FACTORED_*`` values.

    banks1994 tables hold constant factors (D = G = 1, its formulas are closed) on the smallest
    grid, 2 samples per axis, whatever the resolutions asked for.
    """
    m = get_model(model)
    if params is None:
        params = m.params_type()
    elif isinstance(params, dict):
        params = m.params_type.from_mapping(params, model)
    refuse_unfactored(m, params)
    n = float(getattr(params, "exponent"))
    if m.tile_segments == (0, 0):  # closed form: nothing varies
        phi_l = phi_e = r_samples = 2
        heights = None
        kappa = 0.0
    else:
        kappa = KAPPA_PER_EXPONENT * n
    axes = [chebyshev_axis("phi_l", FACTORED_PHI_L if phi_l is None else phi_l),
            chebyshev_axis("phi_e", FACTORED_PHI_E if phi_e is None else phi_e)]
    if m.has_height and height is None:
        axes.append(height_axis(FACTORED_HEIGHTS if heights is None else heights))
    axes.append(sqrt_axis(R_AXIS, FACTORED_R if r_samples is None else r_samples, r_max(n)))
    return FactoredSpec(model, params, tuple(axes), quantity, precision, height, kappa)


@dataclass
class Tabulated:
    """The two channels of a tabulated spec, each an image in storage order (rows × columns)."""

    spec: TableSpec
    channels: dict[str, NDArray]
    device: str


def can_mirror(spec: TableSpec) -> bool:
    """Whether the mirror symmetries of MODEL.md §8.1 let the kernel compute only θ_L > 0, φ_L > 0."""
    if spec.folded:
        return False  # a folded table stores just that quarter already
    names = ("theta_l", "phi_l", "theta_v", "phi_e")
    return (spec.axis("theta_l").count % 2 == 0 and spec.axis("phi_l").count % 2 == 0
            and all(spec.axis(n).symmetric for n in names))


def quarter_spec(spec: TableSpec) -> TableSpec:
    """The fundamental domain θ_L > 0, φ_L > 0 of a mirrorable spec, as a folded spec."""
    axes = list(spec.axes)
    for k, a in enumerate(axes):
        if a.name in ("theta_l", "phi_l"):
            axes[k] = Axis(a.name, a.samples[a.count // 2:], a.sampling, a.domain, True)
    return TableSpec(spec.model, spec.params, tuple(axes), spec.quantity, spec.precision,
                     spec.fixed_height, spec.channels)


def storage_grid(spec: TableSpec) -> tuple[NDArray[np.float64], ...]:
    """(θ_L, φ_L, θ_V, φ_E, H) of every cell, each shaped like the storage array."""
    h = spec.heights
    tl, tv = spec.axis("theta_l").samples, spec.axis("theta_v").samples
    pl, pe = spec.axis("phi_l").samples, spec.axis("phi_e").samples
    H, TL, TV, PL, PE = np.meshgrid(h, tl, tv, pl, pe, indexing="ij")
    return TL, PL, TV, PE, H
