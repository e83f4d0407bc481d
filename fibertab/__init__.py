"""fibertab: OpenCL batch BRDF tabulator for fibre shading.

The models of MODEL.md (Banks 1994, Poulin–Fournier 1990, Hast 2006 varying topology, and
topology maps) as float64 NumPy references and OpenCL kernels, sampled into self-describing
OpenEXR tables. Nothing heavy is imported here: OpenCL and OpenEXR load on first use.
"""

from __future__ import annotations

__version__ = "0.1.0"

from fibertab.errors import FibertabError
from fibertab.models import DEFAULT_MODEL, MODELS, get_model

__all__ = ["__version__", "FibertabError", "MODELS", "DEFAULT_MODEL", "get_model", "load", "Table"]


#: submodules reachable as attributes after ``import fibertab`` (imported on first use)
_LAZY_MODULES = ("gl", "shading", "table", "mitsuba_plugin")


def __getattr__(name: str) -> object:
    # the loader pulls in OpenEXR: import it on first use, not with the package
    if name in ("load", "Table"):
        from fibertab import table

        return getattr(table, name)
    if name in _LAZY_MODULES:
        import importlib

        return importlib.import_module(f"fibertab.{name}")
    raise AttributeError(f"module 'fibertab' has no attribute {name!r}")
