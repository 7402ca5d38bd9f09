"""The one block loop of the text formats: one row policy, every line counted once, the same
output whatever the block size, errors naming file, line and field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from hsitool.errors import InputError
from hsitool.ingest import read_metadata, read_tracks
from hsitool.ingest.common import ConvertContext, namespaced_ids
from hsitool.ingest.params import CsvIngest
from hsitool.ingest.textio import Block
from hsitool.ingest.textloop import Layout, NotInTimeOrder, Order, RowPolicy, TextAdapter
from hsitool.ingest.textloop import convert_text as run_loop
from hsitool.ingest.writer import SourceInfo

_NAMES = ("t", "id", "x", "y")
_PARAMS = CsvIngest(time="t", id="id", x="x", y="y")


class _Plain(TextAdapter):
    """t, id, x, y without header; rows whose x is 99 are refined away (reason ``odd``)."""

    def __init__(self, order: Order = "check") -> None:
        self.source = SourceInfo(dataset="d", source_file="f.csv", converter="test", run="r")
        types = {"t": pa.float64(), "id": pa.string(), "x": pa.float64(), "y": pa.float64()}
        self.layout = Layout(names=_NAMES, types=types, include=_NAMES, delimiter=",")
        self.policy = RowPolicy(required=_NAMES, time="t", values=("x", "y"), order=order)

    def times(self, table: pa.Table) -> np.ndarray:
        t: np.ndarray = table.column("t").to_numpy()
        return t

    def refine(self, table: pa.Table, t: np.ndarray, bad) -> tuple[pa.Table, np.ndarray]:
        odd = table.column("x").to_numpy() == 99
        bad["odd"] += int(odd.sum())
        return table.filter(pa.array(~odd)), t[~odd]

    def to_tracks(self, block: Block, table: pa.Table, t: np.ndarray) -> pa.RecordBatch:
        n = table.num_rows
        return pa.RecordBatch.from_pydict(
            {
                "t": pa.array(t),
                "agent_id": namespaced_ids("d", "r", table.column("id")),
                "kind": pa.repeat("human", n),
                "x": table.column("x").combine_chunks(),
                "y": table.column("y").combine_chunks(),
            }
        )


_LINES = [f"{k * 0.1:.1f},p{k % 3},{k},{-k}" for k in range(40)]
_BAD = list(_LINES)
_BAD[5] = "0.5,p2,,-5"  # null x: missing_value
_BAD[8] = "nan,p2,8,-8"  # pyarrow reads nan as null: missing_value
_BAD[11] = "-1,p2,11,-11"  # negative time: bad_time (not also time_goes_back)
_BAD[14] = "1.4,p2,inf,-14"  # bad_value
_BAD[17] = "1.7,p2,99,-17"  # the adapter's refinement
_BAD[20] = "0.2,p2,20,-20"  # goes back: time_goes_back
_BAD[23] = "2.3,p2,zz,-23"  # not a number: non_numeric (the block reader)


def _convert(tmp_path: Path, lines: list[str], params: CsvIngest, order: Order = "check"):
    src = tmp_path / "f.csv"
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / f"o{params.block_bytes}.mcap"
    return run_loop(src, out, ConvertContext(), params, _Plain(order)), out


@pytest.mark.parametrize("block_bytes", [1024, 16 << 20])
def test_each_bad_row_is_counted_once_by_its_first_reason(tmp_path: Path, block_bytes) -> None:
    params = CsvIngest(time="t", id="id", x="x", y="y", on_bad="skip", block_bytes=block_bytes)
    summary, out = _convert(tmp_path, _BAD * 8 if block_bytes == 1024 else _BAD, params)
    copies = 8 if block_bytes == 1024 else 1
    # copies 2..8 of the file go back in time as a whole (but their bad rows keep their reason)
    assert summary.rows_read == 40 * copies
    assert summary.dropped["missing_value"] == 2 * copies
    assert summary.dropped["bad_time"] == copies
    assert summary.dropped["bad_value"] == copies
    assert summary.dropped["odd"] == copies
    assert summary.dropped["non_numeric"] == copies
    assert summary.rows_written + sum(summary.dropped.values()) == summary.rows_read
    meta = read_metadata(out)
    assert int(meta["rows_dropped"]) == sum(summary.dropped.values())


def test_the_output_does_not_depend_on_the_block_size(tmp_path: Path) -> None:
    outs = []
    for block_bytes in (1024, 4096, 16 << 20):
        params = CsvIngest(time="t", id="id", x="x", y="y", on_bad="skip", block_bytes=block_bytes)
        _summary, out = _convert(tmp_path, _BAD * 20, params)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] == outs[2]


@pytest.mark.parametrize(
    ("row", "field", "text"),
    [
        (5, "x", "missing value"),
        (11, "t", "negative time"),
        (14, "x", "not a finite number"),
        (20, "t", "time goes back"),
        (23, "x", "not a number"),
    ],
)
def test_error_names_file_line_and_field(tmp_path: Path, row: int, field: str, text: str) -> None:
    lines = list(_LINES)
    lines[row] = _BAD[row]
    with pytest.raises(InputError) as err:
        _convert(tmp_path, lines, _PARAMS)
    assert (err.value.line, err.value.field) == (row + 1, field)
    assert text in str(err.value)
    assert not list(tmp_path.glob("*.mcap"))  # nothing half-written


def test_detect_raises_at_the_first_row_back_and_sort_orders(tmp_path: Path) -> None:
    lines = list(reversed(_LINES))
    with pytest.raises(NotInTimeOrder, match="line 2 goes back"):
        _convert(tmp_path, lines, _PARAMS, "detect")
    summary, out = _convert(tmp_path, lines, _PARAMS, "sort")
    assert summary.rows_written == 40 and not summary.dropped
    t = np.concatenate([b.column("t").to_numpy() for b in read_tracks(out)])
    assert np.all(np.diff(t) >= 0) and len(t) == 40
