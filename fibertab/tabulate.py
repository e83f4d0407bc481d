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
from fibertab.opencl import QuadratureRule, Runtime, get_runtime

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
#: cells per kernel launch: bounds the device and staging memory of an export
DEFAULT_CHUNK = 1 << 20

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
    spec: TableSpec, runtime: Runtime | None = None, *, chunk: int = DEFAULT_CHUNK,
    progress: Progress | None = None, mirror: bool = True,
) -> Tabulated:
    """Sample ``spec`` on an OpenCL device.

    The kernel runs over ``chunk`` cells at a time, each chunk copied into the final arrays, so
    peak memory is the output plus two chunks. ``progress(cells_done)`` is called after each chunk.
    With ``mirror`` (the default) and symmetric axes of even θ_L and φ_L resolution, the kernel
    computes only the quarter θ_L > 0, φ_L > 0 and the exact mirror symmetries of every model
    (MODEL.md §8.1) fill in the rest: a quarter of the work, and tables exactly symmetric.
    """
    rt = runtime if runtime is not None else get_runtime()
    out = {c: np.empty(spec.cells, dtype=spec.dtype) for c in spec.channels}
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

