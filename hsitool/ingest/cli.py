"""CLI: ``hsitool ingest <format>`` converters and ``hsitool info``."""

from __future__ import annotations

from pathlib import Path

import typer

ingest_app = typer.Typer(
    help="Convert raw tracking logs (THÖR, THÖR-MAGNI, ATC, CSV) to common-schema MCAP.",
    no_args_is_help=True,
)


def info(
    log: Path = typer.Argument(..., help="A common-schema MCAP log."),
) -> None:
    """Summarise an MCAP log: source, row counts, agents, goals.

    Example: hsitool info sample_logs/human_goal_thor.mcap
    """
    from hsitool.ingest import read_agents, read_goals, read_metadata

    meta = read_metadata(log)
    agents = read_agents(log)
    goals = read_goals(log)
    for key, value in meta.items():
        typer.echo(f"{key}: {value}")
    kinds: dict[str, int] = {}
    for k in agents.column("kind").to_pylist():
        kinds[k] = kinds.get(k, 0) + 1
    typer.echo("agent kinds: " + ", ".join(f"{k}={v}" for k, v in sorted(kinds.items())))
    typer.echo("goals: " + ", ".join(goals.column("goal_id").to_pylist()))


def register(app: typer.Typer) -> None:
    """Add ``ingest`` (with its per-format subcommands) and ``info``."""
    app.add_typer(ingest_app, name="ingest")
    app.command("info")(info)
