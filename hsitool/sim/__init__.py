"""Simulator with known causal ground truth, and writers of its output in raw and MCAP formats."""

from hsitool.sim.model import SCENARIOS, SimResult, WalkParams
from hsitool.sim.scenarios import simulate
from hsitool.sim.writers import (
    goals_csv_path,
    write_atc_csv,
    write_goals_csv,
    write_mcap,
    write_thor_tsv,
)

__all__ = [
    "SCENARIOS",
    "SimResult",
    "WalkParams",
    "goals_csv_path",
    "simulate",
    "write_atc_csv",
    "write_goals_csv",
    "write_mcap",
    "write_thor_tsv",
]
