"""Render time of the Mitsuba plugin against Mitsuba's own ``roughconductor`` on the same scene.

    python bench/bench_mitsuba.py [--variants scalar_rgb,llvm_ad_rgb] [--size 48] [--spp 8] [--table FILE] [--factored]

The scene: a sphere lit by a constant environment and one directional light, a path tracer of
depth 3 (light and BSDF sampling with MIS), the BSDF either ``roughconductor`` (GGX, α = 0.2) or
``fibertab`` (k_d = 0.3, k_s = 0.6, H = 0.8) with a 4-D table of the default angle axes
(tabulated unless --table is given), and a trivial Python BSDF (a constant cosine lobe), the
floor of what any Python plugin costs. Each render runs twice and the second time counts (the
first compiles Dr.Jit's kernels in JIT variants, builds the sampler; in a JIT variant the three
scenes then render in turn five times and each one's best counts). Prints seconds per render
and the ratios to roughconductor per variant, and the resident memory the fibertab scene added
(its table, samplers and their Dr.Jit arrays, and the scene's kernels) and what one more table
(a copy of the file, in a second scene) adds. With --factored, then the factored default and the
dense 5-D default in llvm_ad_rgb, each in a process of its own.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile

CHILD = """
import sys, time, json
import mitsuba as mi
mi.set_variant(sys.argv[1])
import fibertab.loaders.mitsuba_plugin as plugin
plugin.register()
size, spp, path = int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
def scene(bsdf):
    return mi.load_dict({
        "type": "scene", "integrator": {"type": "path", "max_depth": 3},
        "sensor": {"type": "perspective", "fov": 30,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": size, "height": size, "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": spp}},
        "sky": {"type": "constant", "radiance": 0.5},
        "sun": {"type": "directional", "direction": [-0.3, -0.5, -0.8], "irradiance": 2.0},
        "ball": {"type": "sphere", "bsdf": bsdf}})
class Trivial(mi.BSDF):
    # the least a Python BSDF does: a constant cosine lobe (the floor of the trampolines' cost)
    def __init__(self, props):
        mi.BSDF.__init__(self, props)
        self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        self.m_components = [self.m_flags]
    def sample(self, ctx, si, s1, s2, active=True):
        bs = mi.BSDFSample3f()
        bs.wo = mi.warp.square_to_cosine_hemisphere(s2)
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = mi.UInt32(0)
        return bs, mi.Color3f(0.5)
    def eval(self, ctx, si, wo, active=True):
        return mi.Color3f(0.5) * mi.warp.square_to_cosine_hemisphere_pdf(wo)
    def pdf(self, ctx, si, wo, active=True):
        return mi.warp.square_to_cosine_hemisphere_pdf(wo)
    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)
    def to_string(self):
        return "Trivial"
mi.register_bsdf("trivial_python", lambda props: Trivial(props))
def rss():  # resident memory now, bytes
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * __import__("os").sysconf("SC_PAGE_SIZE")
out = {}
scalar = sys.argv[1].startswith("scalar")
def render(sc, k):
    t0 = time.perf_counter()
    img = mi.render(sc, seed=k)
    if not scalar:  # the LLVM backend runs kernels asynchronously: wait for the image
        import drjit as dr
        dr.eval(img)
        dr.sync_thread()
    return time.perf_counter() - t0
scenes = {}
for name, bsdf in (("roughconductor", {"type": "roughconductor", "alpha": 0.2}),
                   ("trivial_python", {"type": "trivial_python"}),
                   ("fibertab", {"type": "fibertab", "filename": path, "height": 0.8,
                                 "diffuse_reflectance": 0.3, "specular_reflectance": 0.6})):
    if name == "fibertab":
        import gc; gc.collect()
        before = rss()
    scenes[name] = scene(bsdf)
    render(scenes[name], 0)  # compiles the kernels (JIT), builds the sampler
    if name == "fibertab":
        out["rss"] = rss() - before  # the table, its samplers and their arrays, and the scene's kernels
# the renders timed in turn, round after round (a busy spell of the shared CPU hits them alike);
# each scene's best round counts
for name in scenes:
    out[name] = float("inf")
for k in range(1 if scalar else 5):
    for name, sc in scenes.items():
        out[name] = min(out[name], render(sc, k + 1))
# one more table (a copy of the file: a table of its own) in a scene of its own, the kernels compiled
import shutil, tempfile, os
copy = os.path.join(tempfile.mkdtemp(), "copy.exr")
shutil.copy(path, copy)
before = rss()
sc2 = scene({"type": "fibertab", "filename": copy, "height": 0.8, "diffuse_reflectance": 0.3,
             "specular_reflectance": 0.6})
for k in range(2):
    img = mi.render(sc2, seed=k)
    mi.Float(0) if sys.argv[1].startswith("scalar") else __import__("drjit").eval(img)
out["rss_table"] = rss() - before
print(json.dumps(out))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", default="scalar_rgb,llvm_ad_rgb")
    ap.add_argument("--size", type=int, default=48)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--table", default=None)
    ap.add_argument("--factored", action="store_true",
                    help="also the factored default (make_spec(factored=True)) and the dense 5-D default, in llvm_ad_rgb")
    args = ap.parse_args()
    import json

    path = args.table
    tables = []
    if path is None:
        from fibertab.io.exrio import write_any, write_table
        from fibertab.tabulate import make_spec, tabulate

        folder = tempfile.mkdtemp()
        path = str(write_table(os.path.join(folder, "silk.exr"), tabulate(make_spec(height=0.8))))
        if args.factored:
            tables = [("the factored default (5-D)", str(write_any(os.path.join(folder, "silk-factored.exr"),
                                                                     tabulate(make_spec(factored=True))))),
                      ("the dense default (5-D)", str(write_table(os.path.join(folder, "silk-5d.exr"),
                                                                  tabulate(make_spec()))))]
    print(f"bench_mitsuba on {platform.processor() or platform.machine()}: sphere {args.size}x{args.size}, "
          f"{args.spp} spp, path depth 3, table {path}")
    runs = [(v, path, None) for v in args.variants.split(",")]
    runs += [("llvm_ad_rgb", p, label) for label, p in tables]
    for variant, table, label in runs:
        proc = subprocess.run([sys.executable, "-c", CHILD, variant, str(args.size), str(args.spp), table],
                              capture_output=True, text=True, timeout=3600)
        name = variant if label is None else f"{variant}, {label}"
        if proc.returncode != 0:
            print(f"  {name}: failed: {proc.stderr.strip().splitlines()[-1] if proc.stderr else proc.returncode}")
            continue
        t = json.loads(proc.stdout.strip().splitlines()[-1])
        r = t["roughconductor"]
        print(f"  {name}: roughconductor {r:.3f} s, fibertab {t['fibertab']:.3f} s: {t['fibertab'] / r:.1f}x; "
              f"a trivial Python BSDF {t['trivial_python']:.3f} s: {t['trivial_python'] / r:.1f}x; "
              f"resident memory: the fibertab scene {t['rss'] / 2**20:.0f} MiB, one more table "
              f"{t['rss_table'] / 2**20:.0f} MiB")


if __name__ == "__main__":
    main()
