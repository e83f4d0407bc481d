"""What ``fibertab view`` draws: meshes (the poster's torus, OBJ/PLY/STL files), the orbit camera and
the viewer's settings. NumPy only; the GL side is :mod:`fibertab.view.renderer`.

A mesh is a triangle list with, per vertex, a position, a unit normal, a unit fibre tangent and
surface coordinates ``uv``. On the torus ``uv`` holds the major and minor angles (u around the
ring, v around the tube), which the shader turns into H_math (MODEL.md §6.2) and the position
across the fibres; on a user's mesh, its texture coordinates: the fibres run along u (the
tangent is ∂p/∂u, as the Mitsuba plugin's default ``tangent = "dpdu"``), or along a given world
axis projected onto the surface, and ``--fibres`` of them lie across the v range [0, 1].
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import FibertabError, ParameterError
from fibertab.topology import TORUS_MAPPINGS, TORUS_RADIUS_RATIO

__all__ = ["ring_fibres", "MeshFileError", "Mesh", "torus_mesh", "load_mesh", "MESH_SUFFIXES", "MODES", "Mode", "LODS",
           "Camera", "ViewSettings", "DEFAULT_LIGHTS"]

Array = NDArray[np.float64]

#: the mesh files ``--mesh`` reads
MESH_SUFFIXES = (".obj", ".ply", ".stl")


class MeshFileError(FibertabError, OSError):
    """A mesh file that cannot be read, or that lacks what shading needs (normals, a fibre direction)."""


@dataclass(frozen=True)
class Mode:
    """One of the poster's four methods: the model whose table shades it, and whether the map perturbs H."""

    key: str
    model: str
    label: str
    uses_map: bool = False


#: the poster's methods (Fig. 6/7 rows), switchable live: keys 1-4
MODES: dict[str, Mode] = {m.key: m for m in (
    Mode("banks1994", "banks1994", "Banks: fast method"),
    Mode("poulin1990", "poulin1990", "Poulin-Fournier"),
    Mode("hast2006", "hast2006", "Varying topology"),
    Mode("hast2006+map", "hast2006", "Varying topology + map", uses_map=True),
)}
#: the levels of detail: the transition driven by the fibre period in pixels, or one level everywhere
LODS = ("auto", "fibres", "table")
#: light directions in view space (x right, y up, z towards the viewer), as ``fibertab render``'s
DEFAULT_LIGHTS: tuple[tuple[float, float, float], ...] = ((-0.45, 0.75, 1.0), (1.0, 0.3, 0.5))


@dataclass(frozen=True)
class Mesh:
    """Triangles ``faces[m, 3]`` over vertices with ``position``, ``normal``, ``tangent`` ``[n, 3]`` and ``uv`` ``[n, 2]``."""

    position: Array
    normal: Array
    tangent: Array
    uv: Array
    faces: NDArray[np.int32]
    kind: str = "torus"  # "torus" (uv = angles) or "mesh" (uv = texture coordinates)
    name: str = "torus"
    has_uv: bool = True

    def interleaved(self) -> NDArray[np.float32]:
        """Vertex data as float32 rows (position, normal, tangent, uv): 11 floats a vertex."""
        return np.concatenate([self.position, self.normal, self.tangent, self.uv], axis=1).astype(np.float32)

    @property
    def radius(self) -> float:
        return float(np.linalg.norm(self.position, axis=1).max())


def torus_mesh(segments: int = 384, rings: int = 192, R: float = TORUS_RADIUS_RATIO) -> Mesh:
    """The poster's torus (minor radius 1, major ``R``), fibres wound around the tube (T = ∂p/∂v).

    ``segments`` quads around the ring, ``rings`` around the tube; the seam's vertices are doubled
    so that the angles interpolate without a jump.
    """
    if segments < 8 or rings < 8:
        raise ParameterError("a torus mesh needs at least 8 segments each way")
    u = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    v = np.linspace(-np.pi, np.pi, rings + 1)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    cu, su, cv, sv = np.cos(uu), np.sin(uu), np.cos(vv), np.sin(vv)
    rho = R + cv
    pos = np.stack([rho * cu, rho * su, sv], axis=-1)
    nrm = np.stack([cv * cu, cv * su, sv], axis=-1)
    tan = np.stack([-sv * cu, -sv * su, cv], axis=-1)
    uv = np.stack([uu, vv], axis=-1)
    i, j = np.meshgrid(np.arange(segments), np.arange(rings), indexing="ij")
    a = i * (rings + 1) + j
    b = a + rings + 1
    quads = np.stack([a, b, b + 1, a, b + 1, a + 1], axis=-1).reshape(-1, 3)
    return Mesh(pos.reshape(-1, 3), nrm.reshape(-1, 3), tan.reshape(-1, 3), uv.reshape(-1, 2),
                quads.astype(np.int32), "torus", "torus")


