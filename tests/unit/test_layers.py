"""The import rules between the project's layers, checked on the AST of every module.

Layers (who may import whom):

* ``bus_schemas/`` imports nothing of the project;
* the core library (everything in ``swarmrt/`` that is not orchestration or an offline tool) never imports
  ``agents/`` or ``sim/``;
* ``agents/`` and ``sim/`` import the core and ``bus_schemas/`` and never each other;
* only orchestration (``swarmrt/run/``) and the offline tools (``swarmrt/dataset/``, ``swarmrt/evaluation/``,
  ``swarmrt/bench/``, ``swarmrt/cli.py``) import ``agents/`` or ``sim/``.

The core also never imports orchestration or the offline tools (``predictor/evaluate.py`` timing itself with
``bench.predict`` was such a break), with one named exception: ``swarmrt.dataset.importers``, the readers of
real recordings (ETH/UCY, UZH-FPV, PX4 ULog), which ``swarmrt train predictor --eth-ucy`` trains on; it imports
only the core itself, which the test checks too. The readers of residual recordings
(``swarmrt.dataset.controllog``, ``swarmrt.dataset.ulog_residual``), which ``swarmrt train residual`` trains on,
are exceptions of the same kind (they may import each other). Every import counts, including those inside functions: a lazy import is
still a dependency. No import cycles between modules remain (lazy imports included).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("bus_schemas", "agents", "sim", "swarmrt")
TOOLS = ("swarmrt.dataset", "swarmrt.evaluation", "swarmrt.bench", "swarmrt.cli")
ORCHESTRATION = ("swarmrt.run",)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[int, str]]:
    """(line, imported project module) for every import in the file, resolved to a known module."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                pkg = pkg[: len(pkg) - (node.level - 1)]
                base = ".".join([*pkg, base] if base else pkg)
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        for t in targets:
            if t.split(".")[0] not in PACKAGES:
                continue
            while t and t not in modules:  # `import a.b.c` of a symbol: the deepest known module
                t = t.rpartition(".")[0]
            if t and t != name:
                out.append((node.lineno, t))
    return out


def _layer(mod: str) -> str:
    top = mod.split(".")[0]
    if top != "swarmrt":
        return top
    if any(mod == p or mod.startswith(p + ".") for p in ORCHESTRATION):
        return "run"
    if any(mod == p or mod.startswith(p + ".") for p in TOOLS):
        return "tools"
    return "core"


# tool modules the core may import (each must itself import only the core; checked below)
CORE_READABLE_TOOLS = (
    "swarmrt.dataset.importers",
    "swarmrt.dataset.controllog",
    "swarmrt.dataset.ulog_residual",
)

ALLOWED = {
    "bus_schemas": {"bus_schemas"},
    "core": {"core", "bus_schemas"},
    "agents": {"agents", "core", "bus_schemas"},
    "sim": {"sim", "core", "bus_schemas"},
    "run": {"run", "agents", "sim", "core", "bus_schemas"},
    "tools": {"tools", "run", "agents", "sim", "core", "bus_schemas"},
}


def _graph() -> tuple[dict[str, list[tuple[int, str]]], dict[str, Path]]:
    modules = _modules()
    return {m: _imports(m, p, modules) for m, p in modules.items()}, modules


def test_layer_rules():
    graph, modules = _graph()
    bad = []
    for mod, imps in graph.items():
        src = _layer(mod)
        for line, dep in imps:
            if _layer(dep) not in ALLOWED[src] and not (src == "core" and dep in CORE_READABLE_TOOLS):
                rel = modules[mod].relative_to(ROOT)
                bad.append(f"{rel}:{line}: {mod} ({src}) imports {dep} ({_layer(dep)})")
    for mod in CORE_READABLE_TOOLS:
        for line, dep in graph[mod]:
            if _layer(dep) not in ALLOWED["core"] and dep not in CORE_READABLE_TOOLS:
                bad.append(f"{modules[mod].relative_to(ROOT)}:{line}: {mod} (read by the core) imports {dep}")
    assert not bad, "imports that break the layer rules:\n" + "\n".join(sorted(bad))


def _package_of(mod: str, modules: dict[str, Path]) -> set[str]:
    """A module's parent packages: importing ``a.b.c`` runs ``a/__init__`` and ``a/b/__init__`` first."""
    parts = mod.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts)) if ".".join(parts[:i]) in modules}


def test_no_import_cycles():
    graph, modules = _graph()
    edges = {m: {d for _, d in imps} for m, imps in graph.items()}
    # strongly connected components (Tarjan, iterative)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles = []
    counter = 0
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(edges.get(nxt, ())))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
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
                # a package importing its own submodules (re-exports in __init__) is not a cycle
                comp = [c for c in comp if not any(c in _package_of(o, modules) for o in comp)]
                if len(comp) > 1:
                    cycles.append(sorted(comp))
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_checker_sees_a_break(tmp_path):
    """The checker itself: a core module importing sim is reported."""
    modules = {"swarmrt.x": tmp_path / "x.py", "sim.world": tmp_path / "w.py"}
    (tmp_path / "x.py").write_text("def f():\n    from sim.world import World\n")
    imps = _imports("swarmrt.x", modules["swarmrt.x"], modules)
    assert imps == [(2, "sim.world")]
    assert _layer("swarmrt.x") == "core" and _layer("sim.world") not in ALLOWED["core"]
