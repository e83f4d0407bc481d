"""The self-description of a table file: the JSON document stored in the EXR header.

docs/FORMAT.md is the human-readable form of what this module writes and checks.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
from datetime import datetime, timezone
from typing import Any, Callable

import numpy as np

from fibertab.axes import (CANONICAL_ORDER, COLUMN_AXES, FOLD_PARTNERS, HEIGHT_AXIS, ROW_AXES, STORAGE_ORDER,
                           SYMMETRY_ATOL, Axis)
from fibertab.errors import CorruptFileError, FormatVersionError, ParameterError
from fibertab.models.base import SQRT3

FORMAT_NAME = "fibertab"
#: the version dense tables are written with (unchanged since version 1, so older readers read them)
FORMAT_VERSION = 1
#: the version that added factored tables (the key ``kind``); dense tables may carry it too
FACTORED_FORMAT_VERSION = 2
#: the versions this fibertab reads
READ_VERSIONS = (1, 2)
KINDS = ("dense", "factored")
#: the document checks of the kinds other than dense, by kind: kind -> check(doc, where)
KIND_CHECKS: dict[str, Callable[[dict[str, Any], str], dict[str, Any]]] = {}
#: the EXR header attribute that holds the JSON document
JSON_ATTRIBUTE = "fibertab"
#: refuse larger or deeper JSON documents before parsing them
MAX_JSON_BYTES = 16 << 20
MAX_JSON_DEPTH = 16
#: refuse tables with more cells than this before reading their pixels
MAX_CELLS = 1 << 34
#: samples per axis a file may hold (a folded axis may hold 1: it unfolds to 2)
MIN_AXIS_SAMPLES = 2
MAX_AXIS_SAMPLES = 1 << 16
#: where an axis' samples may lie (FORMAT.md §5, R54): the angles' closed range, and H's
SAMPLE_RANGES = {"angle": (-0.5 * math.pi, 0.5 * math.pi, "[-π/2, π/2]"), HEIGHT_AXIS: (0.0, SQRT3, "[0, √3]")}
#: the keys every document has (docs/FORMAT.md §5); any other key is informative and ignored
REQUIRED_KEYS = ("model", "quantity", "pixel_type", "axes", "layout", "channels", "symmetry")
PIXEL_TYPES = ("float32", "float16")

QUANTITY_DEFINITIONS = {
    "intensity": ("I = f_r · (N·L) for unit colours, the cosine-weighted value the poster computes: diffuse = I_d, "
                  "specular = I_s, in [0, 1], with no factor 1/pi; the renderer applies the light and the colours "
                  "k_d, k_s (docs/FORMAT.md §2)."),
    "brdf": ("f = I / (N·L) with N·L = cos θ_L cos φ_L: diffuse = I_d / (N·L), specular = I_s / (N·L), the "
             "intensity table's numbers divided by N·L, with no factor 1/pi (MODEL.md §7: "
             "f_r = k_d/π · diffuse + k_s · specular for an albedo k_d)."),
}

CHANNEL_DEFINITIONS = {
    "diffuse": "diffuse value (I_d, or D~ = I_d / N·L for a BRDF table); apply k_d at render time",
    "specular": "specular value (I_s, or S~ = I_s / N·L for a BRDF table); apply k_s at render time",
}

FRAME = {
    "basis": "T = fibre tangent, N = macro-surface normal, B = N x T (across the fibres); N = T x B",
    "directions": "L (towards the light) and V (towards the viewer) both point away from the surface",
    "theta": "theta = asin(w.T) in [-pi/2, pi/2]",
    "phi": "phi = atan2(w.B, w.N) in (-pi/2, pi/2), measured from N towards B",
    "vector": "w = (sin(theta), cos(theta) sin(phi), cos(theta) cos(phi)) in (T, B, N)",
    "units": "angles in radians, lengths in fibre radii",
}

SYMMETRY_RULES = {
    "phi_l": "f(theta_l, -phi_l, theta_v, -phi_e) = f(theta_l, phi_l, theta_v, phi_e)  [B -> -B mirror]",
    "theta_l": "f(-theta_l, phi_l, -theta_v, phi_e) = f(theta_l, phi_l, theta_v, phi_e)  [T -> -T reversal]",
}
SYMMETRY_NOTE = ("a folded axis stores only its samples > 0; a loader unfolds the table (the samples mirrored, "
                 "the values by the rules) and locates lookups in the unfolded axes")


def layout(axes: dict[str, Axis], width: int, height: int) -> dict[str, Any]:
    rows = [n for n in ROW_AXES if n in axes]
    return {
        "storage_order": [n for n in STORAGE_ORDER if n in axes],
        "rows": rows,
        "columns": list(COLUMN_AXES),
        "width": width,
        "height": height,
        "row_index": " + ".join(_horner(rows)),
        "column_index": "i_phi_l * n_phi_e + i_phi_e",
        "scanline_order": "row 0 is the first scanline (EXR y = data window min y), x increases to the right",
        "description": ("The N-D array, in storage_order with the last axis fastest, is the image read row by "
                        "row: pixel (x, y) holds the cell whose row axes flatten to y and whose column axes "
                        "flatten to x. Each tile of n_phi_e x n_theta_v pixels is the view-direction lobe "
                        "for one light direction (and height)."),
    }


def _horner(names: list[str]) -> list[str]:
    # y = ((i_a * n_b + i_b) * n_c + i_c), written as a readable sum
    terms = []
    for k, n in enumerate(names):
        rest = names[k + 1:]
        factor = " * ".join(f"n_{r}" for r in rest)
        terms.append(f"i_{n}" + (f" * {factor}" if factor else ""))
    return terms


def created() -> datetime:
    """When a table is written: now, or ``SOURCE_DATE_EPOCH`` (seconds since 1970, UTC) where that
    is set, the reproducible-builds convention; with it two writes of the same table (an export
    and a sweep, say) are byte for byte the same file. It is the only field of a table that
    changes from one write of the same spec on the same device to the next."""
    raw = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if not raw:
        return datetime.now(timezone.utc)
    try:
        return datetime.fromtimestamp(int(raw), timezone.utc)
    except (ValueError, OverflowError, OSError):
        raise ParameterError(f"SOURCE_DATE_EPOCH must be a whole number of seconds since 1970; got {raw!r}") from None


def model_json(model: Any, spec: Any) -> dict[str, Any]:
    """The document's "model" object, the same for every kind: the model and its parameters."""
    return {"name": model.name, "title": model.title, "reference": model.citation,
            "specification": "MODEL.md of the fibertab project", "parameters": spec.params.as_dict()}


