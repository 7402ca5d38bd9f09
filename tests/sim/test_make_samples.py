"""sample_logs/ is what ``python -m hsitool.sim.make_samples`` writes, byte for byte."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsitool.ingest import read_goals, read_metadata
from hsitool.sim.make_samples import SAMPLES, make_samples

SAMPLE_DIR = Path(__file__).resolve().parents[2] / "sample_logs"


def test_sample_logs_regenerate_identically(tmp_path: Path) -> None:
    written = make_samples(tmp_path)
    assert len(written) == 3 * len(SAMPLES)
    for path in written:
        committed = SAMPLE_DIR / path.name
        assert committed.is_file(), f"{committed} missing: run python -m hsitool.sim.make_samples"
        assert path.read_bytes() == committed.read_bytes(), f"{path.name} differs"


@pytest.mark.parametrize("sample", SAMPLES, ids=[s.stem for s in SAMPLES])
def test_sample_mcaps_are_converted_raw_files_with_goals(sample: object) -> None:
    stem = sample.stem  # type: ignore[attr-defined]
    fmt = sample.fmt  # type: ignore[attr-defined]
    meta = read_metadata(SAMPLE_DIR / f"{stem}.mcap")
    assert meta["dataset"] == fmt
    assert meta["source_file"].startswith(stem)
    assert read_goals(SAMPLE_DIR / f"{stem}.mcap").num_rows >= 4
    total = sum(p.stat().st_size for p in SAMPLE_DIR.iterdir() if p.is_file())
    assert total < 8_000_000
