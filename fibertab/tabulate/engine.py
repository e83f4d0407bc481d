"""Sampling a model into a table: on an OpenCL device in chunks, or with the NumPy reference."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.axes import (ANGLE_AXES, HEIGHT_AXIS, THETA_INSET, Axis, angle_axis,
                           chebyshev_axis, height_axis, inset_axis)
from fibertab.errors import KernelError, ParameterError
from fibertab.models import get_model
from fibertab.models.base import Model, Params, check_height
from fibertab.tabulate.opencl import QuadratureRule, Runtime, c_floats, get_runtime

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
SAMPLINGS = ("adapted", "uniform")
DEFAULT_SAMPLING = "adapted"
#: cells per launch of the direct kernel: bounds the device and staging memory of an export
DEFAULT_CHUNK = 1 << 20
#: the tabulation kernels: "fast" (kernels/ft_tab.h, the default) and "direct" (ft_entry.h)
KERNELS = ("fast", "direct")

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
    sampling: str = DEFAULT_SAMPLING,
) -> TableSpec:
    """A :class:`TableSpec`; resolutions left out take the ``DEFAULT_*`` values.

    ``sampling`` places the angle samples (see :data:`SAMPLINGS` and :mod:`fibertab.axes`); H
    gets ``heights`` equal nodes of [0, √3]. ``height`` fixes H (a 4-D table); ``fold`` stores
    only θ_L ≥ 0 and φ_L ≥ 0 (MODEL.md §8.1), which needs even θ_L and φ_L resolutions.
    """
    m = get_model(model)
    if params is None:
        params = m.params_type()
    elif isinstance(params, dict):
        params = m.params_type.from_mapping(params, model)
    if sampling not in SAMPLINGS:
        raise ParameterError(f"unknown sampling {sampling!r}; choose one of: {', '.join(SAMPLINGS)}")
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


@dataclass
class Tabulated:
    """The two channels of a tabulated spec, each an image in storage order (rows × columns)."""

    spec: TableSpec
    channels: dict[str, NDArray]
    device: str


def kernel_defines(model: Model, params: Params, quantity: str) -> dict[str, object]:
    """The ``-D`` build options of a model's program for these parameters and quantity."""
    defines: dict[str, object] = dict(model.kernel_options(params))
    defines["FT_BRDF"] = int(quantity == "brdf")
    defines.update(QuadratureRule.for_exponent(model.kernel_args(params)[0]).options())
    return defines


def _symmetric(axis: Axis) -> bool:
    s = axis.samples
    return bool(np.allclose(s, -s[::-1], rtol=0, atol=1e-12))


def can_mirror(spec: TableSpec) -> bool:
    """Whether the mirror symmetries of MODEL.md §8.1 let the kernel compute only θ_L > 0, φ_L > 0."""
    if spec.folded:
        return False  # a folded table stores just that quarter already
    names = ("theta_l", "phi_l", "theta_v", "phi_e")
    return (spec.axis("theta_l").count % 2 == 0 and spec.axis("phi_l").count % 2 == 0
            and all(_symmetric(spec.axis(n)) for n in names))