def build(spec: Any, device: str, generator_version: str, precision_name: str,
          width: int, height: int) -> dict[str, Any]:
    """The JSON document for a tabulated :class:`~fibertab.tabulate.TableSpec`."""
    model = spec.model_obj
    axes = {a.name: a for a in spec.axes}
    doc: dict[str, Any] = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "model": model_json(model, spec),
        "fixed": ({HEIGHT_AXIS: spec.fixed_height} if spec.fixed_height is not None else {}),
        "quantity": spec.quantity,
        "quantity_definition": QUANTITY_DEFINITIONS[spec.quantity],
        "frame": FRAME,
        "channels": [{"name": c, "definition": CHANNEL_DEFINITIONS[c]} for c in spec.channels],
        "pixel_type": "float32" if precision_name == "float" else "float16",
        "axes": [axes[n].to_json() for n in CANONICAL_ORDER if n in axes],
        "layout": layout(axes, width, height),
        "symmetry": {
            "folded": list(spec.folded),
            "rules": {n: SYMMETRY_RULES[n] for n in spec.folded},
            "note": SYMMETRY_NOTE,
        },
        "interpolation": ("multilinear in the axes' own sample values; outside the outermost samples clamp to "
                          "them (no angle axis reaches +-pi/2)"),
        "generator": {
            "name": "fibertab",
            "version": generator_version,
            "device": device,
            "python": platform.python_version(),
            "created": created().isoformat(timespec="seconds"),
        },
    }
    return doc


