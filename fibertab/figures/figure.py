"""The figure of a render: one exposure for every row, the difference rows in diverging false
colours with their scales, the wrap lines dotted, labels and captions (Pillow)."""


from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fibertab.topology import TORUS_RADIUS_RATIO
from fibertab.figures.render import Array, Render, Scene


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
