"""``convert``: one entry point over the format converters (THÖR, THÖR-MAGNI, ATC, CSV, ROS)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Unpack

from hsitool.errors import IngestError, not_a_file
from hsitool.ingest.common import ConvertContext
from hsitool.ingest.params import (
    AtcIngest,
    CsvIngest,
    Format,
    IngestOptions,
    IngestParams,
    MagniIngest,
    McapIngest,
    RosIngest,
    ThorIngest,
    ingest_params,
)
from hsitool.ingest.textio import check_text_input
from hsitool.ingest.writer import WriteSummary

if TYPE_CHECKING:
    import pyarrow as pa

__all__ = ["CONVERTERS", "FORMATS", "convert", "input_bytes"]


def _thor(src: Path, out: Path, ctx: ConvertContext, p: ThorIngest) -> WriteSummary:
    from hsitool.ingest.thor import convert_thor

    return convert_thor(src, out, ctx, p)


def _magni(src: Path, out: Path, ctx: ConvertContext, p: MagniIngest) -> WriteSummary:
    from hsitool.ingest.magni import convert_magni

    return convert_magni(src, out, ctx, p)


def _atc(src: Path, out: Path, ctx: ConvertContext, p: AtcIngest) -> WriteSummary:
    from hsitool.ingest.atc import convert_atc

    return convert_atc(src, out, ctx, p)


def _csv(src: Path, out: Path, ctx: ConvertContext, p: CsvIngest) -> WriteSummary:
    from hsitool.ingest.csvtracks import convert_csv

    return convert_csv(src, out, ctx, p)


def _ros(src: Path, out: Path, ctx: ConvertContext, p: RosIngest) -> WriteSummary:
    from hsitool.ingest.ros import convert_ros

    return convert_ros(src, out, ctx, p)


#: The converter of every :class:`~hsitool.ingest.params.Format` but ``mcap`` (already a log),
#: called with the format's parameter object.
CONVERTERS: dict[str, Callable[[Path, Path, ConvertContext, Any], WriteSummary]] = {
    Format.THOR.value: _thor,
    Format.MAGNI.value: _magni,
    Format.ATC.value: _atc,
    Format.CSV.value: _csv,
    Format.ROS.value: _ros,
}
assert set(CONVERTERS) == {f.value for f in Format} - {Format.MCAP.value}

#: The formats :func:`convert` converts (every one but ``mcap``).
FORMATS: tuple[str, ...] = tuple(CONVERTERS)


def convert(
    src: str | Path,
    out: str | Path,
    params: McapIngest | None = None,
    *,
    fmt: str | None = None,
    force: bool = False,
    **options: Unpack[IngestOptions],
) -> WriteSummary:
    """Convert a raw log ``src`` into a common-schema MCAP file ``out``.

    ``params`` is the format's :class:`~hsitool.ingest.params.IngestParams` subclass (its
    class names the format); as a shortcut, ``fmt`` and the fields as keyword ``options``.
    ``goals``: a goals CSV (id,x,y,radius, or THÖR-MAGNI's day,goal,x,y) or a built-in set
    (``thor-exp1``, ``atc``), stored in the log; ``goals_units`` (m, cm, mm; default m, mm for
    THÖR-MAGNI) applies to a CSV; ``goals_radius`` [m] (default 0.5) is the radius of goals of a
    file without one and ``goals_day`` chooses the day of a THÖR-MAGNI goals file (default: from
    ``src``'s name, see :func:`~hsitool.ingest.goals.load_goals`).
    ``on_bad``: ``error`` (the first bad line raises :class:`~hsitool.errors.InputError`) or
    ``skip`` (bad lines are dropped and counted by reason). ``block_bytes`` sets the read block
    size (the output does not depend on it). A ROS 2 bag ``src`` is a folder. The output is
    written atomically; an existing ``out`` that is not an hsitool MCAP is refused unless
    ``force`` (:func:`hsitool.outputs.guard`).
    """
    from hsitool.ingest.goals import BUILTIN_GOALS, load_goals
    from hsitool.outputs import file_output, guard
    from hsitool.progress import progress

    src, out = Path(src), Path(out)
    if params is None:
        params = ingest_params(fmt or "", options)
    elif options or (fmt is not None and fmt != params.format):
        raise IngestError("give either a parameter object or fmt= and options, not both")
    if not isinstance(params, IngestParams):
        raise IngestError(f"format {params.format!r} is not converted ({', '.join(FORMATS)})")
    if params.format == "ros":
        from hsitool.ingest.ros import bag_kind

        bag_kind(src)  # a ROS 2 bag is a folder
    else:
        check_text_input(src)  # a regular file whose header lines end
    goals = params.goals
    goals_path = None if goals is None or str(goals) in BUILTIN_GOALS else goals
    if goals_path is not None and not Path(goals_path).is_file():
        names = ", ".join(sorted(BUILTIN_GOALS))
        raise not_a_file(goals_path, "goals file", f" (built-in goal sets: {names})")
    if goals_path is not None:
        check_text_input(goals_path)
    guard([file_output(out, "mcap")], [src, goals_path], force=force)
    ctx = ConvertContext()
    if params.goals is not None:
        ctx.goals = load_goals(
            params.goals,
            units=params.goals_units,
            radius=params.goals_radius,
            day=params.goals_day,
            source=src,
        )
        ctx.conversions.append(_goals_note(params.goals, ctx.goals))
    with progress(f"ingest {src.name}", total=input_bytes(src)) as bar:
        ctx.advance = bar.advance
        summary = CONVERTERS[params.format](src, out, ctx, params)
    return summary


def input_bytes(src: Path) -> int:
    """Bytes of the input file, or of every file of a ROS 2 bag folder."""
    if src.is_dir():
        return sum(p.stat().st_size for p in src.rglob("*") if p.is_file())
    return src.stat().st_size


def _goals_note(spec: str | Path, goals: pa.Table) -> str:
    """The conversion note of a goal set, from the metadata :func:`load_goals` attaches."""
    meta = {k.decode(): v.decode() for k, v in (goals.schema.metadata or {}).items()}
    note = f"goals: {Path(str(spec)).name} ({meta.get('units', 'm')} -> m"
    if "day" in meta:
        radius = goals.column("radius")[0].as_py() if goals.num_rows else ""
        note += f"; day {meta['day']}; radius {radius} m"
    return note + ")"
