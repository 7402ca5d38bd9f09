"""``batch --format ros`` over a folder of bags: a ROS 2 bag folder is one input, not many."""

from __future__ import annotations

from pathlib import Path

import pytest

from hsitool.batch import run
from hsitool.batch.params import BatchParams
from hsitool.errors import BatchError
from hsitool.ingest import read_metadata
from tests.ingest.rosbag_support import people_bag


def test_folder_of_bags_ingested_one_task_each(tmp_path: Path, scheduler: str) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    one = people_bag(bags / "walk_ros1", "ros1", "people_msgs/msg/People")
    two = people_bag(bags / "walk_ros2", "mcap", "leg_tracker/msg/PersonArray")
    assert two.is_dir() and (two / "metadata.yaml").is_file()
    (bags / "notes.txt").write_text("not a bag\n")
    out = tmp_path / "out"
    summary = run([bags], out, BatchParams(scheduler=scheduler), fmt="ros", stages=["ingest"])
    by = summary.by_name()
    assert sorted(by) == ["walk_ros1", "walk_ros2"]
    for name, src in (("walk_ros1", one), ("walk_ros2", two)):
        assert by[name].status == "ok" and by[name].rows == 40, by[name]
        assert read_metadata(out / name / "log.mcap")["source_file"] == src.name
    # the ROS 2 bag folder given itself is one input; a re-run with the same bags is skipped
    again = run([two], out, BatchParams(scheduler=scheduler), fmt="ros", stages=["ingest"])
    assert [(r.name, r.status) for r in again.logs] == [("walk_ros2", "skipped")]


def test_folder_without_bags_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(BatchError, match="no ROS bags"):
        run([tmp_path], tmp_path / "out", fmt="ros", stages=["ingest"])
