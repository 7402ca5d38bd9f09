"""Ctrl-C during a batch leaves nothing half-written at a final path."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from batch_support import write_log

SCRIPT = """
import signal, sys
sys.path.insert(0, {here!r})
import batch_support, cloudpickle
cloudpickle.register_pickle_by_value(batch_support)
from hsitool.batch import BatchParams, run
if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)
    run({inputs!r}, {out!r}, BatchParams(workers=1), fmt="mcap", stages=[batch_support.SLOW],
        stage_options={{"slow": {{"started": {started!r}, "seconds": 120}}}})
"""


def test_ctrl_c_leaves_no_artefact_at_final_paths(tmp_path: Path) -> None:
    logs = [str(write_log(tmp_path / f"run_{i}.mcap", seed=i)) for i in range(2)]
    out, started = tmp_path / "out", tmp_path / "started"
    script = tmp_path / "job.py"
    here = str(Path(__file__).parent)
    script.write_text(SCRIPT.format(here=here, inputs=logs, out=str(out), started=str(started)))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, str(script)], env=env, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not started.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    assert started.exists(), proc.stderr.read().decode() if proc.stderr else ""
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    assert not (out / "run_0").exists() and not (out / "run_1").exists()
    doc = json.loads((out / "summary.json").read_text())
    assert [r["status"] for r in doc["logs"]] == ["cancelled", "cancelled"]
    # the interrupted attempt's folder is hidden beside the final one, and removed by a re-run
    assert [p.name.startswith(".run_0.") for p in out.iterdir() if p.is_dir()] == [True]
