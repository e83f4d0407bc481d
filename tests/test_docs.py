"""docs/MODEL.md against the code that cites it, the tests it quotes, and the figure it shows.

* Every citation of MODEL.md in the code and the docs (``MODEL.md §5.2``, ``MODEL.md (3.3)``,
  ``MODEL.md A5``, ``MODEL.md S16``, and the bare ``§n`` and equation tags that the code's
  comments use) names a section heading, a tagged equation, a decision (§12) or a sanity value
  (§11) that exists, and the sections the code relies on still hold the topic it cites them for.
* §11 quotes exactly the numbers that tests/test_reference.py asserts.
* The lemma of §3.3 that the visibility kernels rely on holds on random circles.
* The profile figure's script runs and draws what the figure shows.
"""

from __future__ import annotations

import importlib.util
import io
import math
import os
import re
import tokenize
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from fibertab.models._ft import Arc, ft_visible_arc

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "docs" / "MODEL.md"
SUFFIXES = {".py", ".cl", ".h", ".md", ".glsl"}
CODE_SUFFIXES = {".py", ".cl", ".h", ".glsl"}
SKIP_DIRS = {"build", "dist", "__pycache__", "node_modules"}

# after "MODEL.md": a chain of references such as "§5.2–§5.3", "§6.2, §12 A5", "(3.1), (3.6)", "6.1"
_TOKEN = r"(?:§\s?\d+(?:\.\d+)?|\(\d{1,2}\.\d{1,2}\)|\d{1,2}\.\d{1,2}(?![\d.])|[AS]\d{1,2}\b)"
_SEP = r"(?:[ \t]*(?:,|–|-|and)[ \t]*|[ \t]+)"
CHAIN = re.compile(rf"MODEL\.md(?:'s)?[ \t]*({_TOKEN}(?:{_SEP}{_TOKEN})*)")
SECTION = re.compile(r"§\s?(\d+(?:\.\d+)?)")
# equation tags in the comments of the kernels and models, e.g. "(3.3)"; x.0 is never a tag
TAG_REF = re.compile(r"\(([1-9]\d?\.[1-9]\d?)\)")
# a bare § that cites the poster or FORMAT.md instead, e.g. "[Poster] §3", "WSCG poster, §3–§4"
OTHER_DOC = re.compile(r"poster|FORMAT", re.IGNORECASE)

#: the sections the code cites, with a word their heading must keep (lower case)
TOPICS = {
    "1": "conventions", "1.1": "frame", "1.2": "angles", "2": "banks", "2.1": "formulas",
    "2.3": "options", "3": "integrat", "3.3": "visibility", "3.4": "diffuse", "3.5": "specular",
    "4": "poulin", "4.1": "geometry", "5": "varying topology", "5.2": "zig-zag", "5.3": "tile",
    "5.4": "evaluation", "5.6": "middle", "6": "topology", "6.1": "map", "6.2": "torus",
    "7": "brdf", "8": "symmetr", "8.1": "mirror", "8.2": "azimuth", "8.3": "reciprocity",
    "9": "axes", "11": "sanity", "12": "decisions",
}
#: rows of §11 and §12 that the code cites, with a phrase the row must hold
ROW_TOPICS = {"A5": "shading value", "S16": "albedo", "S11": "middle-only"}


@lru_cache(maxsize=None)
def model_doc() -> dict[str, object]:
    """The headings, equation tags and table rows of docs/MODEL.md."""
    text = MODEL.read_text(encoding="utf-8")
    headings: dict[str, str] = {}
    for m in re.finditer(r"^#{2,6}\s+(\d+(?:\.\d+)?)\.?\s+(.*)$", text, re.MULTILINE):
        assert m.group(1) not in headings, f"section {m.group(1)} appears twice in docs/MODEL.md"
        headings[m.group(1)] = m.group(2).strip()
    tags = set(re.findall(r"\\tag\{(\d+\.\d+)\}", text))
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\|\s*([AS]\d+)\s*\|.*$", text, re.MULTILINE)}
    return {"text": text, "headings": headings, "tags": tags, "rows": rows}


def section_text(number: str) -> str:
    text = str(model_doc()["text"])
    m = re.search(rf"^## {re.escape(number)}\.\s.*?(?=^## |\Z)", text, re.MULTILINE | re.DOTALL)
    assert m, f"docs/MODEL.md has no section {number}"
    return m.group(0)


