"""CLI commands of the causal stage: ``discover`` and ``predict`` (thin wrappers)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from hsitool.causal.params import DiscoverParams, PredictParams, WindowParams
from hsitool.causal.transfer import TransferParams
from hsitool.cliparams import params_command
from hsitool.params import OutputOptions

__all__ = ["register"]


@params_command(discover=DiscoverParams, window=WindowParams, output=OutputOptions)
def discover_cmd(
    features_dir: Annotated[
        Path, typer.Argument(help="Features folder (hsitool features output).")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder GRAPH_DIR.")],
    given: dict[str, dict[str, Any]],
    _skip_bad_agents: Annotated[
        bool,
        typer.Option("--skip-bad-agents", hidden=True, help="The default now (no effect)."),
    ] = False,
) -> None:
    """Discover the lagged causal graph of a features folder with PCMCI.

    Writes graph.json, graph.png (paper style), graph.md and manifest.json into GRAPH_DIR;
    with --window S also one graph per S-second window every --step seconds (graphs.parquet
    with the links appearing / disappearing, windows.parquet, drift.png).

    Example: hsitool discover out/features -o out/graph --test gpdc --resamples 20

    Example: hsitool discover out/features -o out/graph --window 90 --step 10
    """
    from hsitool.causal.discover import run_discover
    from hsitool.causal.window import run_discover_windows

    params, window = DiscoverParams(**given["discover"]), WindowParams(**given["window"])
    if window.window is None:
        graph = run_discover(
            features_dir, out, params, force=OutputOptions(**given["output"]).force
        )
    else:
        graph, windows = run_discover_windows(
            features_dir, out, params, window, force=OutputOptions(**given["output"]).force
        )
    links = ", ".join(f"{x.source}->{x.target}" for x in graph.links) or "none"
    typer.echo(f"{out / 'graph.json'}: links {links}; auto {', '.join(graph.autodependency)}")
    if window.window is not None:
        _windows_summary(out, windows, window.window, window.step)


def _windows_summary(out: Path, windows: Any, window: float, step: float) -> None:
    from hsitool.causal.window import summary

    info = summary(windows)
    typer.echo(
        f"{out / 'graphs.parquet'}: {info['n_windows']} windows of {window:g} s every "
        f"{step:g} s, {info['n_skipped']} skipped, {info['n_events']} link events"
    )
    for item in info["skipped"][:10]:
        typer.echo(
            f"  skipped window {item['window']} [{item['start']:g}, {item['end']:g}) s: "
            f"{item['reason']}",
            err=True,
        )


@params_command(predict=PredictParams, output=OutputOptions)
def predict_cmd(
    features_dir: Annotated[
        Path, typer.Argument(help="Features folder (hsitool features output).")
    ],
    graph: Annotated[Path, typer.Option("--graph", "-g", help="graph.json from hsitool discover.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder PRED_DIR.")],
    given: dict[str, dict[str, Any]],
    train: Annotated[
        Path | None,
        typer.Option(
            "--train",
            help="Features folder to train on (transfer): FEATURES_DIR is then tested whole.",
        ),
    ] = None,
) -> None:
    """Predict each variable from its causal parents vs from all variables (GPR), next to
    persistence and constant velocity, and score NMAE with 95 % intervals.

    Writes metrics.json, metrics.md (Table 1 form), traces.parquet, nmae.png, trace_<var>.png
    and, with --horizon above 1, horizon.png.

    Example: hsitool predict out/features --graph out/graph/graph.json -o out/pred --horizon 5

    Transfer: hsitool predict hotel/features --train eth/features --graph g.json -o transfer
    """
    from hsitool.causal.predict import run_predict

    params = PredictParams(**given["predict"])
    result = run_predict(
        features_dir, graph, out, params, train=train, force=OutputOptions(**given["output"]).force
    )
    m = result.mean
    typer.echo(
        f"{out / 'metrics.json'}: mean NMAE causal {m['causal']:.4f}, "
        f"non-causal {m['non_causal']:.4f}, persistence {m['persistence']:.4f}, "
        f"constant velocity {m['constant_velocity']:.4f}"
    )


@params_command(predict=PredictParams, transfer=TransferParams, output=OutputOptions)
def transfer_cmd(
    train: Annotated[
        Path, typer.Argument(help="Log to train on: a features folder or a pipeline output.")
    ],
    tests: Annotated[
        list[Path], typer.Argument(help="Logs to test on (features folders or pipeline outputs).")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder TRANSFER_DIR.")],
    given: dict[str, dict[str, Any]],
    graph: Annotated[
        Path | None,
        typer.Option("--graph", "-g", help="graph.json (default: TRAIN/graph/graph.json)."),
    ] = None,
) -> None:
    """Train on one log, test on others: causal vs non-causal GPR with their paired difference
    and its 95 % interval, next to persistence and constant velocity (docs/causal.md).

    Writes report.md (one table per test log and TRAIN's own split, with a verdict per
    variable), transfer.json, one prediction folder per run and manifest.json.

    Example: hsitool transfer out/eth out/hotel out/zara -o out/eth_transfer

    Example: hsitool transfer eth/features hotel/features --graph eth/graph/graph.json -o t
    """
    from hsitool.causal.transfer import run_transfer

    params, tp = PredictParams(**given["predict"]), TransferParams(**given["transfer"])
    runs = run_transfer(train, tests, out, params, tp, graph=graph, **given["output"])
    for run in runs:
        m = run.result.mean_difference
        typer.echo(
            f"{out / run.name}: mean NMAE causal {run.result.mean['causal']:.4f}, non-causal "
            f"{run.result.mean['non_causal']:.4f}, difference {m.value:+.4f} "
            f"[{m.low:+.4f}, {m.high:+.4f}]"
        )
    typer.echo(f"{out / 'report.md'}")


def register(app: typer.Typer) -> None:
    """Add ``discover``, ``predict`` and ``transfer`` to the main app."""
    app.command("discover")(discover_cmd)
    app.command("predict")(predict_cmd)
    app.command("transfer")(transfer_cmd)
