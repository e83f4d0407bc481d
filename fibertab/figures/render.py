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
* :func:`render` shades every panel: radiance = E·(k_d/π I_d + k_s I_s) + ambient·k_d per
  colour channel (:data:`RADIANCE`; docs/FORMAT.md §12, k_d the fibres' albedo; the intensities
  already hold the cosine, MODEL.md §7), averaged over each pixel's rays;
* :func:`fibertab.figures.figure.figure` lays the panels out at one exposure for every row (the brightest pixel just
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
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.figures.bumpmap import fibrous_map, sample_map
from fibertab.errors import ParameterError
from fibertab.frame import angles, tbn_from_tangent_normal, to_fibre_frame
from fibertab.models import get_model
from fibertab.models.base import Params
from fibertab.loaders.shading import shade
from fibertab.topology import TORUS_MAPPINGS, check_texels, effective_height, torus_height
from fibertab.figures.torus import Camera, Hits, Torus
from fibertab.tabulate.bounds import error_table, interpolation_error
from fibertab.tabulate.settings import shape_label

__all__ = [
    "ROWS", "MODELS_NEEDED", "DEFAULT_LIGHTS", "Row", "Settings", "Scene", "Shader", "TableShader",
    "DirectShader", "Render", "RowDifference", "export_tables", "check_tables", "render", "compare",
    "error_bound", "row_notes", "exr_attributes", "RADIANCE",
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

#: what every pixel of a render is, as the module docstring and every ``--exr`` header say it:
#: the one shading convention (fibertab.loaders.shading.shade, docs/FORMAT.md §12) times the light
RADIANCE = "E (k_d/π I_d + k_s I_s) + ambient k_d"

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
    runtime: Any = None, progress: Callable[[str, int], Progress | None] | None = None, factored: bool = False,
) -> dict[str, Any]:
    """Tabulate the figure's tables in memory, ``{model: Tabulated}`` (nothing is written).

    Every angle axis gets ``resolution`` samples, hast2006 also ``heights`` nodes of H; the
    models' default parameters apart from the exponent (poulin1990: adjacent cylinders resting
    on the floor, d = 2, h = 1). Even resolutions are folded (MODEL.md §8.1: only θ_L ≥ 0,
    φ_L ≥ 0 are computed, a quarter of the cells) and unfolded by the loader.
    ``progress(label, cells)`` may return a callback that receives the cells of each chunk.
    ``factored`` makes factored tables at their default axes instead (docs/FORMAT.md §13;
    ``resolution`` and ``heights`` are the dense tables').
    """
    from fibertab.tabulate.opencl import get_runtime
    from fibertab.tabulate import make_spec, tabulate

    rt = runtime if runtime is not None else get_runtime()
    out = {}
    for name in models:
        if factored:
            spec = make_spec(name, {"exponent": exponent}, factored=True)
        else:
            spec = make_spec(name, {"exponent": exponent}, theta_l=resolution, phi_l=resolution,
                             theta_v=resolution, phi_e=resolution, heights=heights, fold=resolution % 2 == 0)
        label = f"{name} {shape_label(spec)}"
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
                if getattr(shader, "per_hit", False):  # a shader that needs to know which hits (the close-up level)
                    values[sl] = shader(light[sl], view[sl], H[sl], where=sl)
                else:
                    values[sl] = shader(light[sl], view[sl], H[sl])
                if progress is not None:
                    progress(min(chunk, hits.count - a))
            # RADIANCE: E (k_d/π I_d + k_s I_s) + ambient k_d  (fibertab.loaders.shading.shade, FORMAT.md §12)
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



def exr_attributes(result: Render, sources: Mapping[str, str], extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Header attributes describing a render grid (layout, settings, where each row's values came from)."""
    nr, nc, h, w, _ = result.image.shape
    doc = {
        "what": "fibertab render: a fibre-wound torus shaded four ways (A. Hast, Topology maps, Figures 6/7)",
        "layout": {"rows": [r.key for r in result.rows], "columns": [f"light {j + 1}" for j in range(nc)],
                   "panel": [w, h], "gap": 0},
        "radiance": f"{RADIANCE}, linear, per pixel averaged over samples^2 rays",
        "settings": result.settings.as_dict(),
        "sources": dict(sources),
        **dict(extra or {}),
    }
    return {"fibertab:render": json.dumps(doc, ensure_ascii=False),
            "comments": "fibertab render grid, linear RGB; see the 'fibertab:render' attribute"}
