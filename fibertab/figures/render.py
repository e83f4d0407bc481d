"""The poster's comparison: a fibre-wound torus shaded four ways under several lights.

[Poster] Figures 6 and 7 show a torus wound with silk, shaded (top to bottom) with Banks' fast
method, Poulin–Fournier, Hast's varying topology, and varying topology with a topology map,
under two lighting conditions. This module renders that grid from fibertab's own tables:

* :class:`Scene` holds what every panel shares: the torus seen by an orthographic camera
  (:mod:`fibertab.figures.torus`), each ray hit's fibre frame (T, B, N), its mathematical height
  H_math (MODEL.md §6.2, :func:`fibertab.topology.torus_height`) and its height with the
  topology map, H_eff = clamp(H_math + m, 0, √3) (§6.1, :func:`fibertab.topology.effective_height`);
* a *shader* maps fibre-frame light and view vectors and a height to (I_d, I_s):
  :class:`TableShader` looks them up in a :class:`~fibertab.loaders.table.Table` through
  :meth:`~fibertab.loaders.table.Table.eval`, the path a user's renderer takes, and
  :class:`DirectShader` evaluates the model itself (its OpenCL kernel or the NumPy reference);
* :func:`render` shades every panel: radiance = E·(k_d I_d + k_s I_s) + ambient·k_d per
  colour channel (MODEL.md §7: the intensities already hold the cosine), averaged over each
  pixel's rays;
* :func:`figure` lays the panels out at one exposure for every row (the brightest pixel just
  below white), then the difference rows (:data:`DIFFERENCES`: varying topology minus
  Poulin–Fournier, map minus no map) in diverging false colours with their scales, with the
  line where the climb wraps from √3 back to 0 (:func:`wrap_lines`) dotted.

At that line the shading is continuous (H = 0 and H = √3 are the same flat layer, MODEL.md
§5.2) but creased: H(v) of §6.2 reaches √3 with a finite slope and leaves 0 with a steep one,
so the slope of the shading along the tube jumps there, in the model itself, not the renderer.
With a map the shading steps there, because H + m is clamped, not wrapped (§6.1).

The renderer is local: no cast shadows between parts of the torus and no interreflection,
like the poster's. Rows 2–4 share the fibre geometry (Poulin–Fournier with adjacent cylinders
resting on the floor is exactly varying topology at H = 0, MODEL.md §5.4), so they agree where
the fibres lie flat, on the outer equator.

References
----------
A. Hast, "Topology maps for anisotropic shading", WSCG poster, §3–§4, Figures 4–7.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.figures.bumpmap import fibrous_map, sample_map
from fibertab.errors import FibertabError, ParameterError
from fibertab.frame import angles, tbn_from_tangent_normal, to_fibre_frame
from fibertab.models import get_model
from fibertab.models.base import Params
from fibertab.loaders.shading import shade
from fibertab.topology import TORUS_MAPPINGS, TORUS_RADIUS_RATIO, check_texels, effective_height, torus_height
from fibertab.figures.torus import Camera, Hits, Torus

__all__ = [
    "ROWS", "MODELS_NEEDED", "DEFAULT_LIGHTS", "Row", "Settings", "Scene", "Shader", "TableShader",
    "DirectShader", "Render", "RowDifference", "export_tables", "check_tables", "render", "compare",
    "interpolation_error", "error_table", "error_bound", "row_notes", "to_srgb8", "figure", "panel_origin", "write_png", "write_exr", "exr_attributes",
    "DIFFERENCES", "Difference", "difference", "figure_exposure", "figure_size", "diverging", "wrap_angles", "wrap_lines",
]

Array = NDArray[np.float64]
Progress = Callable[[int], None]


@dataclass(frozen=True)
class Row:
    """One row of the figure: a model, and whether the topology map perturbs its height."""

    key: str
    model: str
    label: str
    uses_height: bool = False
    uses_map: bool = False


#: the poster's rows, top to bottom
ROWS: tuple[Row, ...] = (
    Row("banks1994", "banks1994", "Banks: fast method"),
    Row("poulin1990", "poulin1990", "Poulin-Fournier"),
    Row("hast2006", "hast2006", "Varying topology", uses_height=True),
    Row("hast2006+map", "hast2006", "Varying topology + map", uses_height=True, uses_map=True),
)
#: the tables the figure needs, one per model
MODELS_NEEDED: tuple[str, ...] = ("banks1994", "poulin1990", "hast2006")

#: light directions in view space (x right, y up, z towards the viewer): upper left front, and
#: low from the right, so that the highlight crosses the inner side where the topology climbs
DEFAULT_LIGHTS: tuple[tuple[float, float, float], ...] = ((-0.45, 0.75, 1.0), (1.0, 0.3, 0.5))


def _unit(v: ArrayLike, what: str) -> Array:
    v = np.asarray(v, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ParameterError(f"{what} must be 3 finite numbers; got {v.tolist()}")
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ParameterError(f"{what} must not be the zero vector")
    return v / n


def _colour(c: ArrayLike, what: str) -> Array:
    c = np.asarray(c, dtype=np.float64)
    if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0.0):
        raise ParameterError(f"{what} must be 3 finite numbers ≥ 0 (linear R, G, B); got {c.tolist()}")
    return c


@dataclass(frozen=True)
class Settings:
    """What a render looks like; panel sizes are in pixels, light directions in view space."""

    width: int = 320
    height: int = 256
    samples: int = 2  # rays per pixel along each image axis
    elevation: float = 55.0  # camera elevation above the torus' plane, degrees (55: the inner side shows)
    lights: tuple[tuple[float, float, float], ...] = DEFAULT_LIGHTS
    light_intensity: float = 1.0
    diffuse: tuple[float, float, float] = (0.9, 0.19, 0.125)  # k_d (albedo, shaded as k_d/π), linear RGB: red silk
    specular: tuple[float, float, float] = (0.9, 0.85, 0.75)  # k_s, linear RGB
    ambient: float = 0.016  # times k_d, so that unlit fibres are not black
    background: tuple[float, float, float] = (0.015, 0.015, 0.018)
    topology: str = "geometric"  # H_math: "geometric" (§6.2) or "linear" (β = 60°·s, A5)
    map_repeat: tuple[int, int] = (4, 1)  # map tiles around the ring and around the tube

    def __post_init__(self) -> None:
        if not self.lights:
            raise ParameterError("give at least one light direction")
        lights = tuple(tuple(float(x) for x in _unit(l, f"light {i + 1}")) for i, l in enumerate(self.lights))
        object.__setattr__(self, "lights", lights)
        for name in ("diffuse", "specular", "background"):
            object.__setattr__(self, name, tuple(float(x) for x in _colour(getattr(self, name), f"the {name} colour")))
        for name in ("light_intensity", "ambient"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ParameterError(f"{name.replace('_', ' ')} must be a finite number ≥ 0; got {value}")
            object.__setattr__(self, name, value)
        if self.topology not in TORUS_MAPPINGS:
            raise ParameterError(f"unknown topology mapping {self.topology!r}; choose one of: {', '.join(TORUS_MAPPINGS)}")
        rep = tuple(self.map_repeat)
        if len(rep) != 2 or any(isinstance(n, bool) or int(n) != n or not 1 <= n <= 1024 for n in rep):
            raise ParameterError(f"map_repeat takes two whole numbers in [1, 1024]; got {self.map_repeat!r}")
        object.__setattr__(self, "map_repeat", (int(rep[0]), int(rep[1])))
        self.camera  # validates the sizes

    @property
    def camera(self) -> Camera:
        return Camera(self.width, self.height, self.elevation, self.samples)

    def as_dict(self) -> dict[str, Any]:
        return {"width": self.width, "height": self.height, "samples": self.samples, "elevation": self.elevation,
                "lights_view_space": [list(l) for l in self.lights], "light_intensity": self.light_intensity,
                "diffuse": list(self.diffuse), "specular": list(self.specular), "ambient": self.ambient,
                "background": list(self.background), "topology": self.topology,
                "map_repeat": list(self.map_repeat)}


class Scene:
    """The shared geometry of every panel: ray hits, fibre frames and heights (computed once)."""

    def __init__(self, settings: Settings, topology_map: ArrayLike | None = None) -> None:
        self.settings = settings
        self.torus = Torus()
        self.hits: Hits = settings.camera.cast(self.torus)
        #: the topology map's texels, [rows along the fibres, columns across them]
        self.map = fibrous_map() if topology_map is None else np.asarray(topology_map, dtype=np.float64)
        if self.map.ndim != 2 or self.map.size < 4:
            raise ParameterError("a topology map is a 2-D array of texels in [0, 1]")
        check_texels(self.map)  # FORMAT.md §9: NaN or outside [0, 1] is refused, not clamped

    @property
    def camera(self) -> Camera:
        return self.hits.camera

    @cached_property
    def tbn(self) -> Array:
        """Per hit, the fibre frame: rows T, B, N in world coordinates."""
        return tbn_from_tangent_normal(self.hits.tangent, self.hits.normal)

    @cached_property
    def view(self) -> Array:
        """Per hit, V in the fibre frame (T, B, N)."""
        return to_fibre_frame(self.camera.view, self.tbn)

    def light(self, column: int) -> Array:
        """Per hit, light ``column``'s L in the fibre frame."""
        world = self.camera.basis.T @ np.asarray(self.settings.lights[column])
        return to_fibre_frame(world, self.tbn)

    @cached_property
    def height_math(self) -> Array:
        """H_math per hit: flat on the outer equator, climbing twice towards the inner one."""
        return torus_height(self.hits.v, self.settings.topology)

    @cached_property
    def texels(self) -> Array:
        """The topology map's texel b per hit (x around the ring, y around the tube from the outer equator)."""
        ru, rv = self.settings.map_repeat
        two_pi = 2.0 * np.pi
        return sample_map(self.map, ru * self.hits.u / two_pi, rv * self.hits.v / two_pi)

    @cached_property
    def height_map(self) -> Array:
        """H_eff = clamp(H_math + 0.5·b − 0.25, 0, √3) per hit (MODEL.md §6.1)."""
        return effective_height(self.height_math, self.texels)

    def height(self, row: Row) -> Array:
        if row.uses_map:
            return self.height_map
        if row.uses_height:
            return self.height_math
        return np.zeros(self.hits.count)

    def work(self, rows: Sequence[Row] = ROWS) -> int:
        """Ray samples a :func:`render` of ``rows`` shades (for a progress bar)."""
        return self.hits.count * len(rows) * len(self.settings.lights)


