"""Graphviz rendering of a Drake diagram to SVG or PNG (pygraphviz carries Graphviz itself,
so no system package is needed)."""

from pathlib import Path

import pygraphviz
from pydrake.systems.framework import Diagram

__all__ = ["render_diagram"]


def render_diagram(diagram: Diagram, path: str | Path, max_depth: int = 2) -> Path:
    """Writes ``diagram`` to ``path`` (.svg or .png); ``max_depth`` 1 is the top level only,
    2 also opens each top-level subdiagram."""
    path = Path(path)
    if path.suffix not in (".svg", ".png"):
        raise ValueError(f"{path}: the diagram is written as .svg or .png, not '{path.suffix}'")
    graph = pygraphviz.AGraph(string=diagram.GetGraphvizString(max_depth=max_depth))
    graph.graph_attr.update(rankdir="LR", fontname="Helvetica")
    path.parent.mkdir(parents=True, exist_ok=True)
    graph.draw(str(path), format=path.suffix[1:], prog="dot")
    return path
