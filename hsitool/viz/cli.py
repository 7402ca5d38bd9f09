"""CLI: ``hsitool viz`` writes (or streams, or serves) a Rerun recording."""

from __future__ import annotations

import logging
import re
import time
from pathlib import Path
from typing import Annotated, Any, TypedDict

import typer

from hsitool.cliparams import params_command
from hsitool.errors import VizError
from hsitool.params import OutputOptions
from hsitool.viz.params import VizParams

__all__ = ["connect_url", "register"]


class RecordingSources(TypedDict, total=False):
    """The optional inputs of a recording by the keyword names of ``load_inputs`` and
    ``write_recording`` (spelled once for both calls; mypy checks the keywords)."""

    features: Path | None
    graph: Path | None
    predictions: Path | None
    whatif: Path | None
    forecasts: Path | None


log = logging.getLogger(__name__)


def connect_url(addr: str) -> str:
    """A viewer address as rerun's gRPC URL: ``9876``, ``host:9876`` or a full URL."""
    addr = addr.strip()
    if re.fullmatch(r"\d+", addr):
        return f"rerun+http://127.0.0.1:{addr}/proxy"
    if "://" in addr:
        if not addr.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise VizError(f"--connect {addr}: the URL must start with rerun+http:// or rerun://")
        return addr
    if re.fullmatch(r"[\w.\-]+:\d+", addr):
        return f"rerun+http://{addr}/proxy"
    raise VizError(f"--connect {addr}: expected PORT, HOST:PORT or a rerun+http:// URL")


@params_command(viz=VizParams, output=OutputOptions)
def viz(
    log_path: Annotated[Path, typer.Argument(metavar="LOG.mcap", help="A common-schema MCAP log.")],
    given: dict[str, dict[str, Any]],
    features: Annotated[
        Path | None, typer.Option("--features", help="FEATURES_DIR of this log.")
    ] = None,
    graph: Annotated[
        Path | None, typer.Option("--graph", help="graph.json (or its folder).")
    ] = None,
    predictions: Annotated[
        Path | None,
        typer.Option("--predictions", help="PRED_DIR (metrics.json, metrics.md, traces.parquet)."),
    ] = None,
    whatif: Annotated[
        Path | None,
        typer.Option("--whatif", help="A hsitool whatif OUT: factual and intervened paths."),
    ] = None,
    forecasts: Annotated[
        Path | None,
        typer.Option("--forecasts", help="OUT of hsitool forecast: sample fans and the truth."),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", "--save", help="Write the recording here (.rrd)."),
    ] = None,
    connect: Annotated[
        str | None,
        typer.Option("--connect", help="Also stream to a running viewer: PORT, HOST:PORT or URL."),
    ] = None,
    serve: Annotated[
        bool, typer.Option("--serve", help="Host the recording on a gRPC server until Ctrl-C.")
    ] = False,
    port: Annotated[int, typer.Option("--port", help="gRPC port of --serve [TCP port].")] = 9876,
    web: Annotated[
        bool, typer.Option("--web", help="With --serve: host the web viewer too.")
    ] = False,
    web_port: Annotated[
        int, typer.Option("--web-port", help="HTTP port of the --web viewer [TCP port].")
    ] = 9090,
    bind: Annotated[
        str,
        typer.Option(
            "--bind",
            metavar="ADDRESS",
            help="IP address the --serve / --web servers listen on. The default 127.0.0.1 is "
            "this machine only; 0.0.0.0 (or another interface's address) exposes the recording "
            "to the network with no authentication: anyone who reaches the port can read it.",
        ),
    ] = "127.0.0.1",
    screenshot: Annotated[
        Path | None, typer.Option("--screenshot", help="With --out: a PNG from a headless viewer.")
    ] = None,
    at: Annotated[
        float | None,
        typer.Option("--at", help="Time of the screenshot [s, log clock]; default mid-recording."),
    ] = None,
) -> None:
    """Build a Rerun recording of a log with its features, causal graph and predictions.

    Open the result with `rerun out.rrd`. `--connect` streams to a viewer started with
    `rerun` (default port 9876); `--serve` hosts it for viewers to connect to, on this machine
    only unless --bind says otherwise. `--save` is the old name of `--out`.

    Example: hsitool viz log.mcap --features feats --graph graph/graph.json -o out.rrd
    """
    from hsitool.errors import not_a_file
    from hsitool.outputs import file_output, guard
    from hsitool.viz.recording import (
        RecordingInputs,
        check_span,
        check_time,
        load_inputs,
        write_recording,
    )
    from hsitool.viz.serve import check_bind, host_web_viewer, serve_recording

    params, force = VizParams(**given["viz"]), bool(given["output"].get("force"))
    if out is None and connect is None and not serve:
        raise VizError("nothing to do: give -o OUT.rrd, --connect ADDR or --serve")
    if screenshot is not None and out is None:
        raise VizError("--screenshot needs -o OUT.rrd")
    check_span(params.start, params.end)
    check_time("--at", at)
    bind = check_bind(bind)
    if not log_path.is_file():
        raise not_a_file(log_path)
    sources = [log_path, features, graph, predictions, whatif, forecasts]
    outs = [file_output(out, "rrd")] if out is not None else []
    if screenshot is not None:
        outs.append(file_output(screenshot, "png"))
    guard(outs, sources, force=force)
    url = connect_url(connect) if connect else None
    paths: RecordingSources = {  # a TypedDict: mypy checks both calls' keywords
        "features": features,
        "graph": graph,
        "predictions": predictions,
        "whatif": whatif,
        "forecasts": forecasts,
    }

    def load() -> RecordingInputs:
        return load_inputs(log_path, params, **paths)

    if out is not None:
        saved = write_recording(log_path, out, params, connect=url, force=force, **paths)
        typer.echo(f"wrote {saved}")
        if screenshot is not None:
            from hsitool.viz.screenshot import screenshot as take

            typer.echo(f"wrote {take(saved, screenshot, at=at)}")
    elif url is not None:
        from hsitool.viz.blueprint import build_blueprint
        from hsitool.viz.recording import new_stream, record

        inputs = load()
        rec = new_stream(inputs)
        rec.connect_grpc(url, default_blueprint=build_blueprint(inputs.layout))
        try:
            record(rec, inputs)
            rec.flush()
        finally:
            rec.disconnect()
        typer.echo(f"streamed to {url}")
    if serve:
        from hsitool.view.launch import check_port_free, web_url

        check_port_free(port, "--port")  # one line, not the gRPC server's traceback
        if web:
            check_port_free(web_port, "--web-port")
        inputs = load()
        rec, uri = serve_recording(inputs, port=port, bind=bind)
        viewer = None
        try:
            typer.echo(f"serving on {uri}  (open it with: rerun {uri}); Ctrl-C to stop")
            if web:
                viewer, page = host_web_viewer(uri, port=web_port, bind=bind)
                typer.echo(f"web viewer on {web_url(page, uri)}")  # the page opens the data
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            if viewer is not None:
                viewer.terminate()
                viewer.wait(timeout=30)
            rec.disconnect()


def register(app: typer.Typer) -> None:
    """Add the ``viz`` command."""
    app.command("viz")(viz)