def dumps(doc: dict[str, Any]) -> str:
    return json.dumps(doc, ensure_ascii=False, allow_nan=False, separators=(",", ":"))


def _depth(text: str) -> int:
    depth = best = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            best = max(best, depth)
            if best > MAX_JSON_DEPTH:
                return best
        elif ch in "]}":
            depth -= 1
    return best


#: integers (numbers written without a fraction or exponent) are exact in float64 up to this
MAX_JSON_INTEGER = (1 << 53) - 1
_WS = re.compile(rb"[ \t\n\r]*")
_STRING = re.compile(rb'"(?:[^"\\\x00-\x1f]|\\["\\/bfnrt]|\\u[0-9a-fA-F]{4})*"')
_NUMBER = re.compile(rb"-?(?:0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?")
_ESCAPE = re.compile(rb"\\(u[0-9a-fA-F]{4}|.)", re.S)
_LITERALS = (b"true", b"false", b"null")


def _unexpected(raw: bytes, at: int) -> str:
    if at >= len(raw):
        return f"byte {at}: the document ends early"
    c = raw[at]
    if c == 0:
        return f"byte {at}: a NUL byte"
    if at == 0 and raw.startswith(b"\xef\xbb\xbf"):
        return "byte 0: a byte-order mark (U+FEFF)"
    return f"byte {at}: unexpected character '{chr(c)}'" if 0x21 <= c <= 0x7e else f"byte {at}: unexpected byte 0x{c:02x}"


def _string_fault(raw: bytes, at: int) -> str:
    """Why the string starting at ``at`` is not a JSON string (it failed :data:`_STRING`)."""
    i = at + 1
    while i < len(raw):
        c = raw[i]
        if c == 0x22:  # pragma: no cover - a string that ends here matched _STRING
            break
        if c == 0:
            return f"byte {i}: a NUL byte"
        if c < 0x20:
            return f"byte {i}: control character 0x{c:02x} in a string"
        if c == 0x5c:
            m = _ESCAPE.match(raw, i)
            if m is None or not re.fullmatch(rb'\\(["\\/bfnrt]|u[0-9a-fA-F]{4})', m.group()):
                return f"byte {i}: invalid escape in a string"
            i = m.end()
            continue
        i += 1
    return f"byte {len(raw)}: the document ends early"


def _surrogate_fault(raw: bytes, start: int, end: int) -> str | None:
    """A lone surrogate escape in the string ``raw[start:end]`` (its escapes are well formed)."""
    high = None  # the offset of a high surrogate escape waiting for its low half
    for m in _ESCAPE.finditer(raw, start, end):
        code = int(m.group(1)[1:], 16) if m.group(1)[:1] == b"u" else None
        if high is not None and (code is None or not 0xDC00 <= code <= 0xDFFF or m.start() != high + 6):
            return f"byte {high}: a lone surrogate escape"
        if high is not None:
            high = None
        elif code is not None and 0xD800 <= code <= 0xDBFF:
            high = m.start()
        elif code is not None and 0xDC00 <= code <= 0xDFFF:
            return f"byte {m.start()}: a lone surrogate escape"
    return None if high is None else f"byte {high}: a lone surrogate escape"


