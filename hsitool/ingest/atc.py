"""ATC shopping-centre tracks (Brščić et al. 2013): ``atc-YYYYMMDD.csv`` to common-schema MCAP.

The files have no header and 8 columns: time (unix s, ms decimals), person id, x, y, z [mm],
velocity [mm/s], angle of motion [rad], facing angle [rad]. One day is ~26 M rows, so the file is
streamed in bounded blocks. Velocity becomes ``vx, vy = v cos(motion), v sin(motion)`` in m/s,
``heading`` is the facing angle. Person ids reset daily: ids are ``atc/<YYYYMMDD>/<id>``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.errors import IngestError
from hsitool.ingest.common import ConvertContext, namespaced_ids
from hsitool.ingest.params import AtcIngest
from hsitool.ingest.textio import Block
from hsitool.ingest.textloop import Layout, RowPolicy, TextAdapter, convert_text
from hsitool.ingest.writer import SourceInfo, WriteSummary

__all__ = ["ATC_COLUMNS", "AtcAdapter", "atc_run_name", "convert_atc"]

ATC_COLUMNS = ("time", "person_id", "x", "y", "z", "velocity", "motion_angle", "facing_angle")
_VALUES = ("x", "y", "z", "velocity", "motion_angle", "facing_angle")
_TYPES: dict[str, pa.DataType] = {
    name: (pa.int64() if name == "person_id" else pa.float64()) for name in ATC_COLUMNS
}


def atc_run_name(path: Path) -> str:
    """The recording date ``YYYYMMDD`` from a file name such as ``atc-20121114.csv``."""
    m = re.search(r"(\d{8})", path.stem)
    return m.group(1) if m else path.stem


def convert_atc(src: Path, out: Path, ctx: ConvertContext, params: AtcIngest) -> WriteSummary:
    """Stream an ATC day file into an MCAP log at ``out``.

    ATC has no agent kinds: every person id is a human except those listed in ``params.robots``.
    """
    return convert_text(src, out, ctx, params, AtcAdapter(src, ctx, params))


class AtcAdapter(TextAdapter):
    """ATC's 8 headerless columns, every one required; times in unix seconds."""

    layout = Layout(names=ATC_COLUMNS, types=_TYPES, include=ATC_COLUMNS, delimiter=",")
    policy = RowPolicy(required=ATC_COLUMNS, time="time", values=_VALUES)
    empty = "empty file: no data rows"

    def __init__(self, src: Path, ctx: ConvertContext, params: AtcIngest) -> None:
        self.dataset, self.run = params.dataset, params.run or atc_run_name(src)
        try:
            self.robots = pa.array(sorted({int(r) for r in params.robots}), pa.int64())
        except ValueError as err:
            raise IngestError(
                f"robot ids must be ATC person ids (integers): {list(params.robots)}"
            ) from err
        self.source = SourceInfo(
            dataset=self.dataset,
            source_file=src.name,
            converter="atc",
            run=self.run,
            frame_rate_hz=None,
            conversions="; ".join(
                [
                    "x, y, z: mm -> m (x 0.001)",
                    "velocity: mm/s -> m/s; vx, vy = v cos(motion_angle), v sin(motion_angle)",
                    "heading = facing_angle (rad)",
                    f"agent_id = {self.dataset}/{self.run}/<person id>",
                    f"kind = robot for person ids {self.robots.to_pylist()}, else human",
                    *ctx.conversions,
                ]
            ),
            extra={"time": "unix seconds (UTC)"},
        )

    def times(self, table: pa.Table) -> np.ndarray:
        t: np.ndarray = table.column("time").to_numpy()
        return t

    def to_tracks(self, block: Block, table: pa.Table, t: np.ndarray) -> pa.RecordBatch:
        return _to_tracks(table, self.dataset, self.run, self.robots)


def _to_tracks(table: pa.Table, dataset: str, run: str, robots: pa.Array) -> pa.RecordBatch:
    """ATC columns (mm, mm/s) to the track schema (m, m/s, rad)."""
    n = table.num_rows
    kind: pa.Array = pa.repeat("human", n)
    if len(robots):
        is_robot = pc.is_in(table.column("person_id"), value_set=robots)
        kind = pc.if_else(is_robot, "robot", "human").combine_chunks()
    speed = table.column("velocity").to_numpy() * 0.001
    motion = table.column("motion_angle").to_numpy()
    return pa.RecordBatch.from_pydict(
        {
            "t": table.column("time").combine_chunks(),
            "agent_id": namespaced_ids(dataset, run, table.column("person_id")),
            "kind": kind,
            "x": pa.array(table.column("x").to_numpy() * 0.001),
            "y": pa.array(table.column("y").to_numpy() * 0.001),
            "z": pa.array(table.column("z").to_numpy() * 0.001),
            "vx": pa.array(speed * np.cos(motion)),
            "vy": pa.array(speed * np.sin(motion)),
            "heading": pc.cast(table.column("facing_angle"), pa.float64()).combine_chunks(),
        }
    )