class Shader(Protocol):
    """(I_d, I_s) as ``[..., 2]`` from fibre-frame unit vectors L, V ``[..., 3]`` and heights H."""

    model: str

    def __call__(self, light: Array, view: Array, H: Array) -> Array: ...


@dataclass
class TableShader:
    """Shades through the loader: :meth:`Table.eval`, multilinear in the table's axes."""

    table: Any  # fibertab.loaders.table.Table

    @property
    def model(self) -> str:
        return self.table.model

    @property
    def params(self) -> dict[str, Any]:
        return self.table.parameters

    def __call__(self, light: Array, view: Array, H: Array) -> Array:
        out = self.table.eval(light, view, H if self.table.has_height else None)
        if self.table.quantity == "brdf":  # f = I / (N·L): back to the intensity the renderer sums
            out = out * np.maximum(light[..., 2], 0.0)[..., None]
        return out


@dataclass
class DirectShader:
    """Shades from the model itself: its OpenCL kernel (float32) or the float64 NumPy reference."""

    model: str
    params: Params
    backend: str = "opencl"
    runtime: Any = None

    def __post_init__(self) -> None:
        if self.backend not in ("opencl", "numpy"):
            raise ParameterError(f"unknown direct backend {self.backend!r}; choose opencl or numpy")
        m = get_model(self.model)
        if not isinstance(self.params, m.params_type):
            raise ParameterError(f"{self.model} takes {m.params_type.__name__} parameters")

    def __call__(self, light: Array, view: Array, H: Array) -> Array:
        tl, pl = angles(light)
        tv, pe = angles(view)
        below = (light[..., 2] <= 0.0) | (view[..., 2] <= 0.0)
        if self.backend == "opencl":
            from fibertab.tabulate import evaluate_cl

            d, s = evaluate_cl(self.model, tl, pl, tv, pe, H, self.params, runtime=self.runtime)
        else:
            d, s = get_model(self.model).evaluate(tl, pl, tv, pe, H, params=self.params)
        out = np.stack([d, s], axis=-1).astype(np.float64)
        return np.where(below[..., None], 0.0, out)

    @classmethod
    def like(cls, shader: TableShader, backend: str = "opencl", runtime: Any = None) -> "DirectShader":
        """The direct twin of a table: the same model and parameters."""
        m = get_model(shader.model)
        return cls(m.name, m.params_type.from_mapping(shader.params, m.name), backend, runtime)


