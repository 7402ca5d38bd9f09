"""THÖR-MAGNI (2022) recordings to common-schema MCAP.

``THOR-Magni_<DDMMYY>_SC<k><A|B>_R<k>.csv``: 16 header rows ``KEY,values`` (FILE_ID, ...,
N_BODIES, BODY_NAMES, BODY_ROLES, ...), a column header ``Frame, Time, <Body> - k X|Y|Z, ...,
<Body> Centroid_X|Y|Z, <Body> R0..R8, gaze ...`` and one line per frame at 100 Hz, in mm. Only
``Frame``, ``Time`` and the centroid columns are read. Kinds follow BODY_ROLES / names
(DARKO_Robot -> robot, LO1 -> object, helmets -> human). Repeated ``Frame`` rows are dropped
and counted (``duplicate_frame``); a body without a centroid at a frame is ``no_position``.
Row accounting counts one candidate state per body and frame.

The LHMP challenge's **tracklet files** (``challenge_Scenario_<k>_tracklets_<f>Hz.csv``: one
header line ``Time, frame_id, x, y, z, ag_id, data_label, ..., tracklet_id`` and one row per
tracklet and frame, in metres, sorted by agent) are recognised by that header and read as
long-format tracks: one agent per ``tracklet_id`` (the helmet ids ``ag_id`` are shared by
different people at one time), the kind from ``data_label`` (its role), sorted into time
order (:mod:`hsitool.ingest.csvtracks`).
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow as pa

from hsitool.errors import InputError
from hsitool.ingest.common import (
    ConvertContext,
    body_ids,
    column_stack,
    kind_from_role,
    read_header_lines,
)
from hsitool.ingest.params import MagniIngest
from hsitool.ingest.textio import Block
from hsitool.ingest.textloop import BodyFrames, TextAdapter, convert_text, frame_rows
from hsitool.ingest.writer import SourceInfo, WriteSummary

__all__ = ["MagniAdapter", "convert_magni", "magni_run_name", "parse_magni_header"]


def magni_run_name(src: Path) -> str:
    """``120522_SC1A_R1`` from ``THOR-Magni_120522_SC1A_R1.csv``."""
    return re.sub(r"^THOR-Magni_", "", src.stem, flags=re.IGNORECASE)


def _values(parts: list[str]) -> list[str]:
    vals = [p.strip() for p in parts if p.strip()]
    if len(vals) == 1 and " " in vals[0]:
        vals = vals[0].split()
    return vals


def parse_magni_header(src: Path) -> tuple[dict[str, list[str]], list[str], int, int]:
    """(header keys, column names, byte offset of the data, first data line number)."""
    lines, header, offset = read_header_lines(
        src,
        until=lambda s: s.split(",", 1)[0].strip().strip('"') == "Frame",
        max_lines=64,
        what="'Frame,Time' column line",
    )
    keys: dict[str, list[str]] = {}
    for number, text in enumerate(lines, start=1):
        key, *rest = text.split(",")
        key = key.strip().strip('"')
        if not re.fullmatch(r"[A-Z][A-Z0-9_]*", key):
            raise InputError(
                src, f"wrong header: {key[:30]!r} is not a THÖR-MAGNI key", line=number
            )
        keys[key] = _values(rest)
    for need in ("N_BODIES", "BODY_NAMES"):
        if need not in keys:
            raise InputError(
                src, f"wrong header: no {need} row (not a THÖR-MAGNI CSV)", line=1, field=need
            )
    names = [n.strip().strip('"') for n in header.split(",")]
    return keys, names, offset, len(lines) + 2


#: the columns that make a CSV a THÖR-MAGNI tracklet file (the LHMP challenge's layout)
TRACKLET_COLUMNS = ("Time", "x", "y", "z", "ag_id", "data_label", "tracklet_id")


def is_tracklet_file(src: Path) -> bool:
    """Whether ``src``'s first line is the column header of a THÖR-MAGNI tracklet file."""
    try:
        with open(src, encoding="utf-8", errors="replace") as fh:
            first = fh.readline(65_536)
    except OSError:
        return False  # the converter's own reading names the problem
    names = {c.strip().strip('"') for c in first.split(",")}
    return set(TRACKLET_COLUMNS) <= names


def convert_magni(src: Path, out: Path, ctx: ConvertContext, params: MagniIngest) -> WriteSummary:
    """Stream a THÖR-MAGNI CSV (a recording, or a challenge tracklet file) into an MCAP log."""
    if is_tracklet_file(src):
        return _convert_tracklets(src, out, ctx, params)
    return convert_text(src, out, ctx, params, MagniAdapter(src, ctx, params))


