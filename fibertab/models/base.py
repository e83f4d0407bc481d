"""What every fibre model provides: parameters, a float64 reference and its kernel's arguments."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import ParameterError
from fibertab.models._ft import LOBES, Dirs

Array = NDArray[np.float64]

SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True)
class Params:
    """Base of the models' frozen parameter records; subclasses validate in ``__post_init__``."""

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], model: str) -> "Params":
        unknown = sorted(set(values) - set(cls.names()))
        if unknown:
            raise ParameterError(
                f"unknown parameter {', '.join(map(repr, unknown))} for model {model!r}; "
                f"its parameters are: {', '.join(cls.names())}")
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def check_exponent(n: float) -> float:
    n = float(n)
    if not math.isfinite(n) or n < 0.0:
        raise ParameterError(f"the specular exponent must be a finite number ≥ 0; got {n}")
    if n > 1e5:
        raise ParameterError(f"the specular exponent must be at most 1e5; got {n}")
    return n


def check_lobe(lobe: str) -> str:
    if lobe not in LOBES:
        raise ParameterError(f"unknown lobe {lobe!r}; choose one of: {', '.join(LOBES)}")
    return lobe


def check_height(H: float) -> float:
    H = float(H)
    if not (0.0 <= H <= SQRT3 + 1e-12):
        raise ParameterError(f"the topology height H must lie in [0, √3] = [0, {SQRT3:.6f}]; got {H}")
    return min(H, SQRT3)


@dataclass(frozen=True)
class IntegratingParams(Params):
    """Options every integrating model (poulin1990, hast2006) takes (MODEL.md §3.5)."""

    exponent: float = 20.0
    lobe: str = "phong"
    spec_cos: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "exponent", check_exponent(self.exponent))
        object.__setattr__(self, "lobe", check_lobe(self.lobe))
        if not isinstance(self.spec_cos, (bool, np.bool_)):
            raise ParameterError(f"spec_cos must be true or false; got {self.spec_cos!r}")
        object.__setattr__(self, "spec_cos", bool(self.spec_cos))


class Model:
    """A fibre shading model: one module ``fibertab/models/<name>.py``, one ``kernels/<name>.cl``."""

    name: ClassVar[str]
    title: ClassVar[str]
    citation: ClassVar[str]
    params_type: ClassVar[type[Params]]
    #: whether the model has the topology height H as an input (5-D tables)
    has_height: ClassVar[bool] = False
    #: what each parameter means, for help texts
    parameter_help: ClassVar[dict[str, str]] = {}
    #: (arcs, floor segments) of one period of the profile, which the model's .cl file
    #: enumerates (ft_tile_arc, ft_tile_floor) and the kernels get as FT_N_ARCS, FT_N_FLOORS;
    #: (0, 0): no profile
    tile_segments: ClassVar[tuple[int, int]] = (0, 0)
    #: the most occluders of one arc or floor segment (FT_MAX_OCC)
    tile_occluders: ClassVar[int] = 1

    def intensities(self, d: Dirs, H: Array, params: Params) -> tuple[Array, Array]:
        """(I_d, I_s), the cosine-weighted diffuse and specular values (MODEL.md §7)."""
        raise NotImplementedError

    def factors(self, phi_l: ArrayLike, phi_e: ArrayLike, H: ArrayLike, r: ArrayLike,
                params: Params) -> tuple[Array, Array]:
        """The θ-free factors (D, G) of a factored table (docs/MODEL.md §3.5, MODEL.md §8.5),
        float64: I_d = cos^a θ_L · D and, for c = cos(θ_L + θ_V) > 0 and r = 2 cos θ_L cos θ_V / c,
        I_s = c^n cos^b θ_L · G(r) (a, b: :meth:`factor_powers`)."""
        raise ParameterError(f"model {self.name} has no factored form")

    def factor_powers(self, params: Params) -> tuple[float, float]:
        """(a, b): the powers of cos θ_L in I_d = cos^a θ_L · D and I_s = c^n cos^b θ_L · G."""
        return 1.0, float(bool(getattr(params, "spec_cos", False)))

    def kernel_flags(self, params: Params) -> dict[str, int]:
        """The switches of the kernel's argument block (kernels/fibertab.h ft_args): the
        Blinn lobe and the n·L factor of the specular."""
        lobe = getattr(params, "lobe", "phong")
        return {"blinn": int(lobe == "blinn"), "spec_cos": int(bool(getattr(params, "spec_cos", False)))}

    def pair_diffuse(self, params: Params, rho_l: Array) -> Array | None:
        """For a model without a profile (``tile_segments == (0, 0)``), whose values depend on
        (θ_L, θ_V) alone: the diffuse I_d at ρ_L = cos θ_L, which the fast kernel takes from
        the pair data; None for a model with a profile."""
        return None

    def kernel_args(self, params: Params) -> tuple[float, float, float]:
        """The run-time scalar arguments (exponent, p0, p1) of the kernel."""
        raise NotImplementedError

    def evaluate(
        self, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_e: ArrayLike,
        H: ArrayLike = 0.0, params: Params | None = None, quantity: str = "intensity",
    ) -> tuple[Array, Array]:
        """Reference (float64) diffuse and specular values at fibre-frame angles.

        ``quantity`` is ``"intensity"`` (I = f·cos θ_i, the default) or ``"brdf"`` (f = I / N·L).
        """
        params = self.params_type() if params is None else params
        if not isinstance(params, self.params_type):
            raise ParameterError(f"{self.name} takes {self.params_type.__name__}, got {type(params).__name__}")
        arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64)
                                       for x in (theta_l, phi_l, theta_v, phi_e, H)))
        shape = arrays[0].shape
        tl, pl, tv, pe, h = (x.ravel() for x in arrays)
        d = Dirs(tl, pl, tv, pe)
        i_d, i_s = self.intensities(d, h, params)
        if quantity == "brdf":
            n_dot_l = np.cos(tl) * np.cos(pl)
            i_d, i_s = i_d / n_dot_l, i_s / n_dot_l
        elif quantity != "intensity":
            raise ParameterError(f"unknown quantity {quantity!r}; choose 'intensity' or 'brdf'")
        return i_d.reshape(shape), i_s.reshape(shape)
