"""The package's layering, read from its source (AST): imports point down, never up, and
never in a circle.

Layers, bottom up (README, "Layout"): the base (``config_io``, ``resources``, the package
itself) ← ``laws`` ← ``blocks`` ← ``scenario`` ← ``diagram`` ← ``simulation`` ← ``results``
← ``verification`` ← ``campaign``, ``live`` ← ``cli``. A module may import its own layer or a lower
one, and the import graph has no cycle. Imports under ``if TYPE_CHECKING:`` (annotations
only, never executed) are not imports. An import inside a function must say why on its line
(``# lazy: ...``): the only reasons are keeping ``--help`` fast and an optional dependency.
"""

import ast
import dataclasses
from pathlib import Path

import pytest

PACKAGE_ROOT = Path(__file__).resolve().parents[1] / "drake_exo"

#: Layer of each top-level name of the package (a subpackage or a module).
LAYERS = {"": 0, "config_io": 0, "resources": 0, "models": 0,
          "laws": 1, "blocks": 2, "scenario": 3, "diagram": 4, "simulation": 5,
          "results": 6, "verification": 7, "campaign": 8, "live": 8, "cli": 9, "__main__": 9}


@dataclasses.dataclass(frozen=True)
class Import:
    """``source`` (a module) imports ``target`` (a module) at ``line``; ``local`` when inside
    a function, with the text of that line."""

    source: str
    target: str
    line: int
    local: bool
    text: str


def _module_name(root: Path, package: str, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([package, *parts])


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports_in(node, source: str, lines: list[str], modules: set[str], package: str,
                local: bool, out: list[Import]) -> None:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child):
            for grandchild in child.orelse:
                _imports_in(grandchild, source, lines, modules, package, local, out)
            continue
        names = []
        if isinstance(child, ast.Import):
            names = [a.name for a in child.names]
        elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
            names = [f"{child.module}.{a.name}" if f"{child.module}.{a.name}" in modules
                     else child.module for a in child.names]
        for name in dict.fromkeys(names):
            if name == package or name.startswith(f"{package}."):
                target = name
                while target not in modules and "." in target:
                    target = target.rpartition(".")[0]
                out.append(Import(source, target, child.lineno, local,
                                  lines[child.lineno - 1]))
        inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        _imports_in(child, source, lines, modules, package, inner, out)


def package_imports(root: Path, package: str) -> list[Import]:
    """Every import of the package's own modules by its modules (``root`` is the package's
    folder, ``package`` its name)."""
    modules = {_module_name(root, package, p) for p in root.rglob("*.py")}
    out: list[Import] = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        _imports_in(ast.parse(text), _module_name(root, package, path), text.splitlines(),
                    modules, package, False, out)
    return out


def layer(module: str, package: str = "drake_exo") -> int:
    top = module[len(package):].lstrip(".").split(".")[0]
    return LAYERS[top]


def upward_imports(imports: list[Import]) -> list[Import]:
    """The imports of a module from a layer above its own."""
    return [i for i in imports if layer(i.target) > layer(i.source)]


def cycles(imports: list[Import]) -> list[list[str]]:
    """The import cycles: strongly connected components of more than one module, or a
    module importing itself (Tarjan's algorithm)."""
    graph: dict[str, set[str]] = {}
    for i in imports:
        graph.setdefault(i.source, set()).add(i.target)
        graph.setdefault(i.target, set())
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def connect(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph[v]:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return found


@pytest.fixture(scope="module")
def imports() -> list[Import]:
    return package_imports(PACKAGE_ROOT, "drake_exo")


def test_every_module_has_a_layer(imports):
    names = {i.source for i in imports} | {i.target for i in imports}
    assert len(names) > 40
    for name in names:
        layer(name)  # a KeyError names a module outside the declared order


def test_imports_point_down(imports):
    assert upward_imports(imports) == []


def test_no_import_cycle(imports):
    assert cycles(imports) == []


def test_blocks_never_import_verification(imports):
    assert not [i for i in imports if i.source.startswith("drake_exo.blocks")
                and i.target.startswith("drake_exo.verification")]


def test_function_local_imports_say_why(imports):
    unexplained = [f"{i.source}:{i.line}: {i.text.strip()}" for i in imports
                   if i.local and "# lazy:" not in i.text]
    assert unexplained == []


def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / "drake_exo" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "drake_exo"


def test_the_checks_see_a_cycle_an_upward_import_and_an_unexplained_local_one(tmp_path):
    """The checks on a small package of the same layout, with one defect of each kind."""
    root = _write(tmp_path, {
        "__init__.py": "",
        "laws/__init__.py": "",
        "laws/a.py": "from drake_exo.laws import b\n",
        "laws/b.py": "import drake_exo.laws.a\nfrom typing import TYPE_CHECKING\n"
                     "if TYPE_CHECKING:\n    from drake_exo.cli import main\n",
        "blocks/__init__.py": "",
        "blocks/c.py": "from drake_exo.verification.d import x\n"
                       "def f():\n    from drake_exo.laws import a  # lazy: keeps --help fast\n"
                       "    from drake_exo.laws import b\n",
        "verification/__init__.py": "",
        "verification/d.py": "x = 1\n",
        "cli.py": "",
    })
    found = package_imports(root, "drake_exo")
    assert cycles(found) == [["drake_exo.laws.a", "drake_exo.laws.b"]]
    assert [(i.source, i.target) for i in upward_imports(found)] == [
        ("drake_exo.blocks.c", "drake_exo.verification.d")]  # not the TYPE_CHECKING one
    local = [(i.target, "# lazy:" in i.text) for i in found if i.local]
    assert local == [("drake_exo.laws.a", True), ("drake_exo.laws.b", False)]
