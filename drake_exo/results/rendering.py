"""Graphviz rendering of the Fig. 2 diagram to SVG or PNG (pygraphviz carries Graphviz
itself, so no system package is needed).

The diagram is flat (``drake_exo.diagram``); its grouping into the paper's blocks is drawn
here: ``depth`` 2 draws every system, boxed in a cluster per block, and ``depth`` 1 one node
per block, with an edge per signal that crosses blocks.
"""

from collections.abc import Mapping
from pathlib import Path

import pygraphviz
from pydrake.systems.framework import Diagram

from drake_exo.diagram import BLOCKS
from drake_exo.results.folder import write_output_file

__all__ = ["SUFFIXES", "render_diagram"]

#: The formats ``render_diagram`` writes.
SUFFIXES = (".svg", ".png")


def _block_of(blocks: Mapping[str, tuple[str, ...]]) -> dict[str, str]:
    return {system: block for block, systems in blocks.items() for system in systems}


def _block_graph(diagram: Diagram, blocks: Mapping[str, tuple[str, ...]]) -> pygraphviz.AGraph:
    """One node per block and one edge per output port that feeds another block."""
    owner = _block_of(blocks)
    graph = pygraphviz.AGraph(directed=True, strict=False, name=diagram.get_name())
    for block in blocks:
        graph.add_node(block, shape="box", style="rounded", label=block)
    edges = set()
    for (dst, _), (src, out_index) in diagram.connection_map().items():
        a, b = owner.get(src.get_name()), owner.get(dst.get_name())
        if a is not None and b is not None and a != b:
            port = src.get_output_port(out_index).get_name()
            # Drake primitives name their port y0: name it after the system instead.
            edges.add((a, b, src.get_name() if port == "y0" else port))
    for a, b, label in sorted(edges):
        graph.add_edge(a, b, label=label, fontsize=10)
    return graph


def _clustered_graph(diagram: Diagram, blocks: Mapping[str, tuple[str, ...]]
                     ) -> pygraphviz.AGraph:
    """Drake's own Graphviz drawing of every system, each block's systems in a cluster."""
    graph = pygraphviz.AGraph(string=diagram.GetGraphvizString(max_depth=1))
    owner = _block_of(blocks)
    members: dict[str, list[str]] = {block: [] for block in blocks}
    for node in graph.nodes():
        label = node.attr.get("label") or ""
        for line in label.splitlines():
            if line.startswith("name="):
                block = owner.get(line[len("name="):].strip())
                if block is not None:
                    members[block].append(str(node))
    systems = graph.get_subgraph(next(name for name in (sub.name for sub in graph.subgraphs())
                                      if name.endswith("diagram")))
    inner = next(sub for sub in systems.subgraphs() if sub.name.endswith("subsystems"))
    for block, nodes in members.items():
        if nodes:
            inner.add_subgraph(nodes, name=f"cluster_{block}", label=block, color="grey40",
                               style="rounded", fontname="Helvetica-Bold")
    return graph


def render_diagram(diagram: Diagram, path: str | Path, depth: int = 2,
                   blocks: Mapping[str, tuple[str, ...]] | None = None,
                   overwrite: bool = False, option: str = "--out") -> Path:
    """Writes ``diagram`` to ``path`` (.svg or .png), atomically and with the marker of a
    diagram (``results.folder.write_output_file``: an existing file is replaced only if it
    is an earlier diagram of ours, or with ``overwrite``): ``depth`` 1 the blocks of Fig. 2
    and the signals between them, 2 every system in its block's cluster. ``blocks`` maps
    block name → system names (default ``diagram.BLOCKS``).

    Raises ValueError for another suffix.
    """
    path = Path(path)
    if path.suffix not in SUFFIXES:
        raise ValueError(f"{path}: the diagram is written as {' or '.join(SUFFIXES)}, "
                         f"not '{path.suffix or 'no suffix'}'")
    blocks = BLOCKS if blocks is None else blocks
    graph = _block_graph(diagram, blocks) if depth == 1 else _clustered_graph(diagram, blocks)
    graph.graph_attr.update(rankdir="LR", fontname="Helvetica")
    data = graph.draw(format=path.suffix[1:], prog="dot")
    return write_output_file(path, data, "diagram", overwrite=overwrite, option=option)
