"""fibertab: OpenCL batch BRDF tabulator for fibre shading.

The models of MODEL.md (Banks 1994, Poulin–Fournier 1990, Hast 2006 varying topology, and
topology maps) as float64 NumPy references and OpenCL kernels, sampled into self-describing
OpenEXR tables. Nothing heavy is imported here: OpenCL and OpenEXR load on first use.

The package is grouped by concern: ``models/`` (the references), ``tabulate/`` (specs, the
OpenCL tabulation, validation, sweeps), ``io/`` (the EXR files and their JSON), ``loaders/`` (the
Python, GLSL and Mitsuba loaders and the shading convention) and ``figures/`` (the torus
comparison and the lobe plots); ``errors``, ``frame``, ``axes`` and ``topology`` are shared by all.
"""

from __future__ import annotations

from fibertab._version import __version__
from fibertab.errors import FibertabError
from fibertab.models import DEFAULT_MODEL, MODELS, get_model

__all__ = ["__version__", "FibertabError", "MODELS", "DEFAULT_MODEL", "get_model", "load", "Table"]


#: modules reachable as attributes after ``import fibertab`` (imported on first use): the loaders
#: and the lobe plots under their short names (``fibertab.gl.upload``, ``from fibertab import plot``),
#: and the subpackages
_LAZY_MODULES = {
    "gl": "fibertab.loaders.gl", "shading": "fibertab.loaders.shading", "table": "fibertab.loaders.table",
    "mitsuba_plugin": "fibertab.loaders.mitsuba_plugin", "plot": "fibertab.figures.lobes",
    "tabulate": "fibertab.tabulate", "io": "fibertab.io", "loaders": "fibertab.loaders", "figures": "fibertab.figures",
}


def __getattr__(name: str) -> object:
    # the loader pulls in OpenEXR: import it on first use, not with the package
    if name in ("load", "Table"):
        from fibertab.loaders import table

        return getattr(table, name)
    if name in _LAZY_MODULES:
        import importlib

        return importlib.import_module(_LAZY_MODULES[name])
    raise AttributeError(f"module 'fibertab' has no attribute {name!r}")
