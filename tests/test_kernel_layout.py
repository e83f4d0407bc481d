"""The host–kernel layouts are defined once, in fibertab/tabulate/layout.py and the models, and
the two sides agree: the kernels define none of them themselves, use only slots the host defines,
and what a built kernel writes and reads by those names is what the host means by them (the
tile of each model against its Python profile, a triple's header against the reference)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from fibertab.models import MODELS, hast2006, poulin1990
from fibertab.tabulate import layout, program_defines
from fibertab.tabulate.opencl import kernel_dir

SOURCES = sorted(kernel_dir().glob("*.cl")) + sorted(kernel_dir().glob("*.h"))
#: the defines the host owns (layout.py and Model.tile_segments / tile_occluders)
OWNED = re.compile(r"#\s*define\s+(FT_(?:A|P|H)_\w+|FT_A_LEN|FT_PAIR|FT_HDR|FT_N_ARCS|FT_N_FLOORS|FT_MAX_OCC|FT_R_BLOCK)\b")


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.name)
def test_kernels_define_no_layout_of_their_own(path):
    assert OWNED.findall(path.read_text()) == []


def test_kernels_use_only_slots_the_host_defines():
    defined = {**layout.ARGS.defines(), **layout.PAIR.defines(), **layout.header(2).defines()}
    used = set()
    for path in SOURCES:
        used |= set(re.findall(r"\b(FT_(?:A|P|H)_[A-Z0-9_]+)\b", path.read_text()))
    assert used and used <= set(defined), sorted(used - set(defined))
    # and every slot the host fills is read by some kernel
    assert {k for k in defined if k[3] in "APH" and k[4] == "_"} <= used


def _probe_tile(runtime, model, hs, p0, p1):
    import pyopencl as cl

    m = MODELS[model]
    prg = runtime.program(model, program_defines(m, "setup"), width=1)
    n_arcs, n_floors = m.tile_segments
    per = 1 + (n_arcs + n_floors) * (5 + 2 * m.tile_occluders)
    hs = np.asarray(hs, np.float32)
    mf = cl.mem_flags
    b_hs = cl.Buffer(runtime.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=hs)
    out = np.empty(hs.size * per, np.float32)
    b_out = cl.Buffer(runtime.ctx, mf.WRITE_ONLY, size=out.nbytes)
    cl.Kernel(prg, "ft_probe_tile")(runtime.queue, (hs.size,), (1,), b_hs, np.int32(hs.size), np.float32(p0),
                                    np.float32(p1), b_out)
    cl.enqueue_copy(runtime.queue, out, b_out, is_blocking=True)
    return out.reshape(hs.size, per).astype(np.float64)


def _unpack(row, n_seg, n_occ_max):
    period, rest = row[0], row[1:].reshape(n_seg, 5 + 2 * n_occ_max)
    segs = []
    for r in rest:
        k = int(r[4])
        segs.append((r[:4], list(zip(r[5:5 + k], r[5 + n_occ_max:5 + n_occ_max + k]))))
    return period, segs


def _same(got, want, tol=2e-6):
    np.testing.assert_allclose(np.asarray(got, np.float64), np.asarray(want, np.float64), atol=tol, rtol=0)


def test_hast_tile_is_the_profile(runtime):
    """hast2006.cl's tile against fibertab/models/hast2006.py's profile (MODEL.md §5.2–§5.3)."""
    hs = [0.0, 0.37, 1.0, 1.5, math.sqrt(3.0)]
    rows = _probe_tile(runtime, "hast2006", hs, 0.0, 0.0)
    for H, row in zip(hs, rows):
        arcs, period = hast2006.profile(np.float64(np.float32(H)))
        got_p, segs = _unpack(row, 2, MODELS["hast2006"].tile_occluders)
        _same(got_p, period)
        assert len(segs) == len(arcs)
        for (c, occ), arc in zip(segs, arcs):
            _same(c, [arc.cx, arc.cy, arc.lo, arc.hi])
            _same(occ, [(float(x), float(y)) for x, y in arc.occluders])


@pytest.mark.parametrize("d, h", [(2.0, 1.0), (4.0, 0.5), (3.0, -0.5), (2.5, 0.9)])
def test_poulin_tile_is_the_profile(runtime, d, h):
    """poulin1990.cl's tile against fibertab/models/poulin1990.py's profile (MODEL.md §4.1); an
    empty floor is an empty interval in the kernel, and no floor in the profile."""
    (row,) = _probe_tile(runtime, "poulin1990", [0.0], d, h)
    arcs, floors = poulin1990.profile(d, h)
    got_p, segs = _unpack(row, 2, MODELS["poulin1990"].tile_occluders)
    _same(got_p, d)
    (c, occ), (f, focc) = segs
    _same(c, [arcs[0].cx, arcs[0].cy, arcs[0].lo, arcs[0].hi])
    _same(occ, arcs[0].occluders)
    if floors:
        _same(f[:2], [floors[0].x0, floors[0].x1])
        _same(focc, floors[0].occluders)
    else:
        assert f[1] <= f[0]


def test_triple_header_holds_what_the_host_reads(runtime):
    """ft_setup_triples writes each header slot that layout.header names: φ_L, φ_E, 1/cos φ_L,
    1/(P cos φ_E), and J/(P cos φ_E), which is I_d at θ_L = θ_V = 0 (ρ_L = 1) of the reference."""
    import pyopencl as cl

    from fibertab.tabulate.build import kernel_args

    m = MODELS["hast2006"]
    prg = runtime.program("hast2006", program_defines(m, "setup"), width=1)
    hs = np.array([0.0, 0.8, 1.4], np.float32)
    ph_l = np.array([-1.2, -0.3, 0.4, 1.3], np.float32)
    ph_e = np.array([-1.0, 0.1, 0.9], np.float32)
    phis = np.concatenate([ph_l, ph_e])
    n_arcs = m.tile_segments[0]
    hdr_layout = layout.header(n_arcs)
    H, PL, PE = (g.ravel().astype(np.int32) for g in np.meshgrid(np.arange(3), np.arange(4), np.arange(3), indexing="ij"))
    n_tri = H.size
    mf = cl.mem_flags
    ctx, q = runtime.ctx, runtime.queue

    def ro(a):
        return cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a))

    seg = cl.Buffer(ctx, mf.READ_WRITE, size=hs.size * phis.size * n_arcs * 8)
    cl.Kernel(prg, "ft_setup_arcs")(q, (hs.size * phis.size,), (1,), ro(phis), np.int32(phis.size), ro(hs),
                                    np.int32(hs.size), np.float32(0), np.float32(0), seg)
    args = kernel_args(m, m.params_type(), "intensity", shared=0, k_max=1)
    hdr = np.empty(n_tri * hdr_layout.size, np.float32)
    b_hdr = cl.Buffer(ctx, mf.READ_WRITE, size=hdr.nbytes)
    s2, w = (cl.Buffer(ctx, mf.READ_WRITE, size=n_tri * 4) for _ in range(2))
    nn = ro(np.zeros(n_tri, np.int32))
    cl.Kernel(prg, "ft_setup_triples")(q, (n_tri // 3,), (1,), ro(H), ro(PL), ro(PE), np.int32(0), np.int32(n_tri // 3),
                                       ro(ph_l), ro(ph_e), ro(hs), np.int32(4), np.int32(3), seg, np.float32(0),
                                       np.float32(0), ro(args), b_hdr, s2, w, nn)
    cl.enqueue_copy(q, hdr, b_hdr, is_blocking=True)
    hdr = hdr.reshape(n_tri, hdr_layout.size).astype(np.float64)
    at = hdr_layout.offsets
    pl, pe, hh = ph_l[PL].astype(np.float64), ph_e[PE].astype(np.float64), hs[H].astype(np.float64)
    period = hast2006.profile(hh)[1]
    _same(hdr[:, at["phi_l"]], pl, 0)
    _same(hdr[:, at["phi_e"]], pe, 0)
    _same(hdr[:, at["inv_cl"]], 1 / np.cos(pl), 1e-5)
    _same(hdr[:, at["inv_den"]], 1 / (period * np.cos(pe)), 1e-5)
    _same(hdr[:, at["floor"]], 0.0, 0)
    i_d, _ = m.evaluate(0.0, pl, 0.0, pe, hh)
    _same(hdr[:, at["jn"]], i_d, 2e-6)
    seg_ab = hdr[:, at["seg"]:at["seg"] + 2 * n_arcs].reshape(n_tri, n_arcs, 2)
    assert (seg_ab[..., 1] >= seg_ab[..., 0]).all()  # b ≥ a: each interval clipped to empty at worst
