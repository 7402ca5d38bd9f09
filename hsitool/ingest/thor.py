"""THÖR (Örebro 2019) runs to common-schema MCAP: Qualisys marker TSV or the MATLAB ``.mat``.

TSV: a Qualisys Track Manager 3D export as QTM writes it: header lines ``KEY<TAB>values`` (the
documented keys FILE_VERSION, NO_OF_FRAMES, NO_OF_CAMERAS, NO_OF_MARKERS, FREQUENCY, NO_OF_ANALOG,
ANALOG_FREQUENCY, DESCRIPTION, TIME_STAMP (date, then seconds since the PC started), DATA_INCLUDED,
EVENT rows, MARKER_NAMES, TRAJECTORY_TYPES; optional ones may be absent), a column header
``Frame, Time, <Body> - k X|Y|Z, ...`` (QTM may end it with a TAB the data lines lack) and one
line per frame (100 Hz in THÖR), LF or CRLF, positions in mm with ``0.000`` or an empty field for
a missing marker. A body's position is the mean of its valid markers (a body with none at a frame
is dropped and counted as ``no_valid_marker``); a marker without a ``<Body> - k`` label
(unlabelled trajectories such as ``New 0000``) is a body of its own. 6DOF exports (DATA_INCLUDED
6D) are refused with a pointer to the 3D export or the MAT file.

MAT: ``<run>.RigidBodies.Name`` / ``.Positions`` (bodies x 3 x frames, mm, NaN when lost) and
``.FrameRate``; classic MAT files are read with scipy, v7.3 (HDF5) with h5py. Frames whose body is
lost are dropped and counted as ``body_lost``.

Citi_1 is the robot; L_frame, Velodyne and Helmet_1 (unused in the experiments) are not agents
unless ``keep_bodies``. Row accounting counts one candidate state per kept body and frame.
"""

from __future__ import annotations

import logging
import math
import re
from pathlib import Path

import numpy as np
import pyarrow as pa

from hsitool.errors import InputError, not_a_file
from hsitool.ingest.common import (
    ConvertContext,
    body_ids,
    column_stack,
    kind_from_role,
    read_header_lines,
    require_rows,
)
from hsitool.ingest.params import ThorIngest
from hsitool.ingest.schema import MAX_TIME_S
from hsitool.ingest.textio import Block
from hsitool.ingest.textloop import BodyFrames, TextAdapter, convert_text, frame_rows
from hsitool.ingest.writer import SourceInfo, TrackWriter, WriteSummary

log = logging.getLogger(__name__)

__all__ = [
    "NOT_AGENTS",
    "ThorAdapter",
    "convert_thor",
    "convert_thor_mat",
    "convert_thor_tsv",
    "thor_kind",
]


#: Bodies that are not agents in THÖR (kept with ``keep_bodies``).
NOT_AGENTS = frozenset({"L_frame", "Velodyne", "Helmet_1"})
_MARKER = re.compile(r"^(?P<marker>.+) (?P<axis>[XYZ])$")
_MAT_BATCH_FRAMES = 50_000
#: Time steps of the first lines that give the Time column's rate (see _time_column_rate).
_RATE_STEPS = 10_000


def thor_kind(body: str) -> str:
    """Agent kind of a THÖR body: Citi_* robot, L_frame / Velodyne object, helmets human."""
    if body in ("L_frame", "Velodyne"):
        return "object"
    return kind_from_role(body)


def _run_name(src: Path) -> str:
    return re.sub(r"_6D$", "", src.stem)


def convert_thor(src: Path, out: Path, ctx: ConvertContext, params: ThorIngest) -> WriteSummary:
    """Convert a THÖR run, ``.tsv`` or ``.mat`` by suffix."""
    if src.suffix.lower() == ".mat":
        return convert_thor_mat(src, out, ctx, params)
    return convert_thor_tsv(src, out, ctx, params)


