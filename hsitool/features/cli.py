"""CLI: ``hsitool features LOG.mcap -o DIR``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from hsitool.cliparams import params_command
from hsitool.features.params import FeatureParams
from hsitool.params import OutputOptions

__all__ = ["features", "register"]


@params_command(features=FeatureParams, output=OutputOptions)
def features(
    log: Annotated[Path, typer.Argument(help="A common-schema MCAP log (hsitool ingest).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output features folder (replaced).")],
    given: dict[str, dict[str, Any]],
) -> None:
    """Compute interaction variables (theta_g, d_g, v, VO risk) from an MCAP log into Parquet.

    Example: hsitool features sample_logs/human_goal_thor.mcap -o out/features --subsample static:10
    """
    from hsitool.features.compute import compute_features

    summary = compute_features(
        log, out, FeatureParams(**given["features"]), force=OutputOptions(**given["output"]).force
    )
    typer.echo(summary.line())


def register(app: typer.Typer) -> None:
    """Add the ``features`` command."""
    app.command("features")(features)