def export_tables(
    exponent: float = 20.0, *, resolution: int = 32, heights: int = 9, models: Sequence[str] = MODELS_NEEDED,
    runtime: Any = None, progress: Callable[[str, int], Progress | None] | None = None,
) -> dict[str, Any]:
    """Tabulate the figure's tables in memory, ``{model: Tabulated}`` (nothing is written).

    Every angle axis gets ``resolution`` samples, hast2006 also ``heights`` nodes of H; the
    models' default parameters apart from the exponent (poulin1990: adjacent cylinders resting
    on the floor, d = 2, h = 1). Even resolutions are folded (MODEL.md §8.1: only θ_L ≥ 0,
    φ_L ≥ 0 are computed, a quarter of the cells) and unfolded by the loader.
    ``progress(label, cells)`` may return a callback that receives the cells of each chunk.
    """
    from fibertab.tabulate.opencl import get_runtime
    from fibertab.tabulate import make_spec, tabulate

    rt = runtime if runtime is not None else get_runtime()
    out = {}
    for name in models:
        spec = make_spec(name, {"exponent": exponent}, theta_l=resolution, phi_l=resolution,
                         theta_v=resolution, phi_e=resolution, heights=heights, fold=resolution % 2 == 0)
        label = f"{name} {'x'.join(str(a.count) for a in spec.axes)}"
        out[name] = tabulate(spec, rt, progress=progress(label, spec.cells) if progress else None)
    return out


def check_tables(tables: Sequence[Any]) -> dict[str, Any]:
    """Given tables as ``{model: Table}``: one per model, of a needed model, usable for the figure."""
    out: dict[str, Any] = {}
    for t in tables:
        where = f"'{t.path}'" if t.path is not None else "a table"
        if t.model not in MODELS_NEEDED:
            raise ParameterError(f"{where} holds model {t.model}; the figure uses {', '.join(MODELS_NEEDED)}")
        if t.model in out:
            raise ParameterError(f"two tables of model {t.model} given; give one per model")
        if get_model(t.model).has_height and not t.has_height:
            raise ParameterError(f"{where} is a 4-D {t.model} table (H = {t.fixed_height}); the torus needs "
                                 "varying H: export it with an H axis (without --height)")
        out[t.model] = t
    return out


