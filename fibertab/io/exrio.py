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
import re
import struct
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterator

import numpy as np
from numpy.typing import NDArray

from fibertab._version import __version__
from fibertab.axes import Axis
from fibertab.errors import CorruptFileError, ForeignFileError, TableFileError
from fibertab.io import factored_schema  # noqa: F401 - registers the factored kind's checks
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
        raise TableFileError(f"'{path}' exists; pass overwrite=True to replace it")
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


def factored_header(spec: Any, device: str, compression: str = "zip") -> dict[str, Any]:
    """The EXR header of a factored table (docs/FORMAT.md §13): its JSON document and typed mirrors."""
    from fibertab.io.factored_schema import build_factored

    OpenEXR = _openexr()
    if compression not in COMPRESSIONS:
        raise TableFileError(f"unknown compression {compression!r}; choose one of: {', '.join(COMPRESSIONS)}")
    doc = build_factored(spec, device, __version__)
    comp = {"zip": OpenEXR.ZIP_COMPRESSION, "none": OpenEXR.NO_COMPRESSION,
            "piz": OpenEXR.PIZ_COMPRESSION}[compression]
    header = {"compression": comp, "type": OpenEXR.scanlineimage, JSON_ATTRIBUTE: dumps(doc)}
    attrs = typed_attributes({**doc, "symmetry": {"folded": []}})
    attrs["fibertab:kind"] = "factored"
    attrs["comments"] = (f"fibertab factored table of {doc['model']['name']} ({doc['quantity']}); "
                         f"axes {attrs['fibertab:axes']} = {attrs['fibertab:shape']}, planes D and Ghat(r); "
                         "the JSON attribute 'fibertab' describes it fully (docs/FORMAT.md §13)")
    header.update(attrs)
    return header


def write_factored(path: str | os.PathLike[str], tab: Any, *, overwrite: bool = False,
                   compression: str = "zip") -> Path:
    """Write a :class:`~fibertab.tabulate.factored.FactoredTabulated` table to ``path`` atomically:
    one channel ``factors``, rows (H, φ_L), columns (plane, φ_E)."""
    OpenEXR = _openexr()
    path = check_writable(path, overwrite)
    spec = tab.spec
    header = factored_header(spec, tab.device, compression)
    img = np.ascontiguousarray(tab.values, dtype=spec.dtype).reshape(spec.image_shape)
    if not np.isfinite(img).all():
        raise TableFileError(f"writing '{path}': the factors hold non-finite values")
    with atomic_path(path, overwrite) as tmp:
        try:
            OpenEXR.File(header, {"factors": img}).write(str(tmp))
        except Exception as exc:  # OpenEXR's own errors are plain RuntimeErrors
            raise TableFileError(f"writing '{path}' failed: {exc}") from None
    return path


def write_any(path: str | os.PathLike[str], tab: Any, *, overwrite: bool = False, compression: str = "zip") -> Path:
    """:func:`write_table` or :func:`write_factored`, by the kind of ``tab``'s spec."""
    if getattr(tab.spec, "kind", "dense") == "factored":
        return write_factored(path, tab, overwrite=overwrite, compression=compression)
    return write_table(path, tab, overwrite=overwrite, compression=compression)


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


#: EXR compression codes (the header's ``compression`` byte) by name, as FORMAT.md §3 names them
COMPRESSION_NAMES = {0: "none", 1: "rle", 2: "zips", 3: "zip", 4: "piz", 5: "pxr24", 6: "b44", 7: "b44a",
                     8: "dwaa", 9: "dwab", 10: "htj2k256", 11: "htj2k32", 12: "lj2k", 13: "zstd"}
#: the lossless compressions a table may use (FORMAT.md §3), and the scanlines per chunk of each
LOSSLESS = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32}
#: the bits of the EXR version field that mark a tiled, a deep or a multi-part file
_NOT_SINGLE_SCANLINE = 0x200 | 0x800 | 0x1000


