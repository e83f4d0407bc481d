"""Topology maps: a built-in procedural fibrous bump map, greyscale images, and sampling them.

A topology map holds texels b ∈ [0, 1] (others are refused, docs/FORMAT.md §9); the renderer turns them into heights with
:func:`fibertab.topology.effective_height` (m = 0.5·b − 0.25, H_eff = clamp(H_math + m, 0, √3),
MODEL.md §6.1). Map rows run along the fibres and columns across them: on the torus, image x
follows the ring (the major angle u) and image y the tube (the minor angle v, from the outer
equator). Maps repeat (they wrap in both directions).

The built-in map (:func:`fibrous_map`) stands in for the poster's Figure 5, a bump map "scaled
down to fit the purpose of being used as a topology map". It is a sum of periodic value-noise
octaves that vary quickly across the fibres and slowly along them, sampled along gently wavy
strand lines, and normalised to span [0, 1] exactly, so that the map uses the poster's whole
±0.25 range. The same seed gives the same map on every machine (NumPy's PCG64 generator).

References
----------
A. Hast, "Topology maps for anisotropic shading", WSCG poster, §4 and Figure 5.
K. Perlin, "An image synthesizer", SIGGRAPH 1985 (lattice noise with a smooth fade).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.errors import FibertabError, ParameterError
from fibertab.topology import check_texels

__all__ = ["MapFileError", "DEFAULT_SEED", "fibrous_map", "load_map", "sample_map"]

Array = NDArray[np.float64]

#: the built-in map's default seed
DEFAULT_SEED = 2006


class MapFileError(FibertabError, OSError):
    """A topology-map image that cannot be read."""


def _fade(t: Array) -> Array:
    # Perlin's quintic fade 6t⁵ − 15t⁴ + 10t³: C² joins between lattice cells
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


def _value_noise(lattice: Array, x: Array, y: Array) -> Array:
    """Periodic value noise: ``lattice[ny, nx]`` interpolated at lattice coordinates (x, y), wrapping."""
    ny, nx = lattice.shape
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = _fade(x - x0), _fade(y - y0)
    i0, j0 = x0.astype(np.intp) % nx, y0.astype(np.intp) % ny
    i1, j1 = (i0 + 1) % nx, (j0 + 1) % ny
    top = lattice[j0, i0] * (1.0 - fx) + lattice[j0, i1] * fx
    bottom = lattice[j1, i0] * (1.0 - fx) + lattice[j1, i1] * fx
    return top * (1.0 - fy) + bottom * fy


def fibrous_map(seed: int = DEFAULT_SEED, size: tuple[int, int] = (256, 256), *, strands: int = 48,
                waves: int = 3, octaves: int = 4, gain: float = 0.55, wiggle: float = 1.5) -> Array:
    """The built-in topology map: a tileable fibrous bump map ``[rows, columns]`` with values in [0, 1].

    * ``strands`` lattice cells across the tile (columns) and ``waves`` along it (rows) for the
      first octave: bundles of fibres that are much longer than wide;
    * ``octaves`` octaves, each with twice the lattice frequency in both directions and ``gain``
      times the amplitude of the one before;
    * the strands meander: every octave is sampled at x + ``wiggle``·sin(2π(y/rows + φ₀)), in
      first-octave lattice cells, with one random phase φ₀ per octave (a whole period per tile,
      so the map still tiles);
    * the sum is normalised to span [0, 1].

    Everything random comes from ``numpy.random.default_rng(seed)``.
    """
    rows, cols = (int(n) for n in size)
    if rows < 4 or cols < 4 or rows * cols > 1 << 24:
        raise ParameterError(f"a map needs 4 to 2^24 texels, at least 4 per side; got {rows} x {cols}")
    if strands < 1 or waves < 1 or octaves < 1:
        raise ParameterError("strands, waves and octaves must each be at least 1")
    rng = np.random.default_rng(seed)
    y, x = np.meshgrid((np.arange(rows) + 0.5) / rows, (np.arange(cols) + 0.5) / cols, indexing="ij")
    total = np.zeros((rows, cols))
    amplitude = 1.0
    for o in range(octaves):
        f = 1 << o
        lattice = rng.random((waves * f, strands * f))
        phase = rng.random()
        xs = x * strands + wiggle * np.sin(2.0 * np.pi * (y + phase))
        total += amplitude * _value_noise(lattice, xs * f, y * waves * f)
        amplitude *= gain
    lo, hi = total.min(), total.max()
    return (total - lo) / (hi - lo) if hi > lo else np.full_like(total, 0.5)


def load_map(path: str | os.PathLike[str]) -> Array:
    """A greyscale image (any format Pillow reads) as texels in [0, 1], ``[rows, columns]``.

    8-bit images are divided by 255, 16-bit ones by 65535, floating-point images are taken as
    they are; colour images are converted to luma first (ITU-R 601, Pillow's ``convert("L")``).
    A floating-point image with a texel outside [0, 1] or NaN is refused (docs/FORMAT.md §9: a map
    that was not normalised), as every loader refuses such texels.
    """
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:  # pragma: no cover - pillow is in the 'render' extra
        raise MapFileError("reading a map image needs Pillow: pip install 'fibertab[render]'") from None
    path = Path(path)
    try:
        with Image.open(path) as img:
            img.load()
            mode = img.mode
            if mode.startswith("I;16"):
                arr = np.asarray(img, dtype=np.float64) / 65535.0
            elif mode == "I":
                arr = np.asarray(img, dtype=np.float64) / 65535.0
            elif mode == "F":
                arr = np.asarray(img, dtype=np.float64)
            else:
                arr = np.asarray(img.convert("L"), dtype=np.float64) / 255.0
    except FileNotFoundError:
        raise MapFileError(f"the map image '{path}' does not exist") from None
    except IsADirectoryError:
        raise MapFileError(f"'{path}' is a folder, not a map image") from None
    except UnidentifiedImageError:
        raise MapFileError(f"'{path}' is not an image Pillow can read") from None
    except OSError as exc:
        raise MapFileError(f"cannot read the map image '{path}': {exc}") from None
    if arr.ndim != 2 or min(arr.shape) < 2:
        raise MapFileError(f"the map image '{path}' must be a 2-D image of at least 2 x 2 pixels")
    try:
        return check_texels(arr)
    except ParameterError as exc:
        raise MapFileError(f"the map image '{path}': {exc}") from None


def sample_map(texels: ArrayLike, s: ArrayLike, t: ArrayLike) -> Array:
    """Bilinear lookup, wrapping, at texture coordinates s (across columns) and t (down rows).

    One tile spans s, t ∈ [0, 1); texel (row j, column i) is centred at ((i + ½)/columns, (j + ½)/rows).
    """
    tex = np.asarray(texels, dtype=np.float64)
    rows, cols = tex.shape
    x = np.asarray(s, dtype=np.float64) * cols - 0.5
    y = np.asarray(t, dtype=np.float64) * rows - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    i0, j0 = x0.astype(np.intp) % cols, y0.astype(np.intp) % rows
    i1, j1 = (i0 + 1) % cols, (j0 + 1) % rows
    top = tex[j0, i0] * (1.0 - fx) + tex[j0, i1] * fx
    bottom = tex[j1, i0] * (1.0 - fx) + tex[j1, i1] * fx
    return top * (1.0 - fy) + bottom * fy