def ring_fibres(fibres: float) -> float:
    """The fibres around the torus, rounded to a multiple of 8: then the tiles close around the ring
    at every climb (N/2, N/4 tiles for k = 0, 1), so no seam runs along u = 0."""
    return float(max(8, 8 * round(fibres / 8.0)))


# --- mesh files -----------------------------------------------------------------------------------

def _obj(path: Path) -> tuple[Array, Array | None, Array | None, NDArray[np.int64]]:
    """An OBJ file's (positions, normals, uvs, faces) re-indexed so that every corner has one vertex."""
    v: list[list[float]] = []
    vt: list[list[float]] = []
    vn: list[list[float]] = []
    corners: dict[tuple[int, int, int], int] = {}
    order: list[tuple[int, int, int]] = []
    faces: list[list[int]] = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for number, line in enumerate(fh, 1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            try:
                if parts[0] == "v":
                    v.append([float(x) for x in parts[1:4]])
                elif parts[0] == "vt":
                    vt.append([float(x) for x in parts[1:3]])
                elif parts[0] == "vn":
                    vn.append([float(x) for x in parts[1:4]])
                elif parts[0] == "f":
                    ids = []
                    for corner in parts[1:]:
                        f = (corner.split("/") + ["", ""])[:3]
                        key = tuple(_obj_index(s, n) for s, n in zip(f, (len(v), len(vt), len(vn))))
                        if key not in corners:
                            corners[key] = len(order)
                            order.append(key)  # type: ignore[arg-type]
                        ids.append(corners[key])
                    faces += [[ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1)]
            except (ValueError, IndexError):
                raise MeshFileError(f"'{path}' line {number}: not a valid OBJ statement: {line.strip()[:60]!r}") from None
    if not faces:
        raise MeshFileError(f"'{path}' holds no faces")
    P, T, Nn = np.asarray(v, float), np.asarray(vt, float), np.asarray(vn, float)
    idx = np.asarray(order, dtype=np.int64)
    if (idx[:, 0] < 0).any() or (idx[:, 0] >= len(P)).any():
        raise MeshFileError(f"'{path}': a face names a vertex that does not exist")
    normals = None
    if (idx[:, 2] >= 0).all() and len(Nn):
        if (idx[:, 2] >= len(Nn)).any():
            raise MeshFileError(f"'{path}': a face names a normal that does not exist")
        normals = Nn[idx[:, 2]]
    uvs = None
    if (idx[:, 1] >= 0).all() and len(T):
        if (idx[:, 1] >= len(T)).any():
            raise MeshFileError(f"'{path}': a face names a texture coordinate that does not exist")
        uvs = T[idx[:, 1]]
    return P[idx[:, 0]], normals, uvs, np.asarray(faces, dtype=np.int64)


def _obj_index(text: str, count: int) -> int:
    if not text:
        return -1
    i = int(text)
    return i - 1 if i > 0 else count + i


def _ply(path: Path) -> tuple[Array, Array | None, Array | None, NDArray[np.int64]]:
    """A PLY file (ascii or binary) through pyvista/VTK: positions, point normals, texture coordinates, triangles."""
    mesh = _pyvista_read(path)
    normals = mesh.point_data.get("Normals")
    uvs = mesh.active_texture_coordinates
    return (np.asarray(mesh.points, float), None if normals is None else np.asarray(normals, float),
            None if uvs is None else np.asarray(uvs, float), _triangles(mesh, path))


def _stl(path: Path) -> tuple[Array, Array | None, Array | None, NDArray[np.int64]]:
    """An STL file: its facets with their normals (from the vertex order, the format's right-hand rule)."""
    mesh = _pyvista_read(path)
    tri = _triangles(mesh, path)
    P = np.asarray(mesh.points, float)[tri.reshape(-1)]
    n = np.cross(P[1::3] - P[0::3], P[2::3] - P[0::3])
    n = np.repeat(n, 3, axis=0)
    return P, n, None, np.arange(len(P), dtype=np.int64).reshape(-1, 3)


def _pyvista_read(path: Path) -> Any:
    import pyvista

    try:
        mesh = pyvista.read(str(path))
    except Exception as exc:  # VTK's readers raise bare errors
        raise MeshFileError(f"cannot read the mesh '{path}': {exc}") from None
    if mesh is None or not getattr(mesh, "n_points", 0):
        raise MeshFileError(f"'{path}' holds no mesh VTK can read")
    return mesh.extract_surface() if not hasattr(mesh, "faces") else mesh


def _triangles(mesh: Any, path: Path) -> NDArray[np.int64]:
    tri = mesh.triangulate()
    faces = np.asarray(tri.faces, dtype=np.int64)
    if faces.size == 0:
        raise MeshFileError(f"'{path}' holds no faces")
    return faces.reshape(-1, 4)[:, 1:]


def _unit_rows(a: Array) -> tuple[Array, NDArray[np.bool_]]:
    n = np.linalg.norm(a, axis=1, keepdims=True)
    ok = (n[:, 0] > 1e-20) & np.all(np.isfinite(a), axis=1)
    return np.where(ok[:, None], a / np.where(n > 0, n, 1.0), 0.0), ok


def load_mesh(path: str | os.PathLike[str], tangent_axis: ArrayLike | None = None) -> Mesh:
    """A mesh file (OBJ, PLY or STL) as a :class:`Mesh` scaled to the torus' size, centred at the origin.

    The file must hold vertex normals (an OBJ's ``vn``, a PLY's nx/ny/nz; an STL's facets have
    theirs). The fibre tangent is ∂p/∂u from the texture coordinates, or ``tangent_axis`` (a world
    direction) projected onto the surface; a mesh with neither is refused.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshFileError(f"'{path}': a mesh is {', '.join(MESH_SUFFIXES)} (by its name); got '{suffix or '(nothing)'}'")
    if not path.is_file():
        raise MeshFileError(f"the mesh '{path}' does not exist" if not path.exists() else f"'{path}' is not a file")
    P, normals, uvs, faces = {".obj": _obj, ".ply": _ply, ".stl": _stl}[suffix](path)
    if normals is None:
        raise MeshFileError(f"'{path}' has no vertex normals; fibre shading needs them (export the mesh with normals)")
    N, ok = _unit_rows(np.asarray(normals, float))
    if not ok.all():
        raise MeshFileError(f"'{path}': {int((~ok).sum())} vertex normals are zero or not finite")
    if tangent_axis is not None:
        axis = np.asarray(tangent_axis, dtype=np.float64)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-12:
            raise ParameterError(f"the tangent axis must be a non-zero 3-D vector; got {axis.tolist()}")
        T = np.broadcast_to(axis / np.linalg.norm(axis), N.shape).copy()
    elif uvs is not None:
        T = _tangents_from_uv(P, uvs, faces)
    else:
        raise MeshFileError(f"'{path}' has no texture coordinates to take the fibre direction from; "
                            "give a tangent axis (--tangent-axis X,Y,Z)")
    T = T - np.sum(T * N, axis=1, keepdims=True) * N
    T, tok = _unit_rows(T)
    if not tok.any():
        raise MeshFileError(f"'{path}': the fibre direction is parallel to the normal everywhere")
    T[~tok] = _any_perpendicular(N[~tok])
    centre = 0.5 * (P.min(axis=0) + P.max(axis=0))
    size = float(np.linalg.norm(P - centre, axis=1).max())
    if not size > 0.0:
        raise MeshFileError(f"'{path}': the mesh has no extent")
    P = (P - centre) * ((TORUS_RADIUS_RATIO + 1.0) / size)
    uv = np.zeros((len(P), 2)) if uvs is None else np.asarray(uvs, float)[:, :2]
    return Mesh(P, N, T, uv, faces.astype(np.int32), "mesh", path.name, uvs is not None)


def _tangents_from_uv(P: Array, uv: Array, faces: NDArray[np.int64]) -> Array:
    """Per-vertex ∂p/∂u: each triangle's, accumulated over the triangles that share the vertex."""
    p0, p1, p2 = P[faces[:, 0]], P[faces[:, 1]], P[faces[:, 2]]
    t0, t1, t2 = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    e1, e2 = p1 - p0, p2 - p0
    d1, d2 = t1 - t0, t2 - t0
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    good = np.abs(det) > 1e-20
    inv = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0)
    dpdu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv[:, None]
    T = np.zeros_like(P)
    for k in range(3):
        np.add.at(T, faces[:, k], dpdu)
    return T


