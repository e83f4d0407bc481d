"""Using the tables: the Python loader (:mod:`fibertab.loaders.table`, behind ``fibertab.load``),
the shading convention and its samplers (:mod:`fibertab.loaders.shading`), the GLSL include and its
moderngl upload (:mod:`fibertab.loaders.gl`, ``glsl/fibertab.glsl``) and the Mitsuba 3 BSDF plugin
(:mod:`fibertab.loaders.mitsuba_plugin`). The header-only C++ loader ships in the package as
``cpp/fibertab.hpp`` beside them. Nothing is imported here: each loader loads its own dependencies when used."""
