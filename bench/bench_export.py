"""Tabulation speed: the OpenCL kernels against the NumPy reference on the same cells.

    python bench/bench_export.py [--model hast2006] [--resolution 16] [--heights 5] [--exponent 20]

Both engines tabulate the same table spec (every cell), in one run; the script prints cells per
second for each and their ratio, and checks that the two tables agree.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from fibertab.tabulate.opencl import Runtime
from fibertab.tabulate import make_spec, tabulate, tabulate_reference


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="hast2006")
    ap.add_argument("--resolution", type=int, default=16, help="samples per angle axis")
    ap.add_argument("--heights", type=int, default=5)
    ap.add_argument("--exponent", type=float, default=20.0)
    ap.add_argument("--device", default=None)
    ap.add_argument("--repeat", type=int, default=3, help="OpenCL runs (the best counts)")
    args = ap.parse_args()

    r = args.resolution
    spec = make_spec(args.model, {"exponent": args.exponent}, theta_l=r, phi_l=r, theta_v=r, phi_e=r,
                     heights=args.heights)
    rt = Runtime(args.device)
    tabulate(spec, rt)  # build the program and warm up
    cl_times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        tab = tabulate(spec, rt)
        cl_times.append(time.perf_counter() - t0)
    t_cl = min(cl_times)
    t0 = time.perf_counter()
    ref = tabulate_reference(spec)
    t_ref = time.perf_counter() - t0
    err = max(float(np.abs(tab.channels[c].astype(np.float64) - ref.channels[c]).max()) for c in spec.channels)

    shape = " x ".join(str(a.count) for a in spec.axes)
    print(f"model {args.model}, exponent {args.exponent:g}, table {shape} = {spec.cells} cells")
    print(f"machine: {platform.processor() or platform.machine()}, OpenCL device: {rt.info.name} ({rt.info.platform})")
    print(f"OpenCL     {t_cl:9.3f} s  {spec.cells / t_cl / 1e6:10.3f} M cells/s  (best of {args.repeat})")
    print(f"NumPy ref  {t_ref:9.3f} s  {spec.cells / t_ref / 1e6:10.3f} M cells/s")
    print(f"ratio      {t_ref / t_cl:9.1f} x   max |OpenCL - reference| = {err:.2e}")


if __name__ == "__main__":
    main()
