"""Factored tables (docs/FORMAT.md §13, docs/MODEL.md §3.5): what to tabulate, the float64
reference of the factors, and the OpenCL tabulation (kernels/ft_factored.h).

A Phong model's table factors exactly (MODEL.md §8.2, §8.5): with c = cos(θ_L + θ_V) and
r = 2 cos θ_L cos θ_V / c,

    I_d = cos^a θ_L · D(φ_L, φ_E, H)
    I_s = c^n cos^b θ_L · G(φ_L, φ_E, H, r)      (c > 0; I_s = 0 for c ≤ 0)

(a = 1, or Banks' compensation p; b = 1 with ``spec_cos``). A factored table stores D and
Ĝ = G·√(1 + κ r), κ = n/4, at Chebyshev points of φ_L and φ_E, the H nodes and samples of r
equally spaced in √r on [0, r_max], r_max = 1 + ε^(−1/n): for r > r_max, c < 1/(r − 1) < ε^(1/n)
and the specular is below ε = 1e-6 of its peak. Why these choices (measured on the exact factors at 60
random (H, φ_L, φ_E), 4000 uniform random (θ_L, θ_V) each, interpolating in r alone):

* √r spacing: G changes fastest near r = 0, where the lobe of width 1/√(n r) in φ narrows from
  the whole arc; equal steps in √r resolve that. Equal steps in r err 10× more, q = r/(1 + r)
  1.5× more (RMS of the specular over uniform random directions, 24 samples).
* Ĝ: for n r ≫ 1, G ≈ C/√(n r) (Laplace), so Ĝ tends to a constant and interpolates better
  (RMS 0.047 % instead of 0.077 % with 16 samples; κ = n/20 and κ = n do worse).
* φ and H: the same kinds of placement as the dense default, but a lookup interpolates linearly in the
  Chebyshev angle acos(−2φ/π) (docs/FORMAT.md §13.3), in which the models' √(distance to the
  horizon) behaviour is linear, and which a shader maps without a search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fibertab.axes import R_AXIS
from fibertab.models.base import SQRT3
# the spec of a factored table lives with the dense one's (what to tabulate); re-exported here
from fibertab.tabulate.spec import (FACTORED_HEIGHTS, FACTORED_PHI_E, FACTORED_PHI_L,  # noqa: F401
                                    FACTORED_R, KAPPA_PER_EXPONENT, R_CAP, R_EPSILON, FactoredSpec,
                                    make_factored_spec, r_max, refuse_unfactored)


@dataclass
class FactoredTabulated:
    """The tabulated factors of a spec: ``values`` in storage order (n_H, n_φL, n_planes, n_φE),
    plane 0 D, plane 1 + j Ĝ(r_j)."""

    spec: FactoredSpec
    values: NDArray
    device: str

    @property
    def image(self) -> NDArray:
        """The one channel's image, rows (H, φ_L) × columns (plane, φ_E)."""
        return self.values.reshape(self.spec.image_shape)

    @property
    def channels(self) -> dict[str, NDArray]:
        return {"factors": self.image}


def reference_factors(spec: FactoredSpec) -> NDArray[np.float64]:
    """The factors of ``spec`` from the model's float64 reference, in storage order
    (n_H, n_φL, n_planes, n_φE): D, then Ĝ(r_j) = G(r_j)·√(1 + κ r_j)."""
    model = spec.model_obj
    pl, pe = spec.axis("phi_l").samples, spec.axis("phi_e").samples
    r = spec.axis(R_AXIS).samples
    H = spec.heights
    out = np.empty(spec.storage_shape)
    HH, PL, PE = np.meshgrid(H, pl, pe, indexing="ij")
    for j in range(-1, r.size):
        rj = 0.0 if j < 0 else r[j]
        D, G = model.factors(PL, PE, HH, np.full(PL.shape, rj), spec.params)
        out[:, :, j + 1, :] = D if j < 0 else G * math.sqrt(1.0 + spec.kappa * rj)
    return out


def tabulate_reference(spec: FactoredSpec) -> FactoredTabulated:
    """A factored table from the float64 reference (slow: for tests and small tables)."""
    return FactoredTabulated(spec, reference_factors(spec).astype(spec.dtype), "float64 NumPy reference")



