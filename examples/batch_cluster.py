"""The stages over several logs on a Dask cluster: local by default, or an existing one.

Three short logs are simulated (THÖR TSV format, with their goals CSV), then ingested,
featurised and analysed, one Dask task per log; per-log results land in OUT_DIR/batch/<log>/ and
a summary in OUT_DIR/batch/summary.md.
A second call finds everything done and skips it (resumable).

    python examples/batch_cluster.py [OUT_DIR] [--scheduler tcp://HOST:8786]

To use a cluster: ``dask scheduler`` on one machine, ``dask worker tcp://HOST:8786`` on the
others (same paths on every machine), then pass ``--scheduler tcp://HOST:8786``.
"""

from __future__ import annotations

from pathlib import Path

from hsitool.batch import run
from hsitool.batch.params import BatchParams
from hsitool.sim import simulate, write_goals_csv, write_thor_tsv
from hsitool.view.samples import example_args


def main(out_dir: Path, scheduler: str | None = None) -> None:
    logs = out_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    for seed in range(3):
        result = simulate("human-goal", seed=seed, duration=60.0)
        write_thor_tsv(result, logs / f"walkers_{seed}.tsv")
    goals = write_goals_csv(result, out_dir / "goals.csv")  # the simulator's goal layout

    inputs = sorted(logs.glob("*.tsv"))
    options = {
        "ingest": {"goals": str(goals)},
        "features": {"rate": 5.0},
        "discover": {"test": "parcorr"},
    }
    stages = ["ingest", "features", "discover"]
    summary = run(
        inputs,
        out_dir / "batch",
        BatchParams(workers=2, scheduler=scheduler),
        fmt="thor",
        stages=stages,
        stage_options=options,
    )
    for log in summary.logs:
        print(f"{log.name}: {log.status} ({log.rows} rows, {log.seconds:.1f} s)")
    again = run(
        inputs,
        out_dir / "batch",
        BatchParams(workers=2, scheduler=scheduler),
        fmt="thor",
        stages=stages,
        stage_options=options,
    )
    print("second run:", ", ".join(log.status for log in again.logs))


if __name__ == "__main__":
    args = example_args(__doc__.splitlines()[0], samples=False)
    main(args.out_dir, args.scheduler)
