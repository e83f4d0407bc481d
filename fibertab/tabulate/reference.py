"""Tables sampled with the float64 NumPy reference (slow; for tests and benchmarks)."""

from __future__ import annotations

import numpy as np

from fibertab.tabulate.spec import TableSpec, Tabulated, storage_grid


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