@dataclass
class RawLayout:
    """What a table's own bytes say about where its pixels are: read without OpenEXR, so that
    both loaders check the same things the same way (FORMAT.md §3, R49, R53)."""

    compression: int
    y_min: int
    y_max: int
    header_end: int  # the offset table starts here
    size: int  # of the file, in bytes
    types: dict[bytes, int]  # channel name -> EXR pixel type (0 uint, 1 half, 2 float)

    @property
    def chunks(self) -> int:
        lines = LOSSLESS[self.compression]
        return (self.y_max - self.y_min + lines) // lines


def _cstring(fh: BinaryIO, limit: int = 256) -> bytes | None:
    out = bytearray()
    while len(out) <= limit:
        c = fh.read(1)
        if not c:
            return None
        if c == b"\0":
            return bytes(out)
        out += c
    return None


def raw_layout(path: str | os.PathLike[str]) -> RawLayout | None:
    """The compression, data window rows and end of the header of a single-part scanline EXR,
    parsed from its bytes; None for any other file (or one too damaged to say: OpenEXR then
    names the fault)."""
    with open(path, "rb") as fh:
        head = fh.read(8)
        if len(head) < 8 or int.from_bytes(head[4:8], "little") & _NOT_SINGLE_SCANLINE:
            return None
        compression = window = types = None
        while True:
            name = _cstring(fh)
            if name is None:
                return None
            if not name:
                break
            kind = _cstring(fh)
            raw = fh.read(4)
            if kind is None or len(raw) < 4:
                return None
            size = int.from_bytes(raw, "little", signed=True)
            if size < 0:
                return None
            value = fh.read(size) if name in (b"compression", b"dataWindow", b"channels") else None
            if value is not None and len(value) < size:
                return None  # the file ends inside the header
            if name == b"compression" and kind == b"compression" and size == 1:
                compression = value[0]
            elif name == b"dataWindow" and kind == b"box2i" and size == 16:
                window = struct.unpack("<4i", value)
            elif name == b"channels" and kind == b"chlist":
                types = _chlist(value)
            elif value is None:
                fh.seek(size, os.SEEK_CUR)
        end = fh.tell()
        total = os.fstat(fh.fileno()).st_size
    if compression is None or window is None or types is None or end > total or window[3] < window[1]:
        return None
    return RawLayout(compression, window[1], window[3], end, total, types)


def _chlist(raw: bytes) -> dict[bytes, int] | None:
    # name NUL, int32 pixel type, uint8 pLinear, 3 reserved, int32 x and y sampling; a NUL ends it
    out: dict[bytes, int] = {}
    pos = 0
    while pos < len(raw) and raw[pos] != 0:
        end = raw.find(b"\0", pos)
        if end < 0 or end + 17 > len(raw):
            return None
        out[raw[pos:end]] = int.from_bytes(raw[end + 1:end + 5], "little", signed=True)
        pos = end + 17
    return out


def chunk_fault(path: str | os.PathLike[str], lay: RawLayout) -> str | None:
    """Why the file cannot hold the pixels its header declares, from its offset table: a chunk
    missing (offset 0, as an interrupted write leaves it) or beyond the end of the file (a
    truncated copy). Reads 8 bytes per chunk, and the last chunk's 8-byte leader."""
    n = lay.chunks
    start = lay.header_end
    if start + 8 * n > lay.size:
        return f"the file ends at byte {lay.size}, inside its offset table of {n} chunks"
    last, last_k = -1, -1
    with open(path, "rb") as fh:
        fh.seek(start)
        done = 0
        while done < n:
            k = min(n - done, 1 << 17)
            offsets = np.frombuffer(fh.read(8 * k), dtype="<u8")
            bad = (offsets < start + 8 * n) | (offsets > lay.size - 8)
            if bad.any():
                i = int(np.argmax(bad))
                return f"chunk {done + i} of {n} is missing or lies beyond the end of the file ({lay.size} bytes)"
            top = int(np.argmax(offsets))
            if int(offsets[top]) > last:
                last, last_k = int(offsets[top]), done + top
            done += k
        fh.seek(last)
        _, packed = struct.unpack("<ii", fh.read(8))
    if packed < 0 or last + 8 + packed > lay.size:
        return f"chunk {last_k} of {n} is missing or lies beyond the end of the file ({lay.size} bytes)"
    return None


