"""Image files: PNG figures (Pillow) and linear RGB OpenEXR images, each written atomically."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from fibertab.errors import FibertabError, ParameterError


def _usual_mode(path: Path) -> None:
    # mkstemp creates files readable by their owner only; give the figure the mode a plain open() would
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def write_png(path: str | os.PathLike[str], image: Any, *, overwrite: bool = False) -> Path:
    """Write a Pillow image as PNG atomically (temporary file, then rename)."""
    from fibertab.io.exrio import atomic_path, check_writable

    path = check_writable(path, overwrite)
    with atomic_path(path, overwrite) as tmp:
        try:
            image.save(tmp, format="PNG", optimize=True)
            _usual_mode(tmp)
        except OSError as exc:
            raise FibertabError(f"writing '{path}' failed: {exc}") from None
    return path


def write_exr(path: str | os.PathLike[str], rgb: ArrayLike, *, attributes: Mapping[str, Any] | None = None,
              overwrite: bool = False) -> Path:
    """Write a linear image ``[y, x, 3]`` as a float32 RGB OpenEXR file, atomically.

    One 2-D array per channel (R, G, B): OpenEXR's Python binding would silently misread a
    3-D array with other than 3 or 4 components, so none is passed.
    """
    import OpenEXR

    from fibertab.io.exrio import atomic_path, check_writable

    arr = np.asarray(rgb, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise ParameterError(f"an RGB image is [height, width, 3]; got shape {arr.shape}")
    path = check_writable(path, overwrite)
    header: dict[str, Any] = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(attributes or {})
    channels = {c: np.ascontiguousarray(arr[..., k]) for k, c in enumerate("RGB")}
    with atomic_path(path, overwrite) as tmp:
        try:
            OpenEXR.File(header, channels).write(str(tmp))
            _usual_mode(tmp)
        except Exception as exc:  # OpenEXR raises plain RuntimeErrors
            raise FibertabError(f"writing '{path}' failed: {exc}") from None
    return path