@dataclass
class Render:
    """A rendered grid: ``image[row, column, y, x, rgb]`` in linear radiance."""

    settings: Settings
    rows: tuple[Row, ...]
    image: Array
    scene: Scene

    def panel(self, row: int | str, column: int) -> Array:
        i = row if isinstance(row, int) else [r.key for r in self.rows].index(row)
        return self.image[i, column]

    def grid(self, gap: int = 0) -> Array:
        """The panels as one image ``[y, x, rgb]``, rows top to bottom, separated by ``gap`` pixels."""
        nr, nc, h, w, _ = self.image.shape
        out = np.empty((nr * h + (nr - 1) * gap, nc * w + (nc - 1) * gap, 3))
        out[...] = self.settings.background
        for i in range(nr):
            for j in range(nc):
                out[i * (h + gap):i * (h + gap) + h, j * (w + gap):j * (w + gap) + w] = self.image[i, j]
        return out


def render(scene: Scene, shaders: Mapping[str, Shader], rows: Sequence[Row] = ROWS, *,
           progress: Progress | None = None, chunk: int = 1 << 16) -> Render:
    """Shade every panel of ``rows`` × lights; ``shaders`` maps each row's model to its shader."""
    s = scene.settings
    missing = sorted({r.model for r in rows} - set(shaders))
    if missing:
        raise ParameterError(f"no shader for model(s) {', '.join(missing)}")
    hits = scene.hits
    kd, ks = np.asarray(s.diffuse), np.asarray(s.specular)
    image = np.empty((len(rows), len(s.lights), s.height, s.width, 3))
    view = scene.view
    for j in range(len(s.lights)):
        light = scene.light(j)
        for i, row in enumerate(rows):
            H = scene.height(row)
            shader = shaders[row.model]
            values = np.empty((hits.count, 2))
            for a in range(0, hits.count, chunk):
                sl = slice(a, a + chunk)
                values[sl] = shader(light[sl], view[sl], H[sl])
                if progress is not None:
                    progress(min(chunk, hits.count - a))
            # radiance = E (k_d/π I_d + k_s I_s) + ambient k_d  (fibertab.loaders.shading.shade, FORMAT.md §12)
            rgb = s.light_intensity * shade(values[:, :1], values[:, 1:], kd, ks) + s.ambient * kd
            image[i, j] = hits.resolve(rgb, s.background)
    return Render(s, tuple(rows), image, scene)


@dataclass(frozen=True)
class RowDifference:
    """How two renders of one row differ, over the pixels the torus covers."""

    row: str
    max_abs: float
    rms: float
    p99: float  # 99th percentile of the absolute difference
    peak: float  # the row's brightest value in the reference render

    @property
    def max_rel(self) -> float:
        return self.max_abs / self.peak if self.peak > 0 else 0.0

    def describe(self) -> str:
        return (f"{self.row:<14} max |Δ| {self.max_abs:.2e} ({100 * self.max_rel:.2f} % of the row's peak "
                f"{self.peak:.3f}), 99th percentile {self.p99:.2e}, RMS {self.rms:.2e}")


def compare(table: Render, direct: Render) -> list[RowDifference]:
    """Per row, the difference between a table render and a direct one (all channels, all columns)."""
    if table.image.shape != direct.image.shape:
        raise ParameterError("the two renders have different shapes")
    covered = table.scene.hits.mask.any(axis=-1)
    out = []
    for i, row in enumerate(table.rows):
        a, b = table.image[i][:, covered], direct.image[i][:, covered]
        d = np.abs(a - b).ravel()
        if d.size == 0:
            out.append(RowDifference(row.key, 0.0, 0.0, 0.0, 0.0))
            continue
        out.append(RowDifference(row.key, float(d.max()), float(np.sqrt(np.mean(d * d))),
                                 float(np.percentile(d, 99)), float(b.max())))
    return out


def _neighbourhood_max(a: NDArray, axes: int) -> NDArray:
    """Each node's maximum over its 3^axes neighbourhood in the first ``axes`` dimensions."""
    out = a.copy()
    for ax in range(axes):
        n = a.shape[ax]
        if n < 2:
            continue
        lo = [slice(None)] * a.ndim
        hi = [slice(None)] * a.ndim
        src = out.copy()
        lo[ax], hi[ax] = slice(0, n - 1), slice(1, n)
        np.maximum(out[tuple(lo)], src[tuple(hi)], out=out[tuple(lo)])
        np.maximum(out[tuple(hi)], src[tuple(lo)], out=out[tuple(hi)])
    return out


