"""The sweep folder's manifest: one JSON line per finished table, checksums, and whether a file is the table its row names."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Mapping



MANIFEST = "manifest.jsonl"


# ---------------------------------------------------------------- manifest


def sha256_file(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_manifest(folder: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """The latest manifest row of every table name (lines cut short by a killed client are skipped)."""
    path = Path(folder) / MANIFEST
    rows: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return rows
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict) and isinstance(row.get("name"), str):
                rows[row["name"]] = row
    return rows


def append_row(folder: str | os.PathLike[str], row: Mapping[str, Any]) -> None:
    """Append one JSON line to the manifest and make it durable."""
    line = json.dumps(row, ensure_ascii=False, allow_nan=False, separators=(",", ":")) + "\n"
    with open(Path(folder) / MANIFEST, "a", encoding="utf-8") as fh:
        fh.write(line)
        fh.flush()
        os.fsync(fh.fileno())


def verified(folder: str | os.PathLike[str], row: Mapping[str, Any] | None) -> bool:
    """Whether a manifest row is a finished table whose file is present with its checksum."""
    if not row or row.get("status") != "ok" or not row.get("path"):
        return False
    path = Path(folder) / row["path"]
    try:
        if path.stat().st_size != row.get("bytes"):
            return False
    except OSError:
        return False
    return sha256_file(path) == row.get("sha256")


def same_table(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two table files hold the same pixels, bit for bit, and the same JSON document and
    header apart from ``generator.created`` (the second each was written)."""
    import OpenEXR

    from fibertab.io import exrio
    from fibertab.io.schema import JSON_ATTRIBUTE

    ta, tb_ = exrio.read_table(a), exrio.read_table(b)
    if ta.channels.keys() != tb_.channels.keys():
        return False
    for c in ta.channels:
        x, y = ta.channels[c], tb_.channels[c]
        if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
            return False
    ha = OpenEXR.File(str(a), header_only=True).header()
    hb = OpenEXR.File(str(b), header_only=True).header()
    da, db = json.loads(ha.pop(JSON_ATTRIBUTE)), json.loads(hb.pop(JSON_ATTRIBUTE))
    da["generator"].pop("created", None)
    db["generator"].pop("created", None)
    return da == db and {k: str(v) for k, v in ha.items()} == {k: str(v) for k, v in hb.items()}
