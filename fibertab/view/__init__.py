"""``fibertab view``: the poster's fibre-wound torus (or a user's mesh) shaded from tables in real time.

The package is split by concern, and nothing here imports moderngl or glfw (``import fibertab``
stays light; the GL modules load on first use):

* :mod:`fibertab.view.closeup`: the close-up level of detail in float64 NumPy, the reference of
  the shader's explicit fibres: a 2-D ray cast in the cross-section of the local tile
  (MODEL.md §1.3), and its footprint average, which is the table's value (docs/MODEL.md, "Levels
  of detail");
* :mod:`fibertab.view.scene`: meshes (the torus, OBJ/PLY/STL files), the orbit camera and the
  viewer's settings (modes, lights, exposure, the level of detail);
* :mod:`fibertab.view.renderer`: the moderngl programs (``shaders/*.glsl``, shipped in the
  package) that draw a scene through :func:`fibertab.loaders.gl.upload` and the include's
  ``ft_shade_world``, offscreen images and the frame-time benchmark;
* :mod:`fibertab.view.app`: the interactive window (glfw).

References
----------
A. Hast, "Topology maps for anisotropic shading", WSCG poster, §5 (future work: real time, and
a level of detail from explicit fibres near to the map method far).
"""
