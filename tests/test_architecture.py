"""The import rules of docs/architecture.md, read from the source with ``ast``.

- The core (``riotlog/`` but the app) imports neither ``riotlog.ingest`` nor ``riotlog.train``.
- ``riotlog.ingest`` and ``riotlog.train`` do not import each other.
- ``riotlog.schemas`` imports nothing else of the project.
- No stage imports a later one (:data:`LAYERS`, lowest first).
- No two modules import each other, directly or in a circle, imports inside functions
  included.
"""

from __future__ import annotations

import ast
import shutil
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
APP = ("riotlog.app", "riotlog.__main__")

#: the stages, lowest first: a module may import its own layer and lower ones only
LAYERS = (
    ("riotlog", "riotlog.errors", "riotlog.atomic", "riotlog.geometry", "riotlog.timing",
     "riotlog.store", "riotlog.stage", "riotlog.engine"),  # the foundation
    ("riotlog.schemas",),
    ("riotlog.mcap",),
    ("riotlog.lake",),
    ("riotlog.ingest",),
    ("riotlog.odometry",),
    ("riotlog.train",),
    ("riotlog.eval",),
    ("riotlog.view",),
    APP,
)


def _package_dirs(root: Path) -> dict[str, Path]:
    """Package name -> source folder, from pyproject.toml's package-dir."""
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    return {pkg: root / d for pkg, d in cfg["package-dir"].items()}


def modules(root: Path) -> dict[str, Path]:
    """Every module of the project: dotted name -> file."""
    out: dict[str, Path] = {}
    dirs = _package_dirs(root)
    for pkg, folder in dirs.items():
        for f in folder.rglob("*.py"):
            rel = f.relative_to(folder).with_suffix("").parts
            name = ".".join((pkg, *rel)).removesuffix(".__init__")
            out[name] = f
    return out


def _resolve(target: str, mods: dict[str, Path]) -> str | None:
    """The project module an import names: itself, or the package that holds it."""
    while target and target not in mods:
        target = target.rpartition(".")[0]
    return target or None


def imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports, anywhere in the file."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" for a in node.names] + [mod]
        for t in targets:
            if t.split(".")[0] != "riotlog":
                continue
            m = _resolve(t, mods)
            if m is not None and m != name:
                out.add(m)
    # "from riotlog.lake import logs" names riotlog.lake.logs and riotlog.lake; keep the
    # deepest, the package __init__ only where nothing below it is named
    return {m for m in out if not any(o.startswith(m + ".") for o in out)}


def _layer(name: str) -> int:
    for i, group in enumerate(LAYERS):
        for prefix in group:
            if name == prefix or (prefix != "riotlog" and name.startswith(prefix + ".")):
                return i
    raise AssertionError(f"{name}: in no layer of LAYERS")


def _within(name: str, pkg: str) -> bool:
    return name == pkg or name.startswith(pkg + ".")


def violations(root: Path) -> list[str]:
    """Every broken rule, one line each (empty: the tree keeps them all)."""
    mods = modules(root)
    graph = {m: imports(m, p, mods) for m, p in mods.items()}
    out = []
    for m, deps in sorted(graph.items()):
        core = _within(m, "riotlog") and not any(_within(m, a) for a in APP) and not any(
            _within(m, p) for p in ("riotlog.ingest", "riotlog.train", "riotlog.schemas"))
        for d in sorted(deps):
            if core and (_within(d, "riotlog.ingest") or _within(d, "riotlog.train")):
                out.append(f"{m} imports {d}: the core imports neither ingest nor train")
            elif _within(m, "riotlog.ingest") and _within(d, "riotlog.train") or \
                    _within(m, "riotlog.train") and _within(d, "riotlog.ingest"):
                out.append(f"{m} imports {d}: ingest and train do not import each other")
            elif _within(m, "riotlog.schemas") and not _within(d, "riotlog.schemas"):
                out.append(f"{m} imports {d}: schemas imports nothing else of the project")
            elif _layer(d) > _layer(m):
                out.append(f"{m} imports {d}: a stage imports a later one")
    out += [f"import cycle: {' -> '.join(c)}" for c in _cycles(graph)]
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle for each strongly connected group of modules that import each other."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    out = []
    for group in groups:  # a path round the group, from its first module
        path, seen = [group[0]], {group[0]}
        while True:
            nxt = sorted(d for d in graph[path[-1]] if d in group)
            back = [d for d in nxt if d == group[0]]
            if back and len(path) > 1:
                out.append([*path, group[0]])
                break
            fresh = [d for d in nxt if d not in seen]
            if not fresh:
                out.append([*path, nxt[0]])
                break
            path.append(fresh[0])
            seen.add(fresh[0])
    return out


def test_the_project_keeps_the_import_rules() -> None:
    assert violations(ROOT) == []


def test_every_module_is_in_a_layer() -> None:
    mods = modules(ROOT)
    assert {"riotlog.app.cli", "riotlog.mcap.reader", "riotlog.lake.logs", "riotlog.ingest.oxiod",
            "riotlog.train.trainer", "riotlog.schemas.names", "riotlog.view.replay"} <= set(mods)
    for m in mods:
        _layer(m)


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """A copy of the project's sources, to break on purpose."""
    for d in ("riotlog", "schemas", "ingest", "train"):
        shutil.copytree(ROOT / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    assert violations(tmp_path) == []
    return tmp_path


def _add(path: Path, code: str) -> None:
    path.write_text(path.read_text() + "\n\n" + code + "\n")


@pytest.mark.parametrize(("file", "code", "expected"), [
    ("riotlog/lake/tables.py", "def f():\n    from riotlog.train import trainer\n",
     "riotlog.lake.tables imports riotlog.train.trainer: the core imports neither ingest nor train"),
    ("riotlog/eval/metrics.py", "import riotlog.ingest.oxiod\n",
     "riotlog.eval.metrics imports riotlog.ingest.oxiod: the core imports neither ingest nor train"),
    ("ingest/pipeline.py", "from riotlog.train import runs\n",
     "riotlog.ingest.pipeline imports riotlog.train.runs: ingest and train do not import each other"),
    ("train/data.py", "from riotlog.ingest import synth\n",
     "riotlog.train.data imports riotlog.ingest.synth: ingest and train do not import each other"),
    ("schemas/names.py", "from riotlog import atomic\n",
     "riotlog.schemas.names imports riotlog.atomic: schemas imports nothing else of the project"),
    ("riotlog/mcap/writer.py", "from riotlog.lake import logs\n",
     "riotlog.mcap.writer imports riotlog.lake.logs: a stage imports a later one"),
    ("riotlog/odometry/baselines.py", "def g():\n    from riotlog.app import console\n",
     "riotlog.odometry.baselines imports riotlog.app.console: a stage imports a later one"),
], ids=["core-train-in-function", "core-ingest", "ingest-train", "train-ingest", "schemas",
        "layer", "core-app"])
def test_a_forbidden_import_is_reported(tree: Path, file: str, code: str, expected: str) -> None:
    _add(tree / file, code)
    assert expected in violations(tree)


def test_a_circle_of_imports_is_reported_even_inside_functions(tree: Path) -> None:
    _add(tree / "riotlog/eval/metrics.py", "def f():\n    from riotlog.eval import report\n")
    cycles = [v for v in violations(tree) if v.startswith("import cycle")]
    assert cycles == ["import cycle: riotlog.eval.metrics -> riotlog.eval.report -> "
                      "riotlog.eval.metrics"]