def check_chunks(path: str | os.PathLike[str], lay: RawLayout) -> None:
    """Refuse (R49) a file whose offset table says it cannot hold its pixels (:func:`chunk_fault`)."""
    fault = chunk_fault(path, lay)
    if fault is not None:
        raise CorruptFileError(f"'{path}': its pixels cannot be read (truncated or damaged): {fault}")


#: what OpenEXR prints about a file it cannot read (never passed on, even after a success)
_OPENEXR_SAYS = re.compile(r"Exception raised|EXR_ERR_|\(EXR_")


@contextlib.contextmanager
def quiet_fds() -> Iterator[list[str]]:
    """Run a block of OpenEXR calls with the process' stdout and stderr (file descriptors 1 and 2)
    captured: OpenEXR prints its own reports of a file it cannot read there ("Exception raised
    reading pixel data ...", "(EXR_ERR_BAD_CHUNK_LEADER) ..."), which must not reach a program's
    output. Yields a list that holds the captured lines if the block raises (the first one is a
    refusal's reason); if it completes, whatever was captured (another thread's output) is
    written on to where it was going."""
    lines: list[str] = []
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(1), os.dup(2)]
    sinks = [tempfile.TemporaryFile(), tempfile.TemporaryFile()]
    failed = False
    try:
        os.dup2(sinks[0].fileno(), 1)
        os.dup2(sinks[1].fileno(), 2)
        yield lines
    except BaseException:
        failed = True
        raise
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd, sink in zip(saved, sinks):
            sink.seek(0)
            text = sink.read()
            sink.close()
            said = [ln for ln in text.decode("utf-8", "replace").splitlines(keepends=True) if ln.strip()]
            ours = [ln for ln in said if failed or _OPENEXR_SAYS.search(ln)]
            lines.extend(ln.strip() for ln in ours)
            rest = "".join(ln for ln in said if ln not in ours)
            if rest:
                with contextlib.suppress(OSError):
                    os.write(fd, rest.encode("utf-8"))
            os.close(fd)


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
    """The checked JSON document of a table file, without reading its pixels (see :func:`inspect`)."""
    return inspect(path).doc


@dataclass
class Inspected:
    """A table file's checked header: its document, where its pixels lie, their types."""

    doc: dict[str, Any]
    layout: RawLayout
    types: dict[str, str]  # channel -> "float32", "float16" or "uint32"


def inspect(path: str | os.PathLike[str], chunks: bool = True) -> Inspected:
    """The checked header of a table file, without reading its pixels.

    Refuses, with the messages of docs/FORMAT.md §10, anything but a single-part scanline EXR with
    the channels diffuse and specular, a valid document and a data window of the layout's size,
    stored with a lossless compression, whose offset table says every chunk of pixels is in the
    file (``chunks=False`` leaves that to :func:`check_chunks`, for a loader that first applies
    its own limits).
    """
    OpenEXR = _openexr()
    path = Path(path)
    _sniff(path)
    lay = raw_layout(path)
    if lay is not None and lay.compression not in LOSSLESS:
        name = COMPRESSION_NAMES.get(lay.compression, f"code {lay.compression}")
        raise CorruptFileError(f"'{path}': its pixels are {name}-compressed; a table uses a lossless compression "
                               "(none, rle, zips, zip or piz)")
    try:
        with quiet_fds() as said:
            f = OpenEXR.File(str(path), header_only=True)
            parts = len(f.parts)
            header = f.header()
            names = sorted(c.name for c in header["channels"])  # decoded here: R6 if not UTF-8
    except UnicodeDecodeError:  # an attribute's or a channel's name or a string attribute
        raise CorruptFileError(f"'{path}': its header holds text that is not UTF-8") from None
    except Exception as exc:
        raise CorruptFileError(f"'{path}' is a damaged OpenEXR file: {exc or (said[0] if said else '')}") from None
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
    if doc.get("kind") == "factored":
        if names != ["factors"]:
            raise CorruptFileError(f"'{path}': the channels are {', '.join(names) or 'none'}, not factors")
    elif names != ["diffuse", "specular"]:
        raise CorruptFileError(f"'{path}': the channels are {', '.join(names) or 'none'}, not diffuse and specular")
    for c in header["channels"]:
        if (c.xSampling, c.ySampling) != (1, 1):
            raise CorruptFileError(f"'{path}': channel {c.name} is subsampled ({c.xSampling} x {c.ySampling}); "
                                   "a table stores every pixel")
    if lay is None:  # OpenEXR read a header that this module's parser could not: say so, read nothing
        raise CorruptFileError(f"'{path}' is a damaged OpenEXR file: its header cannot be parsed")
    if chunks:
        check_chunks(path, lay)
    types = {k.decode("utf-8"): _TYPE_NAMES.get(v, f"type {v}") for k, v in lay.types.items()}
    return Inspected(doc, lay, types)