def _any_perpendicular(N: Array) -> Array:
    a = np.where(np.abs(N[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t = np.cross(N, a)
    return t / np.linalg.norm(t, axis=1, keepdims=True)


# --- camera and settings --------------------------------------------------------------------------

@dataclass(frozen=True)
class Camera:
    """A perspective orbit camera looking at the origin: ``distance`` (torus tube radii) from it,
    ``azimuth`` degrees around z and ``elevation`` degrees above the x-y plane, ``fov`` degrees vertically."""

    distance: float = 11.0
    azimuth: float = 0.0
    elevation: float = 55.0
    fov: float = 30.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.distance) and 0.2 <= self.distance <= 1e5):
            raise ParameterError(f"the camera distance must lie in [0.2, 1e5]; got {self.distance}")
        if not (math.isfinite(self.elevation) and -89.0 <= self.elevation <= 89.0):
            raise ParameterError(f"the camera elevation must lie in [-89°, 89°]; got {self.elevation}")
        if not (math.isfinite(self.fov) and 1.0 <= self.fov <= 120.0):
            raise ParameterError(f"the field of view must lie in [1°, 120°]; got {self.fov}")
        if not math.isfinite(self.azimuth):
            raise ParameterError("the camera azimuth must be finite")

    @property
    def basis(self) -> Array:
        """Rows: the camera's right, up and backward (towards the viewer) axes in world coordinates."""
        a, e = math.radians(self.azimuth), math.radians(self.elevation)
        back = np.array([math.sin(a) * math.cos(e), -math.cos(a) * math.cos(e), math.sin(e)])
        right = np.array([math.cos(a), math.sin(a), 0.0])
        up = np.cross(back, right)
        return np.stack([right, up, back])

    @property
    def eye(self) -> Array:
        return self.distance * self.basis[2]

    def view_proj(self, aspect: float, radius: float) -> NDArray[np.float32]:
        """The column-major (OpenGL) view-projection matrix for an image of width/height ``aspect``."""
        right, up, back = self.basis
        view = np.eye(4)
        view[:3, :3] = np.stack([right, up, back])
        view[:3, 3] = -view[:3, :3] @ self.eye
        near = max(1e-3 * self.distance, self.distance - 1.5 * radius)
        far = self.distance + 1.5 * radius
        f = 1.0 / math.tan(math.radians(self.fov) / 2.0)
        proj = np.zeros((4, 4))
        proj[0, 0], proj[1, 1] = f / aspect, f
        proj[2, 2], proj[2, 3] = (far + near) / (near - far), 2.0 * far * near / (near - far)
        proj[3, 2] = -1.0
        return np.ascontiguousarray((proj @ view).T, dtype=np.float32)

    def pixel_size(self, height: int) -> float:
        """World size of a pixel at the origin's depth."""
        return 2.0 * self.distance * math.tan(math.radians(self.fov) / 2.0) / height


def _colour(c: ArrayLike, what: str) -> tuple[float, float, float]:
    c = np.asarray(c, dtype=np.float64)
    if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0.0):
        raise ParameterError(f"{what} must be 3 finite numbers ≥ 0 (linear R, G, B); got {c.tolist()}")
    return (float(c[0]), float(c[1]), float(c[2]))


