"""The figures: the poster's torus comparison (:mod:`fibertab.figures.render` shades it,
:mod:`fibertab.figures.figure` lays it out, with the ray-cast torus in
:mod:`fibertab.figures.torus` and the fibrous topology maps in :mod:`fibertab.figures.bumpmap`) and the lobe plots (:mod:`fibertab.figures.lobes`). Pillow,
pyvista and matplotlib load only when a figure is made."""