def error_table(table: Any) -> NDArray[np.float32]:
    """Per node and channel, a bound on the multilinear interpolation error near it, from the table's data.

    Along each axis, interpolating between samples errs by h²/8·|f''| ≈ |δ²f|/8 where the data
    are smooth and by up to |δ²f|/2 where a kink (a visibility or lobe cut-off) lies between two
    samples, δ²f being the second difference of the table along that axis. Beyond the outermost
    cell centres of an angle axis (within half a spacing of the horizon) the loader clamps, which
    errs by |δ¹f|/2 (δ¹f the first difference of the last cell) if the slope stays as it is, and
    by (√½)/(√(3/2) − √½) ≈ 1.37·|δ¹f| if the value has a square-root edge at the horizon, as
    visibility does at grazing angles; 1.5·|δ¹f| is taken. The bound per node is the sum over the axes of half the larger of
    these differences, maximised over the node's neighbours, so that every corner of a cell
    holds the bound of the whole cell. Interpolate it like the table (:func:`interpolation_error`).
    """
    data = np.asarray(table.data, dtype=np.float32)
    k = data.ndim - 1
    total = np.zeros_like(data)
    for ax, axis in enumerate(table.axes):
        n = data.shape[ax]
        here = np.zeros_like(data)
        if n >= 3:
            d2 = np.abs(np.diff(data, n=2, axis=ax))
            inner = [slice(None)] * data.ndim
            inner[ax] = slice(1, n - 1)
            here[tuple(inner)] = 0.5 * d2
        if n >= 2 and axis.sampling == "cell_centres":
            d1 = np.abs(np.diff(data, n=1, axis=ax))
            for end, nb in ((0, 0), (n - 1, n - 2)):
                idx = [slice(None)] * data.ndim
                idx[ax] = end
                src = [slice(None)] * data.ndim
                src[ax] = nb
                here[tuple(idx)] = np.maximum(here[tuple(idx)], 1.5 * d1[tuple(src)])
        total += _neighbourhood_max(here, k)
    return total


def interpolation_error(table: Any, light: Array, view: Array, H: Array | None = None,
                        errors: NDArray | None = None) -> Array:
    """A local bound on |Table.eval − model| at fibre-frame L, V (and H), ``[..., 2]`` (diffuse, specular).

    ``errors`` is :func:`error_table` of ``table`` (computed if not given).
    """
    from fibertab.loaders.table import multilinear

    errors = error_table(table) if errors is None else errors
    tl, pl = angles(light)
    tv, pe = angles(view)
    coords = [tl, pl, tv, pe] + ([np.asarray(H, dtype=np.float64)] if table.has_height else [])
    out = multilinear(errors, [a.samples for a in table.axes], coords)
    below = (light[..., 2] <= 0.0) | (view[..., 2] <= 0.0)
    return np.where(below[..., None], 0.0, out)


def error_bound(result: Render, tables: Mapping[str, Any], *, chunk: int = 1 << 16) -> Array:
    """Per panel and pixel, the radiance bound E·(k_d/π e_d + k_s e_s) from the tables' interpolation errors.

    ``result`` must be a render through ``tables`` (``{model: Table}``); shaped like ``result.image``.
    """
    scene, s = result.scene, result.settings
    kd, ks = np.asarray(s.diffuse), np.asarray(s.specular)
    errors = {m: error_table(t) for m, t in tables.items() if m in {r.model for r in result.rows}}
    out = np.zeros_like(result.image)
    n = scene.hits.count
    for j in range(len(s.lights)):
        light = scene.light(j)
        for i, row in enumerate(result.rows):
            H = scene.height(row)
            e = np.empty((n, 2))
            for a in range(0, n, chunk):
                sl = slice(a, a + chunk)
                e[sl] = interpolation_error(tables[row.model], light[sl], scene.view[sl], H[sl], errors[row.model])
            out[i, j] = scene.hits.resolve(s.light_intensity * shade(e[:, :1], e[:, 1:], kd, ks), 0.0)
    return out


def row_notes(params: Mapping[str, Mapping[str, Any]], settings: Settings, map_name: str) -> dict[str, str]:
    """Short second lines for the row labels: each model's parameters and where its heights come from."""
    def n(model: str) -> str:
        e = params.get(model, {}).get("exponent")
        return "" if e is None else f"n = {e:g}"

    pf = params.get("poulin1990", {})
    spacing = f"d = {pf['d']:g}, h = {pf['h']:g}, " if "d" in pf and "h" in pf else ""
    topo = "H: torus geometry" if settings.topology == "geometric" else "H: beta = 60 deg x s"
    return {
        "banks1994": n("banks1994"),
        "poulin1990": spacing + n("poulin1990"),
        "hast2006": f"{topo}\n{n('hast2006')}",
        "hast2006+map": f"{topo} + map\n{map_name}",
    }


# --- images -----------------------------------------------------------------------------------

