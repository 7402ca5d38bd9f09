"""CLI: ``hsitool watch LOG.mcap`` (thin wrapper over :func:`hsitool.online.watch`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from hsitool.causal.params import REALTIME_MAX_SAMPLES, DiscoverParams
from hsitool.cliparams import params_command
from hsitool.features.params import FeatureParams
from hsitool.online.watch import WatchParams
from hsitool.params import OutputOptions

__all__ = ["REALTIME_MAX_SAMPLES", "register", "watch_cmd"]


@params_command(
    watch=WatchParams, features=FeatureParams, discover=DiscoverParams, output=OutputOptions
)
def watch_cmd(
    log: Annotated[Path, typer.Argument(help="A common-schema MCAP log, complete or growing.")],
    given: dict[str, dict[str, Any]],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Write a Rerun recording (.rrd).")
    ] = None,
    connect: Annotated[
        str | None,
        typer.Option(
            "--connect",
            help="Stream to a running Rerun viewer: PORT, HOST:PORT or a rerun+http:// URL.",
        ),
    ] = None,
    windows_out: Annotated[
        Path | None,
        typer.Option(
            "--windows-out", help="Folder for graphs.parquet, windows.parquet and drift.png."
        ),
    ] = None,
) -> None:
    """Follow a (growing) MCAP log and re-discover the causal graph every --step seconds.

    Each window of --window seconds is discovered as soon as its features are final; agents,
    the current graph, link strengths and link appear / disappear events go to a Rerun
    recording (-o) or viewer (--connect). Same windows and graphs as
    `hsitool discover FEATURES --window W --step S --max-samples realtime` on the finished
    log's features computed with `--max-segment` = step x rate samples (docs/online.md).

    Takes the options of `features` and `discover` under the same names and defaults, except
    --max-samples: realtime here (at most 5000 samples a window for gpdc-fast).

    Example: hsitool watch robot.mcap --follow --scenario moving-obstacles --rate 5 -o live.rrd
    """
    from hsitool.causal.window import summary, write_window_outputs
    from hsitool.errors import not_a_file
    from hsitool.manifest import write_manifest
    from hsitool.online.watch import watch
    from hsitool.outputs import check_room, file_output, folder_output, guard
    from hsitool.params import to_plain

    given["discover"].setdefault("max_samples", "realtime")  # a window update within a step
    discover = DiscoverParams(**given["discover"])  # checked before the log is opened
    if not log.is_file():  # a FIFO, a device, a folder: refused before anything opens it
        raise not_a_file(log, "MCAP log")
    outs = [file_output(out, "rrd")] if out is not None else []
    if windows_out is not None:
        outs.append(folder_output(windows_out, "watch"))
    guard(outs, [log], force=bool(given.pop("output").get("force")))
    if out is not None:
        check_room(out)  # rerun's file sink blocks on a full disk: refuse one first

    params = WatchParams(
        **given["watch"], features=FeatureParams(**given["features"]), discover=discover
    )
    from hsitool.viz.cli import connect_url

    url = connect_url(connect) if connect else None  # bare ports as in viz --connect
    result = watch(log, params, out_rrd=out, connect=url)
    if windows_out is not None:
        written = write_window_outputs(result.windows, windows_out)
        write_manifest(
            windows_out,
            stage="watch",
            params={
                **to_plain(params),
                "features": to_plain(params.features),
                "discover": to_plain(params.discover),
            },
            inputs=[log],
            extra={"outputs": written},
        )
    info = summary(result.windows)
    where = f" -> {out}" if out else ""
    typer.echo(
        f"{log}: {result.rows} rows in {result.frames} frames"
        f"{'' if result.complete else ' (no data end: log incomplete)'}"
        f"{' (interrupted)' if result.interrupted else ''}; "
        f"{info['n_windows']} windows, {info['n_skipped']} skipped, "
        f"{info['n_events']} link events{where}"
    )


def register(app: typer.Typer) -> None:
    """Add ``watch``."""
    app.command("watch")(watch_cmd)