def json_fault(raw: bytes) -> str | None:
    """The first way the UTF-8 bytes ``raw`` break FORMAT.md §5's JSON rule, or None.

    RFC 8259 strictly, plus: no byte-order mark, no lone surrogate escape, no duplicate key in
    an object, every number finite in float64 and every integer within ±(2^53 − 1). The reason
    names the byte offset; the C++ loader gives the same reason for the same bytes.
    """
    n = len(raw)
    stack: list[set[str] | None] = []  # per open container: its keys (object) or None (array)
    pos = _WS.match(raw, 0).end()
    want_key = False
    while True:
        # a value (or, in an object, a key and its value) at pos
        if want_key:
            if pos >= n or raw[pos] != 0x22:
                return _unexpected(raw, pos)
            m = _STRING.match(raw, pos)
            if m is None:
                return _string_fault(raw, pos)
            fault = _surrogate_fault(raw, pos, m.end())
            if fault:
                return fault
            key = json.loads(m.group())
            keys = stack[-1]
            assert keys is not None
            if key in keys:
                return f"byte {pos}: duplicate key {_shown(key)}"
            keys.add(key)
            pos = _WS.match(raw, m.end()).end()
            if pos >= n or raw[pos] != 0x3a:
                return _unexpected(raw, pos)
            pos = _WS.match(raw, pos + 1).end()
            want_key = False
        c = raw[pos] if pos < n else -1
        if c == 0x7b or c == 0x5b:  # { [
            stack.append(set() if c == 0x7b else None)
            pos = _WS.match(raw, pos + 1).end()
            close = 0x7d if c == 0x7b else 0x5d
            if pos < n and raw[pos] == close:
                stack.pop()
                pos += 1
            else:
                want_key = c == 0x7b
                continue
        elif c == 0x22:
            m = _STRING.match(raw, pos)
            if m is None:
                return _string_fault(raw, pos)
            fault = _surrogate_fault(raw, pos, m.end())
            if fault:
                return fault
            pos = m.end()
        elif c == 0x2d or 0x30 <= c <= 0x39:
            m = _NUMBER.match(raw, pos)
            if m is None:
                return f"byte {pos}: invalid number"
            text = m.group().decode("ascii")
            if m.group(1) is None and m.group(2) is None:
                if abs(int(text)) > MAX_JSON_INTEGER:
                    return f"byte {pos}: integer {text[:40]} beyond ±{MAX_JSON_INTEGER}"
            elif not math.isfinite(float(text)):
                return f"byte {pos}: number {text[:40]} beyond float64"
            pos = m.end()
        else:
            for lit in _LITERALS:
                if raw.startswith(lit, pos):
                    pos += len(lit)
                    break
            else:
                return _unexpected(raw, pos)
        # after a value: a separator, the end of containers, or the end of the document
        while True:
            pos = _WS.match(raw, pos).end()
            if not stack:
                return None if pos == n else (f"byte {pos}: a NUL byte" if raw[pos] == 0
                                              else f"byte {pos}: data after the document")
            c = raw[pos] if pos < n else -1
            if c == 0x2c:  # ,
                pos = _WS.match(raw, pos + 1).end()
                want_key = stack[-1] is not None
                break
            if c == (0x7d if stack[-1] is not None else 0x5d):
                stack.pop()
                pos += 1
                continue
            return _unexpected(raw, pos)


def loads(text: Any, where: str) -> dict[str, Any]:
    """Parse and check a table's JSON document; raise a clear error for anything amiss."""
    if not isinstance(text, str):
        raise CorruptFileError(f"{where}: the '{JSON_ATTRIBUTE}' header attribute is not a string")
    if len(text) > MAX_JSON_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_JSON_BYTES:
        raise CorruptFileError(f"{where}: the '{JSON_ATTRIBUTE}' document is larger than {MAX_JSON_BYTES} bytes")
    if _depth(text) > MAX_JSON_DEPTH:
        raise CorruptFileError(f"{where}: the '{JSON_ATTRIBUTE}' document nests deeper than {MAX_JSON_DEPTH} levels")
    fault = json_fault(text.encode("utf-8", "surrogatepass"))
    if fault is not None:
        raise CorruptFileError(f"{where}: the '{JSON_ATTRIBUTE}' document is not valid JSON ({fault})")
    doc = json.loads(text)  # cannot fail: json_fault accepts only what json.loads reads the same way
    return check(doc, where)


def _need(cond: bool, where: str, what: str) -> None:
    if not cond:
        raise CorruptFileError(f"{where}: {what}")