def sources() -> list[Path]:
    """The repository's code and docs (hidden folders such as .venv and .git left out)."""
    out = []
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and d not in SKIP_DIRS
                         and not d.endswith(".egg-info"))
        out += [Path(folder) / f for f in sorted(files) if Path(f).suffix in SUFFIXES]
    return out


def _comments(path: Path, text: str) -> str:
    """The comments (and, for Python, the strings) of a source file."""
    if path.suffix == ".py":
        parts = []
        for tok in tokenize.generate_tokens(io.StringIO(text).readline):
            if tok.type in (tokenize.COMMENT, tokenize.STRING):
                parts.append(tok.string)
        return "\n".join(parts)
    return "\n".join(re.findall(r"/\*.*?\*/|//[^\n]*", text, re.DOTALL))


def citations() -> list[tuple[str, str, str]]:
    """(where, kind, id) of every MODEL.md citation; kind: section, tag, tag_or_section, row."""
    found = []
    for path in sources():
        text = path.read_text(encoding="utf-8", errors="replace")
        rel = path.relative_to(ROOT).as_posix()
        for m in CHAIN.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            for tok in re.findall(_TOKEN, m.group(1)):
                where = f"{rel}:{line}: {m.group(0)!r}"
                if tok.startswith("§"):
                    found.append((where, "section", tok.lstrip("§ ")))
                elif tok.startswith("("):
                    found.append((where, "tag_or_section", tok.strip("()")))
                elif tok[0] in "AS":
                    found.append((where, "row", tok))
                else:
                    found.append((where, "tag_or_section", tok))
        # bare § in code (and in MODEL.md itself) cite MODEL.md unless they cite the poster or FORMAT.md
        if path.suffix in CODE_SUFFIXES or path == MODEL:
            for m in SECTION.finditer(text):
                if OTHER_DOC.search(text[max(0, m.start() - 32):m.start()]):
                    continue
                line = text.count("\n", 0, m.start()) + 1
                found.append((f"{rel}:{line}: {m.group(0)!r}", "section", m.group(1)))
        # equation tags in the comments of the kernels and the models
        if path.suffix in {".cl", ".h"} or (path.suffix == ".py" and path.parent.name == "models"):
            for m in TAG_REF.finditer(_comments(path, text)):
                found.append((f"{rel}: {m.group(0)!r}", "tag_or_section", m.group(1)))
    return found


def test_model_doc_exists_and_is_linked():
    assert MODEL.is_file()
    assert "docs/MODEL.md" in (ROOT / "README.md").read_text(encoding="utf-8")
    assert "MODEL.md" in (ROOT / "docs" / "README.md").read_text(encoding="utf-8")


def test_the_code_cites_model_md():
    # the scan below must see the code's citations at all, or it would pass vacuously
    kinds = {kind for _, kind, _ in citations()}
    assert len(citations()) >= 60 and {"section", "tag_or_section", "row"} <= kinds


def test_every_citation_resolves():
    doc = model_doc()
    headings, tags, rows = doc["headings"], doc["tags"], doc["rows"]
    missing = []
    for where, kind, ident in citations():
        ok = {"section": ident in headings,
              "tag_or_section": ident in tags or ident in headings,
              "row": ident in rows}[kind]
        if not ok:
            missing.append(f"{where} -> {kind} {ident}")
    assert not missing, "citations of MODEL.md with no target in docs/MODEL.md:\n" + "\n".join(missing)


def test_cited_sections_keep_their_topic():
    headings = model_doc()["headings"]
    wrong = {n: headings.get(n) for n, word in TOPICS.items() if word not in str(headings.get(n, "")).lower()}
    assert not wrong, f"these sections no longer hold what the code cites them for: {wrong}"
    rows = model_doc()["rows"]
    for ident, phrase in ROW_TOPICS.items():
        assert phrase in str(rows.get(ident, "")).lower(), ident


def test_tagged_equations_are_unique_and_sections_ordered():
    text = str(model_doc()["text"])
    tags = re.findall(r"\\tag\{(\d+\.\d+)\}", text)
    assert len(tags) == len(set(tags))
    numbers = [tuple(int(x) for x in n.split(".")) for n in model_doc()["headings"]]
    assert numbers == sorted(numbers)
    # an equation (n.m) lives in section n
    for tag in tags:
        start = text.index(f"\\tag{{{tag}}}")
        before = re.findall(r"^## (\d+)\.", text[:start], re.MULTILINE)
        assert before and before[-1] == tag.split(".")[0], tag


