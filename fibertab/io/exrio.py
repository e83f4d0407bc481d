"""Reading and writing table files (the one module that owns OpenEXR I/O).

A table is one single-part scanline EXR with two channels, ``diffuse`` and ``specular``, and a
string attribute ``fibertab`` holding the JSON document of :mod:`fibertab.io.schema`; a few typed
``fibertab:*`` attributes mirror the essentials for tools that only show headers.

Writes are atomic: the file is written under a temporary name in the target folder and renamed
into place only when complete, so an interrupted export never leaves a partial file under the
final name.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
from numpy.typing import NDArray

from fibertab._version import __version__
from fibertab.axes import Axis
from fibertab.errors import CorruptFileError, ForeignFileError, TableFileError
from fibertab.io.schema import JSON_ATTRIBUTE, build, dumps, loads

EXR_MAGIC = b"\x76\x2f\x31\x01"
TMP_PREFIX = ".fibertab-partial-"


@dataclass
class TableFile:
    """A table as stored: its JSON document, axes and channel images (rows × columns)."""

    path: Path
    meta: dict[str, Any]
    axes: list[Axis]
    channels: dict[str, NDArray]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.count for a in self.axes)


def _openexr() -> Any:
    import OpenEXR

    if OpenEXR.global_thread_count() == 0:  # (de)compress scanline blocks on every core
        OpenEXR.set_global_thread_count(os.cpu_count() or 1)
    return OpenEXR


def typed_attributes(doc: dict[str, Any]) -> dict[str, Any]:
    """The typed mirrors of the essentials, for header viewers such as exrheader."""
    axes = doc["axes"]
    attrs: dict[str, Any] = {
        "fibertab:format_version": int(doc["format_version"]),
        "fibertab:model": str(doc["model"]["name"]),
        "fibertab:quantity": str(doc["quantity"]),
        "fibertab:axes": ",".join(a["name"] for a in axes),
        "fibertab:shape": "x".join(str(a["count"]) for a in axes),
        "fibertab:folded": ",".join(doc["symmetry"]["folded"]) or "none",
        "fibertab:generator": f"fibertab {doc['generator']['version']}",
    }
    for k, v in doc["model"]["parameters"].items():
        attrs[f"fibertab:param:{k}"] = v if isinstance(v, str) else (int(v) if isinstance(v, bool) else float(v))
    for k, v in doc.get("fixed", {}).items():
        attrs[f"fibertab:fixed:{k}"] = float(v)
    attrs["comments"] = (f"fibertab table of {doc['model']['name']} ({doc['quantity']}); "
                         f"axes {attrs['fibertab:axes']} = {attrs['fibertab:shape']}; "
                         "the JSON attribute 'fibertab' describes it fully (docs/FORMAT.md)")
    return attrs


def check_writable(path: str | os.PathLike[str], overwrite: bool) -> Path:
    """Refuse an output path before any work is done: missing folder, or existing file."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise TableFileError(f"the output folder '{folder}' does not exist")
    if path.is_dir():
        raise TableFileError(f"'{path}' is a folder, not a file name")
    if path.exists() and not overwrite:
        raise TableFileError(f"'{path}' exists; pass --force (overwrite=True) to replace it")
    if not os.access(folder, os.W_OK):
        raise TableFileError(f"the output folder '{folder}' is not writable")
    return path


@contextlib.contextmanager
def atomic_path(path: Path, overwrite: bool) -> Iterator[Path]:
    """A temporary path next to ``path``, renamed to ``path`` when the block completes.

    On any exception (KeyboardInterrupt and SystemExit included) the temporary file is removed.
    Without ``overwrite`` the final rename refuses to replace a file that appeared meanwhile.
    """
    fd, tmp_name = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=path.suffix or ".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        if overwrite:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # fails if path exists: no silent overwrite
            except FileExistsError:
                raise TableFileError(f"'{path}' appeared during the export; not overwritten") from None
            except OSError:
                if path.exists():
                    raise TableFileError(f"'{path}' appeared during the export; not overwritten") from None
                os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


COMPRESSIONS = ("zip", "none", "piz")


def table_header(spec: Any, device: str, compression: str = "zip") -> dict[str, Any]:
    """The EXR header of a table of ``spec`` tabulated on ``device``: the JSON document and its
    typed mirrors (one function, so that every writer produces the same header)."""
    OpenEXR = _openexr()
    if compression not in COMPRESSIONS:
        raise TableFileError(f"unknown compression {compression!r}; choose one of: {', '.join(COMPRESSIONS)}")
    height, width = spec.image_shape
    doc = build(spec, device, __version__, spec.precision, width, height)
    comp = {"zip": OpenEXR.ZIP_COMPRESSION, "none": OpenEXR.NO_COMPRESSION,
            "piz": OpenEXR.PIZ_COMPRESSION}[compression]
    header = {"compression": comp, "type": OpenEXR.scanlineimage, JSON_ATTRIBUTE: dumps(doc)}
    header.update(typed_attributes(doc))
    return header


