"""THÖR-MAGNI ``goals_positions.csv`` (day,goal,x,y in mm): day choice, radius, ids, CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hsitool.cli import app
from hsitool.errors import IngestError, InputError
from hsitool.ingest import convert, load_goals, read_goals, read_metadata
from hsitool.ingest.goals import magni_day_from_name

from . import rawfiles

REAL_GOALS = Path("/work/shared/data/real/thor_magni/goals_positions.csv")

# Two days; 0905 checks that a leading zero survives (it is not read as the number 905).
MAGNI_GOALS = """day,goal,x,y
0905,1,1000,-2000
0905,2,3500,250
1205,1,8868,2755
1205,2,9268,-95
1205,3,-1006,-3815
"""


def _goals_file(tmp_path: Path, text: str = MAGNI_GOALS) -> Path:
    path = tmp_path / "goals_positions.csv"
    path.write_text(text)
    return path


def test_day_from_thor_magni_file_name() -> None:
    assert magni_day_from_name("/d/THOR-Magni_120522_SC1A_R1.csv") == "1205"
    assert magni_day_from_name("THOR-Magni_300922_SC3B_R2.csv") == "3009"
    assert magni_day_from_name("challenge_Scenario_5_tracklets_2.5Hz.csv") is None


def test_explicit_day_mm_to_m_default_radius(tmp_path: Path) -> None:
    goals = load_goals(_goals_file(tmp_path), day="0905")
    assert goals["goal_id"].to_pylist() == ["0905/1", "0905/2"]
    np.testing.assert_allclose(goals["x"].to_numpy(), [1.0, 3.5])
    np.testing.assert_allclose(goals["y"].to_numpy(), [-2.0, 0.25])
    np.testing.assert_allclose(goals["radius"].to_numpy(), [0.5, 0.5])
    # DDMMYY as in the recording names is accepted; units and radius can be overridden.
    goals = load_goals(_goals_file(tmp_path), day="120522", radius=1.25, units="cm")
    assert goals["goal_id"].to_pylist() == ["1205/1", "1205/2", "1205/3"]
    np.testing.assert_allclose(goals["x"].to_numpy(), [88.68, 92.68, -10.06])
    np.testing.assert_allclose(goals["radius"].to_numpy(), [1.25] * 3)


def test_day_from_source_name_else_error_listing_days(tmp_path: Path) -> None:
    path = _goals_file(tmp_path)
    goals = load_goals(path, source=tmp_path / "THOR-Magni_120522_SC1A_R1.csv")
    assert goals["goal_id"].to_pylist() == ["1205/1", "1205/2", "1205/3"]
    with pytest.raises(InputError, match=r"2 days \(0905, 1205\).*--goals-day") as info:
        load_goals(path)
    assert info.value.field == "day"
    with pytest.raises(InputError, match=r"no goals for day '1305' .*days: 0905, 1205"):
        load_goals(path, day="1305")
    with pytest.raises(InputError, match=r"day '1705' of THOR-Magni_170522_SC2_R1.csv"):
        load_goals(path, source="THOR-Magni_170522_SC2_R1.csv")
    one_day = _goals_file(tmp_path, "day,goal,x,y\n1305,A,1,2\n1305,B,3,4\n")
    assert load_goals(one_day)["goal_id"].to_pylist() == ["1305/A", "1305/B"]


def test_bad_magni_goals(tmp_path: Path) -> None:
    with pytest.raises(IngestError, match="radius"):
        load_goals(_goals_file(tmp_path), day="0905", radius=0.0)
    bad = _goals_file(tmp_path, "day,goal,x,y\n1205,1,8868,2755\n1205,2,oops,1\n")
    with pytest.raises(InputError) as info:
        load_goals(bad)
    assert info.value.field == "x"
    bad = _goals_file(tmp_path, "day,goal,x,y\n1205,1,8868,2755\n1205,1,9,1\n")
    with pytest.raises(InputError, match="twice") as info:
        load_goals(bad)
    assert (info.value.field, info.value.line) == ("goal", 3)


def test_convert_thor_magni_picks_day_of_recording(tmp_path: Path) -> None:
    src, _ = rawfiles.write_magni_csv(tmp_path / "THOR-Magni_120522_SC1A_R1.csv")
    out = tmp_path / "m.mcap"
    convert(src, out, fmt="thor-magni", goals=_goals_file(tmp_path), goals_radius=0.75)
    goals = read_goals(out)
    assert goals["goal_id"].to_pylist() == ["1205/1", "1205/2", "1205/3"]
    np.testing.assert_allclose(goals["x"].to_numpy(), [8.868, 9.268, -1.006])
    np.testing.assert_allclose(goals["radius"].to_numpy(), [0.75] * 3)
    assert (
        "goals: goals_positions.csv (mm -> m; day 1205; radius 0.75 m)"
        in (read_metadata(out)["conversions"])
    )


def test_cli_goals_radius_and_day(tmp_path: Path) -> None:
    src, _ = rawfiles.write_magni_csv(tmp_path / "THOR-Magni_120522_SC1A_R1.csv")
    out = tmp_path / "m.mcap"
    args = ["ingest", "thor-magni", str(src), "-o", str(out), "--goals", str(_goals_file(tmp_path))]
    res = CliRunner().invoke(app, [*args, "--goals-radius", "2", "--goals-day", "0905"])
    assert res.exit_code == 0, res.output
    goals = read_goals(out)
    assert goals["goal_id"].to_pylist() == ["0905/1", "0905/2"]
    np.testing.assert_allclose(goals["radius"].to_numpy(), [2.0, 2.0])
    res = CliRunner().invoke(app, [*args, "--goals-day", "0101"])
    assert isinstance(res.exception, InputError) and "days: 0905, 1205" in str(res.exception)


def test_real_goals_positions() -> None:
    if not REAL_GOALS.is_file():
        pytest.skip(f"real data not available: {REAL_GOALS}")
    goals = load_goals(REAL_GOALS, source="THOR-Magni_120522_SC1A_R1.csv")
    assert goals["goal_id"].to_pylist() == [f"1205/{g}" for g in range(1, 8)]
    assert goals["x"][0].as_py() == pytest.approx(8.868)
    assert goals["y"][0].as_py() == pytest.approx(2.755)
    assert set(goals["radius"].to_pylist()) == {0.5}
    assert np.abs(goals["x"].to_numpy()).max() < 20  # metres, not millimetres
    with pytest.raises(InputError, match=r"5 days \(1205, 1305, 1705, 1805, 3009\)"):
        load_goals(REAL_GOALS)
    assert load_goals(REAL_GOALS, day="3009").num_rows == 7
