"""The direct kernel's host side (kernels/ft_entry.h): every cell from scratch, in chunks, kept
as the independent check of the fast kernel; and the kernels at arbitrary points (:func:`evaluate_cl`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import KernelError, ParameterError
from fibertab.models import get_model
from fibertab.models.base import Params
from fibertab.tabulate._pages import output_array
from fibertab.tabulate.build import kernel_args, model_defines
from fibertab.tabulate.opencl import Runtime, get_runtime
from fibertab.tabulate.spec import QUANTITIES, Progress, TableSpec, Tabulated, can_mirror, quarter_spec

#: cells per launch of the direct kernel: bounds the device and staging memory of an export
DEFAULT_CHUNK = 1 << 20


def _launch_chunks(spec: TableSpec, rt: Runtime, chunk: int):
    """Run the kernel over ``spec``'s cells ``chunk`` at a time; yield (offset, count, arrays).

    Two sets of device and staging buffers alternate, so that the host consumes one chunk while
    the device computes the next. The yielded arrays are reused: copy what you need.
    """
    import pyopencl as cl

    model = spec.model_obj
    prg = rt.program(model.name, model_defines(model))
    nh, ntl, ntv, npl, npe = spec.storage_shape
    total = spec.cells
    mf = cl.mem_flags
    f32 = np.float32
    consts = [cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(v, dtype=f32))
              for v in (spec.axis("theta_l").samples, spec.axis("phi_l").samples,
                        spec.axis("theta_v").samples, spec.axis("phi_e").samples, spec.heights)]
    args = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                     hostbuf=kernel_args(model, spec.params, spec.quantity))
    consts.append(args)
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
            knl(rt.queue, rt.global_size(count), None, *consts[:5],
                np.int32(ntl), np.int32(npl), np.int32(ntv), np.int32(npe),
                np.int64(offset), np.int32(count), args,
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
    prg = rt.program(m.name, model_defines(m))
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=np.float32) for x in (theta_l, phi_l, theta_v, phi_e, H)))
    shape = arrays[0].shape
    count = int(np.prod(shape))
    if count == 0:
        return np.zeros(shape, np.float32), np.zeros(shape, np.float32)
    mf = cl.mem_flags
    ins = [cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a).ravel())
           for a in arrays]
    outs = [cl.Buffer(rt.ctx, mf.WRITE_ONLY, size=count * 4) for _ in range(2)]
    ins.append(cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=kernel_args(m, params, quantity)))
    cl.Kernel(prg, "ft_evaluate")(rt.queue, rt.global_size(count), None, *ins[:5], np.int32(count), ins[5], *outs)
    res = [np.empty(count, np.float32) for _ in range(2)]
    for r, b in zip(res, outs):
        cl.enqueue_copy(rt.queue, r, b, is_blocking=True)
    for b in ins + outs:
        b.release()
    return res[0].reshape(shape), res[1].reshape(shape)

