"""THÖR-MAGNI: the challenge tracklet layout is recognised by its header (no column options)."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from hsitool.ingest import convert, read_agents, read_metadata, read_tracks
from hsitool.ingest.magni import is_tracklet_file

HEADER = "Time,frame_id,x,y,z,ag_id,data_label,map_name,tracklet_id\n"


def test_tracklets_of_one_helmet_at_one_time_are_two_agents(tmp_path: Path) -> None:
    src = tmp_path / "challenge_Scenario_9_tracklets_2.5Hz.csv"
    rows = [  # sorted by tracklet, as the challenge files are; Helmet_3 twice at t = 0.4
        "0.0,0,1.0,2.0,1.7,Helmet_3,Visitors-Alone,m.png,0.0",
        "0.4,40,1.1,2.0,1.7,Helmet_3,Visitors-Alone,m.png,0.0",
        "0.4,40,5.0,1.0,1.6,Helmet_3,Carrier-Box,m.png,1.0",
        "0.8,80,5.1,1.0,1.6,Helmet_3,Carrier-Box,m.png,1.0",
    ]
    src.write_text(HEADER + "\n".join(rows) + "\n")
    assert is_tracklet_file(src)
    out = tmp_path / "log.mcap"
    convert(src, out, fmt="thor-magni", run="sc9")
    meta = read_metadata(out)
    assert int(meta["rows_read"]) == int(meta["rows_written"]) == 4
    table = pa.Table.from_batches(list(read_tracks(out)))
    assert sorted(set(table["agent_id"].to_pylist())) == ["thor-magni/sc9/0", "thor-magni/sc9/1"]
    assert table["t"].to_pylist() == sorted(table["t"].to_pylist())
    assert set(read_agents(out)["kind"].to_pylist()) <= {"human", "object"}


def test_a_recording_header_is_not_a_tracklet_file(tmp_path: Path) -> None:
    src = tmp_path / "THOR-Magni_120522_SC1A_R1.csv"
    src.write_text("FILE_ID,x\nN_FRAMES,10\n")
    assert not is_tracklet_file(src)
    assert not is_tracklet_file(tmp_path / "absent.csv")
