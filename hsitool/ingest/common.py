"""Helpers shared by the converters: id namespacing, kinds, units, header lines, row accounting."""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.errors import InputError
from hsitool.ingest.schema import MAX_TIME_S
from hsitool.ingest.textio import Block
from hsitool.ingest.writer import TrackWriter

__all__ = [
    "UNIT_SCALE",
    "Advance",
    "AgentIds",
    "ConvertContext",
    "body_ids",
    "check_values",
    "column_stack",
    "drop_null_rows",
    "id_part",
    "kind_from_role",
    "namespaced_ids",
    "pad_trailing_columns",
    "read_header_lines",
    "require_rows",
    "unit_scale",
]

#: Control characters (C0, DEL, C1): never part of an agent name.
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")

#: Metres per source unit.
UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}

Advance = Callable[[int], None]


@dataclass
class ConvertContext:
    """What :func:`~hsitool.ingest.convert.convert` derives for a converter besides its
    parameter object: the goal set loaded, the progress callback, the goals' conversion note."""

    goals: pa.Table | None = None
    advance: Advance | None = None
    conversions: list[str] = field(default_factory=list)


def unit_scale(units: str) -> float:
    """Metres per unit for ``m``, ``cm`` or ``mm``."""
    try:
        return UNIT_SCALE[units]
    except KeyError:
        raise InputError("--units", f"unknown unit {units!r} (choose m, cm or mm)") from None


def id_part(text: str) -> str:
    """Make ``text`` safe as one part of a ``dataset/run/name`` id (no slashes, no blanks)."""
    cleaned = re.sub(r"[/\s]+", "_", text.strip())
    return cleaned or "_"


def namespaced_ids(dataset: str, run: str, names: pa.Array | pa.ChunkedArray) -> pa.Array:
    """``<dataset>/<run>/<name>`` for every name, as a dictionary array (ids repeat a lot).

    Slashes inside a name become ``_`` so an id always has exactly three parts.
    """
    prefix = f"{id_part(dataset)}/{id_part(run)}/"
    if isinstance(names, pa.ChunkedArray):
        names = names.combine_chunks()
    enc = names if pa.types.is_dictionary(names.type) else pc.dictionary_encode(names)
    names_part = pc.replace_substring(pc.cast(enc.dictionary, pa.string()), "/", "_")
    values = pc.binary_join_element_wise(prefix, names_part, "")
    return pa.DictionaryArray.from_arrays(enc.indices, values)


@dataclass
class AgentIds:
    """The agent ids of one conversion: ``<dataset>/<run>/<name>`` (:func:`namespaced_ids`),
    names first passed through ``canon`` (a CSV's trimming and integral numbers as integers).

    Two spellings of a name that would give one id (``a/b`` and ``a_b``, ``1`` and ``1.0``,
    `` ab`` and ``ab``, ``007`` and ``7``) are two agents that must not merge: the second is
    refused, naming its line (``line_of``), both spellings and the id they would share.
    """

    path: str | Path
    dataset: str
    run: str
    column: str
    canon: Callable[[pa.Array], pa.Array] | None = None
    spelling: dict[str, str] = field(default_factory=dict)

    def __call__(
        self, names: pa.Array | pa.ChunkedArray, line_of: Callable[[int], int] | None = None
    ) -> pa.Array:
        if isinstance(names, pa.ChunkedArray):
            names = names.combine_chunks()
        enc = names if pa.types.is_dictionary(names.type) else pc.dictionary_encode(names)
        raw = pc.cast(enc.dictionary, pa.string())
        canon = self.canon(raw) if self.canon is not None else raw
        prefix = f"{id_part(self.dataset)}/{id_part(self.run)}/"
        ids = pc.binary_join_element_wise(prefix, pc.replace_substring(canon, "/", "_"), "")
        codes = enc.indices.to_numpy(zero_copy_only=False)
        for local, (spelled, agent_id) in enumerate(
            zip(raw.to_pylist(), ids.to_pylist(), strict=True)
        ):
            if agent_id not in self.spelling and _CONTROL.search(spelled):
                rows = np.flatnonzero(codes == local)
                line = line_of(int(rows[0])) if line_of is not None and len(rows) else None
                raise InputError(
                    self.path,
                    f"agent name {spelled!r} holds a control character: a corrupt value, "
                    "not a name (ROS 1 payloads carry no checksum)",
                    line=line,
                    field=self.column,
                )
            first = self.spelling.setdefault(agent_id, spelled)
            if first == spelled:
                continue
            rows = np.flatnonzero(codes == local)
            if not len(rows):  # a dictionary entry no row uses
                continue
            line = line_of(int(rows[0])) if line_of is not None else None
            raise InputError(
                self.path,
                f"agent ids {first!r} and {spelled!r} would both become {agent_id!r}: "
                "distinct agents must keep distinct ids (rename one in the source)",
                line=line,
                field=self.column,
            )
        return pa.DictionaryArray.from_arrays(enc.indices, ids)