#: triples per launch of the factored kernels, at most (bounds the nodes' memory)
_MAX_TRIPLES = 1 << 12


def factored_plan(spec: FactoredSpec) -> tuple[Any, str]:
    """How kernels/ft_factored.h tabulates ``spec``: the fast kernel's plan (its argument block,
    node slots, shared nodes or per-cell quadrature; fibertab.tabulate.fast.fast_plan) and the
    entry point's name. The programs are the fast kernels' own: a factored table builds none."""
    from fibertab.tabulate.fast import fast_plan, power_mode

    plan = fast_plan(spec.model_obj, spec.params, "intensity")
    name = f"ft_factored_planes_{power_mode(spec.exponent)}" if plan.shared else "ft_factored_planes_cells"
    return plan, name


def workspace_bytes_factored(spec: FactoredSpec) -> int:
    """Memory a factored tabulation needs beyond its output (an upper bound): one batch's nodes
    and headers, the (H, φ) intervals and the device's copy of the output."""
    if spec.model_obj.tile_segments == (0, 0):
        return 0
    k_max = factored_plan(spec)[0].k_max
    nh, npl, _, npe = spec.storage_shape
    batch = min(nh * npl * npe, max(npe, (_MAX_TRIPLES // npe) * npe))
    return batch * (k_max * 8 + 14 * 4) + nh * npl * npe * 12 + nh * (npl + npe) * 16 + spec.cells * 4


def _mirrorable(spec: FactoredSpec, mirror: bool) -> bool:
    pl, pe = spec.axis("phi_l"), spec.axis("phi_e")
    return mirror and pl.count % 2 == 0 and pl.symmetric and pe.symmetric


def tabulate_factored(spec: FactoredSpec, runtime: Any = None, *, progress: Any = None,
                      mirror: bool = True) -> FactoredTabulated:
    """The factors of ``spec`` on an OpenCL device (kernels/ft_factored.h after ft_tab.h's setup
    passes). With ``mirror`` (B → −B, MODEL.md §8.1: D and G are even in (φ_L, φ_E) together)
    only φ_L > 0 is computed where the φ axes are symmetric with an even φ_L count, and the slice
    H = √3 is copied from H = 0 (the same profile, MODEL.md §5.4).
    ``progress(values_done)`` is called after each batch. banks1994's factors are 1 (its
    formulas are closed): no kernel runs."""
    import pyopencl as cl

    from fibertab.errors import KernelError
    from fibertab.tabulate.opencl import Buffers, get_runtime

    model = spec.model_obj
    shape = spec.storage_shape
    if model.tile_segments == (0, 0):
        values = np.ones(shape, dtype=spec.dtype)
        if progress is not None:
            progress(values.size)
        return FactoredTabulated(spec, values, "closed form (no kernel)")
    from fibertab.tabulate import layout
    from fibertab.tabulate.fast import fast_program_defines

    rt = runtime if runtime is not None else get_runtime()
    prg_setup = rt.program(model.name, fast_program_defines(model, "setup"), width=1)
    prg = rt.program(model.name, fast_program_defines(model, "main", "float"))
    plan, entry = factored_plan(spec)
    _, p0, p1 = (np.float32(v) for v in model.kernel_args(spec.params))
    nh, npl, n_planes, npe = shape
    n_arcs, n_floors = model.tile_segments
    n_seg = n_arcs + n_floors
    k_max = plan.k_max
    hdr_floats = layout.header(n_arcs).size  # ft_tab.h FT_HDR
    sym = _mirrorable(spec, mirror)
    i_pl = np.arange(npl // 2, npl) if sym else np.arange(npl)
    # H = √3 is the same profile as H = 0 (MODEL.md §5.4): its slice is a copy, not computed
    hs_all = spec.heights
    same_ends = mirror and nh > 2 and hs_all[0] == 0.0 and abs(hs_all[-1] - SQRT3) < 1e-12
    n_comp = nh - 1 if same_ends else nh
    H, PL, PE = (g.ravel().astype(np.int32)
                 for g in np.meshgrid(np.arange(n_comp), i_pl, np.arange(npe), indexing="ij"))
    n_tri = H.size
    f32 = np.float32
    r = spec.axis(R_AXIS).samples
    bufs = Buffers(rt.ctx)
    buf, scratch = bufs.input, bufs.scratch

    out = np.zeros(shape, dtype=np.float32)
    try:
        ph_l = spec.axis("phi_l").samples.astype(f32)
        ph_e = spec.axis("phi_e").samples.astype(f32)
        hs = spec.heights.astype(f32)
        b_phl, b_phe, b_hs = buf(ph_l), buf(ph_e), buf(hs)
        b_th, b_tpl, b_tpe = buf(H), buf(PL), buf(PE)
        b_args = buf(plan.args)
        # padded past the last sample (kernels/ft_factored.h reads whole blocks of layout.R_BLOCK)
        b_r = buf(np.concatenate([r, np.full(layout.R_BLOCK, 1e30)]).astype(f32))
        b_rs = buf(np.sqrt(1.0 + spec.kappa * r).astype(f32))
        b_out = scratch(out.nbytes)
        phis = np.concatenate([ph_l, ph_e])
        b_seg = scratch(nh * phis.size * max(n_seg, 1) * 8)
        cpu = rt.info.kind == "cpu"  # one work item per work-group on CPUs, as fast.py launches ft_tab.h's
        cl.Kernel(prg_setup, "ft_setup_arcs")(rt.queue, (nh * phis.size,), (1,) if cpu else None, buf(phis),
                                              np.int32(phis.size), b_hs, np.int32(nh), p0, p1, b_seg)
        rows = int(max(1, min(_MAX_TRIPLES // npe, n_tri // npe)))
        batch = rows * npe
        b_hdr = scratch(batch * hdr_floats * 4)
        # (the main pass loads whole vectors of a row's nodes: FT_W floats of slack at the end)
        pad = 4 * rt.vector_width
        b_s2, b_w, b_nn = scratch(batch * k_max * 4 + pad), scratch(batch * k_max * 4 + pad), scratch(batch * 4)
        # the node slots past each triple's list (ft_tab.h ft_setup_triples), once
        cl.enqueue_fill_buffer(rt.queue, b_s2, np.float32(2.0), 0, batch * k_max * 4 + pad)
        cl.enqueue_fill_buffer(rt.queue, b_w, np.float32(0.0), 0, batch * k_max * 4 + pad)
        cl.enqueue_fill_buffer(rt.queue, b_nn, np.int32(0), 0, batch * 4)
        setup = cl.Kernel(prg_setup, "ft_setup_triples")
        planes = cl.Kernel(prg, entry)
        n_blocks = -(-npe // rt.vector_width)
        for t0 in range(0, n_tri, batch):
            count = min(batch, n_tri - t0)
            setup(rt.queue, (count // npe,), (1,) if cpu else None, b_th, b_tpl, b_tpe, np.int32(t0),
                  np.int32(count // npe), b_phl, b_phe, b_hs, np.int32(npl), np.int32(npe), b_seg, p0, p1,
                  b_args, b_hdr, b_s2, b_w, b_nn)
            planes(rt.queue, (n_blocks, count // npe), (1, 1) if cpu else None, b_th, b_tpl, np.int32(t0),
                   b_r, b_rs, np.int32(r.size), np.int32(npl), np.int32(npe), np.int32(sym), b_hdr, b_s2, b_w,
                   b_nn, b_args, b_out)
            if progress is not None:
                rt.queue.finish()
                progress(count * n_planes * (2 if sym else 1))
        cl.enqueue_copy(rt.queue, out, b_out)
        rt.queue.finish()
        if same_ends:
            out[-1] = out[0]
            if progress is not None:
                progress(out[-1].size)
    except cl.Error as exc:
        raise KernelError(f"the {model.name} factored tabulation kernel failed on {rt.info.name}: {exc}") from None
    finally:
        rt.queue.finish()
        bufs.release()
    return FactoredTabulated(spec, out.astype(spec.dtype, copy=False), rt.info.name)
