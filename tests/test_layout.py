"""The package's layout: every module imports on its own, the module graph has no cycle, and
``import fibertab`` stays light (issue 13).

The graph is read from the source, not from an import: each module's ``import`` and ``from``
statements, wherever they stand (a function's lazy import is a dependency too, and the CLI's old
cycle went through one), resolved to the package's own modules. ``from a import b`` is an edge to
the module ``a.b`` where there is one, else to ``a``; the implicit import of a module's parent
packages is not an edge (a package's ``__init__`` may import its own modules).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the import roots: the folder that holds each top-level package
PACKAGES = {"fibertab": ROOT, "fibertab_cli": ROOT / "cli"}
#: not imported by ``import fibertab``: the plots, the renderer's and the loaders' engines, the cluster
HEAVY = ("pyvista", "vtkmodules", "matplotlib", "mitsuba", "drjit", "moderngl", "dask", "distributed")


def modules() -> dict[str, Path]:
    """Every module of the two packages, by dotted name (a package by its own name)."""
    found = {}
    for package, base in PACKAGES.items():
        for path in sorted((base / package).rglob("*.py")):
            parts = path.relative_to(base).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(parts)] = path
    return found


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's own modules that the module ``name`` (file ``path``) imports anywhere in it."""
    is_package = path.name == "__init__.py"
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                here = name.split(".") if is_package else name.split(".")[:-1]
                base = ".".join(here[:len(here) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for target in targets:
            # the deepest of the package's modules that the dotted name reaches
            parts = target.split(".")
            while parts and ".".join(parts) not in known:
                parts.pop()
            if parts and ".".join(parts) != name:
                out.add(".".join(parts))
    return out


def graph() -> dict[str, set[str]]:
    found = modules()
    return {name: imports(name, path, set(found)) for name, path in found.items()}


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the directed graph as a list of nodes (its first repeated last), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = 2
        path.pop()
        return None

    for node in sorted(edges):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_cycle_finder_finds_a_cycle_and_resolves_relative_imports(tmp_path):
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None
    src = tmp_path / "m.py"
    src.write_text("from . import x\nfrom .y import z\nfrom .. import w\nimport p.q.r\n"
                   "def f():\n    from p.q import s\n", encoding="utf-8")
    known = {"p", "p.q", "p.q.x", "p.q.y", "p.w", "p.q.s"}
    assert imports("p.q.m", src, known) == {"p.q.x", "p.q.y", "p.w", "p.q", "p.q.s"}


def test_the_walk_sees_the_layout():
    g = graph()
    # the packages of the layout, and edges through the re-exports, relative imports and lazy imports
    for name in ("fibertab.tabulate", "fibertab.io", "fibertab.loaders", "fibertab.figures",
                 "fibertab.figures.lobes", "fibertab_cli.main"):
        assert name in g
    assert "fibertab.tabulate.engine" in g["fibertab.tabulate"]
    # the tabulation path reads top-down: spec → engine → a kernel's host side → OpenCL
    assert {"fibertab.tabulate.fast", "fibertab.tabulate.direct"} <= g["fibertab.tabulate.engine"]
    assert "fibertab.tabulate.opencl" in g["fibertab.tabulate.fast"]
    assert "fibertab.tabulate.opencl" in g["fibertab.tabulate.direct"]
    assert not {"fibertab.tabulate.engine", "fibertab.tabulate.fast", "fibertab.tabulate.direct"} & (
        g["fibertab.tabulate.spec"] | g["fibertab.tabulate.opencl"])
    assert "fibertab.loaders.table" in g["fibertab"]  # the lazy fibertab.load
    assert "fibertab_cli.plot_cmd" in g["fibertab_cli.main"]


def test_the_module_graph_has_no_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_cli_modules_do_not_import_main():
    g = graph()
    importers = sorted(name for name, targets in g.items() if "fibertab_cli.main" in targets)
    assert importers == ["fibertab_cli.__main__"], importers


def _run(code: str) -> str:
    env_path = [str(base) for base in PACKAGES.values()]
    proc = subprocess.run([sys.executable, "-c", f"import sys; sys.path[:0] = {env_path!r}\n" + code],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_every_module_imports_on_its_own():
    """Each module imported first, in a fresh state of the package (its modules dropped from
    sys.modules before each), so that no module works only because another was imported before it.
    ``fibertab_cli.__main__`` runs the command when imported: ``python -m fibertab_cli`` is tested
    in test_cli.py."""
    names = sorted(name for name in modules() if not name.endswith(".__main__"))
    code = f"""
import importlib, traceback
failed = []
for name in {names!r}:
    for key in [k for k in sys.modules if k.split('.')[0] in ('fibertab', 'fibertab_cli')]:
        del sys.modules[key]
    try:
        importlib.import_module(name)
    except Exception:
        failed.append(name + ': ' + traceback.format_exc().strip().splitlines()[-1])
print('\\n'.join(failed))
"""
    failed = _run(code).strip()
    assert not failed, failed


def test_import_fibertab_is_light():
    out = _run(f"import fibertab\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
               "print(sorted(m for m in sys.modules if m.startswith('fibertab.')))")
    heavy, loaded = out.strip().splitlines()
    assert heavy == "[]", f"import fibertab loads {heavy}"
    # only the errors and the model registry with the package itself
    assert not any(m.startswith(("'fibertab.tabulate", "'fibertab.io", "'fibertab.loaders", "'fibertab.figures"))
                   for m in loaded.strip("[]").split(", ")), loaded


def test_the_public_names_stay_where_the_readme_shows_them():
    out = _run("""
import fibertab
from fibertab.tabulate import make_spec, tabulate, tabulate_reference, evaluate_cl, TableSpec, Tabulated
from fibertab import plot
import fibertab.mitsuba_plugin
import fibertab.gl
import sys
from fibertab.loaders import gl, mitsuba_plugin, shading, table
from fibertab.figures import lobes
assert fibertab.load is table.load and fibertab.Table is table.Table
assert fibertab.gl is gl and fibertab.shading is shading and fibertab.table is table and plot is lobes
assert fibertab.mitsuba_plugin is mitsuba_plugin and callable(fibertab.mitsuba_plugin.register)
assert sys.modules['fibertab.gl'] is gl and 'moderngl' not in sys.modules  # import fibertab.gl, no GL yet
assert fibertab.get_model('hast2006').name == 'hast2006'
assert TableSpec.__module__ == 'fibertab.tabulate.spec'
print('ok')
""")
    assert out.strip() == "ok"


def test_kernels_and_glsl_are_found_from_their_new_places():
    from fibertab.loaders.gl import glsl_path
    from fibertab.tabulate.opencl import kernel_dir

    assert (kernel_dir() / "fibertab.h").is_file()
    assert glsl_path().is_file() and glsl_path().parent.parent.name == "loaders"


@pytest.mark.parametrize("old", ["fibertab/opencl.py", "fibertab/table.py", "fibertab/plot.py",
                                 "fibertab/render.py", "fibertab/exrio.py", "fibertab/glsl/"])
def test_no_text_names_an_old_path(old):
    hits = []
    for suffix in ("*.py", "*.md", "*.toml", "*.glsl", "*.hpp", "*.cpp"):
        for path in ROOT.rglob(suffix):
            rel = path.relative_to(ROOT)
            if rel.parts[0].startswith(".") or rel == Path("tests/test_layout.py"):
                continue
            if old in path.read_text(encoding="utf-8", errors="replace"):
                hits.append(str(rel))
    assert not hits, f"{old} is named in {hits}"


#: what may stand at the top of the repository (the layout of README.md): no dumps of a tool or test
TOP_LEVEL = {".ci", ".gitignore", "BENCHMARKS.md", "README.md", "pyproject.toml", "bench", "cli", "docs",
             "fibertab", "kernels", "tests"}


def test_the_top_level_holds_only_the_layout():
    import shutil
    import subprocess

    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout (an sdist): nothing tracked to check")
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    top = {f.split("/", 1)[0] for f in files.splitlines() if f}
    assert top <= TOP_LEVEL, f"unexpected at the top level: {sorted(top - TOP_LEVEL)}"