def _decimals_in_test_reference() -> set[str]:
    path = ROOT / "tests" / "test_reference.py"
    lines = path.read_text(encoding="utf-8").splitlines()
    out = set()
    with path.open(encoding="utf-8") as f:
        for tok in tokenize.generate_tokens(f.readline):
            if tok.type == tokenize.NUMBER and re.fullmatch(r"\d+\.\d{4,}", tok.string):
                if "rng." not in lines[tok.start[0] - 1]:  # ranges of random inputs, not expected values
                    out.add(tok.string)
    return out


def test_section_11_quotes_exactly_what_test_reference_asserts():
    quoted = set(re.findall(r"(?<![\d.])\d+\.\d{4,}(?!\d)", section_text("11")))
    asserted = _decimals_in_test_reference()
    assert len(asserted) >= 25
    assert quoted == asserted, (f"only in docs/MODEL.md §11: {sorted(quoted - asserted)}; "
                                f"only in tests/test_reference.py: {sorted(asserted - quoted)}")
    # and every sanity test of that file has its row
    names = re.findall(r"^def test_(S\d+)_", (ROOT / "tests" / "test_reference.py").read_text(), re.MULTILINE)
    assert set(names) <= set(model_doc()["rows"]), set(names) - set(model_doc()["rows"])


FORMAT = ROOT / "docs" / "FORMAT.md"
# "FORMAT.md §12", "FORMAT.md 9", "FORMAT.md's §8"
FORMAT_CITE = re.compile(r"FORMAT\.md(?:'s)?[ \t]*(?:§\s?)?(\d{1,2})(?![\d.])")
#: words of a citing line that say what the cited section is about, and that section's heading word
#: (refusals and lookups are not among them: §9 states the texels' refusal with the lookups)
FORMAT_TOPICS = {"shading": "shading", "f_r": "shading"}


def test_format_md_citations_name_the_section_of_their_topic():
    """A citation of FORMAT.md by number names a section that exists, and a line about shading
    cites the section of that name (§12)."""
    headings = {m.group(1): m.group(2).lower() for m in
                re.finditer(r"^## (\d+)\.\s+(.*)$", FORMAT.read_text(encoding="utf-8"), re.MULTILINE)}
    assert headings.get("12", "").startswith("shading"), headings
    wrong, seen = [], 0
    for path in sources():
        if path.suffix not in CODE_SUFFIXES and path.suffix not in {".hpp", ".cpp"}:
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            for m in FORMAT_CITE.finditer(line):
                seen += 1
                where = f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
                heading = headings.get(m.group(1))
                if heading is None:
                    wrong.append(f"{where} -> no section {m.group(1)}")
                    continue
                # the words just before the citation (within its clause) say what it is cited for
                before = line[:m.start()].lower().rsplit(";", 1)[-1]
                topics = {want for word, want in FORMAT_TOPICS.items() if word in before}
                if len(topics) == 1 and topics.pop() not in heading:
                    wrong.append(f"{where} -> §{m.group(1)} is {heading!r}")
    assert seen >= 10
    assert not wrong, "\n".join(wrong)


def _sentences(text: str) -> list[str]:
    return re.split(r"(?<=[.;])\s+(?=[A-Z*`(])", re.sub(r"\s+", " ", text))


def test_what_render_computes_is_stated_with_k_d_over_pi():
    """Wherever the docs say what `fibertab render` computes, it is the shading of FORMAT.md §12,
    E (k_d/π I_d + k_s I_s) (fibertab.figures.render.RADIANCE), never the poster's k_d I_d."""
    from fibertab.figures.render import RADIANCE

    assert "k_d/π I_d" in RADIANCE
    said = 0
    for path in (MODEL, FORMAT, ROOT / "README.md", ROOT / "fibertab" / "figures" / "render.py"):
        for s in _sentences(path.read_text(encoding="utf-8")):
            if re.search(r"`?(fibertab )?render`?|renderer", s) and re.search(r"k_d ?/ ?π|k_d\)? ?I_d", s):
                said += 1
                assert not re.search(r"\(k_d I_d", s), f"{path.name}: {s}"
    assert said >= 2


