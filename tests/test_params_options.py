"""Parameter objects travel whole: every stage entry takes its frozen parameter object and no
keyword catch-all (so mypy --strict sees the real calls and no option is silently ignored);
ingest's typed keyword form names exactly the formats' fields."""

from __future__ import annotations

import dataclasses
import inspect
import typing

import pytest

from hsitool.batch import run as batch_run
from hsitool.batch.params import BatchParams
from hsitool.causal import discover, predict, run_discover, run_predict
from hsitool.causal.params import DiscoverParams, PredictParams, WindowParams
from hsitool.causal.predict import run_predict_on
from hsitool.causal.window import WindowRunner, discover_windows, run_discover_windows
from hsitool.features import compute_features
from hsitool.features.params import FeatureParams
from hsitool.ingest.params import INGEST_PARAMS, IngestOptions
from hsitool.pipeline import run_pipeline
from hsitool.viz import write_recording
from hsitool.viz.params import VizParams
from hsitool.whatif import WhatIfParams, run_whatif, whatif

ENTRIES: list[tuple[typing.Callable[..., object], tuple[type, ...]]] = [
    (compute_features, (FeatureParams,)),
    (discover, (DiscoverParams,)),
    (run_discover, (DiscoverParams,)),
    (discover_windows, (WindowParams, DiscoverParams)),
    (run_discover_windows, (DiscoverParams, WindowParams)),
    (WindowRunner, (DiscoverParams,)),
    (predict, (PredictParams,)),
    (run_predict, (PredictParams,)),
    (run_predict_on, (PredictParams,)),
    (write_recording, (VizParams,)),
    (whatif, (WhatIfParams,)),
    (run_whatif, (WhatIfParams,)),
    (run_pipeline, (FeatureParams, DiscoverParams, PredictParams)),
    (batch_run, (BatchParams,)),
]


def _init_fields(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls) if f.init}


@pytest.mark.parametrize(("func", "classes"), ENTRIES, ids=lambda x: getattr(x, "__name__", ""))
def test_stage_entries_take_their_objects_and_no_catch_all(
    func: typing.Callable[..., object], classes: tuple[type, ...]
) -> None:
    params = inspect.signature(func).parameters.values()
    assert not [p for p in params if p.kind is p.VAR_KEYWORD], "no **options"
    annotations = " ".join(str(p.annotation) for p in params)
    for cls in classes:
        assert cls.__name__ in annotations


def test_ingest_keywords_are_every_formats_fields() -> None:
    every = set().union(*(_init_fields(c) for c in INGEST_PARAMS.values()))
    assert set(typing.get_type_hints(IngestOptions)) == every


def test_a_field_given_as_keyword_is_refused() -> None:
    with pytest.raises(TypeError, match="rate"):
        compute_features("missing.mcap", "out", rate=5.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="test"):
        discover("missing", test="parcorr")  # type: ignore[call-arg]