def quarter_spec(spec: TableSpec) -> TableSpec:
    """The fundamental domain θ_L > 0, φ_L > 0 of a mirrorable spec, as a folded spec."""
    axes = list(spec.axes)
    for k, a in enumerate(axes):
        if a.name in ("theta_l", "phi_l"):
            axes[k] = Axis(a.name, a.samples[a.count // 2:], a.sampling, a.domain, True)
    return TableSpec(spec.model, spec.params, tuple(axes), spec.quantity, spec.precision,
                     spec.fixed_height, spec.channels)


def _launch_chunks(spec: TableSpec, rt: Runtime, chunk: int):
    """Run the kernel over ``spec``'s cells ``chunk`` at a time; yield (offset, count, arrays).

    Two sets of device and staging buffers alternate, so that the host consumes one chunk while
    the device computes the next. The yielded arrays are reused: copy what you need.
    """
    import pyopencl as cl

    model = spec.model_obj
    prg = rt.program(model.name, kernel_defines(model, spec.params, spec.quantity))
    n, p0, p1 = model.kernel_args(spec.params)
    nh, ntl, ntv, npl, npe = spec.storage_shape
    total = spec.cells
    mf = cl.mem_flags
    f32 = np.float32
    consts = [cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(v, dtype=f32))
              for v in (spec.axis("theta_l").samples, spec.axis("phi_l").samples,
                        spec.axis("theta_v").samples, spec.axis("phi_e").samples, spec.heights)]
    chunk = max(1, min(int(chunk), total))
    sets = [({c: np.empty(chunk, dtype=f32) for c in spec.channels},
             {c: cl.Buffer(rt.ctx, mf.WRITE_ONLY, size=chunk * 4) for c in spec.channels})
            for _ in range(2)]
    knl = cl.Kernel(prg, "ft_tabulate")
    pending = None
    try:
        for k, offset in enumerate(range(0, total, chunk)):
            count = min(chunk, total - offset)
            staging, dev = sets[k % 2]
            knl(rt.queue, rt.global_size(count), None, *consts,
                np.int32(ntl), np.int32(npl), np.int32(ntv), np.int32(npe),
                np.int64(offset), np.int32(count), f32(n), f32(p0), f32(p1),
                dev["diffuse"], dev["specular"])
            events = [cl.enqueue_copy(rt.queue, staging[c][:count], dev[c], is_blocking=False)
                      for c in spec.channels]
            if pending is not None:
                cl.wait_for_events(pending[0])
                yield pending[1:]
            pending = (events, offset, count, {c: v[:count] for c, v in staging.items()})
        if pending is not None:
            cl.wait_for_events(pending[0])
            yield pending[1:]
    except cl.Error as exc:
        raise KernelError(f"the {model.name} kernel failed on {rt.info.name}: {exc}") from None
    finally:
        rt.queue.finish()
        for _, dev in sets:
            for b in dev.values():
                b.release()
        for b in consts:
            b.release()


def tabulate(
    spec: TableSpec, runtime: Runtime | None = None, *, chunk: int | None = None,
    progress: Progress | None = None, mirror: bool = True, kernel: str = "fast",
) -> Tabulated:
    """Sample ``spec`` on an OpenCL device.

    ``kernel`` is ``"fast"`` (the default: kernels/ft_tab.h, which computes what depends on
    (H, φ) and on (H, φ_L, φ_E) once and then only the θ-dependent part per cell, writing
    straight into the output) or ``"direct"`` (kernels/ft_entry.h: every cell from scratch,
    kept as an independent check). Both run over about ``chunk`` cells per launch (by default
    :data:`DEFAULT_CHUNK` for the direct kernel, up to 16384 (H, φ_L, φ_E) triples for the fast
    one) and call ``progress(cells_done)`` after each. With ``mirror`` (the default) the exact mirror
    symmetries of every model (MODEL.md §8.1) let the kernels compute only θ_L > 0 and φ_L > 0
    where the axes are symmetric with even θ_L and φ_L counts: a quarter of the work, and
    tables exactly symmetric.
    """
    if kernel not in KERNELS:
        raise ParameterError(f"unknown kernel {kernel!r}; choose one of: {', '.join(KERNELS)}")
    rt = runtime if runtime is not None else get_runtime()
    if kernel == "fast":
        return _tabulate_fast(spec, rt, chunk, progress, mirror)
    return _tabulate_direct(spec, rt, DEFAULT_CHUNK if chunk is None else chunk, progress, mirror)


def _tabulate_direct(spec: TableSpec, rt: Runtime, chunk: int, progress: Progress | None,
                     mirror: bool) -> Tabulated:
    """The direct kernel over chunks of cells, mirrored on the host (peak memory: the output
    plus two chunks)."""
    out = {c: output_array(spec.cells, spec.dtype) for c in spec.channels}
    if mirror and can_mirror(spec):
        quarter = quarter_spec(spec)
        nh, ntl, ntv, npl, npe = spec.storage_shape
        h_tl, h_pl = ntl // 2, npl // 2
        slab = ntv * h_pl * npe  # quarter cells per (H, θ_L) pair
        full = {c: v.reshape(nh, ntl, ntv, npl, npe) for c, v in out.items()}
        for offset, count, arrays in _launch_chunks(quarter, rt, max(1, chunk // slab) * slab):
            for c, vals in arrays.items():
                q = vals.reshape(-1, ntv, h_pl, npe)
                for r in range(q.shape[0]):
                    i_h, i = divmod(offset // slab + r, h_tl)
                    f = q[r]
                    full[c][i_h, h_tl + i, :, h_pl:, :] = f
                    full[c][i_h, h_tl + i, :, :h_pl, :] = f[:, ::-1, ::-1]  # B → −B
                    full[c][i_h, h_tl - 1 - i, :, h_pl:, :] = f[::-1]  # T → −T
                    full[c][i_h, h_tl - 1 - i, :, :h_pl, :] = f[::-1, ::-1, ::-1]
            if progress is not None:
                progress(4 * count)
    else:
        for offset, count, arrays in _launch_chunks(spec, rt, chunk):
            for c, vals in arrays.items():
                out[c][offset:offset + count] = vals
            if progress is not None:
                progress(count)
    shape = spec.image_shape
    return Tabulated(spec, {c: v.reshape(shape) for c, v in out.items()}, rt.info.name)


@dataclass(frozen=True)
class SharedNodes:
    """The specular quadrature nodes that the fast kernel shares between all (θ_L, θ_V) of a
    (H, φ_L, φ_E) triple (kernels/ft_tab.h): on each side of the peak φ*, graded pieces of
    widths w0, w0·g, w0·g², ... (w0 = ``first``/√n) with ``nodes`` Gauss–Legendre points each.

    With the Phong lobe S = max(0, cos(θ_L + θ_V) − 2ρ_Lρ_V sin²(φ − φ*))^n the peak does not
    move with θ, and the lobe's width in φ is 1/(2√n)·√(1 − tan θ_L tan θ_V): where the lobe
    matters (its peak value cos(θ_L + θ_V)^n is not negligible) it is at least about half of
    1/(2√n) and at most the whole arc, and graded pieces resolve that whole range. Below
    ``MIN_EXPONENT`` the lobe's support edge, a kink of order n that moves with θ, can fall
    inside an arc; the kernel then integrates per cell (and always for Blinn, whose peak moves
    with θ). tests/test_tabulate_fast.py holds both against the reference and the direct kernel.
    """

    MIN_EXPONENT = 4.0
    nodes: int = 6
    first: float = 0.5
    growth: float = 3.0

    def width(self, exponent: float) -> float:
        return self.first / math.sqrt(exponent)

    def slots(self, exponent: float, n_arcs: int, n_floors: int) -> int:
        """An upper bound on the nodes of one triple: both sides of every arc, to π."""
        pieces = 2 + math.ceil(math.log(math.pi / self.width(exponent)) / math.log(self.growth))
        return n_arcs * 2 * max(pieces, 1) * self.nodes + n_floors

    @staticmethod
    def applies(lobe: str, exponent: float) -> bool:
        return lobe == "phong" and exponent >= SharedNodes.MIN_EXPONENT


SHARED_NODES = SharedNodes()
#: floats per (θ_L, θ_V) pair handed to the fast kernel
_PAIR_FLOATS = 8
#: triples per launch of the fast kernel, at most
_MAX_TRIPLES = 1 << 14


#: the largest whole exponent that the fast kernels raise by repeated squaring of 1 − x, whose
#: float32 rounding costs n·3e-8 of the value (3e-6 at 128); above, 2^(n·x·Q(x)) keeps x exact
SQUARING_MAX = 128


def _fit(f, lo: float, hi: float, tol: float, max_degree: int = 14) -> NDArray[np.float64]:
    """Power-series coefficients of the lowest-degree Chebyshev fit of f on [lo, hi] whose
    relative error stays below ``tol`` (or of degree ``max_degree``)."""
    x = np.linspace(lo, hi, 4001)
    y = f(x)
    for deg in range(2, max_degree + 1):
        fit = np.polynomial.Chebyshev.fit(x, y, deg, domain=[lo, hi])
        if np.max(np.abs(fit(x) - y) / np.abs(y)) < tol:
            break
    return fit.convert(kind=np.polynomial.Polynomial).coef


def _log2_1mx_over_x(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """log2(1 − x)/x, −1/ln 2 at x = 0."""
    safe = np.where(x == 0.0, 0.5, x)
    return np.where(x == 0.0, -1.0 / math.log(2.0), np.log1p(-safe) / (math.log(2.0) * safe))


def _pow_defines(n: float) -> dict[str, object]:
    """How the fast kernels raise to the power n (kernels/fibertab.h ft_powx)."""
    if n.is_integer() and n <= SQUARING_MAX:
        # bases whose power is below 2^-100 count as 0 (no denormals in the squaring)
        b_min = 2.0 ** (-100.0 / n) if n > 0 else 0.0
        return {"FT_N_INT": int(n), "FT_N_BITS": int(n).bit_length(), "FT_B_MIN": f"{b_min:.9e}f"}
    defines: dict[str, object] = {}
    # relative errors ε of log2 and exp2 move S by at most ε·|y|·2^y ≤ ε/e absolute (y = n log2 b):
    # 1e-6 is 4e-7, far below float32's own n·3e-8 and the 2e-5 tolerance
    exp2_c = _fit(np.exp2, -0.5, 0.5, 1e-6)
    defines.update({"FT_EXP2_N": exp2_c.size, "FT_EXP2_C": c_floats(exp2_c)})
    if n > SQUARING_MAX:
        cut = 24.0 / n
        q = _fit(_log2_1mx_over_x, 0.0, cut, 2e-9)
        defines.update({"FT_LOG1P_N": q.size, "FT_LOG1P_C": c_floats(q), "FT_X_CUT": f"{cut:.9e}f"})
    else:
        lo, hi = math.sqrt(0.5) - 1.0, math.sqrt(2.0) - 1.0
        c = _fit(lambda u: -_log2_1mx_over_x(-u), lo, hi, 1e-6)
        defines.update({"FT_LOG2_N": c.size, "FT_LOG2_C": c_floats(c)})
    return defines


def fast_kernel_defines(model: Model, params: Params, quantity: str, precision: str = "float",
                        rule: SharedNodes = SHARED_NODES) -> dict[str, object]:
    """The ``-D`` build options of the fast tabulation kernels (kernels/ft_tab.h)."""
    defines = kernel_defines(model, params, quantity)
    n = float(model.kernel_args(params)[0])
    defines["FT_FAST"] = 1
    defines["FT_N_REAL"] = f"{n:.9e}f"
    defines.update(_pow_defines(n))
    lobe = getattr(params, "lobe", "phong")
    n_arcs, n_floors = model.tile_segments
    shared = n_arcs > 0 and rule.applies(lobe, n)  # a profile to integrate (not banks1994)
    defines["FT_SHARED"] = int(shared)
    if shared:
        x, w = np.polynomial.legendre.leggauss(rule.nodes)
        defines.update({"FT_Q_M": rule.nodes, "FT_Q_X": c_floats(x), "FT_Q_WT": c_floats(w),
                        "FT_Q_W0": f"{rule.width(n):.9e}f", "FT_Q_G": f"{rule.growth:.9e}f",
                        "FT_K_MAX": rule.slots(n, n_arcs, n_floors)})
    else:
        defines["FT_K_MAX"] = 1
    defines["FT_OUT_HALF"] = int(precision == "half")
    return defines


@dataclass(frozen=True)
class _Symmetry:
    """Which mirrors of MODEL.md §8.1 the fast kernel uses for a spec."""

    b: bool  # B → −B: (φ_L, φ_E) → (−φ_L, −φ_E); compute φ_L > 0 only
    t: bool  # T → −T: (θ_L, θ_V) → (−θ_L, −θ_V); compute θ_L > 0 only


def _symmetry(spec: TableSpec, mirror: bool) -> _Symmetry:
    def mirrorable(first: str, second: str) -> bool:
        a, b = spec.axis(first), spec.axis(second)
        return (mirror and not a.folded and not b.folded and a.count % 2 == 0
                and _symmetric(a) and _symmetric(b))

    return _Symmetry(b=mirrorable("phi_l", "phi_e"), t=mirrorable("theta_l", "theta_v"))


@dataclass
class _Pairs:
    """The (θ_L, θ_V) pairs the fast kernel computes (kernels/ft_tab.h ft_tabulate_fast)."""

    floats: NDArray  # _PAIR_FLOATS per pair, float32
    off: NDArray  # cell offset of the pair's row block
    moff: NDArray  # the T → −T image's, or −1
    rho2: NDArray  # ρ_L of the swapped pair (θ_V, θ_L)
    off2: NDArray  # its offset, or −1 where the pair stands for no swap
    moff2: NDArray  # its T → −T image's, or −1
    cells: int  # (θ_L, θ_V) cells the pairs fill, images included


def _pairs(spec: TableSpec, sym: _Symmetry, swap: bool) -> _Pairs:
    """The pairs: their floats (float64 from the float32 samples the kernels see, rounded once)
    and where their values go. With ``sym.t`` only θ_L > 0 is computed (T → −T gives the rest);
    with ``swap`` too (the shared-node sum is symmetric in θ_L ↔ θ_V, and both θ axes are the
    same), only |θ_V| ≤ θ_L, each pair also standing for (θ_V, θ_L)."""
    model = spec.model_obj
    nh, ntl, ntv, npl, npe = spec.storage_shape
    tl_all = spec.axis("theta_l").samples.astype(np.float32).astype(np.float64)
    tv_all = spec.axis("theta_v").samples.astype(np.float32).astype(np.float64)
    i_tl = np.arange(ntl // 2, ntl) if sym.t else np.arange(ntl)
    I_TL, I_TV = (g.ravel() for g in np.meshgrid(i_tl, np.arange(ntv), indexing="ij"))
    if swap:  # |θ_V| ≤ θ_L: index ntl − 1 − a ≤ b ≤ a (symmetric axes)
        keep = (I_TV >= ntl - 1 - I_TL) & (I_TV <= I_TL)
        I_TL, I_TV = I_TL[keep], I_TV[keep]
    tl, tv = tl_all[I_TL], tv_all[I_TV]
    f = np.empty((tl.size, _PAIR_FLOATS))
    f[:, 0], f[:, 1] = tl, tv
    f[:, 2], f[:, 3] = np.sin(tl), np.cos(tl)
    f[:, 4], f[:, 5] = np.sin(tv), np.cos(tv)
    f[:, 6] = 2.0 * np.sin(0.5 * (tl + tv)) ** 2  # x0 = 1 − cos(θ_L + θ_V)
    f[:, 7] = 2.0 * f[:, 3] * f[:, 5]
    if model.name == "banks1994":  # (2.1) ρ_L^p in the A2 slot (kernels/ft_tab.h)
        f[:, 7] = np.power(f[:, 3], model.kernel_args(spec.params)[1])
    row = npl * npe
    off = (I_TL * ntv + I_TV) * row
    moff = ((ntl - 1 - I_TL) * ntv + (ntv - 1 - I_TV)) * row if sym.t else np.full(off.size, -1)
    none = np.full(off.size, -1)
    off2, moff2, rho2 = none, none, np.zeros(off.size)
    if swap:
        # (θ_V, θ_L) is a cell of its own unless it is the pair itself (θ_V = θ_L) or its
        # T → −T image (θ_V = −θ_L)
        own = (I_TV != I_TL) & (I_TV != ntl - 1 - I_TL)
        off2 = np.where(own, (I_TV * ntv + I_TL) * row, -1)
        moff2 = np.where(own, ((ntl - 1 - I_TV) * ntv + (ntv - 1 - I_TL)) * row, -1)
        rho2 = np.cos(tv)
    per = 1 + (moff >= 0) + (off2 >= 0) + (moff2 >= 0)
    return _Pairs(f.astype(np.float32).ravel(), off.astype(np.int64), moff.astype(np.int64),
                  rho2.astype(np.float32), off2.astype(np.int64), moff2.astype(np.int64),
                  int(per.sum()))


def _triples(spec: TableSpec, sym: _Symmetry) -> tuple[NDArray, ...]:
    """The (H, φ_L, φ_E) triples the fast kernel computes, H slowest, φ_E fastest, with their
    cell offsets and mirrored offsets."""
    nh, ntl, ntv, npl, npe = spec.storage_shape
    i_pl = np.arange(npl // 2, npl) if sym.b else np.arange(npl)
    H, PL, PE = (g.ravel() for g in np.meshgrid(np.arange(nh), i_pl, np.arange(npe), indexing="ij"))
    block = ntl * ntv * npl * npe
    off = H * block + PL * npe + PE
    moff = H * block + (npl - 1 - PL) * npe + (npe - 1 - PE) if sym.b else np.full(off.size, -1)
    return (H.astype(np.int32), PL.astype(np.int32), PE.astype(np.int32),
            off.astype(np.int64), moff.astype(np.int64))


def output_array(n: int, dtype, populate: bool = True) -> NDArray:
    """A 1-D output array of ``n`` items, page-aligned (each whole-vector store of the kernels
    fills one cache line; NumPy's own arrays start 16 bytes into a page) and, on Linux, an
    anonymous mapping whose pages are mapped up front (MAP_POPULATE; with ``populate=False`` the
    caller maps them, see :func:`_populate`): a system call instead of a page fault per 4 KiB,
    which on the machines measured here cost more than the whole tabulation (0.85 s for the
    default table's 272 MiB through np.empty, 0.1 s populated; BENCHMARKS.md)."""
    import mmap

    nbytes = max(1, n * np.dtype(dtype).itemsize)
    flag = getattr(mmap, "MAP_POPULATE", 0) if populate else 0
    if hasattr(mmap, "MAP_ANONYMOUS"):
        try:
            buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | flag)
            return np.frombuffer(buf, dtype=dtype, count=n)
        except (OSError, ValueError):
            pass
    raw = np.empty(nbytes + 4096, dtype=np.uint8)
    start = -raw.ctypes.data % 4096
    return raw[start:start + nbytes].view(dtype)[:n]


_MADV_POPULATE_WRITE = 23  # Linux 5.14: fault pages in, writable, contents unchanged


def _populate(array: NDArray, first: int, stop: int) -> bool:
    """Map the pages of ``array[first:stop]`` (MADV_POPULATE_WRITE), leaving their contents as
    they are, so that it may run while a kernel writes the neighbouring cells; False where the
    system cannot (then the caller should have populated up front)."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:
        return False
    page = 4096
    base = array.ctypes.data
    lo = (base + first * array.itemsize) // page * page
    hi = -(-(base + stop * array.itemsize) // page) * page
    if hi <= lo:
        return True
    return libc.madvise(ctypes.c_void_p(lo), ctypes.c_size_t(hi - lo), _MADV_POPULATE_WRITE) == 0


def _can_populate_late() -> bool:
    probe = output_array(1024, np.uint8, populate=False)
    return _populate(probe, 0, probe.size)


def workspace_bytes(spec: TableSpec, kernel: str = "fast", chunk: int | None = None) -> int:
    """Memory a tabulation needs beyond its output arrays (an upper bound): the direct kernel's
    two float32 staging chunks per channel, or the fast kernel's nodes and headers of one batch
    of triples plus its per-(H, φ) intervals and pair data."""
    if kernel == "direct":
        c = max(1, min(int(DEFAULT_CHUNK if chunk is None else chunk), spec.cells))
        return 2 * 2 * len(spec.channels) * 4 * c
    model = spec.model_obj
    k_max = int(fast_kernel_defines(model, spec.params, spec.quantity)["FT_K_MAX"])
    nh, ntl, ntv, npl, npe = spec.storage_shape
    n_tri = nh * npl * npe
    batch = min(n_tri, max(npe, (_MAX_TRIPLES // npe) * npe))
    return (batch * (k_max * 8 + 14 * 4) + n_tri * 20 + nh * (npl + npe) * 16
            + ntl * ntv * (_PAIR_FLOATS * 4 + 16))


def _tabulate_fast(spec: TableSpec, rt: Runtime, chunk: int | None, progress: Progress | None,
                   mirror: bool, extra_defines: dict[str, object] | None = None) -> Tabulated:
    """kernels/ft_tab.h over ``spec``: the (H, φ) setup, then per batch of triples their setup
    and the main pass, which writes every value (and its mirror images) in place into the
    output arrays; peak memory is the output plus one batch's nodes."""
    import pyopencl as cl

    model = spec.model_obj
    defines = {**fast_kernel_defines(model, spec.params, spec.quantity, spec.precision), **(extra_defines or {})}
    prg_setup = rt.program(model.name, defines, width=1)
    prg = rt.program(model.name, defines)
    n, p0, p1 = (np.float32(v) for v in model.kernel_args(spec.params))
    nh, ntl, ntv, npl, npe = spec.storage_shape
    sym = _symmetry(spec, mirror)
    # the θ_L ↔ θ_V swap of the shared-node sum, where both θ axes are the same
    swap = (sym.t and bool(defines["FT_SHARED"])
            and np.array_equal(spec.axis("theta_l").samples, spec.axis("theta_v").samples))
    pairs = _pairs(spec, sym, swap)
    tri_h, tri_pl, tri_pe, tri_off, tri_moff = _triples(spec, sym)
    n_pair, n_tri = pairs.off.size, tri_off.size
    # (θ_L, θ_V) cells per pair on average, times the B → −B image: cells each triple fills
    cells_per_triple = pairs.cells * (2 if sym.b else 1)
    k_max = int(defines["FT_K_MAX"])
    n_arcs, n_floors = model.tile_segments
    n_seg = n_arcs + n_floors  # intervals per (H, φ) (kernels/ft_tab.h FT_N_SEG)
    hdr_floats = 6 + 2 * n_arcs  # a triple's header (FT_HDR)

    # map the output's pages batch by batch, each while the kernel computes the batch before it
    late = _can_populate_late()
    out = {c: output_array(spec.cells, spec.dtype, populate=not late) for c in spec.channels}
    mf = cl.mem_flags
    f32 = np.float32
    bufs: list = []

    def buf(array: NDArray, flags: int = mf.READ_ONLY) -> "cl.Buffer":
        b = cl.Buffer(rt.ctx, flags | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(array))
        bufs.append(b)
        return b

    def scratch(nbytes: int) -> "cl.Buffer":
        b = cl.Buffer(rt.ctx, mf.READ_WRITE, size=max(int(nbytes), 4))
        bufs.append(b)
        return b

    ph_l = spec.axis("phi_l").samples.astype(f32)
    ph_e = spec.axis("phi_e").samples.astype(f32)
    hs = spec.heights.astype(f32)
    # the output, written in place by the kernel (zero-copy on CPU devices)
    outs = [cl.Buffer(rt.ctx, mf.WRITE_ONLY | mf.USE_HOST_PTR, hostbuf=out[c]) for c in spec.channels]
    try:
        b_phl, b_phe, b_hs = buf(ph_l), buf(ph_e), buf(hs)
        b_pair, b_poff, b_pmoff = buf(pairs.floats), buf(pairs.off), buf(pairs.moff)
        b_rho2, b_poff2, b_pmoff2 = buf(pairs.rho2), buf(pairs.off2), buf(pairs.moff2)
        b_th, b_tpl, b_tpe = buf(tri_h), buf(tri_pl), buf(tri_pe)
        b_toff, b_tmoff = buf(tri_off), buf(tri_moff)
        # per (H, φ): the visible interval of every arc and floor, φ_L rows then φ_E rows
        phis = np.concatenate([ph_l, ph_e])
        b_seg = scratch(nh * phis.size * max(n_seg, 1) * 8)
        if n_seg:
            cl.Kernel(prg_setup, "ft_setup_arcs")(
                rt.queue, (nh * phis.size,), None, buf(phis), np.int32(phis.size), b_hs,
                np.int32(nh), p0, p1, b_seg)
        # whole (H, φ_L) rows of triples per launch: about `chunk` cells, at most
        # _MAX_TRIPLES triples (which bounds the nodes' memory)
        row = npe
        cells_per_row = max(1, cells_per_triple * row)
        rows = _MAX_TRIPLES // row if chunk is None else chunk // cells_per_row
        if late and chunk is None:  # at least 8 batches, so that mapping the output overlaps
            rows = min(rows, -(-(n_tri // row) // 8))
        rows = int(max(1, min(rows, n_tri // row)))
        batch = rows * row
        b_hdr = scratch(batch * hdr_floats * 4)
        b_s2 = scratch(batch * k_max * 4)
        b_w = scratch(batch * k_max * 4)
        b_nn = scratch(batch * 4)
        # the node slots past each triple's list (kernels/ft_tab.h ft_setup_triples), once
        cl.enqueue_fill_buffer(rt.queue, b_s2, np.float32(2.0), 0, batch * k_max * 4)
        cl.enqueue_fill_buffer(rt.queue, b_w, np.float32(0.0), 0, batch * k_max * 4)
        cl.enqueue_fill_buffer(rt.queue, b_nn, np.int32(0), 0, batch * 4)
        setup = cl.Kernel(prg_setup, "ft_setup_triples")
        main = cl.Kernel(prg, "ft_tabulate_fast")
        n_blocks = -(-npe // rt.vector_width)
        # one work item per work-group on CPUs: PoCL's own choices packed whole rows into few
        # groups (a core idle, the default table 10x slower) and gave each setup group of many
        # items private node lists of their own (2.5x slower)
        local = (1, 1) if rt.info.kind == "cpu" else None
        block = ntl * ntv * npl * npe  # cells of one H slice

        def map_batch(t0: int) -> None:
            if late and t0 < n_tri:  # the H slices this batch's triples write
                h0, h1 = int(tri_h[t0]), int(tri_h[min(t0 + batch, n_tri) - 1]) + 1
                for v in out.values():
                    _populate(v, h0 * block, h1 * block)

        map_batch(0)
        for t0 in range(0, n_tri, batch):
            count = min(batch, n_tri - t0)
            setup(rt.queue, (count // row,), None if local is None else (1,), b_th, b_tpl, b_tpe,
                  np.int32(t0), np.int32(count // row),
                  b_phl, b_phe, b_hs, np.int32(npl), np.int32(npe), b_seg, p0, p1,
                  b_hdr, b_s2, b_w, b_nn)
            main(rt.queue, (n_blocks, count // row), local, b_pair, b_poff, b_pmoff, b_rho2,
                 b_poff2, b_pmoff2, np.int32(n_pair), b_toff, b_tmoff, np.int32(t0), np.int32(npe), b_hdr, b_s2,
                 b_w, b_nn, p0, p1, *outs)
            rt.queue.flush()
            map_batch(t0 + batch)  # while the device computes this one
            if progress is not None:
                rt.queue.finish()
                progress(count * cells_per_triple)
        for b, c in zip(outs, spec.channels):  # the host's view of what the kernel wrote
            mapped, _ = cl.enqueue_map_buffer(rt.queue, b, cl.map_flags.READ, 0, out[c].shape,
                                              out[c].dtype, is_blocking=True)
            mapped.base.release()
        rt.queue.finish()
    except cl.Error as exc:
        raise KernelError(f"the {model.name} tabulation kernel failed on {rt.info.name}: {exc}") from None
    finally:
        rt.queue.finish()
        for b in bufs + outs:
            b.release()
    shape = spec.image_shape
    return Tabulated(spec, {c: v.reshape(shape) for c, v in out.items()}, rt.info.name)


def storage_grid(spec: TableSpec) -> tuple[NDArray[np.float64], ...]:
    """(θ_L, φ_L, θ_V, φ_E, H) of every cell, each shaped like the storage array."""
    h = spec.heights
    tl, tv = spec.axis("theta_l").samples, spec.axis("theta_v").samples
    pl, pe = spec.axis("phi_l").samples, spec.axis("phi_e").samples
    H, TL, TV, PL, PE = np.meshgrid(h, tl, tv, pl, pe, indexing="ij")
    return TL, PL, TV, PE, H


def tabulate_reference(spec: TableSpec, *, chunk: int = 1 << 14) -> Tabulated:
    """Sample ``spec`` with the float64 NumPy reference (slow; for tests and benchmarks)."""
    model = spec.model_obj
    grids = [g.ravel() for g in storage_grid(spec)]
    out = {c: np.empty(spec.cells, dtype=np.float64) for c in spec.channels}
    for s in range(0, spec.cells, chunk):
        sl = slice(s, s + chunk)
        d, sp = model.evaluate(*(g[sl] for g in grids), params=spec.params, quantity=spec.quantity)
        out["diffuse"][sl], out["specular"][sl] = d, sp
    shape = spec.image_shape
    return Tabulated(spec, {c: v.reshape(shape) for c, v in out.items()}, "numpy-reference")


def evaluate_cl(
    model: str, theta_l: ArrayLike, phi_l: ArrayLike, theta_v: ArrayLike, phi_e: ArrayLike,
    H: ArrayLike = 0.0, params: Params | None = None, quantity: str = "intensity",
    runtime: Runtime | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The model's OpenCL kernel at arbitrary points (float32), shaped like the inputs."""
    import pyopencl as cl

    m = get_model(model)
    params = m.params_type() if params is None else params
    rt = runtime if runtime is not None else get_runtime()
    if quantity not in QUANTITIES:
        raise ParameterError(f"unknown quantity {quantity!r}; choose one of: {', '.join(QUANTITIES)}")
    prg = rt.program(m.name, kernel_defines(m, params, quantity))
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float32) for x in (theta_l, phi_l, theta_v, phi_e, H)))
    shape = arrays[0].shape
    count = int(np.prod(shape))
    if count == 0:
        return np.zeros(shape, np.float32), np.zeros(shape, np.float32)
    mf = cl.mem_flags
    ins = [cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a).ravel())
           for a in arrays]
    outs = [cl.Buffer(rt.ctx, mf.WRITE_ONLY, size=count * 4) for _ in range(2)]
    n, p0, p1 = m.kernel_args(params)
    f32 = np.float32
    cl.Kernel(prg, "ft_evaluate")(rt.queue, rt.global_size(count), None, *ins, np.int32(count), f32(n), f32(p0), f32(p1), *outs)
    res = [np.empty(count, np.float32) for _ in range(2)]
    for r, b in zip(res, outs):
        cl.enqueue_copy(rt.queue, r, b, is_blocking=True)
    for b in ins + outs:
        b.release()
    return res[0].reshape(shape), res[1].reshape(shape)