def _header_keys(src: Path, lines: list[str]) -> dict[str, list[str]]:
    """``KEY<TAB>values`` header lines by key (EVENT rows: one entry per event)."""
    keys: dict[str, list[str]] = {}
    for number, text in enumerate(lines, start=1):
        if not text.strip():
            continue
        key, *values = text.split("\t")
        if not re.fullmatch(r"[A-Z][A-Z0-9_]*", key.strip()):
            raise InputError(src, f"wrong header: {key[:30]!r} is not a Qualisys key", line=number)
        if key.strip() == "EVENT":  # one row per event: name, frame, time
            keys.setdefault("EVENT", []).append("\t".join(v.strip() for v in values))
            continue
        keys[key.strip()] = [v.strip() for v in values]
    return keys


def _parse_tsv_header(src: Path) -> tuple[dict[str, list[str]], list[str], int, int]:
    def is_columns(text: str) -> bool:
        return text.split("\t", 1)[0].strip() == "Frame"

    lines, header, offset = read_header_lines(
        src, until=is_columns, max_lines=64, what="'Frame<TAB>Time' column line"
    )
    keys = _header_keys(src, lines)
    if "NO_OF_FRAMES" not in keys:
        raise InputError(src, "wrong header: no NO_OF_FRAMES line (not a Qualisys TSV)", line=1)
    included = (keys.get("DATA_INCLUDED") or ["3D"])[0].upper()
    if included != "3D":
        number = next(i for i, t in enumerate(lines, 1) if t.startswith("DATA_INCLUDED"))
        raise InputError(
            src,
            f"a QTM {included} export: only 3D marker exports are read (export 3D from QTM, "
            "or convert the run's .mat file)",
            line=number,
            field="DATA_INCLUDED",
        )
    names = [n.strip() for n in header.split("\t")]
    while names and not names[-1]:  # QTM ends the column header with a TAB, data lines not
        names.pop()
    return keys, names, offset, len(lines) + 2


def convert_thor_tsv(src: Path, out: Path, ctx: ConvertContext, params: ThorIngest) -> WriteSummary:
    """Stream a Qualisys marker TSV into an MCAP log."""
    return convert_text(src, out, ctx, params, ThorAdapter(src, ctx, params))


def _markers(src: Path, names: list[str], line: int) -> dict[str, dict[str, dict[str, str]]]:
    """body -> marker -> axis -> column, every marker with its X, Y and Z columns."""
    markers: dict[str, dict[str, dict[str, str]]] = {}
    for name in names:
        m = _MARKER.match(name)
        if m:
            body = m.group("marker").split(" - ")[0].strip()  # unlabelled: the marker itself
            markers.setdefault(body, {}).setdefault(m.group("marker"), {})[m.group("axis")] = name
    for body, marks in markers.items():
        for marker, axes in marks.items():
            missing = next((a for a in "XYZ" if a not in axes), None)
            if missing is not None:
                raise InputError(
                    src, f"missing column for body {body}", line=line, field=f"{marker} {missing}"
                )
    return markers


