"""Pixel variance of a specular-only fibre sphere, with the tables' importance sampling and
without it (cosine sampling, what the Mitsuba plugin did before), at equal samples per pixel.

    python bench/bench_sampling.py [--exponents 20,200] [--size 40] [--samples 20] [--draws 400]
                                   [--table FILE] [--mitsuba]

The scene: an orthographic view (V = +z) of the unit sphere wound with fibres around its vertical
axis, k_d = 0, k_s = 1, H = 0.8, under a uniform environment of radiance 1, one bounce, every
sample drawn by the BSDF (no light sampling): each pixel estimates ∫ f_r (N·L) dω_L, the
specular albedo towards the camera. For each exponent a 4-D hast2006 table with the default
angle axes is tabulated (or --table is used), ``--draws`` samples per pixel are drawn with
``Table.sample(strategy="mis")`` and with ``strategy="cosine"``, and the script prints, over
the pixels inside the sphere, the mean variance of a pixel rendered with ``--samples`` samples
(var(weight) / n), its ratio, and the median samples per pixel for a 1% relative error
(var(weight) / (0.01·mean)²). ``--mitsuba`` repeats the measurement through the Mitsuba
plugin in llvm_ad_rgb (the ``direct`` integrator with BSDF samples only), where Dr.Jit's LLVM
backend is available.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from fibertab.frame import tbn_from_tangent_normal, to_fibre_frame
from fibertab.loaders.table import Table, from_tabulated, load

H = 0.8


def sphere(size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    x, y = np.meshgrid(c, c)
    r2 = x * x + y * y
    inside = r2 < 0.9
    n = np.stack([x, y, np.sqrt(np.clip(1.0 - r2, 0.0, None))], axis=-1)[inside]
    tangent = np.stack([-n[:, 2], np.zeros(len(n)), n[:, 0]], axis=-1)
    view = to_fibre_frame(np.array([0.0, 0.0, 1.0]), tbn_from_tangent_normal(tangent, n))
    return view, n, tangent


def weights(table: Table, view: np.ndarray, draws: int, strategy: str, rng: np.random.Generator) -> np.ndarray:
    """[pixels, draws] estimator values f·cos/pdf (the environment is 1)."""
    out = np.empty((len(view), draws))
    block = max(1, 200_000 // draws)
    for s in range(0, len(view), block):
        v = np.repeat(view[s:s + block, None, :], draws, axis=1)
        _, _, w = table.sample(v, rng.random(v.shape), 0.0, 1.0, H, strategy=strategy)
        out[s:s + block] = w[..., 0]
    return out


def report(name: str, w_mis: np.ndarray, w_cos: np.ndarray, n: int) -> list[str]:
    v_mis, v_cos = w_mis.var(axis=1) / n, w_cos.var(axis=1) / n
    mean = w_cos.mean(axis=1)
    lit = mean > 1e-4
    need_mis = np.median(w_mis.var(axis=1)[lit] / (0.01 * mean[lit]) ** 2)
    need_cos = np.median(w_cos.var(axis=1)[lit] / (0.01 * mean[lit]) ** 2)
    ratio = v_cos[lit].mean() / v_mis[lit].mean()
    # both estimate the same integral: the sphere's mean pixel, with its standard error
    m_mis, m_cos = w_mis.mean(), w_cos.mean()
    e_mis, e_cos = w_mis.std() / np.sqrt(w_mis.size), w_cos.std() / np.sqrt(w_cos.size)
    return [f"  {name}: mean pixel variance at {n} spp: cosine {v_cos[lit].mean():.3e}, "
            f"lobe+cosine MIS {v_mis[lit].mean():.3e}: {ratio:,.0f}x lower",
            f"  {name}: median spp for 1% error: cosine {need_cos:,.0f}, MIS {need_mis:.3g}",
            f"  {name}: mean over the sphere: cosine {m_cos:.5f} ± {e_cos:.5f}, MIS {m_mis:.5f} ± {e_mis:.5f}"]


def mitsuba_variance(path: str, size: int, n: int, renders: int) -> tuple[float, float] | None:
    try:
        import mitsuba as mi

        mi.set_variant("llvm_ad_rgb")
    except Exception as exc:  # no LLVM backend here
        print(f"  mitsuba llvm_ad_rgb unavailable: {exc}")
        return None
    import fibertab.loaders.mitsuba_plugin as plugin

    plugin.register()
    out = []
    for strategy in ("mis", "cosine"):
        scene = mi.load_dict({
            "type": "scene",
            "integrator": {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1},
            "sensor": {"type": "orthographic",
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": size, "height": size, "pixel_format": "luminance",
                                "rfilter": {"type": "box"}},
                       "sampler": {"type": "independent", "sample_count": n}},
            "sky": {"type": "constant", "radiance": 1.0},
            "ball": {"type": "sphere", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], 90),
                     "bsdf": {"type": "fibertab", "filename": path, "height": H, "diffuse_reflectance": 0.0,
                              "specular_reflectance": 1.0, "sampling": strategy}},
        })
        imgs = np.stack([np.array(mi.render(scene, seed=k))[..., 0] for k in range(renders)])
        c = (np.arange(size) + 0.5) / size * 2.0 - 1.0
        x, y = np.meshgrid(c, c)
        inside = (x * x + y * y) < 0.8
        out.append(float(imgs.var(axis=0)[inside].mean()))
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--exponents", default="20,200")
    ap.add_argument("--size", type=int, default=40)
    ap.add_argument("--samples", type=int, default=20, help="samples per pixel of the compared renders")
    ap.add_argument("--draws", type=int, default=400, help="samples per pixel drawn to measure the variance")
    ap.add_argument("--table", default=None, help="use this table file instead of tabulating")
    ap.add_argument("--mitsuba", action="store_true")
    ap.add_argument("--renders", type=int, default=24, help="independent Mitsuba renders per strategy")
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    view, _, _ = sphere(args.size)
    print(f"bench_sampling on {platform.processor() or platform.machine()}: {len(view)} sphere pixels, "
          f"k_d = 0, k_s = 1, H = {H}, {args.draws} draws per pixel")
    tables: list[tuple[str, Table, str | None]] = []
    if args.table:
        tables.append((args.table, load(args.table), args.table))
    else:
        from fibertab.tabulate import make_spec, tabulate

        for n in (float(x) for x in args.exponents.split(",")):
            t0 = time.perf_counter()
            tab = tabulate(make_spec("hast2006", {"exponent": n}, height=H))
            table = from_tabulated(tab)
            print(f"  tabulated n = {n:g}: {'x'.join(map(str, table.shape))} in {time.perf_counter() - t0:.1f} s")
            path = None
            if args.mitsuba:
                import tempfile

                from fibertab.io.exrio import write_table

                path = str(write_table(tempfile.mkdtemp() + f"/n{n:g}.exr", tab))
            tables.append((f"n = {n:g}", table, path))
    for name, table, path in tables:
        t0 = time.perf_counter()
        table.sampler("radiance")
        build = time.perf_counter() - t0
        w_mis = weights(table, view, args.draws, "mis", rng)
        w_cos = weights(table, view, args.draws, "cosine", rng)
        print(f"  {name}: sampler built in {build:.2f} s, {table.sampler('radiance').nbytes / 2**20:.1f} MiB; "
              f"largest albedo {table.max_albedo()}")
        for line in report(name, w_mis, w_cos, args.samples):
            print(line)
        if args.mitsuba and path is not None:
            res = mitsuba_variance(path, args.size, args.samples, args.renders)
            if res is not None:
                print(f"  {name}: Mitsuba llvm_ad_rgb, {args.renders} renders at {args.samples} spp: pixel variance "
                      f"cosine {res[1]:.3e}, MIS {res[0]:.3e}: {res[1] / res[0]:,.0f}x lower")


if __name__ == "__main__":
    main()
