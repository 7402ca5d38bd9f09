"""``hsitool forecast``: a thin typer wrapper over :func:`hsitool.forecast.run_forecast`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from hsitool.cliparams import params_command
from hsitool.forecast.params import ForecastParams
from hsitool.params import OutputOptions

__all__ = ["register"]


@params_command(forecast=ForecastParams, output=OutputOptions)
def forecast_cmd(
    log: Annotated[Path, typer.Argument(help="MCAP log (hsitool ingest output).")],
    features: Annotated[
        Path,
        typer.Option("--features", "-f", help="Features folder of the log (models fitted on it)."),
    ],
    graph: Annotated[Path, typer.Option("--graph", "-g", help="graph.json from hsitool discover.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder OUT.")],
    given: dict[str, dict[str, Any]],
    queries: Annotated[
        Path | None,
        typer.Option(
            "--queries",
            help="CSV agent_id,origin_time [s],steps: forecast exactly these (extra columns "
            "ignored).",
        ),
    ] = None,
    train: Annotated[
        Path | None,
        typer.Option("--train", help="Features folder of other logs to fit on (no cross-fitting)."),
    ] = None,
) -> None:
    """Forecast every person's position over the next seconds (K sample paths) with the causal
    model, next to the non-causal model, a goal-blended constant velocity, constant velocity
    and standing still, from the observed past only.

    Writes forecasts.parquet (method, agent_id, origin_time [s], horizon [s], sample, x, y [m],
    goal_id), truth.parquet, metrics.json / metrics.md (ADE and FDE per horizon, mean over
    samples and best of K, 95 % intervals over agents), forecast.png and manifest.json.

    Example: hsitool forecast eth.mcap --features f --graph g/graph.json -o fc --protocol lhmp

    Example: hsitool forecast run.mcap -f f -g g/graph.json -o fc --queries q.csv --no-evaluate
    """
    from hsitool.forecast.report import run_forecast

    params = ForecastParams(**given["forecast"])
    doc = run_forecast(
        log,
        features,
        graph,
        out,
        params,
        queries=queries,
        train=train,
        force=OutputOptions(**given["output"]).force,
    )
    text = f"{out / 'forecasts.parquet'}: {doc['n_forecasts']} forecasts"
    m = doc.get("metrics")
    if m and m["forecasts"]:
        k = max(i for i, c in enumerate(m["forecasts"]) if c > 0)
        ade = {x: m["methods"][x]["ade"][k]["value"] for x in doc["methods"]}
        cells = ", ".join(f"{x} {v:.2f}" for x, v in ade.items() if v is not None)
        text += f"; ADE at {m['horizon_s'][k]:g} s [m]: {cells}"
    typer.echo(text)


def register(app: typer.Typer) -> None:
    """Add ``forecast`` to the main app."""
    app.command("forecast")(forecast_cmd)