class ThorAdapter(TextAdapter):
    """Frame, Time and the marker columns of the agent bodies [mm]; a body's position is the
    mean of its valid markers at a frame."""

    empty = "no data lines after the header"

    def __init__(self, src: Path, ctx: ConvertContext, params: ThorIngest) -> None:
        self.src, self.on_bad = src, params.on_bad
        self.keys, names, offset, first_line = _parse_tsv_header(src)
        if "Time" not in names:
            raise InputError(src, "missing column 'Time'", line=first_line - 1, field="Time")
        markers = _markers(src, names, first_line - 1)
        self.bodies = [b for b in markers if params.keep_bodies or b not in NOT_AGENTS]
        if not self.bodies:
            raise InputError(src, "no marker columns of agent bodies", line=first_line - 1)
        self.layout, self.policy = frame_rows(
            src,
            names,
            [col for b in self.bodies for axes in markers[b].values() for col in axes.values()],
            delimiter="\t",
            offset=offset,
            first_line=first_line,
            bodies=len(self.bodies),
        )
        self.source = self._source(src, ctx, params, sorted(set(markers) - set(self.bodies)))
        self.ids = body_ids(params.dataset, self.source.run, self.bodies)
        self.kinds = pa.array([thor_kind(b) for b in self.bodies])
        self.marker_cols = {
            b: [[axes[a] for a in "XYZ"] for axes in markers[b].values()] for b in self.bodies
        }
        self.steps: list[np.ndarray] = []

    def _source(
        self, src: Path, ctx: ConvertContext, params: ThorIngest, excluded: list[str]
    ) -> SourceInfo:
        run = params.run or _run_name(src)
        keys = self.keys
        return SourceInfo(
            dataset=params.dataset,
            source_file=src.name,
            converter="thor-tsv",
            run=run,
            frame_rate_hz=_float_or_none((keys.get("FREQUENCY") or [""])[0]),
            conversions="; ".join(
                [
                    "marker X, Y, Z: mm -> m (x 0.001); 0.000 = missing marker",
                    "body position = mean of its valid markers",
                    f"agent_id = {params.dataset}/{run}/<body>",
                    *ctx.conversions,
                ]
            ),
            extra={
                "excluded_bodies": ",".join(excluded),
                "time": "seconds from run start",
                "qtm_time_stamp": (keys.get("TIME_STAMP") or [""])[0],
                "qtm_events": str(len(keys.get("EVENT", []))),
            },
        )

    def times(self, table: pa.Table) -> np.ndarray:
        t: np.ndarray = table.column("Time").to_numpy()
        return t

    def to_tracks(self, block: Block, table: pa.Table, t: np.ndarray) -> BodyFrames:
        if sum(len(d) for d in self.steps) < _RATE_STEPS:
            self.steps.append(np.diff(t))
        n = table.num_rows
        pos = np.zeros((n, len(self.bodies), 3))
        valid = np.zeros((n, len(self.bodies)), dtype=bool)
        for j, body in enumerate(self.bodies):
            xyz = np.stack(
                [column_stack(table, marker) for marker in self.marker_cols[body]], axis=1
            )  # (n, markers, 3)
            ok = np.isfinite(xyz).all(axis=-1) & (xyz != 0.0).any(axis=-1)
            count = ok.sum(axis=1)
            total = np.where(ok[..., None], xyz, 0.0).sum(axis=1)
            valid[:, j] = count > 0
            with np.errstate(invalid="ignore", divide="ignore"):
                pos[:, j] = total / count[:, None] * 0.001
        return BodyFrames(t, pos, valid, self.ids, self.kinds, lost="no_valid_marker")

    def finish(self, writer: TrackWriter) -> None:
        """The header's NO_OF_FRAMES against the lines read; the rate from the Time column."""
        _check_frame_count(self.src, self.keys, writer, len(self.bodies), self.on_bad)
        rate = self.source.frame_rate_hz
        self.source.frame_rate_hz = _time_column_rate(self.src, rate, self.steps, self.source.extra)


def _check_frame_count(
    src: Path, keys: dict[str, list[str]], writer: TrackWriter, n_bodies: int, on_bad: str
) -> None:
    """The data lines read against the header's NO_OF_FRAMES: a file cut at a line end parses
    cleanly, only the count tells. Fewer lines: an error with ``on_bad="error"``, else the
    missing frames' states are counted as read and dropped (``frame_missing``); more: an error
    with ``error``, else a warning."""
    text = (keys.get("NO_OF_FRAMES") or [""])[0]
    try:
        declared = int(text)
    except ValueError:
        raise InputError(
            src, f"NO_OF_FRAMES {text[:20]!r} is not a whole number", field="NO_OF_FRAMES"
        ) from None
    lines = writer.rows_read // max(n_bodies, 1)
    if lines == declared:
        return
    msg = f"NO_OF_FRAMES declares {declared} frames, the file has {lines} data lines"
    if on_bad == "error":
        why = "the file may be cut short" if lines < declared else "more lines than declared"
        raise InputError(src, f"{msg} ({why}; --on-bad skip reads what is there)")
    log.warning("%s: %s", src, msg)
    if lines < declared:
        writer.count_read((declared - lines) * n_bodies)
        writer.count_dropped("frame_missing", (declared - lines) * n_bodies)


