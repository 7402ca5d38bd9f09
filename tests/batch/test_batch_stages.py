"""Stage choice and option checks happen before any work starts."""

from __future__ import annotations

from pathlib import Path

import pytest
from batch_support import STATS

from hsitool.batch.params import BatchParams
from hsitool.batch.stages import normalise_options, resolve_stages
from hsitool.errors import BatchError


def test_builtin_stages_run_in_pipeline_order() -> None:
    stages = resolve_stages(["viz", "ingest"], "atc", {})
    assert [s.name for s in stages] == ["ingest", "viz"]


@pytest.mark.parametrize(
    ("stages", "fmt", "options", "message"),
    [
        (["ingest", "bogus"], "atc", {}, "unknown stage 'bogus'"),
        (["ingest"], "xml", {}, "unknown format 'xml'"),
        (["discover"], "atc", {}, "'discover' needs 'features'"),
        (["features"], "thor", {}, "--format mcap"),
        (["ingest"], "atc", {"discover": {"test": "parcorr"}}, "not run"),
        (["ingest"], "mcap", {"ingest": {"goals": "x.csv"}}, "no options with --format mcap"),
        ([], "atc", {}, "no stages"),
        (["ingest", STATS, STATS], "mcap", {}, "twice"),
    ],
)
def test_bad_stage_choices_are_rejected(
    stages: list[object], fmt: str, options: dict[str, dict[str, object]], message: str
) -> None:
    with pytest.raises(BatchError, match=message):
        resolve_stages(stages, fmt, options)  # type: ignore[arg-type]


def test_unknown_option_of_a_stage_function_is_rejected() -> None:
    opts = {"discover": {"tset": "parcorr"}}
    with pytest.raises(BatchError, match=r"stage 'discover': tset: unknown option"):
        resolve_stages(["ingest", "features", "discover"], "mcap", opts)


def test_reserved_options_are_rejected() -> None:
    with pytest.raises(BatchError, match="out: not an option of format atc"):
        resolve_stages(["ingest"], "atc", {"ingest": {"out": "/elsewhere.mcap"}})


def test_options_are_normalised_to_json_values() -> None:
    from pathlib import Path

    import numpy as np

    opts = normalise_options(
        {"features": {"goals": Path("g.csv"), "eta0": np.float64(2.0), "agents": ("a", "b")}}
    )
    assert opts == {"features": {"goals": "g.csv", "eta0": 2.0, "agents": ["a", "b"]}}
    with pytest.raises(BatchError, match="not JSON"):
        normalise_options({"features": {"bad": object()}})


def test_unknown_features_option_is_rejected_through_its_params() -> None:
    ok = {"features": {"scenario": "moving-obstacles", "max_gap": 1.0}}
    assert [s.name for s in resolve_stages(["features"], "mcap", ok)] == ["features"]
    with pytest.raises(BatchError, match=r"stage 'features': scenaro: unknown option"):
        resolve_stages(["features"], "mcap", {"features": {"scenaro": "human-goal"}})


def test_pooled_discovery_needs_features_and_checks_its_options(tmp_path: Path) -> None:
    from batch_support import write_log

    from hsitool.batch import run

    log = write_log(tmp_path / "a.mcap")
    with pytest.raises(BatchError, match="needs the features stage"):
        run([log], tmp_path / "o", BatchParams(discover_pooled=True), fmt="mcap", stages=["ingest"])
    with pytest.raises(BatchError, match="unknown option"):
        run(
            [log],
            tmp_path / "o",
            BatchParams(discover_pooled=True),
            fmt="mcap",
            stages=["features"],
            stage_options={"discover": {"tset": "parcorr"}},
        )
    assert not (tmp_path / "o").exists()


def test_built_in_stages_are_the_pipeline_steps_with_one_run_config() -> None:
    """No "module:callable" strings: a built-in stage is the pipeline's step of its name, and
    the batch's options become the stages' parameter objects once (a RunConfig)."""
    from hsitool.batch.stages import STAGES, batch_config
    from hsitool.features.params import FeatureParams
    from hsitool.ingest.params import ThorIngest
    from hsitool.steps import STEPS

    assert list(STAGES) == list(STEPS) and all(s.func is None for s in STAGES.values())
    config = batch_config("thor", {"features": {"rate": 5.0}}, ["ingest", "features"])
    assert config.features == FeatureParams(rate=5.0)
    assert config.ingest == ThorIngest() and config.viz is None  # viz not run
    with pytest.raises(BatchError, match="stage 'ingest': out: not an option of format thor"):
        batch_config("thor", {"ingest": {"out": "x"}}, ["ingest"])
