"""Goal sets: built-ins in metres, CSV files with units, errors naming file and field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hsitool.errors import InputError
from hsitool.ingest import convert, load_goals, read_goals

from . import rawfiles


def test_builtin_thor_exp1_in_metres() -> None:
    goals = load_goals("thor-exp1")
    assert goals["goal_id"].to_pylist() == ["G1", "G2", "G3", "G4", "G5"]
    np.testing.assert_allclose(goals["x"].to_numpy(), [3.91515, 6.0, 1.93, -4.7, -0.207612])
    np.testing.assert_allclose(goals["radius"].to_numpy(), [2, 0.75, 2, 2, 1.5])


def test_csv_goals_in_millimetres_written_to_log(tmp_path: Path) -> None:
    path = tmp_path / "goals.csv"
    path.write_text("id,x,y,radius\nA,1500,-2500,500\nB,0,10,1000\n")
    goals = load_goals(path, units="mm")
    np.testing.assert_allclose(goals["x"].to_numpy(), [1.5, 0.0])
    np.testing.assert_allclose(goals["radius"].to_numpy(), [0.5, 1.0])
    src, _ = rawfiles.write_atc_csv(tmp_path / "atc-20121114.csv")
    out = tmp_path / "a.mcap"
    convert(src, out, fmt="atc", goals=path, goals_units="mm")
    assert read_goals(out).equals(goals)


def test_goals_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="built-in goal sets: atc, thor-exp1"):
        load_goals("nowhere")
    path = tmp_path / "g.csv"
    path.write_text("id,x,y\nA,1,2\n")
    with pytest.raises(InputError) as info:
        load_goals(path)
    assert info.value.field == "radius" and info.value.line == 1
    path.write_text("id,x,y,radius\nA,1,2,\n")
    with pytest.raises(InputError) as info:
        load_goals(path)
    assert info.value.field == "radius" and info.value.line == 2
