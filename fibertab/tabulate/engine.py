"""Sampling a spec on an OpenCL device: :func:`tabulate` hands it to the fast kernel
(:mod:`fibertab.tabulate.fast`) or the direct one (:mod:`fibertab.tabulate.direct`),
:func:`workspace_bytes` says what either needs beyond its output, and :func:`warm_up` builds
and compiles every kernel ahead (``fibertab devices --warm``).

Builds: a program depends on the model, the kernel kind and the precision only
(:func:`fibertab.tabulate.build.program_defines`), and PoCL compiles each of its kernels on the
first launch. So the first table of a kernel in a process first runs a table of 2⁴ cells (a
factored table: 2³ values) through the same kernel: what that costs is the build (from PoCL's cache, ~0.05 s, or compiled, ~1 s),
counted in :attr:`Runtime.build_seconds`, and the table's own time is its tabulation."""

from __future__ import annotations

import time
from typing import Iterator

from fibertab.errors import ParameterError
from fibertab.models import MODELS, Model, Params
from fibertab.tabulate import layout
from fibertab.tabulate.direct import DEFAULT_CHUNK, _tabulate_direct, evaluate_cl
from fibertab.tabulate.build import model_defines
from fibertab.tabulate.fast import _MAX_TRIPLES, _tabulate_fast, fast_plan, fast_program_defines
from fibertab.tabulate.opencl import Runtime, get_runtime
from fibertab.tabulate.spec import (PRECISIONS, QUANTITIES, FactoredSpec, Progress, TableSpec, Tabulated,
                                    make_factored_spec, make_spec)

#: the tabulation kernels: "fast" (kernels/ft_tab.h, the default) and "direct" (ft_entry.h)
KERNELS = ("fast", "direct")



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
    if getattr(spec, "kind", "dense") == "factored":  # docs/FORMAT.md §13: kernels/ft_factored.h
        from fibertab.tabulate.factored import tabulate_factored

        if kernel != "fast":
            raise ParameterError("a factored table is tabulated by its own kernel (after the fast kernel's setup); "
                                 "drop kernel='direct'")
        rt = runtime if runtime is not None else get_runtime()
        _compile_factored(spec, rt)  # type: ignore[arg-type]
        return tabulate_factored(spec, rt, progress=progress, mirror=mirror)  # type: ignore[arg-type,return-value]
    rt = runtime if runtime is not None else get_runtime()
    _compile(spec, rt, kernel)
    if kernel == "fast":
        return _tabulate_fast(spec, rt, chunk, progress, mirror)
    return _tabulate_direct(spec, rt, DEFAULT_CHUNK if chunk is None else chunk, progress, mirror)


#: the programs of a model: "direct" (kernels/ft_entry.h, libm powers), "setup" (the fast
#: kernel's per-(H, φ) and per-triple passes) and "main" (its main pass)
PROGRAM_KINDS = ("direct", "setup", "main")


def program_defines(model: Model, kind: str = "direct", precision: str = "float") -> dict[str, object]:
    """The ``-D`` build options of one of a model's programs (:data:`PROGRAM_KINDS`); none of
    them depends on a parameter value."""
    if kind not in PROGRAM_KINDS:
        raise ParameterError(f"unknown program kind {kind!r}; choose one of: {', '.join(PROGRAM_KINDS)}")
    if kind == "direct":
        return model_defines(model)
    return fast_program_defines(model, kind, precision)


def _kernel_key(spec: TableSpec, kernel: str) -> tuple[str, ...]:
    """What a tabulation compiles: the model's program of this kind and the kernel it launches."""
    if kernel == "direct":
        return (spec.model, "direct")
    return (spec.model, fast_plan(spec.model_obj, spec.params, spec.quantity).kernel, spec.precision)


def _tiny(spec: TableSpec) -> TableSpec:
    """A 2⁴ (× 2) table that takes the same kernels as ``spec``."""
    m = spec.model_obj
    return make_spec(m.name, spec.params, theta_l=2, phi_l=2, theta_v=2, phi_e=2,
                     heights=2 if m.has_height else None, quantity=spec.quantity, precision=spec.precision)