def test_the_torus_default_topology_is_a_stated_decision():
    """The torus' default rule (fibertab render --topology) is a row of §12 that names its
    alternative, β = 60°·s, and §6.2 points to that row."""
    from fibertab.figures.render import Settings
    from fibertab_cli.render_cmd import command

    choices = next(p for p in command.params if p.name == "topology").type.choices
    default = Settings().topology
    other = [c for c in choices if c != default]
    assert default == "geometric" and other == ["linear"]
    row = next((r for r in model_doc()["rows"].values() if "torus" in r.split("|")[2] and "default" in r), None)
    assert row is not None, "no decision of §12 about the torus' default topology rule"
    ident, question, choice, why, alternative = (c.strip() for c in row.strip("|").split("|")[:5])
    assert f"`{default}`" in choice and "cos β = 2^k c" in choice
    assert f"`{other[0]}`" in alternative and "β = 60°·s" in alternative
    assert why
    assert f"decision, {ident}" in section_text("6")


def test_section_3_3_lemma_one_cut_per_occluder(rng):
    """Sampled directly, the facing points a non-overlapping circle occludes form one interval
    that reaches an end of the facing range, and ft_visible_arc's cut is its end."""
    n_cases, n_psi = 300, 4001
    dist = np.concatenate([[2.0] * 20, rng.uniform(2.0, 4.5, n_cases - 20)])
    angle = rng.uniform(-np.pi, np.pi, n_cases)
    c1 = np.stack([dist * np.sin(angle), dist * np.cos(angle)], axis=-1)  # c0 = origin
    phi_w = rng.uniform(-1.5, 1.5, n_cases)
    psi = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n_psi)[1:-1]
    step = psi[1] - psi[0]
    for k in range(n_cases):
        phi = phi_w[k] + psi
        p = np.stack([np.sin(phi), np.cos(phi)], axis=-1)
        u = np.array([math.sin(phi_w[k]), math.cos(phi_w[k])])
        q = p - c1[k]
        b = q @ u
        disc = b * b - (np.sum(q * q, axis=1) - 1.0)
        occluded = (disc > 0.0) & (-b - np.sqrt(np.maximum(disc, 0.0)) > 0.0)  # enters c1 ahead
        if occluded.any():
            idx = np.flatnonzero(occluded)
            assert idx[-1] - idx[0] + 1 == idx.size, "occluded set is not one interval"
            assert idx[0] == 0 or idx[-1] == psi.size - 1, "occluded set reaches neither end"
        arc = Arc(0.0, 0.0, -np.pi, np.pi, [(c1[k, 0], c1[k, 1])])
        lo, hi = ft_visible_arc(arc, np.array([phi_w[k]]))
        inside = (psi > lo[0] - phi_w[k] + 2 * step) & (psi < hi[0] - phi_w[k] - 2 * step)
        outside = (psi < lo[0] - phi_w[k] - 2 * step) | (psi > hi[0] - phi_w[k] + 2 * step)
        assert not occluded[inside].any() and occluded[outside].all()


def _load_figure_script():
    spec = importlib.util.spec_from_file_location("fibertab_profile_figure", ROOT / "docs" / "figures" / "profile.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_profile_figure_script_draws_every_panel(tmp_path):
    pytest.importorskip("matplotlib")
    Image = pytest.importorskip("PIL.Image")
    fig = _load_figure_script()
    out = fig.write(tmp_path / "profile.png")
    assert out.is_file() and not list(tmp_path.glob("*.tmp.png"))
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    h, w, _ = img.shape
    assert (w, h) == (1200, 960)

    def near(hex_colour: str) -> np.ndarray:
        rgb = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)])
        return np.abs(img - rgb).sum(axis=-1) < 40

    view, light = near(fig.COLOURS["view"]), near(fig.COLOURS["light"])
    # 3 × 2 panels: four Hast heights and the Poulin–Fournier floor show 𝒱 and 𝓛 along many
    # arcs (about 1000 pixels of each colour); the legend, last, holds one short line of each
    for k in range(6):
        i, j = divmod(k, 2)
        cell = (slice(i * h // 3, (i + 1) * h // 3), slice(j * w // 2, (j + 1) * w // 2))
        least = 20 if k == 5 else 500
        assert view[cell].sum() > least and light[cell].sum() > least, (i, j)
