"""The header-only C++ loader, ``fibertab.hpp``, and a small program on it, ``example.cpp``,
shipped in this folder of the package. ``python -m fibertab.loaders.cpp`` prints the folder,
for a compiler's ``-I``:

    g++ -std=c++17 -I"$(python -m fibertab.loaders.cpp)" app.cpp $(pkg-config --cflags --libs OpenEXR)
"""

from __future__ import annotations

from pathlib import Path

#: the header's file name in :func:`include_dir`
HEADER = "fibertab.hpp"


def include_dir() -> Path:
    """The folder that holds ``fibertab.hpp`` (and ``example.cpp``): what ``-I`` takes."""
    return Path(__file__).resolve().parent


__all__ = ["HEADER", "include_dir"]
