"""One bad file per refusal of docs/FORMAT.md §10, for the Python and the C++ loader's tests.

``CASES[id](src, folder)`` writes a file that breaks exactly the rule of row ``id`` and returns
``(path, max_cells)``: the loader must refuse it with that row's message (``max_cells`` is the
loader limit to pass, None for the default). The files are built with OpenEXR's Python API from
a sound 5-D table (``src.path``) and a folded one (``src.folded``), or by patching bytes where
that API cannot write the fault.
"""

from __future__ import annotations

import copy
import json
import math
import re
import socket
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

FORMAT_MD = Path(__file__).resolve().parents[1] / "docs" / "FORMAT.md"


@dataclass
class Refusal:
    id: str
    error: str
    message: str

    def pattern(self, path: Path | str) -> re.Pattern[str]:
        """The message as a regular expression: ``{path}`` is the file, any other ``{…}`` a value."""
        parts = re.split(r"(\{[a-z_]+\})", self.message)
        out = []
        for p in parts:
            if p == "{path}":
                out.append(re.escape(str(path)))
            elif re.fullmatch(r"\{[a-z_]+\}", p):
                out.append(".*?")
            else:
                out.append(re.escape(p))
        return re.compile("^" + "".join(out) + "$", re.S)


def refusals() -> dict[str, Refusal]:
    """The rows of FORMAT.md §10, by id."""
    rows = {}
    for line in FORMAT_MD.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\| (R\d+) \| .+? \| `(\w+)` \| `([^`]+)`", line)
        if m:
            rows[m.group(1)] = Refusal(m.group(1), m.group(2), m.group(3))
    return rows


def key_table(title: str) -> dict[str, str]:
    """A key table of FORMAT.md §5 (the one whose header row starts with ``| key |`` after the
    line naming ``title``): key → its 'required' cell."""
    text = FORMAT_MD.read_text(encoding="utf-8")
    start = text.index(title)
    out: dict[str, str] = {}
    in_table = False
    for line in text[start:].splitlines()[1:]:
        if line.startswith("| key |"):
            in_table = True
            continue
        if in_table:
            if not line.startswith("|"):
                break
            cells = [c.strip() for c in line.strip("|").split("|")]
            if cells[0].startswith("---"):
                continue
            for key in re.findall(r"`([^`]+)`", cells[0]):
                out[key] = cells[2]
    return out


@dataclass
class Source:
    """The sound tables the bad files are made from."""

    path: Path
    folded: Path
    _cache: dict[Path, tuple[dict[str, Any], dict[str, np.ndarray]]] = field(default_factory=dict)

    def _read(self, path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        if path not in self._cache:
            import OpenEXR

            f = OpenEXR.File(str(path), separate_channels=True)
            doc = json.loads(f.header()["fibertab"])
            chans = {k: np.array(v.pixels) for k, v in f.channels().items()}
            self._cache[path] = (doc, chans)
        return self._cache[path]

    def doc(self, folded: bool = False) -> dict[str, Any]:
        return copy.deepcopy(self._read(self.folded if folded else self.path)[0])

    def channels(self, folded: bool = False) -> dict[str, np.ndarray]:
        return {k: v.copy() for k, v in self._read(self.folded if folded else self.path)[1].items()}


def write(path: Path, header: dict[str, Any], channels: Any) -> Path:
    import OpenEXR

    OpenEXR.File(header, channels).write(str(path))
    return path


def with_doc(src: Source, folder: Path, name: str, doc: Any, folded: bool = False, text: str | None = None,
             channels: dict[str, np.ndarray] | None = None) -> Path:
    body = text if text is not None else json.dumps(doc, ensure_ascii=False)
    return write(folder / f"{name}.exr", {"fibertab": body}, channels if channels is not None else src.channels(folded))


def edit(change: Callable[[dict[str, Any]], Any], folded: bool = False) -> Callable[[Source, Path], tuple[Path, None]]:
    """A case that edits the sound document with ``change(doc)``."""
    def build(src: Source, folder: Path) -> tuple[Path, None]:
        doc = src.doc(folded)
        change(doc)
        return with_doc(src, folder, "case", doc, folded), None
    return build


def _patch(path: Path, old: bytes, new: bytes) -> Path:
    raw = bytearray(path.read_bytes())
    at = raw.index(old)
    raw[at:at + len(new)] = new
    path.write_bytes(bytes(raw))
    return path


def _socket(src: Source, folder: Path) -> tuple[Path, None]:
    path = folder / "socket.exr"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))  # a socket: it exists, but open() fails (ENXIO) even for root
    s.close()
    return path, None


def _damaged_header(src: Source, folder: Path) -> tuple[Path, None]:
    path = folder / "case.exr"
    path.write_bytes(src.path.read_bytes()[:40])
    return path, None


def _not_utf8(src: Source, folder: Path) -> tuple[Path, None]:
    doc = src.doc()
    doc["note"] = "QQQQ"
    return _patch(with_doc(src, folder, "case", doc), b"QQQQ", b"\xff\xfe\xff\xfe"), None


def _two_parts(src: Source, folder: Path) -> tuple[Path, None]:
    import OpenEXR

    text = json.dumps(src.doc())
    parts = [OpenEXR.Part({"fibertab": text, "type": OpenEXR.scanlineimage}, src.channels(), name)
             for name in ("one", "two")]
    path = folder / "case.exr"
    OpenEXR.File(parts).write(str(path))
    return path, None


def _tiled(src: Source, folder: Path) -> tuple[Path, None]:
    import OpenEXR

    tiles = OpenEXR.TileDescription()
    tiles.xSize = tiles.ySize = 16
    tiles.mode = OpenEXR.ONE_LEVEL
    header = {"fibertab": json.dumps(src.doc()), "type": OpenEXR.tiledimage, "tiles": tiles}
    return write(folder / "case.exr", header, src.channels()), None


def _foreign(src: Source, folder: Path) -> tuple[Path, None]:
    img = np.ones((3, 3), np.float32)
    return write(folder / "case.exr", {}, {"R": img, "G": img, "B": img}), None


def _raw(text: str) -> Callable[[Source, Path], tuple[Path, None]]:
    def build(src: Source, folder: Path) -> tuple[Path, None]:
        return with_doc(src, folder, "case", None, text=text), None
    return build


def _huge_document(src: Source, folder: Path) -> tuple[Path, None]:
    doc = src.doc()
    doc["padding"] = "x" * (16 << 20)
    return with_doc(src, folder, "case", doc), None


def _set(*keys: Any, value: Any = None, delete: bool = False) -> Callable[[dict[str, Any]], None]:
    def change(doc: dict[str, Any]) -> None:
        obj = doc
        for k in keys[:-1]:
            obj = obj[k]
        if delete:
            del obj[keys[-1]]
        else:
            obj[keys[-1]] = value
    return change


def _too_many_cells(doc: dict[str, Any]) -> None:
    for k in (0, 1):
        doc["axes"][k]["samples"] = np.linspace(-1.5, 1.5, 1 << 16).tolist()
        doc["axes"][k]["count"] = 1 << 16


def _unsymmetric_partner(doc: dict[str, Any]) -> None:
    doc["axes"][3]["samples"][0] -= 0.01  # phi_e, the partner of the folded phi_l


def _image_size(src: Source, folder: Path) -> tuple[Path, None]:
    half = {k: np.ascontiguousarray(v[: v.shape[0] // 2]) for k, v in src.channels().items()}
    return with_doc(src, folder, "case", src.doc(), channels=half), None


def _other_channels(src: Source, folder: Path) -> tuple[Path, None]:
    ch = src.channels()
    return with_doc(src, folder, "case", src.doc(), channels={"diffuse": ch["diffuse"], "gloss": ch["specular"]}), None


def _subsampled(src: Source, folder: Path) -> tuple[Path, None]:
    import OpenEXR

    path = write(folder / "case.exr", {"fibertab": json.dumps(src.doc()), "compression": OpenEXR.NO_COMPRESSION},
                 src.channels())
    raw = bytearray(path.read_bytes())
    at = raw.index(b"specular\0") + len(b"specular\0") + 8  # pixel type (4), pLinear + reserved (4)
    raw[at:at + 8] = struct.pack("<ii", 2, 2)
    path.write_bytes(bytes(raw))
    return path, None


def _max_cells(src: Source, folder: Path) -> tuple[Path, int]:
    return src.path, 1000


def _pixels_truncated(src: Source, folder: Path) -> tuple[Path, None]:
    path = folder / "case.exr"
    data = src.path.read_bytes()
    path.write_bytes(data[: 2 * len(data) // 3])
    return path, None


def _uint_pixels(src: Source, folder: Path) -> tuple[Path, None]:
    ints = {k: (v * 1000).astype(np.uint32) for k, v in src.channels().items()}
    return with_doc(src, folder, "case", src.doc(), channels=ints), None


def _half_pixels(src: Source, folder: Path) -> tuple[Path, None]:
    halves = {k: v.astype(np.float16) for k, v in src.channels().items()}
    return with_doc(src, folder, "case", src.doc(), channels=halves), None


def _nan_pixel(src: Source, folder: Path) -> tuple[Path, None]:
    ch = src.channels()
    ch["specular"][3, 5] = np.nan
    return with_doc(src, folder, "case", src.doc(), channels=ch), None


def compressed(src: Source, folder: Path, compression: Any, name: str = "case") -> Path:
    """The sound table, as half (``pixel_type`` float16), written with ``compression``."""
    doc = src.doc()
    doc["pixel_type"] = "float16"
    halves = {k: v.astype(np.float16) for k, v in src.channels().items()}
    return write(folder / f"{name}.exr", {"fibertab": json.dumps(doc), "compression": compression}, halves)


def _lossy(src: Source, folder: Path) -> tuple[Path, None]:
    import OpenEXR

    return compressed(src, folder, OpenEXR.B44_COMPRESSION), None


def _folder(src: Source, folder: Path) -> tuple[Path, None]:
    (folder / "dir.exr").mkdir()
    return folder / "dir.exr", None


def _missing(src: Source, folder: Path) -> tuple[Path, None]:
    return folder / "nothing.exr", None


def _not_exr(src: Source, folder: Path) -> tuple[Path, None]:
    (folder / "case.exr").write_bytes(b"GIF89a not an image at all")
    return folder / "case.exr", None


def _deep_doc(src: Source, folder: Path) -> tuple[Path, None]:
    return with_doc(src, folder, "case", None, text='{"a":' * 20 + "1" + "}" * 20), None


#: the bad file of each row of FORMAT.md §10
CASES: dict[str, Callable[[Source, Path], tuple[Path, int | None]]] = {
    "R1": _missing,
    "R2": _folder,
    "R3": _socket,
    "R4": _not_exr,
    "R5": _damaged_header,
    "R6": _not_utf8,
    "R7": _two_parts,
    "R8": _tiled,
    "R9": _foreign,
    "R10": lambda src, folder: (write(folder / "case.exr", {"fibertab": 5}, src.channels()), None),
    "R11": _huge_document,
    "R12": _deep_doc,
    "R13": _raw("{not json"),
    "R14": _raw("[1, 2, 3]"),
    "R15": edit(_set("format", value="fibretab")),
    "R16": edit(_set("format_version", value="1")),
    "R17": edit(_set("format_version", value=3)),
    "R18": edit(_set("pixel_type", delete=True)),
    "R19": edit(_set("model", "parameters", value=[])),
    "R20": edit(_set("quantity", value="radiance")),
    "R21": edit(_set("pixel_type", value="uint32")),
    "R22": edit(lambda d: d["axes"].__delitem__(slice(3, None))),
    "R23": edit(_set("axes", 2, value="theta_v")),
    "R24": edit(_set("axes", 4, "name", value="height")),
    "R25": edit(_set("axes", 0, "folded", value="no")),
    "R26": edit(_set("axes", 2, "samples", value=["-1", "1"])),
    "R27": edit(_set("axes", 0, "count", value=11)),
    "R28": edit(_set("axes", 0, "sampling", value=3)),
    "R29": edit(_set("axes", 0, "domain", value=[-1.5])),
    "R30": edit(lambda d: d["axes"][2]["samples"].reverse()),
    "R31": edit(lambda d: d["axes"].insert(0, d["axes"].pop(1))),
    "R32": edit(_too_many_cells),
    "R33": edit(_set("fixed", value=[0.8])),
    "R34": edit(_set("fixed", value={"H": 0.8})),
    "R35": edit(_set("layout", "width", value=float(144))),
    "R36": edit(_set("layout", "storage_order", value=["theta_l", "theta_v", "H", "phi_l", "phi_e"])),
    "R37": edit(_set("layout", "columns", value=["phi_e", "phi_l"])),
    "R38": edit(lambda d: d["layout"].update(width=d["layout"]["width"] * 2, height=d["layout"]["height"] // 2)),
    "R39": edit(lambda d: d["channels"].reverse()),
    "R40": edit(_set("symmetry", "folded", value=["H"])),
    "R41": edit(_set("axes", 1, "folded", value=False), folded=True),
    "R42": edit(lambda d: d["axes"][1]["samples"].__setitem__(0, 0.0), folded=True),
    "R43": edit(_unsymmetric_partner, folded=True),
    "R44": _image_size,
    "R45": _other_channels,
    "R46": _subsampled,
    "R47": _max_cells,
    "R48": None,  # type: ignore[dict-item]  # the machine's memory: only the Python test fakes it
    "R49": _pixels_truncated,
    "R50": _uint_pixels,
    "R51": _half_pixels,
    "R52": _nan_pixel,
    "R53": _lossy,
    "R54": edit(lambda d: d["axes"][4]["samples"].__setitem__(-1, 1e308)),
}


def unfolded_cells(doc: dict[str, Any]) -> int:
    return math.prod(a["count"] * (2 if a.get("folded") else 1) for a in doc["axes"])


# ---------------------------------------------------------------------------------------------
# Hostile files beyond one per row (issue 20): each is refused by both loaders with the same
# message, which is the expected one where ``HOSTILE`` gives it. ``{at:X}`` in an expected
# reason stands for the byte offset of the text X in the document (its first occurrence).

def _doc_text(src: Source) -> str:
    doc = src.doc()
    doc["zz_note"] = "NOTE"
    return json.dumps(doc, ensure_ascii=False)


def _json_case(change: Callable[[str], str]) -> Callable[[Source, Path], Path]:
    def build(src: Source, folder: Path) -> Path:
        return with_doc(src, folder, "hostile", None, text=change(_doc_text(src)))
    return build


def _shown_case(value: Any) -> Callable[[Source, Path], Path]:
    def build(src: Source, folder: Path) -> Path:
        doc = src.doc()
        doc["format"] = value
        return with_doc(src, folder, "hostile", doc)
    return build


def _compression(name: str) -> Callable[[Source, Path], Path]:
    def build(src: Source, folder: Path) -> Path:
        import OpenEXR

        return compressed(src, folder, getattr(OpenEXR, f"{name.upper()}_COMPRESSION"), "hostile")
    return build


def _cut(where: Callable[[bytes], int]) -> Callable[[Source, Path], Path]:
    def build(src: Source, folder: Path) -> Path:
        data = src.path.read_bytes()
        path = folder / "hostile.exr"
        path.write_bytes(data[:where(data)])
        return path
    return build


def _header_end(data: bytes) -> int:
    from fibertab.io.exrio import raw_layout

    import tempfile
    with tempfile.NamedTemporaryFile(suffix=".exr") as fh:
        fh.write(data)
        fh.flush()
        lay = raw_layout(fh.name)
    assert lay is not None
    return lay.header_end


def _zero_offset(src: Source, folder: Path) -> Path:
    data = bytearray(src.path.read_bytes())
    at = _header_end(bytes(data)) + 8 * 3  # chunk 3: as an interrupted write leaves it
    data[at:at + 8] = bytes(8)
    path = folder / "hostile.exr"
    path.write_bytes(bytes(data))
    return path


def _channel_not_utf8(src: Source, folder: Path) -> Path:
    import OpenEXR

    ch = src.channels()
    path = write(folder / "hostile.exr", {"fibertab": json.dumps(src.doc()), "compression": OpenEXR.NO_COMPRESSION},
                 {"diffuse": ch["diffuse"], "specQQ": ch["specular"]})
    return _patch(path, b"specQQ", b"spec\xff\xfe")


def _sample(axis: int, index: int, value: float) -> Callable[[Source, Path], Path]:
    def build(src: Source, folder: Path) -> Path:
        doc = src.doc()
        doc["axes"][axis]["samples"][index] = value
        return with_doc(src, folder, "hostile", doc)
    return build


_R13 = "'{path}': the 'fibertab' document is not valid JSON (%s)"
_R53 = "'{path}': its pixels are %s-compressed; a table uses a lossless compression (none, rle, zips, zip or piz)"

#: name -> (build(src, folder) -> path, error class, expected message or None)
HOSTILE: dict[str, tuple[Callable[[Source, Path], Path], str, str | None]] = {
    "bom": (_json_case(lambda t: "\ufeff" + t), "CorruptFileError", _R13 % "byte 0: a byte-order mark (U+FEFF)"),
    "nul_after": (_json_case(lambda t: t + "\0 ignored?"), "CorruptFileError", _R13 % "byte {at:\0}: a NUL byte"),
    "nul_in_string": (_json_case(lambda t: t.replace("NOTE", "NO\0TE")), "CorruptFileError",
                      _R13 % "byte {at:\0}: a NUL byte"),
    "control_in_string": (_json_case(lambda t: t.replace("NOTE", "NO\x01TE")), "CorruptFileError",
                          _R13 % "byte {at:\x01}: control character 0x01 in a string"),
    "lone_high_surrogate": (_json_case(lambda t: t.replace("NOTE", "\\ud83d!")), "CorruptFileError",
                            _R13 % "byte {at:\\ud83d}: a lone surrogate escape"),
    "lone_low_surrogate": (_json_case(lambda t: t.replace("NOTE", "\\ude00")), "CorruptFileError",
                           _R13 % "byte {at:\\ude00}: a lone surrogate escape"),
    "reversed_pair": (_json_case(lambda t: t.replace("NOTE", "\\ude00\\ud83d")), "CorruptFileError",
                      _R13 % "byte {at:\\ude00}: a lone surrogate escape"),
    "invalid_escape": (_json_case(lambda t: t.replace("NOTE", "\\x41")), "CorruptFileError",
                       _R13 % "byte {at:\\x41}: invalid escape in a string"),
    "duplicate_key": (_json_case(lambda t: t.replace('"quantity": ', '"quantity": "brdf", "quantity": ', 1)),
                      "CorruptFileError", _R13 % 'byte {at:"quantity": "intensity"}: duplicate key "quantity"'),
    "duplicate_escaped_key": (_json_case(lambda t: t.replace('"zz_note": ', '"zz_n\\u006fte": 1, "zz_note": ', 1)),
                              "CorruptFileError", _R13 % 'byte {at:"zz_note": "NOTE"}: duplicate key "zz_note"'),
    "integer_2_64": (_json_case(lambda t: t.replace('"format_version": 1', '"format_version": 18446744073709551616')),
                     "CorruptFileError", _R13 % "byte {at:18446744073709551616}: integer 18446744073709551616 "
                                                "beyond ±9007199254740991"),
    "integer_2_53": (_json_case(lambda t: t.replace('"NOTE"', "-9007199254740992")), "CorruptFileError",
                     _R13 % "byte {at:-9007199254740992}: integer -9007199254740992 beyond ±9007199254740991"),
    "number_1e400": (_json_case(lambda t: t.replace('"NOTE"', "-1.5E+400")), "CorruptFileError",
                     _R13 % "byte {at:-1.5E+400}: number -1.5E+400 beyond float64"),
    "trailing_data": (_json_case(lambda t: t + " [7]"), "CorruptFileError",
                      _R13 % "byte {at:[7]}: data after the document"),
    "ends_early": (_json_case(lambda t: t[:-1]), "CorruptFileError", _R13 % "byte {end}: the document ends early"),
    "single_quotes": (_json_case(lambda t: t.replace('"NOTE"', "'NOTE'")), "CorruptFileError",
                      _R13 % "byte {at:'NOTE'}: unexpected character '''"),
    "non_ascii_outside_strings": (_json_case(lambda t: t.replace('"NOTE"', "é")), "CorruptFileError",
                                  _R13 % "byte {at:é}: unexpected byte 0xc3"),
    "leading_zero": (_json_case(lambda t: t.replace('"NOTE"', "[0x]")), "CorruptFileError",
                     _R13 % "byte {at:x]}: unexpected character 'x'"),
    "count_written_6.0": ((lambda src, folder: with_doc(src, folder, "hostile", None, text=json.dumps(src.doc())
                                                        .replace('"count": 12,', '"count": 12.0,', 1))),
                          "CorruptFileError", "'{path}': axis theta_l: count does not match its samples"),
    "format_long_text": (_shown_case("é" * 100), "CorruptFileError",
                         "'{path}': the document's format is \"" + "é" * 79 + ", not \"fibertab\""),
    "format_big_numbers": (_shown_case([1e15, 1e16, 1e-4, 1e-5, -0.0, 1e300]), "CorruptFileError",
                           "'{path}': the document's format is [1000000000000000.0, 1e+16, 0.0001, 1e-05, -0.0, "
                           "1e+300], not \"fibertab\""),
    "format_small_numbers": (_shown_case([1.5, 123456789.125, 5e-324, 3, -2.5e-7]), "CorruptFileError",
                             "'{path}': the document's format is [1.5, 123456789.125, 5e-324, 3, -2.5e-07], "
                             "not \"fibertab\""),
    "format_object": (_shown_case({"b": [True, None], "a": {"x": "\n"}}), "CorruptFileError",
                      "'{path}': the document's format is {\"b\": [true, null], \"a\": {\"x\": \"\\n\"}}, "
                      "not \"fibertab\""),
    "b44a": (_compression("b44a"), "CorruptFileError", _R53 % "b44a"),
    "pxr24": (_compression("pxr24"), "CorruptFileError", _R53 % "pxr24"),
    "dwaa": (_compression("dwaa"), "CorruptFileError", _R53 % "dwaa"),
    "dwab": (_compression("dwab"), "CorruptFileError", _R53 % "dwab"),
    "zstd": (_compression("zstd"), "CorruptFileError", _R53 % "zstd"),  # lossless, but OpenEXR < 3.4 cannot read it
    "cut_in_half": (_cut(lambda d: len(d) // 2), "CorruptFileError", None),
    "cut_in_offset_table": (_cut(lambda d: _header_end(d) + 12), "CorruptFileError",
                            "'{path}': its pixels cannot be read (truncated or damaged): the file ends at byte {size}, "
                            "inside its offset table of 45 chunks"),
    "zero_offset": (_zero_offset, "CorruptFileError",
                    "'{path}': its pixels cannot be read (truncated or damaged): chunk 3 of 45 is missing or lies "
                    "beyond the end of the file ({size} bytes)"),
    "channel_name_not_utf8": (_channel_not_utf8, "CorruptFileError", "'{path}': its header holds text that is not UTF-8"),
    "H_sample_huge": (_sample(4, -1, 1e308), "CorruptFileError", "'{path}': axis H: samples must lie in [0, √3]"),
    "theta_sample_beyond_pole": (_sample(0, 0, -1.5707963267948968), "CorruptFileError",
                                 "'{path}': axis theta_l: samples must lie in [-π/2, π/2]"),
}


def expected(message: str, path: Path) -> str:
    """An expected message of :data:`HOSTILE` for the file at ``path``."""
    import OpenEXR

    out = message.replace("{path}", str(path)).replace("{size}", str(path.stat().st_size))
    if "{at:" in out or "{end}" in out:
        text = OpenEXR.File(str(path), header_only=True).header()["fibertab"].encode("utf-8")
        out = out.replace("{end}", str(len(text)))
        for m in re.findall(r"\{at:(.*?)\}(?=:)", out, re.S):
            out = out.replace("{at:" + m + "}", str(text.index(m.encode("utf-8"))))
    return out