def _time_column_rate(
    src: Path, header_rate: float | None, steps: list[np.ndarray], extra: dict[str, str]
) -> float | None:
    """The log's frame rate: the header's FREQUENCY when the Time column agrees with it (its
    median step within 1 %) or when it is absent (None: unknown), else the Time column's,
    with a warning and the header's value kept in ``extra.header_frequency``: the log's times
    are the Time column's, so a rate that contradicts them (``FREQUENCY 1e-12`` over 100 Hz
    lines) would mislead every later stage."""
    diffs = np.concatenate(steps) if steps else np.zeros(0)
    diffs = diffs[diffs > 0]
    if header_rate is None or not len(diffs):  # unknown: features measure the Time column
        return header_rate
    time_rate = float(1.0 / np.median(diffs))
    if abs(header_rate / time_rate - 1.0) <= 0.01:
        return header_rate
    extra["header_frequency"] = repr(header_rate)
    log.warning(
        "%s: FREQUENCY %g Hz contradicts the Time column (median step %.6g s = %.6g Hz): the "
        "log's rate is the Time column's (its times are)",
        src,
        header_rate,
        1.0 / time_rate,
        time_rate,
    )
    return round(time_rate, 6)


def _float_or_none(text: str) -> float | None:
    """A positive finite rate from header text, else None (unknown)."""
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and value > 0 else None


def _load_mat(src: Path) -> tuple[list[str], np.ndarray, float]:
    """(body names, positions (bodies, 3, frames) in mm, frame rate) from a THÖR MAT file."""
    import h5py

    if not src.is_file():
        raise not_a_file(src)
    try:
        if h5py.is_hdf5(src):
            return _load_mat_v73(src)
        import scipy.io

        data = scipy.io.loadmat(src, simplify_cells=True)
    except InputError:
        raise
    except Exception as err:  # scipy raises ValueError, TypeError, OSError... on bad files
        raise InputError(src, f"unreadable MAT file ({type(err).__name__}: {err})") from err
    for key, value in data.items():
        if key.startswith("__") or not isinstance(value, dict):
            continue
        bodies = value.get("RigidBodies")
        if isinstance(bodies, dict) and "Positions" in bodies and "Name" in bodies:
            names = [str(n) for n in np.atleast_1d(bodies["Name"])]
            pos = np.asarray(bodies["Positions"], dtype=np.float64)
            if pos.ndim == 2:
                pos = pos[None]
            rate = float(np.asarray(value.get("FrameRate", 100.0)).ravel()[0])
            return names, pos, rate
    raise InputError(
        src, "no struct with RigidBodies.Name/Positions in the MAT file", field="RigidBodies"
    )


def _load_mat_v73(src: Path) -> tuple[list[str], np.ndarray, float]:
    import h5py

    with h5py.File(src, "r") as f:
        for key in f:
            grp = f[key]
            if not isinstance(grp, h5py.Group) or "RigidBodies" not in grp:
                continue
            rb = grp["RigidBodies"]
            pos = np.asarray(rb["Positions"][()], dtype=np.float64).T  # MATLAB order
            names = []
            for ref in np.asarray(rb["Name"][()]).ravel():
                chars = np.asarray(f[ref][()]).ravel()
                names.append("".join(chr(int(c)) for c in chars))
            rate = (
                float(np.asarray(grp["FrameRate"][()]).ravel()[0]) if "FrameRate" in grp else 100.0
            )
            return names, pos, rate
    raise InputError(src, "no struct with RigidBodies in the MAT (v7.3) file", field="RigidBodies")


