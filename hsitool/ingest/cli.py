"""CLI: ``hsitool ingest <format>`` converters and ``hsitool info``."""

from __future__ import annotations

import inspect
import logging
from pathlib import Path
from typing import Annotated, Any

import typer

from hsitool.cliparams import params_command
from hsitool.ingest.convert import FORMATS
from hsitool.ingest.params import INGEST_PARAMS, Format, GoalOptions, ingest_params
from hsitool.params import OutputOptions

__all__ = ["ingest_app", "register"]

ingest_app = typer.Typer(
    help="Convert raw tracking logs (THÖR, THÖR-MAGNI, ATC, CSV, ROS bags) to common-schema MCAP.",
    no_args_is_help=True,
)

#: (SRC help, command help) of each converted format
_HELP: dict[str, tuple[str, str]] = {
    Format.THOR: (
        "THÖR run: Qualisys marker .tsv or MATLAB .mat.",
        """Convert a THÖR run (Qualisys TSV or MAT rigid bodies) to MCAP.

    Example: hsitool ingest thor Exp_1_run_1.tsv -o Exp_1_run_1.mcap --goals thor-exp1
    """,
    ),
    Format.MAGNI: (
        "THÖR-MAGNI recording CSV (16 header rows) or LHMP challenge tracklet CSV.",
        """Convert a THÖR-MAGNI recording (centroids, roles, duplicate frames dropped) to MCAP.

    A challenge tracklet file (header Time,frame_id,x,y,z,ag_id,data_label,...,tracklet_id;
    metres) is recognised by its header: one agent per tracklet_id, kind from data_label.

    Example: hsitool ingest thor-magni THOR-Magni_120522_SC1A_R1.csv -o sc1a_r1.mcap

    Example: hsitool ingest thor-magni challenge_Scenario_5_tracklets_2.5Hz.csv -o sc5.mcap
    """,
    ),
    Format.ATC: (
        "ATC day file atc-YYYYMMDD.csv (no header, 8 columns).",
        """Convert an ATC day file (streamed in blocks; ids namespaced by date) to MCAP.

    Example: hsitool ingest atc atc-20121114.csv -o atc-20121114.mcap --goals atc
    """,
    ),
    Format.CSV: (
        "Long-format track file, one row per agent-sample.",
        """Convert a generic CSV / whitespace track file (ETH/UCY obsmat, derived datasets) to MCAP.

    Example: hsitool ingest csv obsmat.txt --sep whitespace --time 0 --id 1 --x 2 --y 4 -o e.mcap

    ETH/UCY obsmat columns are frame, ped, x, z, y, vx, vz, vy (add --vx 5 --vy 7 and
    --time-scale, e.g. 0.0667 s per frame for seq_eth). Files ordered by track are sorted.
    """,
    ),
    Format.ROS: (
        "ROS 1 .bag, ROS 2 bag folder (metadata.yaml) or ROS 2 .mcap file.",
        """Convert a ROS recording (people, robot, goals, tf) to MCAP, without a ROS install.

    Example: hsitool ingest ros walk.bag -o walk.mcap --fixed-frame map

    People come from topics of a person type (people_msgs, spencer_tracking_msgs, pedsim_msgs,
    leg_tracker, PoseArray / MarkerArray on a people topic), the robot (kind robot) from
    Odometry, tf or amcl_pose, its goals from move_base_simple/goal or goal_pose; every position
    [m] is transformed into the fixed frame through /tf and /tf_static at its header stamp.
    """,
    ),
}


def _converter(fmt: str) -> None:
    """Register ``hsitool ingest FMT``: one option per field of the format's parameters."""
    cls = INGEST_PARAMS[fmt]
    first = (cls.__doc__ or fmt).strip().splitlines()[0]
    src_help, doc = _HELP.get(fmt, (first, cls.__doc__ or first))

    @params_command(ingest=cls, output=OutputOptions)
    def command(
        src: Path,
        out: Annotated[
            Path, typer.Option("--out", "-o", help="Output MCAP file (written atomically).")
        ],
        given: dict[str, dict[str, Any]],
    ) -> None:
        from hsitool.ingest.convert import convert

        summary = convert(src, out, ingest_params(fmt, given["ingest"]), **given["output"])
        if logging.getLogger("hsitool").isEnabledFor(logging.INFO):  # not --quiet
            dropped = ", ".join(f"{k}={v}" for k, v in sorted(summary.dropped.items())) or "none"
            typer.echo(
                f"{summary.path}: read {summary.rows_read}, wrote {summary.rows_written} states, "
                f"dropped {summary.rows_dropped} ({dropped}); {summary.agents} agents, "
                f"{summary.frames} frames"
            )

    command.__doc__ = doc
    sig = inspect.signature(command)
    src = sig.parameters["src"].replace(annotation=Annotated[Path, typer.Argument(help=src_help)])
    command.__signature__ = sig.replace(  # type: ignore[attr-defined]
        parameters=[src if p.name == "src" else p for p in sig.parameters.values()]
    )
    command.__annotations__["src"] = src.annotation
    ingest_app.command(fmt)(command)


