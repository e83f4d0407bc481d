"""Every pyvista and VTK import of the lobe plots happens in this module (matplotlib's Figure is
imported where a figure is made), inside the functions that need them, so that importing fibertab
(and fibertab.figures.lobes) stays light; also the fonts and colours of the scene."""

from __future__ import annotations

import os
import sys
from typing import Any

from fibertab.figures.lobes.sources import PlotError


def _require() -> Any:
    try:
        import matplotlib  # noqa: F401
        import pyvista as pv
    except ImportError as exc:
        raise PlotError(f"lobe plots need pyvista and matplotlib ({exc.name} is missing): "
                        "pip install 'fibertab[plot]'") from None
    return pv


def _prefer_egl() -> None:
    """Off-screen on Linux with no X display: ask VTK for its EGL window straight away.

    VTK's wheels try X first and, with no display, print a "bad X server connection" warning
    before falling back to EGL; an explicit choice already made (the variable set) is kept.
    """
    if not sys.platform.startswith("linux") or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    import vtkmodules.vtkRenderingOpenGL2 as gl

    if hasattr(gl, "vtkEGLRenderWindow"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def _font_file() -> str | None:
    """A TrueType font with Greek letters (matplotlib's DejaVu Sans): VTK's own fonts have none."""
    import matplotlib

    path = os.path.join(matplotlib.get_data_path(), "fonts", "ttf", "DejaVuSans.ttf")
    return path if os.path.exists(path) else None


def _use_font(prop: Any, font: str | None) -> None:
    if font is not None:
        from vtkmodules.vtkCommonCore import VTK_FONT_FILE

        prop.SetFontFamily(VTK_FONT_FILE)
        prop.SetFontFile(font)


COLOURS = {
    "T": "#d95f02", "B": "#1b9e77", "N": "#386cb0", "L": "#e6ab02", "cone": "#7570b3",
    "fibre": "#d9c7a7", "floor": "#9e9e9e", "overlay": "black",
}

#: pixels between the colour bar's title and its top (the top label reaches half its height above it)
COLOUR_BAR_TITLE_GAP = 14