@dataclass(frozen=True)
class ViewSettings:
    """Everything a frame depends on apart from the mesh and the tables (sizes in pixels, angles in degrees)."""

    width: int = 1280
    height: int = 720
    camera: Camera = field(default_factory=Camera)
    mode: str = "hast2006+map"
    split: str | None = None  # a second mode on the right half
    lights: tuple[tuple[float, float, float], ...] = DEFAULT_LIGHTS
    lights_on: tuple[bool, bool] = (True, True)
    irradiance: float = 1.0
    diffuse: tuple[float, float, float] = (0.9, 0.19, 0.125)  # k_d, red silk as in `fibertab render`
    specular: tuple[float, float, float] = (0.9, 0.85, 0.75)
    ambient: float = 0.016
    exposure: float = 2.0
    lod: str = "auto"
    fibres: float = 256.0  # fibres around the torus' outer equator (a mesh: across its v range)
    lod_near: float = 0.25  # tiles per pixel where the transition starts (a tile: 2 fibres, 4 pixels)
    lod_far: float = 0.5  # ... and where it is complete (2 pixels a tile)
    samples_per_tile: float = 16.0  # close-up samples per tile across the footprint
    max_samples: int = 8  # per pixel (auto); --lod fibres allows MAX_SAMPLES_FIBRES
    topology: str = "geometric"
    map_strength: float = 1.0
    map_repeat: tuple[float, float] = (4.0, 1.0)
    height_math: float = 0.8  # a mesh's H_math
    background: tuple[float, float, float] = (0.015, 0.015, 0.018)

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or not 1 <= v <= 16384:
                raise ParameterError(f"the image {name} must be a whole number in [1, 16384] pixels; got {v!r}")
        for name in ("mode", "split"):
            v = getattr(self, name)
            if v is not None and v not in MODES:
                raise ParameterError(f"unknown mode {v!r}; choose one of: {', '.join(MODES)}")
        if self.lod not in LODS:
            raise ParameterError(f"unknown level of detail {self.lod!r}; choose one of: {', '.join(LODS)}")
        if self.topology not in TORUS_MAPPINGS:
            raise ParameterError(f"unknown topology mapping {self.topology!r}; choose one of: {', '.join(TORUS_MAPPINGS)}")
        if len(self.lights) != 2:
            raise ParameterError("the viewer has two lights; give two directions")
        lights = []
        for i, l in enumerate(self.lights):
            a = np.asarray(l, dtype=np.float64)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
                raise ParameterError(f"light {i + 1} must be a non-zero direction of 3 finite numbers; got {a.tolist()}")
            a = a / np.linalg.norm(a)
            lights.append((float(a[0]), float(a[1]), float(a[2])))
        object.__setattr__(self, "lights", tuple(lights))
        for name in ("diffuse", "specular", "background"):
            object.__setattr__(self, name, _colour(getattr(self, name), f"the {name} colour"))
        for name, lo, hi in (("irradiance", 0.0, 1e6), ("ambient", 0.0, 1e6), ("exposure", 1e-6, 1e6),
                             ("fibres", 2.0, 1e7), ("map_strength", 0.0, 4.0), ("height_math", 0.0, math.sqrt(3.0)),
                             ("samples_per_tile", 1.0, 256.0)):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ParameterError(f"{name.replace('_', ' ')} must lie in [{lo:g}, {hi:g}]; got {v}")
            object.__setattr__(self, name, v)
        if not (0.0 < self.lod_near < self.lod_far <= 8.0):
            raise ParameterError(f"the transition needs 0 < near < far ≤ 8 tiles per pixel; got {self.lod_near}, {self.lod_far}")
        if not 1 <= int(self.max_samples) <= 64:
            raise ParameterError(f"max samples must lie in [1, 64]; got {self.max_samples}")
        rep = tuple(float(x) for x in self.map_repeat)
        if len(rep) != 2 or not all(math.isfinite(x) and x > 0 for x in rep):
            raise ParameterError(f"the map repeat takes two numbers > 0; got {self.map_repeat!r}")
        object.__setattr__(self, "map_repeat", rep)

    def with_(self, **changes: Any) -> "ViewSettings":
        return replace(self, **changes)

    def light_world(self, i: int) -> Array:
        """Light ``i``'s direction in world coordinates (the lights are given in view space)."""
        return self.camera.basis.T @ np.asarray(self.lights[i])

    @property
    def modes(self) -> tuple[str, ...]:
        return (self.mode,) if self.split is None else (self.mode, self.split)
