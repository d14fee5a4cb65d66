"""The package's import graph: no import circle between files, imports point one way (docs/architecture.md).

Every module under ``slippipe/`` is parsed (``ast``, nothing is imported) and each ``import`` /
``from ... import`` becomes an edge to the slippipe module it names, wherever it stands: an import
inside a function (a lazy import) is an edge too. Imports under ``if TYPE_CHECKING:`` are left out
(they never run, so they cannot make a circle at run time). An import of ``a.b`` names ``a.b``, not
its parent package.

The rules (docs/architecture.md, "Layers"):

- no circle among slippipe files (lazy imports included), except the edges of
  :data:`ALLOWED_CYCLE_EDGES`, each with its reason and owner;
- no science module (``gait``, ``shoe``, ``control``, ``validation``, ``hzd``, ``methods``, ``model``)
  imports ``slippipe.stages``, ``slippipe.runner``, ``slippipe.cli`` or ``slippipe.io``;
- ``methods`` and ``model`` import no science above them;
- a stage (``slippipe.stages``) imports neither ``io``, ``click``, ``matplotlib``, the runner, the CLI,
  nor the test-data generators (``simulate``);

except the imports of :data:`ALLOWED_LAYER_IMPORTS`. Both lists are explicit so that this test
passes today and fails on any new violation; an entry that no longer occurs fails too (remove it).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "slippipe"

#: Edges that close a circle today, each with why and who clears it (issue 24, "The house"). The test
#: removes these edges and then requires the graph to have no circle.
ALLOWED_CYCLE_EDGES: dict[tuple[str, str], str] = {}

#: Imports against the layers that exist today: ``(importing module, imported module) -> reason / owner``.
ALLOWED_LAYER_IMPORTS: dict[tuple[str, str], str] = {}

SCIENCE = ("gait", "shoe", "control", "validation", "hzd", "methods", "model")
LOW = ("methods", "model")
SCIENCE_MAY_NOT = ("slippipe.stages", "slippipe.runner", "slippipe.cli", "slippipe.io")
LOW_MAY_NOT = ("slippipe.gait", "slippipe.shoe", "slippipe.control", "slippipe.validation", "slippipe.hzd")
STAGE_MAY_NOT = ("slippipe.io", "slippipe.runner", "slippipe.cli", "slippipe.simulate", "click", "matplotlib")


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:`` (never run)."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else test.attr if isinstance(test, ast.Attribute) else ""
            if name == "TYPE_CHECKING":
                for sub in node.body:
                    skip.update(id(n) for n in ast.walk(sub))
    return skip


def _targets(module: str, path: Path, node, modules: dict) -> list[str]:
    """The modules an import node names (slippipe ones resolved to a file's module name; others as written)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    if node.level:
        base = package.split(".")[: len(package.split(".")) - node.level + 1]
        name = ".".join(base + ([node.module] if node.module else []))
    else:
        name = node.module
    return [f"{name}.{a.name}" if f"{name}.{a.name}" in modules else name for a in node.names]


def _nearest(name: str, modules: dict) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, dict[str, int]]:
    """``module -> {imported name: line}`` for every slippipe module (slippipe names resolved to modules)."""
    modules = _modules()
    graph = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        skip = _type_checking_nodes(tree)
        edges: dict[str, int] = {}
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)) or id(node) in skip:
                continue
            for target in _targets(module, path, node, modules):
                if target == "slippipe" or target.startswith("slippipe."):
                    target = _nearest(target, modules)
                if target and target != module:
                    edges.setdefault(target, node.lineno)
        graph[module] = edges
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in graph:
                    continue
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def _under(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_no_import_circle(graph):
    """No circle among slippipe files, lazy imports included (the allowed edges aside)."""
    modules = set(graph)
    g = {m: {t for t in edges if t in modules and (m, t) not in ALLOWED_CYCLE_EDGES} for m, edges in graph.items()}
    cycles = _cycles(g)
    lines = []
    for comp in cycles:
        lines.append(" <-> ".join(comp))
        for a in comp:
            for b in sorted(g[a] & set(comp)):
                lines.append(f"    {a} -> {b} (line {graph[a][b]})")
    assert not cycles, "import circles (break them, or list an edge in ALLOWED_CYCLE_EDGES with why):\n" + \
        "\n".join(lines)


def _layer_violations(graph) -> dict[tuple[str, str], str]:
    out = {}
    for module, edges in graph.items():
        room = _room(module)
        for target, line in edges.items():
            if room in SCIENCE and _under(target, SCIENCE_MAY_NOT):
                out[(module, target)] = f"science imports {target} (line {line})"
            if room in LOW and _under(target, LOW_MAY_NOT):
                out[(module, target)] = f"methods/model import the science above them: {target} (line {line})"
            if room == "stages" and _under(target, STAGE_MAY_NOT):
                out[(module, target)] = f"a stage imports {target} (line {line})"
    return out


def test_imports_point_one_way(graph):
    """Science imports no stage, runner, CLI or io/; methods and model no science; stages no io/click/plots."""
    bad = {k: v for k, v in _layer_violations(graph).items() if k not in ALLOWED_LAYER_IMPORTS}
    assert not bad, "imports against the layers (docs/architecture.md):\n" + "\n".join(
        f"  {a} -> {b}: {why}" for (a, b), why in sorted(bad.items()))


def test_allow_lists_are_current(graph):
    """An allowed edge that no longer exists is removed from the list (the list only shrinks)."""
    gone = [e for e in ALLOWED_CYCLE_EDGES if e[1] not in graph.get(e[0], {})]
    gone += [e for e in ALLOWED_LAYER_IMPORTS if e not in _layer_violations(graph)]
    assert not gone, f"remove from the allow-lists of tests/test_layers.py: {gone}"


def test_the_graph_sees_lazy_imports(graph):
    """A lazy import inside a function is an edge (the check would be blind without it)."""
    assert "slippipe.io.trialfile" in graph["slippipe"]          # inside slippipe.open_trial
    assert "slippipe.options" in graph["slippipe.hzd.sweep"]      # top-level, relative
    assert "slippipe.hzd.analysis" in graph["slippipe.hzd"]       # the package's re-exports
