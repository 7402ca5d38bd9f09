"""Fault class 5: a features folder is checked against its declared schema on every read.

The folder is made by the real features stage from the repository's sample log, then damaged:
stray files, empty / garbage part files, missing or mistyped columns, null ids, NaN, duplicated
rows. Each damage is either ignored (non-data files) or one InputError naming file and column.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from hsitool.errors import FeaturesError, InputError
from hsitool.features import load_features
from hsitool.features.store import BASE_SCHEMA, REQUIRED_COLUMNS, declared_schema, part_files

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: shared fault helpers
from ingest.faults import assert_fault, run_main

from hsitool.features.params import FeatureParams

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "human_goal_thor.mcap"


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from hsitool.features import compute_features

    out = tmp_path_factory.mktemp("feat") / "feat"
    compute_features(SAMPLE, out, FeatureParams(scenario="human-goal", subsample="static:10"))
    return out


@pytest.fixture
def feat(made: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "feat"
    shutil.copytree(made, copy)
    return copy


def _part(feat: Path) -> Path:
    return part_files(feat)[0]


def _rewrite(feat: Path, change) -> Path:  # type: ignore[no-untyped-def]
    path = _part(feat)
    pq.write_table(change(pq.read_table(path)), path)
    return path


def test_schema_is_declared_once() -> None:
    from hsitool.features import segment

    assert segment.BASE_SCHEMA is BASE_SCHEMA
    assert set(REQUIRED_COLUMNS) == {"agent_id", "segment", "t"}
    assert set(BASE_SCHEMA.names) <= set(declared_schema().names)


def test_written_folder_matches_declaration(feat: Path) -> None:
    table = load_features(feat)
    assert table.num_rows > 0
    for f in BASE_SCHEMA:
        assert table.schema.field(f.name).type == f.type


def test_non_data_files_are_ignored(feat: Path) -> None:
    ref = load_features(feat)
    (feat / "features" / "README.txt").write_text("notes\n")
    (_part(feat).parent / "README.txt").write_text("notes\n")
    (_part(feat).parent / ".part-00000.parquet.tmp").write_bytes(b"half")
    (feat / "features" / "dataset=notes").mkdir()
    (feat / "features" / "dataset=notes" / "todo.md").write_text("x")
    assert load_features(feat).equals(ref)


@pytest.mark.parametrize("content", [b"", b"PAR1 this is not parquet PAR1", b"\x00" * 100])
def test_empty_or_garbage_part_file(feat: Path, capsys, content: bytes) -> None:
    bad = _part(feat).parent / "part-99999.parquet"
    bad.write_bytes(content)
    with pytest.raises(InputError, match=r"part-99999\.parquet"):
        load_features(feat)
    line = assert_fault(run_main(capsys, "discover", str(feat), "-o", str(feat.parent / "g")))
    assert "part-99999.parquet" in line


@pytest.mark.parametrize("column", ["t", "agent_id", "segment"])
def test_missing_required_column(feat: Path, column: str) -> None:
    path = _rewrite(feat, lambda t: t.drop_columns([column]))
    with pytest.raises(InputError, match=f"field '{column}': missing required") as err:
        load_features(feat)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(
    ("column", "cast"),
    [("t", pa.string()), ("segment", pa.float64()), ("theta_g", pa.string()), ("kept", pa.int8())],
)
def test_mistyped_column(feat: Path, column: str, cast: pa.DataType) -> None:
    def change(t: pa.Table) -> pa.Table:
        i = t.schema.get_field_index(column)
        return t.set_column(i, column, pc.cast(t.column(column), cast))

    _rewrite(feat, change)
    with pytest.raises(InputError, match=f"field '{column}': column has type"):
        load_features(feat)


def test_null_agent_ids(feat: Path) -> None:
    def change(t: pa.Table) -> pa.Table:
        ids = t.column("agent_id").to_pylist()
        ids = [None if i % 5 == 0 else a for i, a in enumerate(ids)]  # 20 % null
        return t.set_column(t.schema.get_field_index("agent_id"), "agent_id", pa.array(ids))

    _rewrite(feat, change)
    with pytest.raises(InputError, match=r"field .agent_id.: \d+ rows have no value"):
        load_features(feat)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_non_finite_time(feat: Path, value: float) -> None:
    def change(t: pa.Table) -> pa.Table:
        times = t.column("t").to_numpy().copy()
        times[3] = value
        return t.set_column(0, "t", pa.array(times))

    _rewrite(feat, change)
    with pytest.raises(InputError, match="field 't': 1 rows are not finite"):
        load_features(feat)


def test_duplicated_rows(feat: Path, capsys) -> None:
    shutil.copy(_part(feat), _part(feat).parent / "part-99999.parquet")
    with pytest.raises(InputError, match="duplicated rows"):
        load_features(feat)
    assert_fault(
        run_main(capsys, "discover", str(feat), "-o", str(feat.parent / "g")), "duplicated"
    )


def test_no_part_files(feat: Path) -> None:
    for p in part_files(feat):
        p.unlink()
    with pytest.raises(FeaturesError, match="no part-"):
        load_features(feat)


def test_extra_unknown_column_is_ignored(feat: Path) -> None:
    ref = load_features(feat)
    _rewrite(feat, lambda t: t.append_column("note", pa.array(["x"] * t.num_rows)))
    assert load_features(feat).equals(ref)


def test_corrupt_manifest_of_features(feat: Path, capsys) -> None:
    (feat / "manifest.json").write_bytes(b'{"stage": "features", "params": ')
    result = run_main(capsys, "discover", str(feat), "-o", str(feat.parent / "g"))
    assert_fault(result, "manifest.json", "corrupt manifest")
