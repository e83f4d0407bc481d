"""The fast kernel's host side (kernels/ft_tab.h): its shared quadrature nodes, its power
polynomials and build options, the (θ_L, θ_V) pairs and (H, φ_L, φ_E) triples it computes, and
the launches that write the output in place."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fibertab.errors import KernelError
from fibertab.models.base import Model, Params
from fibertab.tabulate._pages import _can_populate_late, _populate, output_array
from fibertab.tabulate import layout
from fibertab.tabulate.build import kernel_args, model_defines
from fibertab.tabulate.opencl import Buffers, Runtime, c_floats
from fibertab.tabulate.spec import Progress, TableSpec, Tabulated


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
#: the largest exponent the models accept (fibertab.models.base.check_exponent): the node slots'
#: capacity of a build covers it
MAX_EXPONENT = 1e5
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


@functools.cache
def _fixed_polynomials() -> dict[str, object]:
    """The power's polynomials that no exponent changes (kernels/fibertab.h ft_exp2_neg,
    ft_pow_real): 2^f on [−½, ½] and log2(1 + u)/u on [√½ − 1, √2 − 1]."""
    # relative errors ε of log2 and exp2 move S by at most ε·|y|·2^y ≤ ε/e absolute (y = n log2 b):
    # 1e-6 is 4e-7, far below float32's own n·3e-8 and the 2e-5 tolerance
    exp2_c = _fit(np.exp2, -0.5, 0.5, 1e-6)
    lo, hi = math.sqrt(0.5) - 1.0, math.sqrt(2.0) - 1.0
    log2_c = _fit(lambda u: -_log2_1mx_over_x(-u), lo, hi, 1e-6)
    return {"FT_EXP2_N": exp2_c.size, "FT_EXP2_C": c_floats(exp2_c),
            "FT_LOG2_N": log2_c.size, "FT_LOG2_C": c_floats(log2_c), "FT_LOG1P_N": layout.LOG1P_TERMS}


#: the power's three ways (kernels/fibertab.h ft_powx), as the main kernels' names end
POWER_MODES = ("int", "real", "big")


def power_mode(n: float) -> str:
    """How the fast kernels raise to the power n: "int" (binary powering, whole n ≤ 128),
    "real" (log2/exp2, real n ≤ 128) or "big" (2^(n x Q(x)), n > 128)."""
    if float(n).is_integer() and n <= SQUARING_MAX:
        return "int"
    return "real" if n <= SQUARING_MAX else "big"


@functools.lru_cache(maxsize=256)
def _log1p_fit(n: float) -> tuple[float, ...]:
    """Q(x) = log2(1 − x)/x on [0, 24/n] to 2e-9 relative: at most LOG1P_TERMS coefficients
    (degree 7 suffices from n = 128 on, fewer for larger n)."""
    q = _fit(_log2_1mx_over_x, 0.0, 24.0 / n, 2e-9, max_degree=layout.LOG1P_TERMS - 1)
    return tuple(float(c) for c in q)


def power_args(n: float) -> dict[str, object]:
    """The power's slots of the argument block for exponent n (kernels/fibertab.h ft_args)."""
    mode = power_mode(n)
    out: dict[str, object] = {"mode": POWER_MODES.index(mode)}
    if mode == "int":
        # bases whose power is below 2^-100 count as 0 (no denormals in the squaring)
        out.update({"n_int": int(n), "b_min": 2.0 ** (-100.0 / n) if n > 0 else 0.0})
    elif mode == "big":
        q = _log1p_fit(float(n))
        out.update({"x_cut": 24.0 / n, "log1p_n": len(q), "log1p_c": q})
    return out


def fast_program_defines(model: Model, kind: str = "main", precision: str = "float") -> dict[str, object]:
    """The ``-D`` build options of the fast kernels' programs (kernels/ft_tab.h): ``kind``
    "setup" (the setup passes alone) or "main" (the main pass, whose output has ``precision``)."""
    return dict(_fast_program_defines(model, kind, "float" if kind == "setup" else precision))