#: OpenEXR's pixel types as FORMAT.md §10 names them
_TYPE_NAMES = {0: "uint32", 1: "float16", 2: "float32"}


def read_rows(path: str | os.PathLike[str], head: Inspected,
              block_bytes: int = 32 << 20, round_to: int = 1) -> Iterator[tuple[int, dict[str, NDArray[np.float32]]]]:
    """The pixels of a checked table (``doc`` from :func:`read_header`), a block of whole rows at
    a time, as float32 (half converts exactly): yields ``(first_row, {channel: rows × width})``.
    ``head`` is the file's :func:`inspect`.

    Only one block (about ``block_bytes`` per channel, a multiple of ``round_to`` rows) is held
    at a time, so a loader that places each block where it belongs needs no second copy of the
    table. Pixels that cannot be read raise R49 with OpenEXR's reason; its own printed warnings
    are kept off stdout and stderr.
    """
    import Imath

    OpenEXR = _openexr()
    path = Path(path)
    lay = head.layout
    width, height = int(head.doc["layout"]["width"]), int(head.doc["layout"]["height"])
    step = max(1, block_bytes // (4 * width))
    step = max(round_to, step // round_to * round_to)
    kind = Imath.PixelType(Imath.PixelType.FLOAT)
    try:
        with quiet_fds() as said:
            f = OpenEXR.InputFile(str(path))
        for y0 in range(0, height, step):
            y1 = min(height, y0 + step)
            with quiet_fds() as said:
                raw = f.channels(["diffuse", "specular"], kind, lay.y_min + y0, lay.y_min + y1 - 1)
            yield y0, {c: np.frombuffer(b, dtype=np.float32).reshape(y1 - y0, width)
                       for c, b in zip(("diffuse", "specular"), raw)}
    except (OSError, RuntimeError, ValueError, TypeError) as exc:
        reason = str(exc) or (said[0] if said else "unknown")
        raise CorruptFileError(f"'{path}': its pixels cannot be read (truncated or damaged): {reason}") from None


def read_table(path: str | os.PathLike[str]) -> TableFile:
    """Read and check a table file: header first, then (only if it is sound) the pixels."""
    OpenEXR = _openexr()
    path = Path(path)
    doc = read_header(path)
    try:
        with quiet_fds() as said:
            f = OpenEXR.File(str(path), separate_channels=True)
            chans = {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}
    except Exception as exc:
        reason = str(exc) or (said[0] if said else "unknown")
        raise CorruptFileError(f"'{path}': its pixels cannot be read (truncated or damaged): {reason}") from None
    shape = (doc["layout"]["height"], doc["layout"]["width"])
    for name, img in chans.items():
        if img.shape != shape:  # pragma: no cover - the header's data window and sampling are checked
            raise CorruptFileError(f"'{path}': channel {name} is {img.shape}, expected {shape}")
    axes = doc.pop("_axes")
    if doc.get("kind") == "factored":
        return TableFile(path, doc, axes, chans)
    if math.prod(a.count for a in axes) != shape[0] * shape[1]:  # pragma: no cover - checked in schema
        raise CorruptFileError(f"'{path}': the axes do not match the pixel count")
    return TableFile(path, doc, axes, chans)