def body_ids(dataset: str, run: str, bodies: Sequence[str]) -> pa.Array:
    """``<dataset>/<run>/<body>`` for the bodies of a motion-capture run (THÖR, THÖR-MAGNI)."""
    return pa.array([f"{id_part(dataset)}/{id_part(run)}/{b}" for b in bodies])


def kind_from_role(name: str, role: str = "") -> str:
    """Agent kind from a body name and an optional role (THÖR, THÖR-MAGNI, CSV kind columns)."""
    text_role = role.strip().lower()
    if text_role in ("human", "robot", "object"):
        return text_role
    lname = name.lower()
    if "robot" in lname or "robot" in text_role or lname.startswith("citi"):
        return "robot"
    if re.fullmatch(r"lo\d*", lname) or text_role in ("lo", "object", "static", "obstacle"):
        return "object"
    return "human"


def read_header_lines(
    path: Path, *, until: Callable[[str], bool], max_lines: int, what: str
) -> tuple[list[str], str, int]:
    """Read text lines until ``until(line)``: (lines before it, that line, byte offset after).

    Raises :class:`InputError` for an empty file or when no such line appears in ``max_lines``.
    """
    lines: list[str] = []
    offset = 0
    with open(path, "rb") as fh:
        for number in range(1, max_lines + 1):
            raw = fh.readline()
            if not raw:
                if number == 1:
                    raise InputError(path, "empty file", line=1)
                raise InputError(path, f"file ends inside the header ({what})", line=number)
            offset += len(raw)
            try:
                text = raw.decode("utf-8-sig" if number == 1 else "utf-8").rstrip("\r\n")
            except UnicodeDecodeError:
                raise InputError(path, "not UTF-8 text", line=number) from None
            if until(text):
                return lines, text, offset
            lines.append(text)
    raise InputError(path, f"wrong header: no {what} in the first {max_lines} lines", line=1)


def pad_trailing_columns(path: Path, offset: int, names: list[str], delimiter: str) -> list[str]:
    """Names extended for empty trailing fields (exports ending each line with a delimiter)."""
    with open(path, "rb") as fh:
        fh.seek(offset)
        for raw in fh:
            text = raw.decode("utf-8", errors="replace").rstrip("\r\n")
            if not text.strip():
                continue
            fields = text.split(delimiter)
            extra = fields[len(names) :]
            if extra and all(not f.strip() for f in extra):
                return names + [f"_trailing_{i}" for i in range(len(extra))]
            return names
    return names


def drop_null_rows(
    block: Block, table: pa.Table, columns: list[str], on_bad: str, bad: Counter[str]
) -> pa.Table:
    """Rows with a null in a required column: an error naming the line, or dropped and counted."""
    mask = None
    for name in columns:
        col = table.column(name)
        if col.null_count:
            nulls = col.is_null()
            mask = nulls if mask is None else pc.or_(mask, nulls)
    if mask is None:
        return table
    arr = np.asarray(mask.to_numpy(zero_copy_only=False), dtype=bool)
    if on_bad == "error":
        row = int(np.argmax(arr))
        field_name = next(c for c in columns if table.column(c)[row].as_py() is None)
        raise InputError(block.path, "missing value", line=block.line_of_row(row), field=field_name)
    bad["missing_value"] += int(arr.sum())
    return table.filter(pa.array(~arr))