def _compile(spec: TableSpec, rt: Runtime, kernel: str) -> bool:
    """Build and compile the kernels ``spec`` takes, once per runtime, by a tiny table through
    them; its time goes to ``rt.build_seconds``. True if it ran."""
    key = _kernel_key(spec, kernel)
    if key in rt.compiled:
        return False
    before, t0 = rt.build_seconds, time.perf_counter()
    tiny = _tiny(spec)
    if kernel == "fast":
        _tabulate_fast(tiny, rt, None, None, True)
    else:
        _tabulate_direct(tiny, rt, DEFAULT_CHUNK, None, True)
    rt.build_seconds = before + time.perf_counter() - t0
    rt.compiled.add(key)
    return True


def _compile_factored(spec: "FactoredSpec", rt: Runtime) -> bool:
    """:func:`_compile` for a factored table: its kernel (kernels/ft_factored.h, an entry of the
    fast kernels' main program) by a 2 × 2 × 2 (× 2) factored table through it, once per
    runtime; banks1994's closed form runs none. True if it ran."""
    from fibertab.tabulate.factored import factored_plan, tabulate_factored
    from fibertab.tabulate.spec import make_factored_spec

    model = spec.model_obj
    if model.tile_segments == (0, 0):
        return False
    key = (spec.model, factored_plan(spec)[1], "float")
    if key in rt.compiled:
        return False
    before, t0 = rt.build_seconds, time.perf_counter()
    tabulate_factored(make_factored_spec(spec.model, spec.params, phi_l=2, phi_e=2, r_samples=2,
                                         heights=2 if model.has_height and spec.fixed_height is None else None,
                                         height=spec.fixed_height), rt)
    rt.build_seconds = before + time.perf_counter() - t0
    rt.compiled.add(key)
    return True


def _variants(model: Model) -> Iterator[Params]:
    """Parameters that take each of a model's fast kernels (kernels/ft_tab.h FT_MAIN_ENTRY, and
    the factored tables' kernels/ft_factored.h FT_FACTORED_ENTRY): the shared nodes with each of
    the power's three ways, and the per-cell quadrature."""
    for n in (20.0, 20.5, 200.5):  # int, real, big
        yield model.params_type(exponent=n)
    if model.tile_segments[0]:
        yield model.params_type(exponent=2.0)


def warm_up(runtime: Runtime | None = None, models: list[str] | None = None) -> tuple[int, float]:
    """Build and compile every kernel of ``models`` (default: all) on the runtime's device, for
    both precisions and both quantities' paths, and the factored tables' kernels, so that later
    processes find them in PoCL's cache (e.g. in a Dockerfile or at a worker's start). Returns (kernels compiled here, seconds)."""
    rt = runtime if runtime is not None else get_runtime()
    t0, done = time.perf_counter(), 0
    for name in models if models is not None else list(MODELS):
        m = MODELS[name]
        done += _compile(make_spec(name, None, quantity=QUANTITIES[0]), rt, "direct")
        for params in _variants(m):
            for precision in PRECISIONS:
                done += _compile(make_spec(name, params, precision=precision), rt, "fast")
            done += _compile_factored(make_factored_spec(name, params), rt)  # none for banks1994
        evaluate_cl(name, 0.1, 0.2, 0.3, 0.4, 0.5, runtime=rt)  # ft_evaluate
    return done, time.perf_counter() - t0


def workspace_bytes(spec: TableSpec, kernel: str = "fast", chunk: int | None = None) -> int:
    """Memory a tabulation needs beyond its output arrays (an upper bound): the direct kernel's
    two float32 staging chunks per channel, or the fast kernel's nodes and headers of one batch
    of triples plus its per-(H, φ) intervals and pair data."""
    if getattr(spec, "kind", "dense") == "factored":
        from fibertab.tabulate.factored import workspace_bytes_factored

        return workspace_bytes_factored(spec)  # type: ignore[arg-type]
    if kernel == "direct":
        c = max(1, min(int(DEFAULT_CHUNK if chunk is None else chunk), spec.cells))
        return 2 * 2 * len(spec.channels) * 4 * c
    model = spec.model_obj
    k_max = fast_plan(model, spec.params, spec.quantity).k_max
    nh, ntl, ntv, npl, npe = spec.storage_shape
    n_tri = nh * npl * npe
    batch = min(n_tri, max(npe, (_MAX_TRIPLES // npe) * npe))
    return (batch * (k_max * 8 + 14 * 4) + n_tri * 20 + nh * (npl + npe) * 16
            + ntl * ntv * (layout.PAIR.size * 4 + 16))