#: pixels per channel written at once by :func:`write_table`: small enough that one block
#: (compressed on every core) takes well under a second, so that an interrupt takes effect soon
WRITE_BLOCK_PIXELS = 1 << 19


def write_table(path: str | os.PathLike[str], tab: Any, *, overwrite: bool = False,
                compression: str = "zip") -> Path:
    """Write a :class:`~fibertab.tabulate.Tabulated` table to ``path`` atomically.

    The rows go out in blocks of about :data:`WRITE_BLOCK_PIXELS` pixels (:func:`stream_table`,
    which writes the same bytes as one call of OpenEXR would): Python handles a signal between
    two blocks, so Ctrl-C or SIGTERM stops a large write within a fraction of a second, and the
    partial file goes with its temporary name."""
    _openexr()
    spec = tab.spec
    height, width = spec.image_shape
    channels = {}
    for name in spec.channels:
        img = np.ascontiguousarray(tab.channels[name]).reshape(height, width)
        if img.dtype != spec.dtype:
            img = img.astype(spec.dtype)
        channels[name] = img
    rows = max(1, WRITE_BLOCK_PIXELS // max(width, 1))
    with stream_table(path, spec, tab.device, overwrite=overwrite, compression=compression) as write:
        for r0 in range(0, height, rows):
            write({name: img[r0:r0 + rows] for name, img in channels.items()})
    return Path(path)


def _scanline_header(header: dict[str, Any], spec: Any) -> dict[str, Any]:
    """:func:`table_header` in the form of OpenEXR's scanline-by-scanline writer (``OutputFile``):
    bytes for strings and Imath types; the file it writes is byte for byte the one of
    :func:`write_table` (tests/test_sweep.py checks this)."""
    import Imath
    OpenEXR = _openexr()

    height, width = spec.image_shape
    out = OpenEXR.Header(width, height)
    kind = Imath.PixelType.HALF if spec.precision == "half" else Imath.PixelType.FLOAT
    out["channels"] = {c: Imath.Channel(Imath.PixelType(kind)) for c in spec.channels}
    comp = {OpenEXR.ZIP_COMPRESSION: Imath.Compression.ZIP_COMPRESSION,
            OpenEXR.NO_COMPRESSION: Imath.Compression.NO_COMPRESSION,
            OpenEXR.PIZ_COMPRESSION: Imath.Compression.PIZ_COMPRESSION}[header["compression"]]
    out["compression"] = Imath.Compression(comp)
    out["type"] = b"scanlineimage"
    for k, v in header.items():
        if k not in ("compression", "type"):
            out[k] = v.encode("utf-8") if isinstance(v, str) else v
    return out


@contextlib.contextmanager
def stream_table(path: str | os.PathLike[str], spec: Any, device: str, *, overwrite: bool = False,
                 compression: str = "zip") -> Iterator[Callable[[dict[str, NDArray]], None]]:
    """Write a table of ``spec`` in storage order, a block of rows at a time, atomically.

    The block yields ``write(channels)``: each call appends the next rows (``channels`` maps
    each channel to an array of whole image rows, ``k × width``); only the block passed in is
    held in memory. When the block ends every row must have been written, else nothing is left
    under ``path``. The file is byte for byte what :func:`write_table` writes for the same
    spec, device and values (the same header from :func:`table_header`).
    """
    OpenEXR = _openexr()
    if not hasattr(OpenEXR, "OutputFile"):  # pragma: no cover - depends on the OpenEXR release
        raise TableFileError("this OpenEXR module has no scanline writer (OutputFile); "
                             "writing a table in slabs needs OpenEXR 3.x with it")
    path = check_writable(path, overwrite)
    height, width = spec.image_shape
    header = _scanline_header(table_header(spec, device, compression), spec)
    with atomic_path(path, overwrite) as tmp:
        out = OpenEXR.OutputFile(str(tmp), header)
        done = 0

        def write(channels: dict[str, NDArray]) -> None:
            nonlocal done
            rows = {c: np.ascontiguousarray(channels[c], dtype=spec.dtype).reshape(-1, width)
                    for c in spec.channels}
            n = {r.shape[0] for r in rows.values()}
            if len(n) != 1:
                raise TableFileError(f"writing '{path}': the channels hold different numbers of rows")
            k = n.pop()
            if done + k > height:
                raise TableFileError(f"writing '{path}': {done + k} rows given for an image of {height}")
            try:
                out.writePixels({c: r.tobytes() for c, r in rows.items()}, k)
            except Exception as exc:
                raise TableFileError(f"writing '{path}' failed: {exc}") from None
            done += k

        try:
            yield write
        except BaseException:
            with contextlib.suppress(Exception):
                out.close()
            raise
        out.close()
        if done != height:
            raise TableFileError(f"writing '{path}': {done} of its {height} rows were written")


def _sniff(path: Path) -> None:
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except FileNotFoundError:
        raise TableFileError(f"'{path}' does not exist") from None
    except IsADirectoryError:
        raise TableFileError(f"'{path}' is a folder, not a table file") from None
    except OSError as exc:
        raise TableFileError(f"cannot read '{path}': {exc.strerror}") from None
    if magic != EXR_MAGIC:
        raise ForeignFileError(f"'{path}' is not an OpenEXR file")


#: EXR storage types other than a scanline image, as the refusal names them
_STORAGE_NAMES = {"tiledimage": "tiled", "deepscanline": "deep scanline", "deeptile": "deep tiled"}


def read_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The checked JSON document of a table file, without reading its pixels.

    Refuses, with the messages of docs/FORMAT.md §10, anything but a single-part scanline EXR with
    the channels diffuse and specular, a valid document and a data window of the layout's size.
    """
    OpenEXR = _openexr()
    path = Path(path)
    _sniff(path)
    try:
        f = OpenEXR.File(str(path), header_only=True)
        parts = len(f.parts)
        header = f.header()
    except UnicodeDecodeError:  # an attribute's or a channel's name or a string attribute
        raise CorruptFileError(f"'{path}': its header holds text that is not UTF-8") from None
    except Exception as exc:
        raise CorruptFileError(f"'{path}' is a damaged OpenEXR file: {exc}") from None
    if parts != 1:
        raise CorruptFileError(f"'{path}' has {parts} parts; a table is a single-part file")
    storage = getattr(header.get("type"), "name", "scanlineimage")
    if storage != "scanlineimage":
        raise CorruptFileError(f"'{path}' is a {_STORAGE_NAMES.get(storage, storage)} image; "
                               "a table is a scanline image")
    if JSON_ATTRIBUTE not in header:
        raise ForeignFileError(
            f"'{path}' is an OpenEXR image but not a fibertab table (it has no '{JSON_ATTRIBUTE}' attribute)")
    doc = loads(header[JSON_ATTRIBUTE], f"'{path}'")
    lo, hi = header["dataWindow"]
    width, height = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
    if (width, height) != (doc["layout"]["width"], doc["layout"]["height"]):
        raise CorruptFileError(
            f"'{path}': the image is {width} x {height} pixels but its axes describe "
            f"{doc['layout']['width']} x {doc['layout']['height']}")
    names = sorted(c.name for c in header["channels"])
    if names != ["diffuse", "specular"]:
        raise CorruptFileError(f"'{path}': the channels are {', '.join(names) or 'none'}, not diffuse and specular")
    for c in header["channels"]:
        if (c.xSampling, c.ySampling) != (1, 1):
            raise CorruptFileError(f"'{path}': channel {c.name} is subsampled ({c.xSampling} x {c.ySampling}); "
                                   "a table stores every pixel")
    return doc


def read_table(path: str | os.PathLike[str]) -> TableFile:
    """Read and check a table file: header first, then (only if it is sound) the pixels."""
    OpenEXR = _openexr()
    path = Path(path)
    doc = read_header(path)
    try:
        f = OpenEXR.File(str(path), separate_channels=True)
        chans = {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}
    except Exception as exc:
        raise CorruptFileError(f"'{path}': its pixels cannot be read (truncated or damaged): {exc}") from None
    shape = (doc["layout"]["height"], doc["layout"]["width"])
    for name, img in chans.items():
        if img.shape != shape:  # pragma: no cover - the header's data window and sampling are checked
            raise CorruptFileError(f"'{path}': channel {name} is {img.shape}, expected {shape}")
    axes = doc.pop("_axes")
    if math.prod(a.count for a in axes) != shape[0] * shape[1]:  # pragma: no cover - checked in schema
        raise CorruptFileError(f"'{path}': the axes do not match the pixel count")
    return TableFile(path, doc, axes, chans)
