"""Lobes: interactive 3-D plots of fibre BRDFs (pyvista) and their polar slices (matplotlib)."""

from __future__ import annotations

from fibertab.figures.lobes.scene import (CHANNELS, FIBRE_RADIUS, LobeSettings, LobeSource, LobeView, ModelSource,
                                          PlotError, PolarSlices, TableSource, fibre_profile, lobe_points,
                                          lobe_values, lobe_view, make_sources, plot, polar_slices, resolve_height,
                                          screenshot, slice_angles, view_grid)

__all__ = [
    "CHANNELS", "PlotError", "LobeSettings", "LobeSource", "TableSource", "ModelSource", "LobeView",
    "make_sources", "lobe_view", "plot", "screenshot", "polar_slices", "PolarSlices", "lobe_values", "lobe_points",
    "fibre_profile", "view_grid", "resolve_height", "slice_angles", "FIBRE_RADIUS",
]
