"""The registry of fibre models: one module per published method, named author + year."""

from __future__ import annotations

from fibertab.errors import UnknownModelError
from fibertab.models import banks1994, hast2006, poulin1990
from fibertab.models.base import Model, Params

__all__ = ["MODELS", "DEFAULT_MODEL", "get_model", "Model", "Params"]

MODELS: dict[str, Model] = {
    "banks1994": banks1994.model,
    "poulin1990": poulin1990.model,
    "hast2006": hast2006.model,
}

DEFAULT_MODEL = "hast2006"


def get_model(name: str) -> Model:
    """The model registered under ``name``; the error lists the valid names."""
    try:
        return MODELS[name]
    except KeyError:
        raise UnknownModelError(
            f"unknown model {name!r}; choose one of: {', '.join(MODELS)}") from None
