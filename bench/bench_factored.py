"""Factored tables against the dense default: size, accuracy and tabulation time, in one run.

    python bench/bench_factored.py            # Markdown tables on stdout

* Accuracy: 20 000 points uniform over (θ_L, φ_L, θ_V, φ_E, H) ∈ (−π/2, π/2)⁴ × [0, √3] (seed 0,
  as `fibertab validate` draws them), each table's lookup against the float64 reference of
  hast2006 (n = 20); errors as fractions of the dense default's peaks (its largest stored values),
  the same for every table.
* Time: `tabulate()` of the dense default and of the factored default, alternately, after a
  warm-up that builds both programs; the smallest and the median of the repetitions, and their
  ratios. The machine's cores are shared with other work: compare the ratios, not the seconds.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fibertab.loaders.table import from_tabulated  # noqa: E402
from fibertab.models import get_model  # noqa: E402
from fibertab.tabulate import make_spec, tabulate  # noqa: E402
from fibertab.tabulate.opencl import get_runtime  # noqa: E402

POINTS = 20000
REPEATS = 7
#: about 64 MB: the resolution that brings the RMS to ≤ 0.05 % of the peak in both channels
LARGE = dict(phi_l=128, phi_e=128, heights=48, r_samples=20)


def points(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    half = 0.5 * math.pi
    return [rng.uniform(np.nextafter(-half, half), half, n) for _ in range(4)] + \
           [rng.uniform(np.nextafter(0.0, 1.0), math.sqrt(3.0), n)]


def main() -> None:
    rt = get_runtime()
    dense_spec = make_spec("hast2006")
    fac_spec = make_spec("hast2006", factored=True)
    large_spec = make_spec("hast2006", factored=True, **LARGE)
    tabulate(make_spec("hast2006", theta_l=4, phi_l=4, theta_v=4, phi_e=4, heights=2), rt)  # build both
    tabulate(make_spec("hast2006", factored=True, phi_l=4, phi_e=4, heights=2, r_samples=3), rt)

    dense_t, fac_t = [], []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        dense = tabulate(dense_spec, rt)
        t1 = time.perf_counter()
        fac = tabulate(fac_spec, rt)
        t2 = time.perf_counter()
        dense_t.append(t1 - t0)
        fac_t.append(t2 - t1)
    t0 = time.perf_counter()
    large = tabulate(large_spec, rt)
    large_t = time.perf_counter() - t0

    x = points(POINTS)
    d_ref, s_ref = get_model("hast2006").evaluate(*x)
    ref = np.stack([d_ref, s_ref], axis=-1)
    dense_table = from_tabulated(dense)
    peaks = dense_table.peaks
    rows = []
    for name, spec, tab in (("dense default", dense_spec, dense_table), ("factored default", fac_spec, fac),
                            ("factored, about 64 MB", large_spec, large)):
        table = tab if name == "dense default" else from_tabulated(tab)
        err = np.abs(table.eval_angles(*x) - ref) / peaks
        rms, mx = np.sqrt((err ** 2).mean(axis=0)), err.max(axis=0)
        shape = " x ".join(str(a.count) for a in spec.axes)
        size = spec.cells * 2 * 4 if name == "dense default" else spec.nbytes
        rows.append(f"| {name} | {shape}{'' if name == 'dense default' else ' (+ D plane)'} | {size / 1e6:.2f} MB "
                    f"| {rms[0]:.3%} | {mx[0]:.2%} | {rms[1]:.3%} | {mx[1]:.2%} |")
    print(f"Accuracy over {POINTS} uniform random points against the float64 reference (hast2006, n = 20), "
          f"errors as fractions of the dense default's peaks ({peaks[0]:.4g}, {peaks[1]:.4g}); sizes uncompressed:")
    print()
    print("| table | axes | size | diffuse RMS | diffuse max | specular RMS | specular max |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(r)
    print()
    print(f"Tabulation on {rt.info.name}, {REPEATS} alternating runs (seconds):")
    print()
    print("| table | smallest | median | ratio to dense (smallest) | ratio to dense (median) |")
    print("|---|---|---|---|---|")
    dmin, dmed = min(dense_t), float(np.median(dense_t))
    fmin, fmed = min(fac_t), float(np.median(fac_t))
    print(f"| dense default ({dense_spec.cells / 1e6:.1f} M cells) | {dmin:.3f} | {dmed:.3f} | 1 | 1 |")
    print(f"| factored default ({fac_spec.cells / 1e6:.2f} M values) | {fmin:.3f} | {fmed:.3f} | {fmin / dmin:.3f} "
          f"| {fmed / dmed:.3f} |")
    print(f"| factored, about 64 MB ({large_spec.cells / 1e6:.1f} M values, one run) | {large_t:.3f} | | "
          f"{large_t / dmin:.3f} | |")


if __name__ == "__main__":
    main()
