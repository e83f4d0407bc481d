"""The close-up level of detail in the offline figure: ``fibertab render --closeup``.

The same level as the viewer's shader (MODEL.md §14), in float64 NumPy through
:mod:`fibertab.view.closeup`, on the ray-cast torus of :mod:`fibertab.figures.torus`: each ray
hit gets its position ξ across the fibres (in tiles, the torus' tile phase of §14) and its
footprint w (tiles per ray, from the orthographic camera's pixel size and the surface's
Jacobian), averages K = min(⌈16 w⌉, 8) close-up samples over that footprint, and blends to the
table between w = ¼ and w = ½, exactly as the shader does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fibertab.errors import ParameterError
from fibertab.topology import climb, torus_compression
from fibertab.view.closeup import CLOSEUP_MODELS, intensities, profile, tile_shift
from fibertab.view.scene import ring_fibres

__all__ = ["torus_tiles", "CloseupShader"]

Array = NDArray[np.float64]


def torus_tiles(hits: Any, fibres: float, model: str = "hast2006") -> tuple[Array, Array]:
    """(ξ, w) per hit of a :class:`~fibertab.figures.torus.Hits`: the position across the fibres in tiles
    and the footprint of one ray in tiles (its pixel's size over the rays per pixel side).

    hast2006's tile holds two fibres and halves in number at each climb; poulin1990's holds one
    and its fibres do not climb (``fibres`` tiles around the ring)."""
    if not (math.isfinite(fibres) and fibres >= 2.0):
        raise ParameterError(f"the torus needs at least 2 fibres; got {fibres}")
    fibres = ring_fibres(fibres)
    torus, cam = hits.torus, hits.camera
    u, v = hits.u, hits.v
    k, _ = climb(torus_compression(v, torus.R / torus.r), torus.R / torus.r)
    if model == "poulin1990":
        k = np.zeros_like(k)
    scale = np.full(u.shape, 2.0) if model == "poulin1990" else np.exp2(-k.astype(np.float64))
    shift = np.array([tile_shift(i) for i in range(int(k.max()) + 1 if k.size else 1)])
    xi = u * fibres / (4.0 * math.pi) * scale + shift[k]
    # ∇u on the view plane: the first row of the inverse of the surface's Jacobian (∂(x, y)/∂(u, v))
    right, up = cam.basis[0], cam.basis[1]
    rho = torus.R + torus.r * np.cos(v)
    dpdu = np.stack([-rho * np.sin(u), rho * np.cos(u), 0.0 * u], axis=-1)
    dpdv = torus.r * np.stack([-np.sin(v) * np.cos(u), -np.sin(v) * np.sin(u), np.cos(v)], axis=-1)
    a, b = dpdu @ right, dpdv @ right
    c, d = dpdu @ up, dpdv @ up
    det = a * d - b * c
    det = np.where(np.abs(det) > 1e-12, det, 1e-12)
    grad = np.hypot(d / det, -b / det)  # |∂u/∂x, ∂u/∂y|
    _, _, pixel = cam.frame(torus)
    w = fibres / (4.0 * math.pi) * scale * grad * pixel / cam.samples
    return xi, w


@dataclass
class CloseupShader:
    """A table's shader with the close-up level near: (I_d, I_s) per hit, blended by the footprint.

    ``table`` is the far level (a :class:`~fibertab.figures.render.TableShader`); ``xi`` and ``w``
    come from :func:`torus_tiles` for the scene's hits, in their order. Called with ``where``, the
    slice of the hits being shaded.
    """

    table: Any
    xi: Array
    w: Array
    near: float = 0.25
    far: float = 0.5
    samples_per_tile: float = 16.0
    max_samples: int = 8
    per_hit = True

    def __post_init__(self) -> None:
        if self.table.model not in CLOSEUP_MODELS:
            raise ParameterError(f"{self.table.model} has no close-up level; the models with a cross-section "
                                 f"are: {', '.join(CLOSEUP_MODELS)}")

    @property
    def model(self) -> str:
        return self.table.model

    @property
    def params(self) -> dict[str, Any]:
        return self.table.params

    def __call__(self, light: Array, view: Array, H: Array, where: slice = slice(None)) -> Array:
        far = self.table(light, view, H)
        w = self.w[where]
        x = np.clip((w - self.near) / (self.far - self.near), 0.0, 1.0)
        t = x * x * (3.0 - 2.0 * x)  # GLSL's smoothstep
        near = t < 1.0
        if not near.any():
            return far
        p = self.params
        xi, wn = self.xi[where][near], w[near]
        count = np.clip(np.ceil(wn * self.samples_per_tile), 1, self.max_samples).astype(np.int64)
        K = int(count.max())
        j = np.arange(K)[None, :]
        s = xi[:, None] + wn[:, None] * ((j + 0.5) / count[:, None] - 0.5)
        used = j < count[:, None]
        if self.model == "hast2006":
            prof = profile("hast2006", H[near][:, None])
        else:
            prof = profile("poulin1990", d=float(p.get("d", 2.0)), h=float(p.get("h", 1.0)))
        frac = s - np.floor(s)
        vals = intensities(frac * prof.period, light[near][:, None, :], view[near][:, None, :], prof,
                           exponent=float(p.get("exponent", 20.0)), lobe=str(p.get("lobe", "phong")),
                           spec_cos=bool(p.get("spec_cos", False)))
        close = np.where(used[..., None], vals, 0.0).sum(axis=1) / count[:, None]
        out = far.copy()
        out[near] = (1.0 - t[near, None]) * close + t[near, None] * far[near]
        return out