@functools.cache
def _fast_program_defines(model: Model, kind: str, precision: str, rule: SharedNodes = SHARED_NODES) -> dict[str, object]:
    """:func:`fibertab.tabulate.build.model_defines` and the fixed power polynomials, the layouts
    of the pair data and the triple header, the shared nodes' Gauss–Legendre rule and growth, the
    node slots' capacity (enough for every exponent up to 1e5), the output's pixel type and the
    factored kernel's r samples per pass (kernels/ft_factored.h)."""
    n_arcs, n_floors = model.tile_segments
    x, w = np.polynomial.legendre.leggauss(rule.nodes)
    defines = {**model_defines(model), "FT_FAST": 1, **_fixed_polynomials(), **layout.PAIR.defines(),
               **layout.header(n_arcs).defines(),
               "FT_Q_M": rule.nodes, "FT_Q_X": c_floats(x), "FT_Q_WT": c_floats(w),
               "FT_Q_G": f"{rule.growth:.9e}f", "FT_K_CAP": max(1, rule.slots(MAX_EXPONENT, n_arcs, n_floors)),
               "FT_OUT_HALF": int(precision == "half"), "FT_R_BLOCK": layout.R_BLOCK}
    if kind == "setup":
        defines["FT_SETUP_ONLY"] = 1
    return defines


@dataclass(frozen=True)
class FastPlan:
    """How the fast kernel tabulates one parameter set: which main kernel, its node slots and
    the argument block."""

    shared: bool  # shared nodes per triple (else per-cell quadrature)
    k_max: int  # node slots per triple
    kernel: str  # the main kernel's name (kernels/ft_tab.h FT_MAIN_ENTRY)
    args: NDArray[np.float32]


def fast_plan(model: Model, params: Params, quantity: str, rule: SharedNodes = SHARED_NODES) -> FastPlan:
    n = float(model.kernel_args(params)[0])
    lobe = getattr(params, "lobe", "phong")
    n_arcs, n_floors = model.tile_segments
    shared = n_arcs > 0 and rule.applies(lobe, n)  # a profile to integrate
    k_max = rule.slots(n, n_arcs, n_floors) if shared else 1
    power = power_args(n)
    if shared or n_arcs == 0:
        kernel = f"ft_tabulate_fast_{power_mode(n)}"
    else:  # one per-cell kernel, the power's way from the block (whole n by its bit loop)
        kernel = "ft_tabulate_cells"
        power["mode"] = 3 if power["mode"] == 0 else power["mode"]
    args = kernel_args(model, params, quantity, **power, shared=int(shared),
                       w0=rule.width(n) if shared else 0.0, k_max=k_max)
    return FastPlan(shared, k_max, kernel, args)


@dataclass(frozen=True)
class _Symmetry:
    """Which mirrors of MODEL.md §8.1 the fast kernel uses for a spec."""

    b: bool  # B → −B: (φ_L, φ_E) → (−φ_L, −φ_E); compute φ_L > 0 only
    t: bool  # T → −T: (θ_L, θ_V) → (−θ_L, −θ_V); compute θ_L > 0 only


def _symmetry(spec: TableSpec, mirror: bool) -> _Symmetry:
    def mirrorable(first: str, second: str) -> bool:
        a, b = spec.axis(first), spec.axis(second)
        return (mirror and not a.folded and not b.folded and a.count % 2 == 0
                and a.symmetric and b.symmetric)

    return _Symmetry(b=mirrorable("phi_l", "phi_e"), t=mirrorable("theta_l", "theta_v"))


@dataclass
class _Pairs:
    """The (θ_L, θ_V) pairs the fast kernel computes (kernels/ft_tab.h ft_tabulate_fast)."""

    floats: NDArray  # layout.PAIR per pair, float32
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
    slot = layout.PAIR.offsets
    f = np.zeros((tl.size, layout.PAIR.size))
    f[:, slot["theta_l"]], f[:, slot["theta_v"]] = tl, tv
    f[:, slot["l_t"]], f[:, slot["rho_l"]] = np.sin(tl), np.cos(tl)
    f[:, slot["v_t"]], f[:, slot["rho_v"]] = np.sin(tv), np.cos(tv)
    f[:, slot["x0"]] = 2.0 * np.sin(0.5 * (tl + tv)) ** 2  # x0 = 1 − cos(θ_L + θ_V)
    f[:, slot["a2"]] = 2.0 * f[:, slot["rho_l"]] * f[:, slot["rho_v"]]
    diffuse = model.pair_diffuse(spec.params, f[:, slot["rho_l"]])
    if diffuse is not None:  # a model without a profile: the diffuse of the pair alone
        f[:, slot["diffuse"]] = diffuse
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


