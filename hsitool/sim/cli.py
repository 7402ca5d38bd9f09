"""CLI: ``hsitool simulate`` writes a simulated log with known causal ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, get_args

import typer

__all__ = ["register", "simulate_cmd"]

#: Output formats, named as ``ingest`` / ``pipeline --format`` read them back.
SimFormat = Literal["thor", "atc", "mcap"]
FORMATS: tuple[str, ...] = get_args(SimFormat)
_OLD_NAMES = {"thor-tsv": "thor", "atc-csv": "atc"}  # accepted, not listed
#: output suffix -> the format it names (and what a file of that format is called)
SUFFIX_FORMATS = {
    ".tsv": ("thor", "a THÖR TSV"),
    ".csv": ("atc", "an ATC CSV"),
    ".mcap": ("mcap", "an MCAP log"),
}


def output_format(fmt: str | None, out: Path) -> str:
    """The format ``simulate`` writes: ``fmt`` (old names accepted), else the one the suffix of
    ``out`` names (.tsv thor, .csv atc, .mcap mcap; another or none: mcap). A suffix naming
    another format than ``fmt`` is an :class:`~hsitool.errors.OptionError`: a file is never
    written under a name that says another format."""
    from hsitool.errors import OptionError

    named = SUFFIX_FORMATS.get(out.suffix.lower())
    if fmt is None:
        return named[0] if named else "mcap"
    fmt = _OLD_NAMES.get(fmt, fmt)
    if fmt not in FORMATS:
        raise OptionError("format", f"{fmt!r} is not one of {', '.join(FORMATS)}")
    if named and named[0] != fmt:
        what = next(w for f, w in SUFFIX_FORMATS.values() if f == fmt)
        raise OptionError(
            "format",
            f"{fmt} writes {what}, but {out.name} is named like {named[1]}: give -o "
            f"{out.stem}{next(x for x, (f, _w) in SUFFIX_FORMATS.items() if f == fmt)} or "
            f"--format {named[0]} (or leave --format out: the suffix tells it)",
        )
    return fmt


def simulate_cmd(
    scenario: Annotated[
        Literal["human-goal", "moving-obstacles"], typer.Argument(help="The scenario.")
    ],
    out: Annotated[Path, typer.Option("-o", "--out", help="Output file.")],
    fmt: Annotated[
        str | None,
        typer.Option(
            "--format",
            "-f",
            help="thor (a THÖR TSV), atc (an ATC CSV) or mcap: read back with the same "
            "--format of ingest / pipeline. Default: what the -o suffix names (.tsv thor, "
            ".csv atc, otherwise mcap); a suffix naming another format is refused.",
            show_default=False,
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="Random seed (same seed, same bytes).")] = 0,
    n_agents: Annotated[
        int | None, typer.Option("--n-agents", help="Goal-directed walkers (default 3 / 5).")
    ] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Duration [s] (default 120 / 150).")
    ] = None,
    rate: Annotated[
        float, typer.Option(help="Track sampling rate [Hz] (THÖR TSV: its FREQUENCY).")
    ] = 100.0,
    robot_enter: Annotated[
        float,
        typer.Option(
            "--robot-enter", help="moving-obstacles: time [s] the robot enters (default 0)."
        ),
    ] = 0.0,
    force: Annotated[
        bool, typer.Option("--force", help="Replace existing files hsitool did not write.")
    ] = False,
) -> None:
    """Simulate walkers with a known causal structure and write a THÖR TSV, ATC CSV or MCAP.

    Raw formats also get the goals beside them as OUT_STEM_goals.csv (id,x,y,radius in m), for
    the converters' --goals. The ground truth is in docs/simulator.md.

    Example: hsitool simulate human-goal --seed 1 -o run.tsv   (a THÖR TSV, from the suffix)

    Example: hsitool simulate moving-obstacles --n-agents 2 --duration 300 --robot-enter 150
    -o r.mcap
    """
    from hsitool.outputs import file_output, guard
    from hsitool.sim import (
        goals_csv_path,
        simulate,
        write_atc_csv,
        write_goals_csv,
        write_mcap,
        write_thor_tsv,
    )

    fmt = output_format(fmt, out)
    outs = [file_output(out, {"thor": "thor-tsv", "atc": "atc-csv"}.get(fmt, "mcap"))]
    if fmt != "mcap":
        outs.append(file_output(goals_csv_path(out), "goals-csv"))
    guard(outs, force=force)
    from hsitool.sim.model import WalkParams

    result = simulate(
        scenario,
        seed=seed,
        n_agents=n_agents,
        duration=duration,
        rate=rate,
        params=WalkParams(robot_enter=robot_enter),
    )
    if fmt == "thor":
        write_thor_tsv(result, out)
    elif fmt == "atc":
        write_atc_csv(result, out)
    else:
        write_mcap(result, out)
    wrote = [str(out)]
    if fmt != "mcap":
        wrote.append(str(write_goals_csv(result, goals_csv_path(out))))
    links = ", ".join(f"{s}->{t}" for s, t in result.truth["links"])
    typer.echo(f"wrote {' and '.join(wrote)}; ground truth (lag 1): {links}")


def register(app: typer.Typer) -> None:
    """Add ``simulate``."""
    app.command("simulate")(simulate_cmd)
