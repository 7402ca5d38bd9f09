"""CLI command ``hsitool whatif`` (a thin wrapper of :func:`hsitool.whatif.run_whatif`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from hsitool.cliparams import params_command
from hsitool.params import OutputOptions
from hsitool.whatif.params import WhatIfParams

__all__ = ["register"]


@params_command(whatif=WhatIfParams, output=OutputOptions)
def whatif_cmd(
    features_dir: Annotated[
        Path, typer.Argument(help="Features folder (hsitool features output).")
    ],
    graph: Annotated[Path, typer.Option("--graph", "-g", help="graph.json from hsitool discover.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder OUT.")],
    given: dict[str, dict[str, Any]],
) -> None:
    """What if the robot went slower, kept farther away, or a variable were set? Factual and
    intervened runs of the fitted causal model, with the same noise.

    Writes effects.parquet (agent, time, variable, factual, intervened, difference),
    paths.parquet (factual and intervened positions [m]), summary.md / summary.json (mean effect
    per variable and lead with 95 % intervals), effects.png and manifest.json into OUT; view the
    paths with hsitool viz LOG --whatif OUT. See docs/whatif.md.

    Example: hsitool whatif out/features -g out/graph/graph.json --do 'robot.speed*=0.5' -o w

    Example: hsitool whatif out/features -g out/graph --do 'risk=1' --do 'v*=0.8' --horizon 5 -o w
    """
    from hsitool.whatif.io import run_whatif

    params = WhatIfParams(**given["whatif"])
    table = run_whatif(
        features_dir, graph, out, params, force=OutputOptions(**given["output"]).force
    )
    overall = [e for e in table if e.lead == 0]
    text = ", ".join(
        f"{e.variable} {d.value:+.4g} [{d.low:+.4g}, {d.high:+.4g}]"
        for e, d in ((e, e.difference) for e in overall)
    )
    typer.echo(f"{out / 'summary.md'}: mean effect over all steps: {text}")


def register(app: typer.Typer) -> None:
    """Add ``whatif`` to the main app."""
    app.command("whatif")(whatif_cmd)
