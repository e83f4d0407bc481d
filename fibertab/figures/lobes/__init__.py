"""Lobes: interactive 3-D plots of fibre BRDFs (pyvista) and their polar slices (matplotlib).

A lobe is one channel of a table or of a model — diffuse, specular, or their weighted sum — drawn
as a surface over the view directions V for one light direction L and one height H: the point in
direction V lies at a distance proportional to the value, and is coloured by it. The scene shows
the fibre frame of MODEL.md §1 with T along x, B along y and N along z: the fibre patch (its
fibres climb with H), the tangent T drawn as a fibre, N and B, the light direction L and the
specular cone θ_V = −θ_L on which the Banks highlight lies (MODEL.md §2.1). Another source, the
model evaluated directly with its float64 reference, can be overlaid as a wireframe, so that
interpolation error shows. Beside the 3-D view, the polar slices across the fibres (the N-B
plane) and along them (the N-T plane).

>>> from fibertab.figures import lobes as plot
>>> view = plot.lobe_view("silk.exr", theta_l=30, H=0.8)             # doctest: +SKIP
>>> view.show()                                  # a window; in Jupyter: view.show(jupyter_backend="server")
>>> plot.screenshot("lobe.png", "silk.exr", channel="specular", log=True)   # doctest: +SKIP

Angles are in **degrees** here, as on the sliders and the command line (the table and the models
take radians). Every pyvista and VTK import of fibertab happens in
:mod:`fibertab.figures.lobes.backend`, and every import of either and of matplotlib happens inside
the functions that need them, so that ``import fibertab`` (and this package) stays light.

The modules, by concern: :mod:`~fibertab.figures.lobes.sources` (the settings, a table or a model
as a source, the values shown), :mod:`~fibertab.figures.lobes.geometry` (the view grid, the fibre
patch, the mesh helpers; NumPy only), :mod:`~fibertab.figures.lobes.backend` (the pyvista, VTK and
matplotlib imports, fonts, colours), :mod:`~fibertab.figures.lobes.scene` (the 3-D view and the
entry points), :mod:`~fibertab.figures.lobes.widgets` (its sliders and buttons) and
:mod:`~fibertab.figures.lobes.slices` (the polar slices).
"""

from __future__ import annotations

from fibertab.figures.lobes.geometry import FIBRE_RADIUS, fibre_profile, lobe_points, view_grid
from fibertab.figures.lobes.scene import LobeView, lobe_view, plot, screenshot
from fibertab.figures.lobes.slices import PolarSlices, polar_slices, slice_angles
from fibertab.figures.lobes.sources import (CHANNELS, LobeSettings, LobeSource, ModelSource, PlotError, TableSource,
                                            lobe_values, make_sources, resolve_height)

__all__ = [
    "CHANNELS", "PlotError", "LobeSettings", "LobeSource", "TableSource", "ModelSource", "LobeView",
    "make_sources", "lobe_view", "plot", "screenshot", "polar_slices", "PolarSlices", "lobe_values", "lobe_points",
    "fibre_profile", "view_grid", "resolve_height", "slice_angles", "FIBRE_RADIUS",
]
