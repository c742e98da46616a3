"""Check the library's imports: private names imported across modules, import circles, and imports
of the command line (lp.cli) by the library.

Parses every module of ``lp/``, ``primitives/`` (``lp.primitives``) and ``calibration/``
(``lp.calibration``) with :mod:`ast` (nothing is imported) and reports

- (a) every use of a private name (one that starts with ``_``, dunders excluded) of another module
  of the library: ``from lp.x import _y``, and ``x._y`` where ``x`` is a module of the library
  bound by an import;
- (b) the cycles of the module import graph, once counting every import (those inside functions,
  the lazy ones, too) and once counting top-level imports only (imports under ``if TYPE_CHECKING:``
  are not edges in either);
- (c) every module outside the command line (:data:`CLI`, ``lp.cli`` and its submodules) that imports
  it, lazily or not, except :data:`CLI_ENTRY_POINTS` (``python -m lp``): the library does not depend
  on its command lines;
- (d) every import, lazy or not, of a module of a higher layer than the importer's (:data:`LAYERS`,
  docs/architecture.md): the layers depend downwards only.

An import of a package's submodule (``from lp.primitives import curves``) is an edge to the
submodule; ``from lp.primitives import Sphere`` is an edge to the package ``lp.primitives``.
Nothing is special-cased: a package's ``__init__`` importing its submodules and a submodule
importing its package's ``__init__`` make a cycle.

Usage: ``python tools/check_imports.py`` prints the findings and the counts; exit status 1 when any
is found. :func:`check` returns them for the tests.
"""
from __future__ import annotations

import ast
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: directory -> the package name it is installed as
PACKAGES = {"lp": "lp", "primitives": "lp.primitives", "calibration": "lp.calibration"}
#: the package of the command lines, and the modules outside it that may import it
CLI = "lp.cli"
CLI_ENTRY_POINTS = ("lp.__main__",)
#: the layers of docs/architecture.md, lowest first: (name, module prefixes); a module belongs to the
#: layer of its longest matching prefix. lp.sim.curves (synthetic cameras and points on curves, on the
#: core alone) is the core's data generator, which the scene files' [simulate] section uses.
LAYERS = (
    ("base", ("lp", "lp.errors", "lp.environment", "lp.rotations", "lp.progress", "lp.outputs", "lp.threads", "lp.jobs")),
    ("core", ("lp.variables", "lp.camera", "lp.curves", "lp.kernels", "lp.observations", "lp.problem",
              "lp.solution", "lp.report", "lp.robust", "lp.diagnostics", "lp.sim.curves")),
    ("geometry", ("lp.primitives",)),
    ("files", ("lp.scene",)),
    ("flows", ("lp.sim", "lp.image", "lp.calibration", "lp.vss", "lp.recognition", "lp.experiments")),
    ("command lines", ("lp.cli", "lp.__main__")),
)


@dataclass
class Findings:
    """What :func:`check` found."""

    private: list[tuple[str, int, str]] = field(default_factory=list)  # (module, line, "from x import _y")
    cycles_all: list[list[str]] = field(default_factory=list)          # with lazy imports
    cycles_top: list[list[str]] = field(default_factory=list)          # top-level imports only
    cli_users: list[tuple[str, str]] = field(default_factory=list)     # (module, the lp.cli module it imports)
    upward: list[tuple[str, str]] = field(default_factory=list)        # (module, a module of a higher layer)
    edges_all: dict[str, set[str]] = field(default_factory=dict)
    edges_top: dict[str, set[str]] = field(default_factory=dict)


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the library: dotted name -> file."""
    found = {}
    for directory, package in PACKAGES.items():
        for path in sorted((root / directory).rglob("*.py")):
            rel = path.relative_to(root / directory).with_suffix("")
            parts = [p for p in rel.parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join([package, *parts])] = path
    return found


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    if level == 0:
        return name or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _walk(tree: ast.AST):
    """Yield (import node, top_level) for every import, skipping ``if TYPE_CHECKING:`` blocks."""
    def visit(node, top):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    yield from visit_one(sub, top)
                continue
            yield from visit_one(child, top)

    def visit_one(child, top):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child, top
        inner = top and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        yield from visit(child, inner)

    yield from visit(tree, True)


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _in_cli(module: str) -> bool:
    return module == CLI or module.startswith(CLI + ".")


def layer(module: str) -> int:
    """Index in :data:`LAYERS` of a module's layer (its longest matching prefix)."""
    best, length = 0, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > length:
                best, length = i, len(p)
    return best


def check(root: Path = ROOT) -> Findings:
    """Parse the library and return its private cross-module imports, import cycles and the modules
    outside the command line that import it."""
    mods = modules(root)
    out = Findings(edges_all={m: set() for m in mods}, edges_top={m: set() for m in mods})
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(), str(path))
        is_package = path.name == "__init__.py"
        aliases: dict[str, str] = {}  # local name -> library module it is bound to
        for node, top in _walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in mods:
                        targets.append(a.name)
                        if a.asname:
                            aliases[a.asname] = a.name
            else:
                base = _resolve(mod, is_package, node.level, node.module)
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    if sub in mods:
                        targets.append(sub)
                        aliases[a.asname or a.name] = sub
                    elif base in mods:
                        targets.append(base)
                        if _private(a.name) and base != mod:
                            out.private.append((mod, node.lineno, f"from {base} import {a.name}"))
            for t in targets:
                if t == mod:
                    continue
                out.edges_all[mod].add(t)
                if top:
                    out.edges_top[mod].add(t)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and _private(node.attr)
                    and aliases[node.value.id] != mod):
                out.private.append((mod, node.lineno, f"{aliases[node.value.id]}.{node.attr}"))
    out.private = sorted(set(out.private))
    out.cli_users = sorted((m, t) for m, targets in out.edges_all.items() if not _in_cli(m) and m not in CLI_ENTRY_POINTS
                           for t in targets if _in_cli(t))
    out.upward = sorted((m, t) for m, targets in out.edges_all.items() for t in targets if layer(t) > layer(m))
    out.cycles_all = cycles(out.edges_all)
    out.cycles_top = cycles(out.edges_top)
    return out


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    result: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                result.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            strong(v)
    return sorted(result)


def main() -> int:
    f = check()
    for mod, line, what in f.private:
        print(f"private: {mod}:{line}: {what}")
    for label, cyc, edges in (("with lazy imports", f.cycles_all, f.edges_all),
                              ("top-level only", f.cycles_top, f.edges_top)):
        for comp in cyc:
            inner = sorted(f"{a} -> {b}" for a in comp for b in edges[a] if b in comp)
            print(f"cycle ({label}): {' , '.join(comp)}\n    " + "\n    ".join(inner))
    for mod, target in f.cli_users:
        print(f"command line imported: {mod} imports {target}")
    for mod, target in f.upward:
        print(f"upward import: {mod} ({LAYERS[layer(mod)][0]}) imports {target} ({LAYERS[layer(target)][0]})")
    print(f"private imports across modules: {len(f.private)}")
    print(f"import cycles with lazy imports: {len(f.cycles_all)}")
    print(f"import cycles, top-level only: {len(f.cycles_top)}")
    print(f"library modules importing the command line: {len(f.cli_users)}")
    print(f"imports of a higher layer: {len(f.upward)}")
    return 1 if (f.private or f.cycles_all or f.cycles_top or f.cli_users or f.upward) else 0


if __name__ == "__main__":
    raise SystemExit(main())
