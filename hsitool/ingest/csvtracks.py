"""Generic long-format track files (one row per agent-sample) to common-schema MCAP.

Columns are named (``--time Time``) or given as 0-based indices (``--time 0``); a header line is
detected (a first line that is not all numbers) unless forced. ``sep`` is one character, ``tab``
or ``whitespace`` (runs of blanks, as in ETH/UCY ``obsmat.txt``: frame, ped, x, z, y, vx, vz, vy,
no header). Positions and velocities are scaled from ``units`` to metres, time by ``time_scale``
(frame numbers at 25 fps: 0.04). Ids become ``<dataset>/<run>/<id>`` (numeric ids written as
integers: ``1.0000000e+00`` -> ``1``). Rows out of time order (files ordered by track, as most
derived datasets are) are detected and sorted by a bounded-memory external sort (``sort=None``,
the default: a first streaming pass stops at the first row going back in time, and the file is
read again through the sorter); ``sort=True`` sorts from the start, ``sort=False`` requires time
order (rows going back are an error, or dropped and counted with ``on_bad="skip"``).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.errors import InputError
from hsitool.ingest.common import (
    AgentIds,
    ConvertContext,
    kind_from_role,
    read_header_lines,
    unit_scale,
)
from hsitool.ingest.params import CsvIngest
from hsitool.ingest.textio import WHITESPACE, Block, all_numbers
from hsitool.ingest.textloop import (
    Layout,
    NotInTimeOrder,
    Order,
    RowPolicy,
    TextAdapter,
    convert_text,
)
from hsitool.ingest.writer import SourceInfo, WriteSummary

__all__ = ["CsvAdapter", "convert_csv"]

log = logging.getLogger(__name__)


_NUMERIC_ID = r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$"
_OPTIONAL = ("z", "vx", "vy", "heading", "speed", "direction")
#: Radians per unit of a direction-of-motion column.
DIRECTION_UNITS = {"rad": 1.0, "deg": float(np.pi / 180.0)}


def _sep(sep: str) -> str:
    if sep in ("tab", "\\t", "\t"):
        return "\t"
    if sep in ("whitespace", "space", "ws"):
        return WHITESPACE
    if len(sep) != 1:
        raise InputError(
            "--sep", f"separator must be one character, 'tab' or 'whitespace': {sep!r}"
        )
    return sep


def _split(text: str, sep: str) -> list[str]:
    return text.split() if sep == WHITESPACE else [f.strip().strip('"') for f in text.split(sep)]


def _resolve(src: Path, spec: str | int, names: list[str], role: str, has_header: bool) -> str:
    if isinstance(spec, int) or (isinstance(spec, str) and spec.isdigit() and spec not in names):
        idx = int(spec)
        if not 0 <= idx < len(names):
            raise InputError(
                src,
                f"column index {idx} out of range (the file has {len(names)})",
                line=1,
                field=role,
            )
        return names[idx]
    if spec not in names:
        where = "header" if has_header else "file (no header: give 0-based indices)"
        raise InputError(src, f"missing column {spec!r} in the {where}", line=1, field=role)
    return spec


def _distinct_columns(src: Path, col: dict[str, str]) -> None:
    """One column, one role: ``--time t --id t`` is a mistake, not a file to convert."""
    option = {"t": "--time", "agent_id": "--id", "kind": "--kind-col"}
    seen: dict[str, str] = {}
    for role, name in col.items():
        if name in seen:
            first, second = (option.get(r, f"--{r}") for r in (seen[name], role))
            raise InputError(
                src, f"column {name!r} is given for both {first} and {second}", line=1, field=name
            )
        seen[name] = role


def _normalise_ids(ids: pa.Array) -> pa.Array:
    """Numeric ids with an integral value become integer text; other ids stay as they are."""
    ids = pc.utf8_trim_whitespace(pc.cast(ids, pa.string()))
    numeric = pc.match_substring_regex(ids, _NUMERIC_ID)
    if not pc.any(numeric).as_py():
        return ids
    mask = numeric.to_numpy(zero_copy_only=False)
    vals = np.zeros(len(ids))
    vals[mask] = pc.cast(ids.filter(numeric), pa.float64()).to_numpy()
    integral = mask & (vals == np.round(vals)) & (np.abs(vals) < 2**53)
    if not integral.any():
        return ids
    as_int = pc.cast(pa.array(np.where(integral, vals, 0).astype(np.int64)), pa.string())
    return pc.if_else(pa.array(integral), as_int, ids)


def convert_csv(src: Path, out: Path, ctx: ConvertContext, params: CsvIngest) -> WriteSummary:
    """Stream a long-format track file into an MCAP log (``params.sort``: see the module
    docstring; None = detect).

    ``speed`` with ``direction`` columns (the layout ``time, id, x, y, speed, angle`` of many
    derived datasets) give vx = speed cos(direction), vy = speed sin(direction); speed in
    ``units`` per second, direction in ``direction_units`` (``rad`` or ``deg``), world frame.
    """
    if params.sort is not None:
        order: Order = "sort" if params.sort else "check"
        return convert_text(src, out, ctx, params, CsvAdapter(src, ctx, params, order))
    try:
        return convert_text(src, out, ctx, params, CsvAdapter(src, ctx, params, "detect"))
    except NotInTimeOrder as err:
        log.info(
            "%s: rows are not in time order (%s): sorting them (bounded-memory external sort; "
            "--sort skips this first pass)",
            src,
            err,
        )
    return convert_text(src, out, ctx, params, CsvAdapter(src, ctx, params, "sort"))


def _header(src: Path, delim: str, header: bool | None) -> tuple[list[str], int, int, bool]:
    """(column names, byte offset of the data, its first line, whether there is a header)."""
    skipped, first, after = read_header_lines(
        src, until=lambda s: bool(s.strip()), max_lines=1_000, what="non-empty line"
    )
    fields = _split(first, delim)
    if header is None:
        header = not all_numbers(fields)
    first_line = len(skipped) + 1
    if not header:
        names = [f"column_{i}" for i in range(len(fields))]
        return names, _line_start(src, first_line), first_line, False
    names = [f or f"_empty_{i}" for i, f in enumerate(fields)]
    if len(set(names)) != len(names):
        raise InputError(src, "duplicate column names in the header", line=first_line)
    return names, after, first_line + 1, True


def _columns(src: Path, params: CsvIngest, names: list[str], has_header: bool) -> dict[str, str]:
    """Role (t, agent_id, x, ...) -> column name, for every column given."""
    spec = {
        "t": params.time,
        "agent_id": params.id,
        "x": params.x,
        "y": params.y,
        "z": params.z,
        "vx": params.vx,
        "vy": params.vy,
        "heading": params.heading,
        "kind": params.kind_col,
        "speed": params.speed,
        "direction": params.direction,
    }
    role_of_opt = {"t": "time", "agent_id": "id", "kind": "kind-col"}
    col = {
        role: _resolve(src, s, names, role_of_opt.get(role, role), has_header)
        for role, s in spec.items()
        if s is not None
    }
    _distinct_columns(src, col)
    return col


def _types(col: dict[str, str]) -> dict[str, pa.DataType]:
    types: dict[str, pa.DataType] = {}
    for role, name in col.items():
        types[name] = pa.string() if role in ("agent_id", "kind") else pa.float64()
    if col["agent_id"] in (col["t"], col["x"], col["y"]):
        types[col["agent_id"]] = pa.string()
    return types


class CsvAdapter(TextAdapter):
    """The columns given by name or index; times scaled by ``time_scale``; ``order``: how time
    order is kept (``detect``: the first pass of ``sort=None``)."""

    def __init__(self, src: Path, ctx: ConvertContext, params: CsvIngest, order: Order) -> None:
        self.params = params
        self.scale = unit_scale(params.units)
        delim = _sep(params.sep)
        names, offset, data_line, has_header = _header(src, delim, params.header)
        col = self.col = _columns(src, params, names, has_header)
        types = _types(col)
        self.layout = Layout(
            names=tuple(names),
            types=types,
            include=tuple(dict.fromkeys(col.values())),
            delimiter=delim,
            start_offset=offset,
            first_line=data_line,
            quoting=delim != WHITESPACE,
        )
        optional = tuple(col[r] for r in _OPTIONAL if r in col)
        values = (col["x"], col["y"], *optional)
        self.policy = RowPolicy(
            required=tuple(col[r] for r in ("t", "agent_id", "x", "y")),
            time=col["t"],
            values=tuple(c for c in dict.fromkeys(values) if types[c] != pa.string()),
            nan_ok=optional,
            scale_hint="--time-scale 0.001"
            if params.time_scale == 1.0
            else f"a --time-scale 1000 times smaller than {params.time_scale!r}",
            order=order,
            order_hint="--sort sorts them",
            sort_run_rows=params.sort_run_rows,
        )
        run = params.run or src.stem
        self.source = self._source(src, ctx, run, sort=order == "sort")
        self.agent_ids = AgentIds(src, params.dataset, run, col["agent_id"], canon=_normalise_ids)

    def _source(self, src: Path, ctx: ConvertContext, run: str, *, sort: bool) -> SourceInfo:
        p, col = self.params, self.col
        conv = [
            f"time: source x {p.time_scale!r} -> s",
            f"positions and velocities: {p.units} -> m (x {self.scale!r})",
            f"agent_id = {p.dataset}/{run}/<{col['agent_id']}>",
            "columns: " + ", ".join(f"{k}={v}" for k, v in col.items()),
        ]
        if sort:
            conv.append("rows sorted by (t, source order)")
        if "speed" in col:
            conv.append(f"vx, vy = speed (cos, sin)(direction [{p.direction_units}])")
        return SourceInfo(
            dataset=p.dataset,
            source_file=src.name,
            converter="csv",
            run=run,
            conversions="; ".join([*conv, *ctx.conversions]),
        )

    def times(self, table: pa.Table) -> np.ndarray:
        t: np.ndarray = table.column(self.col["t"]).to_numpy() * self.params.time_scale
        return t

    def to_tracks(self, block: Block, table: pa.Table, t: np.ndarray) -> pa.RecordBatch:
        ids = self.agent_ids(table.column(self.col["agent_id"]), block.line_of_row)
        per_rad = DIRECTION_UNITS[self.params.direction_units]
        return _to_tracks(table, t, self.col, (self.scale, per_rad), ids, self.params.kind)


def _line_start(src: Path, line_no: int) -> int:
    offset = 0
    with open(src, "rb") as fh:
        for _ in range(line_no - 1):
            offset += len(fh.readline())
    return offset


def _to_tracks(
    table: pa.Table,
    t: np.ndarray,
    col: dict[str, str],
    scales: tuple[float, float],
    ids: pa.Array,
    kind: str,
) -> pa.RecordBatch:
    """Common-schema rows; ``scales``: metres per position unit, radians per direction unit;
    ``ids`` the rows' agent ids (:class:`~hsitool.ingest.common.AgentIds`)."""
    scale, per_rad = scales
    n = table.num_rows
    out: dict[str, pa.Array] = {
        "t": pa.array(t),
        "agent_id": ids,
    }
    if "kind" in col:
        roles = table.column(col["kind"]).combine_chunks()
        enc = pc.dictionary_encode(roles)
        mapped = pa.array([kind_from_role("", str(r)) for r in enc.dictionary.to_pylist()])
        out["kind"] = mapped.take(enc.indices)
    else:
        out["kind"] = pa.repeat(kind, n)

    def values(role: str) -> np.ndarray:
        arr: np.ndarray = table.column(col[role]).to_numpy(zero_copy_only=False)
        return arr.astype(np.float64)

    for role in ("x", "y", "z", "vx", "vy", "heading"):
        if role in col:
            out[role] = pa.array(values(role) if role == "heading" else values(role) * scale)
    if "speed" in col:
        speed, angle = values("speed") * scale, values("direction") * per_rad
        out["vx"], out["vy"] = pa.array(speed * np.cos(angle)), pa.array(speed * np.sin(angle))
    return pa.RecordBatch.from_pydict(out)
