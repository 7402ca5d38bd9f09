"""Regenerate ``sample_logs/`` byte for byte: ``python -m hsitool.sim.make_samples [OUT_DIR]``.

* ``human_goal_thor.tsv`` (+ ``_goals.csv``): human-goal, seed 1, 3 walkers, 100 s, THÖR TSV
  at 100 Hz; ``human_goal_thor.mcap`` is that TSV through ``hsitool.ingest.convert(fmt="thor")``.
* ``moving_obstacles_atc.csv`` (+ ``_goals.csv``): moving-obstacles, seed 1, 5 walkers and the
  robot, 150 s, ATC CSV at ~30 Hz; ``moving_obstacles_atc.mcap`` via ``convert(fmt="atc")``.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from pathlib import Path

import pyarrow.compute as pc

from hsitool.sim.scenarios import simulate
from hsitool.sim.writers import (
    atc_person_ids,
    goals_csv_path,
    write_atc_csv,
    write_goals_csv,
    write_thor_tsv,
)

__all__ = ["SAMPLES", "Sample", "make_samples"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Sample:
    """One sample log: scenario, seed, size, raw format and file stem."""

    stem: str
    scenario: str
    fmt: str  # "thor" or "atc" (the converter's name)
    seed: int
    n_agents: int
    duration: float


SAMPLES = (
    Sample("human_goal_thor", "human-goal", "thor", 1, 3, 100.0),
    Sample("moving_obstacles_atc", "moving-obstacles", "atc", 1, 5, 150.0),
)


def make_samples(out_dir: str | Path) -> list[Path]:
    """Write every sample (raw file, goals CSV, converted MCAP) into ``out_dir``."""
    from hsitool.ingest import convert
    from hsitool.ingest.params import AtcIngest, ThorIngest

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for s in SAMPLES:
        result = simulate(s.scenario, seed=s.seed, n_agents=s.n_agents, duration=s.duration)
        raw = out / (f"{s.stem}.tsv" if s.fmt == "thor" else f"{s.stem}.csv")
        if s.fmt == "thor":
            write_thor_tsv(result, raw)
        else:
            write_atc_csv(result, raw)
        goals = write_goals_csv(result, goals_csv_path(raw))
        mcap = out / f"{s.stem}.mcap"
        params: ThorIngest | AtcIngest = ThorIngest(goals=str(goals))
        if s.fmt == "atc":  # ATC has no kinds: name the robot's person id to the converter
            ids = atc_person_ids(result)
            tracks = result.tracks
            robots = tracks.filter(pc.equal(tracks.column("kind"), "robot")).column("agent_id")
            named = tuple(str(ids[n]) for n in pc.unique(robots).to_pylist())
            params = AtcIngest(goals=str(goals), robots=named)
        convert(raw, mcap, params)
        written += [raw, goals, mcap]
        log.info("sample %s: %s", s.stem, ", ".join(p.name for p in (raw, goals, mcap)))
    return written


def main(argv: list[str] | None = None) -> None:
    """Command-line entry: optional output folder (default ``sample_logs``)."""
    args = sys.argv[1:] if argv is None else argv
    for path in make_samples(args[0] if args else "sample_logs"):
        sys.stdout.write(f"{path}\n")


if __name__ == "__main__":
    main()