def _convert_tracklets(
    src: Path, out: Path, ctx: ConvertContext, params: MagniIngest
) -> WriteSummary:
    """A tracklet file as long-format tracks: agent = tracklet, kind = role, metres."""
    from dataclasses import fields

    from hsitool.ingest.csvtracks import convert_csv
    from hsitool.ingest.params import CsvIngest, IngestParams

    common = {f.name: getattr(params, f.name) for f in fields(IngestParams) if f.init}
    csv = CsvIngest(
        **common,
        time="Time",
        id="tracklet_id",
        x="x",
        y="y",
        z="z",
        kind_col="data_label",
        units="m",
    )
    return convert_csv(src, out, ctx, csv)


def _body_count(src: Path, keys: dict[str, list[str]]) -> int:
    """N_BODIES, which must agree with BODY_NAMES."""
    try:
        n_bodies = int(keys["N_BODIES"][0])
    except (ValueError, IndexError):
        raise InputError(src, "N_BODIES is not an integer", field="N_BODIES") from None
    if n_bodies != len(keys["BODY_NAMES"]):
        raise InputError(
            src,
            f"N_BODIES is {n_bodies} but BODY_NAMES lists {len(keys['BODY_NAMES'])}",
            field="BODY_NAMES",
        )
    return n_bodies


def _centroid_columns(src: Path, names: list[str], bodies: list[str], line: int) -> list[list[str]]:
    """The X, Y, Z centroid columns of each body (after Frame and Time), checked present."""
    for col in ("Frame", "Time"):
        if col not in names:
            raise InputError(src, f"missing column {col!r}", line=line, field=col)
    cols = [[f"{b} Centroid_{axis}" for axis in "XYZ"] for b in bodies]
    for col in (c for xyz in cols for c in xyz):
        if col not in names:
            raise InputError(src, "missing centroid column", line=line, field=col)
    return cols


class MagniAdapter(TextAdapter):
    """Frame, Time and the bodies' centroids [mm]; repeated frames dropped (``refine``)."""

    empty = "no data lines after the header"

    def __init__(self, src: Path, ctx: ConvertContext, params: MagniIngest) -> None:
        keys, names, offset, first_line = parse_magni_header(src)
        bodies = keys["BODY_NAMES"]
        roles = keys.get("BODY_ROLES", [])
        n_bodies = _body_count(src, keys)
        self.xyz_cols = _centroid_columns(src, names, bodies, first_line - 1)
        self.layout, self.policy = frame_rows(
            src,
            names,
            [c for xyz in self.xyz_cols for c in xyz],
            delimiter=",",
            offset=offset,
            first_line=first_line,
            bodies=n_bodies,
        )
        dataset, run = params.dataset, params.run or magni_run_name(src)
        self.source = SourceInfo(
            dataset=dataset,
            source_file=src.name,
            converter="thor-magni",
            run=run,
            frame_rate_hz=100.0,
            conversions="; ".join(
                [
                    "<Body> Centroid_X|Y|Z: mm -> m (x 0.001)",
                    "repeated Frame rows dropped (duplicate_frame)",
                    f"agent_id = {dataset}/{run}/<body>",
                    *ctx.conversions,
                ]
            ),
            extra={
                "body_roles": ",".join(f"{b}={r}" for b, r in zip(bodies, roles, strict=False)),
                "file_id": ",".join(keys.get("FILE_ID", [])),
                "time": "seconds from recording start",
            },
        )
        self.ids = body_ids(dataset, run, bodies)
        self.kinds = pa.array(
            [kind_from_role(b, roles[i] if i < len(roles) else "") for i, b in enumerate(bodies)]
        )
        self.last_frame: float | None = None

    def times(self, table: pa.Table) -> np.ndarray:
        t: np.ndarray = table.column("Time").to_numpy()
        return t

    def refine(
        self, table: pa.Table, t: np.ndarray, bad: Counter[str]
    ) -> tuple[pa.Table, np.ndarray]:
        """Rows repeating the previous row's Frame (also across blocks): ``duplicate_frame``."""
        frame = table.column("Frame").to_numpy()
        if not len(frame):
            return table, t
        prev = np.r_[np.nan if self.last_frame is None else self.last_frame, frame[:-1]]
        dup = frame == prev
        self.last_frame = float(frame[-1])
        if not dup.any():
            return table, t
        bad["duplicate_frame"] += int(dup.sum())
        return table.filter(pa.array(~dup)), t[~dup]

    def to_tracks(self, block: Block, table: pa.Table, t: np.ndarray) -> BodyFrames:
        pos = np.stack([column_stack(table, cols) for cols in self.xyz_cols], axis=1) * 0.001
        valid = np.asarray(np.isfinite(pos).all(axis=-1), dtype=bool)
        return BodyFrames(t, pos, valid, self.ids, self.kinds, lost="no_position")