for _fmt in FORMATS:  # every converted format (the registry), with its help where written
    _converter(_fmt)


def info(
    log: Annotated[Path, typer.Argument(help="A common-schema MCAP log.")],
) -> None:
    """Summarise an MCAP log: source, row counts, agents, goals.

    Example: hsitool info sample_logs/human_goal_thor.mcap
    """
    from hsitool.errors import InputError, not_a_file
    from hsitool.ingest import read_agents, read_goals, read_metadata
    from hsitool.ingest.ros import looks_like_ros
    from hsitool.outputs import node_kind

    if node_kind(log) is not None:  # a FIFO or a device would be read for ever
        raise not_a_file(log, "MCAP log")
    if looks_like_ros(log):
        raise InputError(
            log,
            "a ROS recording, not a common-schema log: convert it with "
            f"`hsitool ingest ros {log} -o LOG.mcap`",
        )
    if not log.is_file():
        raise not_a_file(log, "MCAP log")
    meta = read_metadata(log)
    agents = read_agents(log)
    goals = read_goals(log)
    for key, value in meta.items():
        if key == "extra.ros_topics":  # one source topic a line: name, type, messages, role
            typer.echo("ros topics:")
            for item in value.split("; "):
                typer.echo(f"  {item}")
            continue
        typer.echo(f"{key}: {value}")
    kinds: dict[str, int] = {}
    for k in agents.column("kind").to_pylist():
        kinds[k] = kinds.get(k, 0) + 1
    typer.echo("agent kinds: " + ", ".join(f"{k}={v}" for k, v in sorted(kinds.items())))
    typer.echo(f"goals: {goals.num_rows}")
    for line in goal_lines(goals):
        typer.echo(f"  {line}")


def goal_lines(goals: Any) -> list[str]:
    """A goal table (id, x, y, radius in metres) as aligned text lines with a header."""
    rows = goals.to_pylist()
    if not rows:
        return []
    width = max(len("id"), *(len(str(r["goal_id"])) for r in rows))
    out = [f"{'id':<{width}}  {'x [m]':>10}  {'y [m]':>10}  {'radius [m]':>10}"]
    for r in rows:
        out.append(
            f"{r['goal_id']!s:<{width}}  {r['x']:>10.3f}  {r['y']:>10.3f}  {r['radius']:>10.3f}"
        )
    return out


goals_app = typer.Typer(help="Goal sets: built-in ones, goal CSV files, a log's goals.")


@goals_app.command("show")
@params_command(goals=GoalOptions)
def goals_show(
    spec: Annotated[
        str,
        typer.Argument(
            help="A built-in goal set (thor-exp1, atc), a goals CSV (id,x,y,radius or "
            "THÖR-MAGNI day,goal,x,y) or an MCAP log."
        ),
    ],
    given: dict[str, dict[str, Any]],
) -> None:
    """Print a goal set as a table: id, x, y and radius in metres (its dataset's world frame).

    Example: hsitool goals show thor-exp1

    Example: hsitool goals show goals_positions.csv --goals-day 1205
    """
    from hsitool.ingest.goals import load_goals

    if spec.lower().endswith(".mcap"):
        from hsitool.ingest import read_goals

        table = read_goals(Path(spec))
    else:
        g = GoalOptions(**given["goals"])
        table = load_goals(spec, units=g.goals_units, radius=g.goals_radius, day=g.goals_day)
    lines = goal_lines(table)
    if not lines:
        typer.echo(f"{spec}: no goals")
        return
    for line in lines:
        typer.echo(line)


_FORCE_HELP = OutputOptions.__dataclass_fields__["force"].metadata["help"]
_RECOVER_OUT = typer.Option(
    ..., "--out", "-o", help="Recovered MCAP log (written atomically; not the input)."
)


def recover(
    ctx: typer.Context,
    broken: Annotated[Path, typer.Argument(help="A truncated or partly corrupt MCAP log.")],
    out: Path = _RECOVER_OUT,
    force: Annotated[bool, typer.Option("--force", help=_FORCE_HELP)] = False,
) -> None:
    """Salvage a truncated or corrupt MCAP log: every intact chunk, message, registry, goal
    and metadata record is copied into a new indexed log, in one linear pass (like
    `mcap recover`); corrupt chunks are skipped and counted.

    Example: hsitool recover cut.mcap -o fixed.mcap
    """
    from hsitool.ingest.recover import recover as run_recover

    summary = run_recover(broken, out, force=force)
    if not ctx.find_root().params.get("quiet"):
        typer.echo(summary.line())


def register(app: typer.Typer) -> None:
    """Add ``ingest`` (with its per-format subcommands), ``info`` and ``recover``."""
    app.add_typer(ingest_app, name="ingest")
    app.add_typer(goals_app, name="goals")
    app.command("info")(info)
    app.command("recover")(recover)
