"""``run_whatif``: a features folder and graph in, a whatif folder out (guarded, atomic)."""

from __future__ import annotations

from pathlib import Path

from hsitool.whatif.effects import Effect
from hsitool.whatif.params import WhatIfParams

__all__ = ["run_whatif"]


def run_whatif(
    features_dir: str | Path,
    graph_json: str | Path,
    out_dir: str | Path,
    params: WhatIfParams | None = None,
    *,
    force: bool = False,
) -> list[Effect]:
    """:func:`hsitool.whatif.whatif` on a features folder, written into ``out_dir`` (see
    :mod:`hsitool.whatif.report`); an existing folder that is not a whatif output is refused
    unless ``force``. ``params`` are the :class:`WhatIfParams` (None: the defaults). Returns
    the summary's effects."""
    from hsitool.causal.graph import CausalGraph
    from hsitool.outputs import folder_output, guard
    from hsitool.whatif.report import write_whatif
    from hsitool.whatif.run import whatif

    prm = params or WhatIfParams()
    graph_path = Path(graph_json)
    guard([folder_output(out_dir, "whatif")], [features_dir, graph_path], force=force)
    graph = CausalGraph.read(graph_path)
    res = whatif(Path(features_dir), graph, prm)
    file = graph_path / "graph.json" if graph_path.is_dir() else graph_path
    return write_whatif(res, out_dir, inputs=[file])