def _time_problem(value: float, scale_hint: str) -> str:
    if value != value:  # NaN
        return "time is not a number"
    if value in (np.inf, -np.inf):
        return f"time is {value!r}"
    if value < 0:
        return f"negative time {value!r} s (MCAP log times are unsigned; shift the clock)"
    msg = f"time {value!r} s is past the latest log time ({MAX_TIME_S:.3g} s, the year 2261)"
    if 1e11 <= value <= MAX_TIME_S * 1000:  # unix milliseconds (1973 .. 2261)
        msg += "; it looks like milliseconds"
        if scale_hint:
            msg += f": pass {scale_hint}"
    return msg


def check_values(
    path: str | Path,
    t: np.ndarray,
    coords: Mapping[str, np.ndarray],
    *,
    time_field: str,
    on_bad: str,
    bad: Counter[str],
    line_of: Callable[[int], int] | None = None,
    nan_ok: Sequence[str] = (),
    scale_hint: str = "",
) -> np.ndarray | None:
    """Check times (finite, >= 0, at most :data:`MAX_TIME_S` after scaling) and coordinates.

    ``t`` are the row times in seconds (already scaled), ``coords`` the numeric columns by field
    name; a coordinate must be finite, except NaN in the ``nan_ok`` fields (missing marker,
    absent velocity). With ``on_bad="error"`` the first bad row raises :class:`InputError` naming
    the line (``line_of(row)``) and field; with ``skip`` the bad rows are counted in ``bad``
    (``bad_time`` / ``bad_value``) and the keep mask is returned. None means every row is good.
    Call it before the time-order check, so a bad time does not make later rows "go back".
    ``scale_hint`` is the option that rescales times (``--time-scale 0.001``), for the message.
    """
    t = np.asarray(t, dtype=np.float64)
    bad_t = ~((t >= 0.0) & (t <= MAX_TIME_S))  # NaN compares False
    bad_c = np.zeros(len(t), dtype=bool)
    fields: list[tuple[str, np.ndarray]] = []
    for name, values in coords.items():
        v = np.asarray(values, dtype=np.float64)
        wrong: np.ndarray = np.isinf(v) if name in nan_ok else ~np.isfinite(v)
        if wrong.any():
            fields.append((name, wrong))
            bad_c |= wrong
    if not bad_t.any() and not bad_c.any():
        return None
    if on_bad == "error":
        row_t = int(np.argmax(bad_t)) if bad_t.any() else len(t)
        row_c = int(np.argmax(bad_c)) if bad_c.any() else len(t)
        row = min(row_t, row_c)
        line = line_of(row) if line_of is not None else None
        if row == row_t:
            msg = _time_problem(float(t[row]), scale_hint)
            raise InputError(path, msg, line=line, field=time_field)
        name = next(n for n, wrong in fields if wrong[row])
        raise InputError(path, "not a finite number", line=line, field=name)
    bad["bad_time"] += int(bad_t.sum())
    bad["bad_value"] += int((bad_c & ~bad_t).sum())
    keep: np.ndarray = ~(bad_t | bad_c)
    return keep


def require_rows(writer: TrackWriter, src: Path, line: int | None, empty: str) -> None:
    """A conversion that keeps no row is an error: ``empty`` when nothing was read, else the
    drop reasons (``--on-bad skip`` that dropped every row must not give an empty log)."""
    if writer.rows_read == 0:
        raise InputError(src, empty, line=line)
    if writer.rows_kept == 0:
        reasons = ", ".join(f"{k}={v}" for k, v in sorted(writer.dropped.items())) or "none"
        raise InputError(
            src, f"no row kept: all {writer.rows_read} rows read were dropped ({reasons})"
        )


def column_stack(table: pa.Table, names: Sequence[str]) -> np.ndarray:
    """The float columns ``names`` of ``table`` side by side: shape (rows, len(names))."""
    return np.stack([table.column(n).to_numpy(zero_copy_only=False) for n in names], axis=-1)
