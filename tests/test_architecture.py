"""The package reads as its layers: nothing imports upward, and every layer imports on its own.

The order (docs/architecture.md): the private base modules (``fracsync._*``) < ``fde`` <
``systems`` < ``fuzzy`` < ``control`` < ``viz`` < ``sim`` < ``experiments`` < ``cli``
(``viz`` draws duck-typed results and sits below ``sim`` so that ``Result.plot`` can call it). A
module may import from its own layer and the ones below, never from one above. Function-level
imports count too (they hide the graph, not remove the dependency).
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "fracsync"
LAYERS = ("_base", "fde", "systems", "fuzzy", "control", "viz", "sim", "experiments", "cli")


def _layer(parts: tuple[str, ...]) -> str:
    """The layer of a module given by its path parts under ``fracsync``."""
    head = parts[0].removesuffix(".py") if parts else "__init__"
    if head in ("__init__", "__main__"):
        return "cli"  # the package's face re-exports from every layer, as the CLI does
    if head.startswith("_"):
        return "_base"
    return head


def _imports(path: Path) -> list[tuple[int, tuple[str, ...]]]:
    """``(line, target parts under fracsync)`` of every fracsync import in ``path``."""
    rel = path.relative_to(SRC).parts
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if not (node.module or "").startswith("fracsync"):
                    continue
                target = tuple(node.module.split(".")[1:])  # type: ignore[union-attr]
            else:
                base = rel[:-1][: len(rel) - node.level] if node.level > 1 else rel[:-1]
                target = (*base, *((node.module or "").split(".") if node.module else ()))
            if not target:  # "from fracsync import x" / "from .. import __version__"
                target = tuple(a.name for a in node.names[:1])
            out.append((node.lineno, target))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("fracsync."):
                    out.append((node.lineno, tuple(alias.name.split(".")[1:])))
    return out


def _exists(target: tuple[str, ...]) -> bool:
    """Whether ``fracsync.<target>`` is a module or package of the source tree."""
    path = SRC.joinpath(*target)
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def _modules() -> list[Path]:
    return sorted(SRC.rglob("*.py"))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_no_module_imports_upward(path: Path) -> None:
    own = LAYERS.index(_layer(path.relative_to(SRC).parts))
    for line, target in _imports(path):
        # the imported module exists (a relative import that lost a dot in a move does not)
        assert not target or _exists(target), (
            f"{path.relative_to(SRC)}:{line} imports fracsync.{'.'.join(target)}, which "
            "is not a module of the package"
        )
        layer = _layer(target)
        assert layer in LAYERS, f"{path.name}:{line}: unknown layer {layer!r} ({target})"
        assert LAYERS.index(layer) <= own, (
            f"{path.relative_to(SRC)}:{line} imports {'.'.join(target)} "
            f"({layer}, above {LAYERS[own]})"
        )


@pytest.mark.parametrize("layer", [name for name in LAYERS if name != "_base"])
def test_each_layer_imports_on_its_own(layer: str) -> None:
    # In a fresh interpreter, so that nothing imported by another test hides a missing import.
    code = f"import importlib; importlib.import_module('fracsync.{layer}')"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_every_package_is_a_layer() -> None:
    packages = {p.name for p in SRC.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    modules = {p.stem for p in SRC.glob("*.py") if not p.stem.startswith("_")}
    assert packages | modules == set(LAYERS) - {"_base"}
    assert importlib.import_module("fracsync").__name__ == "fracsync"


def _module_graph() -> dict[str, set[str]]:
    """Which module imports which (a package's ``__init__`` left out: it re-exports)."""
    mods = {".".join(p.relative_to(SRC).with_suffix("").parts): p for p in _modules()}

    def module_of(target: tuple[str, ...]) -> str | None:
        for k in range(len(target), 0, -1):  # "pkg.mod.name" -> "pkg.mod"
            name = ".".join(target[:k])
            if name in mods:
                return name
            if f"{name}.__init__" in mods:
                return None  # a package's face
        return None

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        for _, target in _imports(path):
            t = module_of(target)
            if t is not None and t != m:
                graph[m].add(t)
    return graph


def test_no_circle_of_files() -> None:
    # every import counts, those inside functions too: a lazy import back is still a circle
    graph = _module_graph()
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                circle = [*path[path.index(nxt) :], nxt]
                raise AssertionError("a circle of imports: " + " -> ".join(circle))
            if nxt not in state:
                visit(nxt, [*path, nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert sum(map(len, graph.values())) > 300  # the graph was read