def _tabulate_fast(spec: TableSpec, rt: Runtime, chunk: int | None, progress: Progress | None,
                   mirror: bool, extra_defines: dict[str, object] | None = None) -> Tabulated:
    """kernels/ft_tab.h over ``spec``: the (H, φ) setup, then per batch of triples their setup
    and the main pass, which writes every value (and its mirror images) in place into the
    output arrays; peak memory is the output plus one batch's nodes."""
    import pyopencl as cl

    model = spec.model_obj
    extra = extra_defines or {}
    prg_setup = rt.program(model.name, {**fast_program_defines(model, "setup"), **extra}, width=1)
    prg = rt.program(model.name, {**fast_program_defines(model, "main", spec.precision), **extra})
    plan = fast_plan(model, spec.params, spec.quantity)
    _, p0, p1 = (np.float32(v) for v in model.kernel_args(spec.params))
    nh, ntl, ntv, npl, npe = spec.storage_shape
    sym = _symmetry(spec, mirror)
    # the θ_L ↔ θ_V swap of the shared-node sum, where both θ axes are the same
    swap = (sym.t and plan.shared
            and np.array_equal(spec.axis("theta_l").samples, spec.axis("theta_v").samples))
    pairs = _pairs(spec, sym, swap)
    tri_h, tri_pl, tri_pe, tri_off, tri_moff = _triples(spec, sym)
    n_pair, n_tri = pairs.off.size, tri_off.size
    # (θ_L, θ_V) cells per pair on average, times the B → −B image: cells each triple fills
    cells_per_triple = pairs.cells * (2 if sym.b else 1)
    k_max = plan.k_max
    n_arcs, n_floors = model.tile_segments
    n_seg = n_arcs + n_floors  # intervals per (H, φ) (kernels/ft_tab.h FT_N_SEG)
    hdr_floats = layout.header(n_arcs).size  # a triple's header (FT_HDR)

    # map the output's pages batch by batch, each while the kernel computes the batch before it
    late = _can_populate_late()
    out = {c: output_array(spec.cells, spec.dtype, populate=not late) for c in spec.channels}
    mf = cl.mem_flags
    f32 = np.float32
    bufs = Buffers(rt.ctx)
    buf, scratch = bufs.input, bufs.scratch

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
        b_args = buf(plan.args)
        # one work item per work-group on CPUs: PoCL's own choices packed whole rows into few
        # groups (a core idle, the default table 10x slower) and gave each setup group of many
        # items private node lists of their own (2.5x slower); and a local size that depends on
        # the table would compile each kernel again for each new size
        cpu = rt.info.kind == "cpu"
        # per (H, φ): the visible interval of every arc and floor, φ_L rows then φ_E rows
        phis = np.concatenate([ph_l, ph_e])
        b_seg = scratch(nh * phis.size * max(n_seg, 1) * 8)
        if n_seg:
            cl.Kernel(prg_setup, "ft_setup_arcs")(
                rt.queue, (nh * phis.size,), (1,) if cpu else None, buf(phis), np.int32(phis.size), b_hs,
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
        main = cl.Kernel(prg, plan.kernel)
        n_blocks = -(-npe // rt.vector_width)
        local = (1, 1) if cpu else None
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
                  b_phl, b_phe, b_hs, np.int32(npl), np.int32(npe), b_seg, p0, p1, b_args,
                  b_hdr, b_s2, b_w, b_nn)
            main(rt.queue, (n_blocks, count // row), local, b_pair, b_poff, b_pmoff, b_rho2,
                 b_poff2, b_pmoff2, np.int32(n_pair), b_toff, b_tmoff, np.int32(t0), np.int32(npe), b_hdr, b_s2,
                 b_w, b_nn, b_args, *outs)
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
        bufs.release()
        for b in outs:
            b.release()
    shape = spec.image_shape
    return Tabulated(spec, {c: v.reshape(shape) for c, v in out.items()}, rt.info.name)