def _shown(value: Any) -> str:
    """A JSON value as it appears in an error message (the C++ loader prints it the same way)."""
    return json.dumps(value, ensure_ascii=False, separators=(", ", ": "))[:80]


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _integer(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_axis(obj: Any, where: str) -> Axis:
    _need(isinstance(obj, dict) and "name" in obj and "samples" in obj, where, "an axis lacks its name or samples")
    name = obj["name"]
    _need(isinstance(name, str) and name in CANONICAL_ORDER, where, f"unknown axis {_shown(name)}")
    folded = obj.get("folded", False)
    _need(isinstance(folded, bool), where, f"axis {name}: 'folded' must be true or false")
    samples = obj["samples"]
    least = 1 if folded else MIN_AXIS_SAMPLES
    _need(isinstance(samples, list) and least <= len(samples) <= MAX_AXIS_SAMPLES
          and all(_number(v) for v in samples), where,
          f"axis {name}: 'samples' must list {MIN_AXIS_SAMPLES} to {MAX_AXIS_SAMPLES} numbers (a folded axis 1 to "
          f"{MAX_AXIS_SAMPLES})")
    _need(_integer(obj.get("count")) and obj["count"] == len(samples), where,
          f"axis {name}: count does not match its samples")
    _need(isinstance(obj.get("sampling"), str), where, f"axis {name}: 'sampling' must be a string")
    domain = obj.get("domain")
    _need(isinstance(domain, list) and len(domain) == 2 and all(_number(v) for v in domain), where,
          f"axis {name}: 'domain' must be two numbers")
    ax = Axis.from_json(obj)  # every JSON number is finite (loads refuses overflows)
    _need(bool((ax.samples[1:] > ax.samples[:-1]).all()), where, f"axis {name}: samples must increase")
    lo, hi, shown = SAMPLE_RANGES[HEIGHT_AXIS if name == HEIGHT_AXIS else "angle"]
    _need(bool(ax.samples[0] >= lo and ax.samples[-1] <= hi), where, f"axis {name}: samples must lie in {shown}")
    return ax


def check_head(doc: dict[str, Any], where: str, required: tuple[str, ...]) -> None:
    """The checks every kind's document begins with: its required keys, then the model, the
    quantity and the pixel type (docs/FORMAT.md §10, §13.6)."""
    for key in required:
        _need(key in doc, where, f"the document has no '{key}'")
    model = doc["model"]
    _need(isinstance(model, dict) and isinstance(model.get("name"), str) and isinstance(model.get("parameters"), dict),
          where, "'model' must be an object with a string 'name' and an object 'parameters'")
    _need(isinstance(doc["quantity"], str) and doc["quantity"] in QUANTITY_DEFINITIONS, where,
          f"quantity must be \"intensity\" or \"brdf\"; got {_shown(doc['quantity'])}")
    _need(isinstance(doc["pixel_type"], str) and doc["pixel_type"] in PIXEL_TYPES, where,
          f"pixel_type must be \"float32\" or \"float16\"; got {_shown(doc['pixel_type'])}")


def check(doc: Any, where: str) -> dict[str, Any]:
    """Validate a JSON document, key by key, as docs/FORMAT.md §10 lists (not yet against the pixels).

    ``where`` (the quoted file name) starts every message. Returns the document with the parsed
    axes, in canonical order, under the extra key ``_axes``.
    """
    _need(isinstance(doc, dict), where, "the fibertab document is not a JSON object")
    _need(doc.get("format") == FORMAT_NAME, where,
          f"the document's format is {_shown(doc.get('format'))}, not \"fibertab\"")
    version = doc.get("format_version")
    _need(_integer(version), where, "format_version is missing or not an integer")
    if version not in READ_VERSIONS:
        raise FormatVersionError(
            f"{where}: fibertab format version {version}, but this fibertab reads versions "
            f"{READ_VERSIONS[0]} to {READ_VERSIONS[-1]} only" + ("; upgrade fibertab" if version > READ_VERSIONS[-1] else ""))
    kind = doc.get("kind", "dense") if version >= FACTORED_FORMAT_VERSION else "dense"
    _need(isinstance(kind, str) and kind in KINDS, where, f"kind must be \"dense\" or \"factored\"; got {_shown(kind)}")
    if kind != "dense":
        # each other kind's checks live in its own module, which registers them on import
        # (fibertab.io.factored_schema; fibertab.io.exrio imports it)
        return KIND_CHECKS[kind](doc, where)
    check_head(doc, where, REQUIRED_KEYS)
    axes = doc["axes"]
    _need(isinstance(axes, list) and 4 <= len(axes) <= 5, where, "'axes' must list 4 or 5 axes")
    parsed = [_check_axis(obj, where) for obj in axes]
    names = [a.name for a in parsed]
    _need(names == [n for n in CANONICAL_ORDER if n in names] and set(names) >= set(CANONICAL_ORDER[:4]),
          where, f"axes must be {', '.join(CANONICAL_ORDER[:4])} [, H] in that order; got {', '.join(names)}")
    cells = math.prod(a.count for a in parsed)
    _need(cells <= MAX_CELLS, where, f"the axes describe {cells} cells, more than the {MAX_CELLS} allowed")
    fixed = doc.get("fixed", {})
    _need(isinstance(fixed, dict), where, "'fixed' must be an object")
    if HEIGHT_AXIS in fixed:
        h = fixed[HEIGHT_AXIS]
        _need(HEIGHT_AXIS not in names and _number(h) and 0.0 <= h <= SQRT3, where,
              "fixed H must be a number in [0, √3], in a table without an H axis")
    lay = doc["layout"]
    _need(isinstance(lay, dict) and _integer(lay.get("width")) and _integer(lay.get("height")),
          where, "the layout lacks its width and height")
    by_name = {a.name: a.count for a in parsed}
    order = [n for n in STORAGE_ORDER if n in by_name]
    _need(lay.get("storage_order") == order, where, f"the layout's storage_order must be {', '.join(order)}")
    rows = [n for n in ROW_AXES if n in by_name]
    _need(lay.get("rows") == rows and lay.get("columns") == list(COLUMN_AXES), where,
          f"the layout's rows/columns must be {', '.join(rows)} / {', '.join(COLUMN_AXES)}")
    _need(lay["width"] == by_name["phi_l"] * by_name["phi_e"]
          and lay["height"] == math.prod(by_name[n] for n in rows), where,
          "the layout's width x height does not match the axes' sample counts")
    chans = doc["channels"]
    _need(isinstance(chans, list) and [c.get("name") if isinstance(c, dict) else None for c in chans]
          == ["diffuse", "specular"], where, "channels must be 'diffuse' and 'specular'")
    sym = doc["symmetry"]
    folded = sym.get("folded", []) if isinstance(sym, dict) else None
    _need(isinstance(folded, list) and all(isinstance(f, str) and f in SYMMETRY_RULES for f in folded), where,
          f"symmetry.folded must list folded axes among {', '.join(SYMMETRY_RULES)}")
    for a in parsed:
        _need(a.folded == (a.name in folded), where, f"axis {a.name}: its 'folded' flag disagrees with 'symmetry'")
        if a.folded:
            _need(bool((a.samples > 0).all()), where, f"folded axis {a.name} must hold positive samples only")
            partner = FOLD_PARTNERS[a.name]
            s = parsed[names.index(partner)].samples
            _need(bool(np.all(np.abs(s + s[::-1]) <= SYMMETRY_ATOL)), where,
                  f"a table folded in {a.name} needs {partner} samples symmetric about 0")
    doc["_axes"] = parsed  # parsed copies, not serialised
    return doc


def parameters(doc: dict[str, Any]) -> Any:
    """The model and its parameter record named in a document."""
    from fibertab.models import get_model

    m = doc.get("model", {})
    try:
        model = get_model(m.get("name"))
        params = model.params_type.from_mapping(m.get("parameters", {}), model.name)
    except (ParameterError, TypeError) as exc:
        raise CorruptFileError(f"the table's model or parameters are not valid: {exc}") from None
    return model, params