def _check_mat_rate(src: Path, n_frames: int, rate: float) -> None:
    """FrameRate positive and finite, and every frame time within the log range."""
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(src, f"FrameRate {rate!r} is not a positive number", field="FrameRate")
    last = (n_frames - 1) / rate if n_frames else 0.0
    if last > MAX_TIME_S:
        raise InputError(
            src,
            f"FrameRate {rate!r} Hz puts frame {n_frames} at {last:.3g} s, past the latest log "
            f"time ({MAX_TIME_S:.3g} s)",
            field="FrameRate",
        )


def _mat_source(
    src: Path, ctx: ConvertContext, params: ThorIngest, rate: float, excluded: list[str]
) -> SourceInfo:
    run = params.run or _run_name(src)
    return SourceInfo(
        dataset=params.dataset,
        source_file=src.name,
        converter="thor-mat",
        run=run,
        frame_rate_hz=rate,
        conversions="; ".join(
            [
                "RigidBodies.Positions: mm -> m (x 0.001); NaN = body lost",
                f"t = frame index / FrameRate ({rate} Hz)",
                f"agent_id = {params.dataset}/{run}/<body>",
                *ctx.conversions,
            ]
        ),
        extra={"excluded_bodies": ",".join(excluded), "time": "seconds from run start"},
    )


def _check_finite(src: Path, part: np.ndarray, bodies: list[str], start: int) -> None:
    """NaN is a lost body, an infinite position a corrupt file (``on_bad="error"``)."""
    if np.isinf(part).any():
        frame, body, _axis = (int(i[0]) for i in np.nonzero(np.isinf(part)))
        raise InputError(
            src,
            f"infinite position of body {bodies[body]} at frame {start + frame + 1}",
            field="RigidBodies.Positions",
        )


def convert_thor_mat(src: Path, out: Path, ctx: ConvertContext, params: ThorIngest) -> WriteSummary:
    """Convert the rigid bodies of a THÖR MAT file into an MCAP log."""
    names, pos, rate = _load_mat(src)
    if pos.ndim != 3 or pos.shape[0] != len(names) or pos.shape[1] != 3:
        raise InputError(
            src,
            f"RigidBodies.Positions has shape {pos.shape}, expected bodies x 3 x frames "
            f"with {len(names)} bodies",
            field="RigidBodies.Positions",
        )
    keep = [j for j, b in enumerate(names) if params.keep_bodies or b not in NOT_AGENTS]
    bodies = [names[j] for j in keep]
    source = _mat_source(src, ctx, params, rate, sorted(set(names) - set(bodies)))
    ids = body_ids(params.dataset, source.run, bodies)
    kinds = pa.array([thor_kind(b) for b in bodies])
    n_frames = pos.shape[2]
    _check_mat_rate(src, n_frames, rate)
    size = src.stat().st_size
    with TrackWriter(out, source, goals=ctx.goals, on_bad=params.on_bad) as writer:
        for start in range(0, n_frames, _MAT_BATCH_FRAMES):
            stop = min(start + _MAT_BATCH_FRAMES, n_frames)
            part = np.transpose(pos[keep, :, start:stop], (2, 0, 1)) * 0.001  # frames, bodies, 3
            valid = np.asarray(np.isfinite(part).all(axis=-1), dtype=bool)
            if params.on_bad == "error":
                _check_finite(src, part, bodies, start)
            t = np.arange(start, stop) / rate
            writer.count_read(part.shape[0] * len(bodies))
            writer.count_dropped("body_lost", int((~valid).sum()))
            writer.write_batch(BodyFrames(t, part, valid, ids, kinds, "body_lost").batch())
            if ctx.advance is not None:  # progress over the file's bytes, by frames done
                ctx.advance(int(size * (stop - start) / max(n_frames, 1)))
        require_rows(writer, src, None, "no frames in RigidBodies.Positions")
    return writer.summary