def to_srgb8(linear: ArrayLike, exposure: float = 1.0) -> NDArray[np.uint8]:
    """Linear radiance to 8-bit sRGB (IEC 61966-2-1 transfer function), clipping at 1."""
    x = np.clip(np.asarray(linear, dtype=np.float64) * exposure, 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


#: the brightest pixel of the figure's shading rows maps to this linear value with the automatic exposure
AUTO_WHITE = 0.95


def figure_exposure(result: Render, exposure: float | None = None) -> float:
    """The one exposure of every shading row: ``exposure`` if given, else AUTO_WHITE / the brightest
    colour channel of any row and light, so that no row's highlight reaches white (Banks' is the
    brightest: its single normal catches the full mirror peak, MODEL.md §2)."""
    if exposure is not None:
        return float(exposure)
    covered = result.scene.hits.mask.any(axis=-1)
    peak = float(result.image[:, :, covered].max()) if covered.any() else 0.0
    return AUTO_WHITE / peak if peak > 0.0 else 1.0


@dataclass(frozen=True)
class Difference:
    """A difference row of the figure: ``minuend`` minus ``subtrahend`` (row keys), and what it shows."""

    key: str
    minuend: str
    subtrahend: str
    label: str
    note: str


#: the figure's difference rows: what varying topology adds to Poulin–Fournier, and what the map adds
DIFFERENCES: tuple[Difference, ...] = (
    Difference("hast2006-poulin1990", "hast2006", "poulin1990", "Varying topology - P-F",
               "0 on the outer equator (H = 0);\nwhere the fibres climb, the\nhighlight dims and moves"),
    Difference("map-nomap", "hast2006+map", "hast2006", "Map - no map",
               "H + 0.5 b - 0.25: the map's\ntexture, clamped at 0 and sqrt 3"),
)

#: Rec. 709 luminance weights: a difference of colours as one number
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def difference(result: Render, diff: Difference) -> Array:
    """The luminance of ``minuend − subtrahend`` per column and pixel, ``[columns, y, x]`` (linear)."""
    keys = [r.key for r in result.rows]
    a = result.image[keys.index(diff.minuend)]
    b = result.image[keys.index(diff.subtrahend)]
    return (a - b) @ LUMINANCE


#: ColorBrewer's RdBu anchors (blue for negative, white at 0, red for positive), sRGB 8-bit
_DIVERGING = np.array([[5, 48, 97], [33, 102, 172], [67, 147, 195], [146, 197, 222], [209, 229, 240],
                       [247, 247, 247], [253, 219, 199], [244, 165, 130], [214, 96, 77], [178, 24, 43],
                       [103, 0, 31]], dtype=np.float64)


def diverging(x: ArrayLike) -> NDArray[np.uint8]:
    """Values in [−1, 1] (clipped) as diverging false colours ``[..., 3]``: blue < 0, white 0, red > 0."""
    t = (np.clip(np.asarray(x, dtype=np.float64), -1.0, 1.0) + 1.0) * 0.5 * (len(_DIVERGING) - 1)
    i = np.minimum(np.floor(t).astype(np.intp), len(_DIVERGING) - 2)
    f = (t - i)[..., None]
    return np.round(_DIVERGING[i] * (1.0 - f) + _DIVERGING[i + 1] * f).astype(np.uint8)


def _nice(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 × 10^k that is ≥ x."""
    if not x > 0.0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * 10.0 ** e >= x * (1.0 - 1e-9):
            return m * 10.0 ** e
    return 10.0 ** (e + 1)  # pragma: no cover


def wrap_angles(ratio: float = TORUS_RADIUS_RATIO) -> Array:
    """The minor angles v ∈ (0, π) where a climb completes and H wraps from √3 back to 0 (c = 2^−j)."""
    from fibertab.topology import _max_climbs

    out = []
    for j in range(1, _max_climbs(ratio)):
        cos_v = (ratio + 1.0) * 2.0 ** -j - ratio
        if -1.0 < cos_v < 1.0:
            out.append(math.acos(cos_v))
    return np.asarray(out)


def wrap_lines(scene: Scene) -> NDArray[np.bool_]:
    """Pixels ``[y, x]`` through which a wrap line (|v| = a wrap angle) passes on the visible torus."""
    hits = scene.hits
    out = np.zeros(hits.shape[:2], dtype=bool)
    covered = hits.mask.any(axis=-1)
    for v0 in wrap_angles(scene.torus.R / scene.torus.r):
        side = hits.resolve((np.abs(hits.v) > v0).astype(np.float64)[:, None], np.nan)[..., 0]
        inside = side > 0.5
        edge = np.zeros_like(out)
        edge[:, :-1] |= (inside[:, :-1] != inside[:, 1:]) & covered[:, :-1] & covered[:, 1:]
        edge[:-1, :] |= (inside[:-1, :] != inside[1:, :]) & covered[:-1, :] & covered[1:, :]
        edge |= (side > 0.0) & (side < 1.0)
        out |= edge & covered
    return out


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # pragma: no cover - Pillow without FreeType
        return ImageFont.load_default()


def _fmt_light(l: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in l) + ")"


#: the figure's margins in pixels: left of the panels (row labels), above them (headers), between;
#: right of the panels (the difference rows' colour bars)
FIGURE_LEFT, FIGURE_TOP, FIGURE_GAP, FIGURE_RIGHT = 190, 46, 6, 96
#: the colour of pixels the torus does not cover in a difference panel
DIFFERENCE_BACKGROUND = (200, 200, 200)
#: the colour of the wrap line in the difference panels
WRAP_INK = (0, 0, 0)


def panel_origin(row: int, column: int, panel: tuple[int, int], title: bool = False) -> tuple[int, int]:
    """(x, y) of a panel's top-left pixel in :func:`figure`; ``panel`` is (width, height).

    Rows past the shading rows are the difference rows (:data:`DIFFERENCES`), in that order.
    """
    w, h = panel
    top = FIGURE_TOP + (24 if title else 0)
    return FIGURE_LEFT + column * (w + FIGURE_GAP), top + row * (h + FIGURE_GAP)


def figure_size(panel: tuple[int, int], rows: int, columns: int, differences: int = len(DIFFERENCES),
                title: bool = False) -> tuple[int, int]:
    """(width, height) in pixels of a :func:`figure` of ``rows`` shading and ``differences`` difference rows."""
    w, h = panel
    x_end, y_end = panel_origin(rows + differences - 1, columns - 1, panel, title)
    caption_lines = 3 if differences else 1
    return x_end + w + FIGURE_GAP + (FIGURE_RIGHT if differences else 0), y_end + h + 24 + 15 * caption_lines


def difference_panel(result: Render, diff: Difference, column: int, scale: float,
                     wrap: NDArray[np.bool_] | None = None) -> NDArray[np.uint8]:
    """One difference panel as 8-bit RGB: false colours of Δ / ``scale``, grey off the torus, the wrap line dark."""
    hits = result.scene.hits
    cover = hits.mask.mean(axis=-1)[..., None]
    colours = diverging(difference(result, diff)[column] / scale).astype(np.float64)
    tile = colours * cover + np.asarray(DIFFERENCE_BACKGROUND, dtype=np.float64) * (1.0 - cover)
    if wrap is not None:
        yy, xx = np.nonzero(wrap)
        dotted = (yy + xx) % 4 < 2
        tile[yy[dotted], xx[dotted]] = WRAP_INK
    return np.round(tile).astype(np.uint8)


def figure(result: Render, *, exposure: float | None = None, title: str | None = None,
           row_notes: Mapping[str, str] | None = None, differences: Sequence[Difference] = DIFFERENCES) -> Any:
    """The labelled figure as a Pillow image: the shading rows, then the difference rows.

    Each shading panel is the sRGB encoding (:func:`to_srgb8`) of the linear panel times one
    exposure for all rows (:func:`figure_exposure`: by default the brightest pixel of all rows at
    AUTO_WHITE, below white). Each difference row shows the luminance of one row minus another
    (:data:`DIFFERENCES`) in diverging false colours, with its scale on the right, and the line
    where the climb wraps from √3 back to 0 (:func:`wrap_lines`) dotted. A caption under the
    panels says what the rows show.
    """
    from PIL import Image, ImageDraw

    s = result.settings
    nr, nc, h, w, _ = result.image.shape
    keys = [r.key for r in result.rows]
    differences = [d for d in differences if d.minuend in keys and d.subtrahend in keys]
    nd = len(differences)
    scale_e = figure_exposure(result, exposure)
    font, small = _font(15), _font(12)
    _, y_end = panel_origin(nr + nd - 1, nc - 1, (w, h), title is not None)
    caption = _caption(result, scale_e, exposure is None, differences)
    img = Image.new("RGB", figure_size((w, h), nr, nc, nd, title is not None), (250, 250, 248))
    draw = ImageDraw.Draw(img)
    ink, faint = (20, 20, 24), (90, 90, 96)
    if title is not None:
        draw.text((FIGURE_LEFT, 12), title, fill=ink, font=font)
    for j, light in enumerate(s.lights):
        x, y = panel_origin(0, j, (w, h), title is not None)
        draw.text((x + 4, y - 36), f"light {j + 1}", fill=ink, font=font)
        draw.text((x + 4, y - 18), f"L = {_fmt_light(light)} in view space", fill=faint, font=small)

    def label(i: int, text: str, note: str | None) -> None:
        _, y = panel_origin(i, 0, (w, h), title is not None)
        lines = note.split("\n") if note else []
        y0 = y + h // 2 - 10 - 7 * len(lines)
        draw.text((10, y0), text, fill=ink, font=font)
        for k, line in enumerate(lines):
            draw.text((10, y0 + 22 + 15 * k), line, fill=faint, font=small)

    for i, row in enumerate(result.rows):
        label(i, row.label, (row_notes or {}).get(row.key))
        for j in range(nc):
            tile = Image.fromarray(to_srgb8(result.image[i, j], scale_e), "RGB")
            img.paste(tile, panel_origin(i, j, (w, h), title is not None))
    wrap = wrap_lines(result.scene) if nd else None
    for k, diff in enumerate(differences):
        i = nr + k
        label(i, diff.label, diff.note)
        delta = difference(result, diff)
        covered = result.scene.hits.mask.any(axis=-1)
        scale = _nice(float(np.abs(delta[:, covered]).max()) if covered.any() else 0.0)
        for j in range(nc):
            tile = Image.fromarray(difference_panel(result, diff, j, scale, wrap), "RGB")
            img.paste(tile, panel_origin(i, j, (w, h), title is not None))
        x, y = panel_origin(i, nc - 1, (w, h), title is not None)
        _colour_bar(draw, (x + w + 10, y + 6), (14, h - 12), scale, small, ink)
    for k, line in enumerate(caption):
        draw.text((10, y_end + h + 8 + 15 * k), line, fill=faint, font=small)
    return img


def _colour_bar(draw: Any, origin: tuple[int, int], size: tuple[int, int], scale: float, font: Any,
                ink: tuple[int, int, int]) -> None:
    """A vertical diverging colour bar from −scale (bottom) to +scale (top), its ends and 0 labelled."""
    x0, y0 = origin
    bw, bh = size
    for k in range(bh):
        c = diverging(1.0 - 2.0 * k / max(bh - 1, 1))
        draw.line([(x0, y0 + k), (x0 + bw - 1, y0 + k)], fill=tuple(int(v) for v in c))
    draw.rectangle([x0 - 1, y0 - 1, x0 + bw, y0 + bh], outline=ink)
    for value, yy in ((scale, y0), (0.0, y0 + bh // 2), (-scale, y0 + bh - 1)):
        draw.line([(x0 + bw, yy), (x0 + bw + 3, yy)], fill=ink)
        draw.text((x0 + bw + 6, yy - 7), f"{value:+.3g}" if value else "0", fill=ink, font=font)


def _caption(result: Render, exposure: float, auto: bool, differences: Sequence[Difference]) -> list[str]:
    lines = [f"Shading rows: linear radiance x {exposure:.3g}, one exposure for every row"
             + (" (the brightest pixel, in any row, at 95 % of white), then sRGB." if auto else ", then sRGB.")]
    if differences:
        wraps = ", ".join(f"v = {math.degrees(v):.1f} deg" for v in wrap_angles(result.scene.torus.R / result.scene.torus.r))
        lines.append("Difference rows: luminance of one row minus another, red > 0 > blue, white 0, grey off the torus; "
                     "the scale on the right.")
        lines.append(f"Dotted: where the fibres' climb completes and H wraps from sqrt 3 back to 0 ({wraps} from the "
                     "outer equator, MODEL.md 6.2).")
    return lines


def _usual_mode(path: Path) -> None:
    # mkstemp creates files readable by their owner only; give the figure the mode a plain open() would
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def write_png(path: str | os.PathLike[str], image: Any, *, overwrite: bool = False) -> Path:
    """Write a Pillow image as PNG atomically (temporary file, then rename)."""
    from fibertab.io.exrio import atomic_path, check_writable

    path = check_writable(path, overwrite)
    with atomic_path(path, overwrite) as tmp:
        try:
            image.save(tmp, format="PNG", optimize=True)
            _usual_mode(tmp)
        except OSError as exc:
            raise FibertabError(f"writing '{path}' failed: {exc}") from None
    return path


def write_exr(path: str | os.PathLike[str], rgb: ArrayLike, *, attributes: Mapping[str, Any] | None = None,
              overwrite: bool = False) -> Path:
    """Write a linear image ``[y, x, 3]`` as a float32 RGB OpenEXR file, atomically.

    One 2-D array per channel (R, G, B): OpenEXR's Python binding would silently misread a
    3-D array with other than 3 or 4 components, so none is passed.
    """
    import OpenEXR

    from fibertab.io.exrio import atomic_path, check_writable

    arr = np.asarray(rgb, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise ParameterError(f"an RGB image is [height, width, 3]; got shape {arr.shape}")
    path = check_writable(path, overwrite)
    header: dict[str, Any] = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(attributes or {})
    channels = {c: np.ascontiguousarray(arr[..., k]) for k, c in enumerate("RGB")}
    with atomic_path(path, overwrite) as tmp:
        try:
            OpenEXR.File(header, channels).write(str(tmp))
            _usual_mode(tmp)
        except Exception as exc:  # OpenEXR raises plain RuntimeErrors
            raise FibertabError(f"writing '{path}' failed: {exc}") from None
    return path


def exr_attributes(result: Render, sources: Mapping[str, str], extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Header attributes describing a render grid (layout, settings, where each row's values came from)."""
    nr, nc, h, w, _ = result.image.shape
    doc = {
        "what": "fibertab render: a fibre-wound torus shaded four ways (A. Hast, Topology maps, Figures 6/7)",
        "layout": {"rows": [r.key for r in result.rows], "columns": [f"light {j + 1}" for j in range(nc)],
                   "panel": [w, h], "gap": 0},
        "radiance": "E (k_d I_d + k_s I_s) + ambient k_d, linear, per pixel averaged over samples^2 rays",
        "settings": result.settings.as_dict(),
        "sources": dict(sources),
        **dict(extra or {}),
    }
    return {"fibertab:render": json.dumps(doc, ensure_ascii=False),
            "comments": "fibertab render grid, linear RGB; see the 'fibertab:render' attribute"}
