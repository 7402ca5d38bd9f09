"""Fixtures of the viz tests; the scene they build is in viz_scene.py."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from viz_scene import (
    GRAPH,
    Bundle,
    _features,
    _simulate,
    write_features,
    write_log,
    write_predictions,
)


@pytest.fixture(scope="session")
def bundle(tmp_path_factory: pytest.TempPathFactory) -> Bundle:
    root = tmp_path_factory.mktemp("viz_inputs")
    tracks = _simulate()
    write_log(root / "log.mcap", tracks)
    feats = _features(tracks)
    write_features(root / "features", feats)
    (root / "graph").mkdir()
    (root / "graph" / "graph.json").write_text(json.dumps(GRAPH))
    write_predictions(root / "pred", feats)
    return Bundle(
        root / "log.mcap",
        root / "features",
        root / "graph" / "graph.json",
        root / "pred",
        tracks,
        feats,
    )


@pytest.fixture()
def rerun_env(tmp_path: Path) -> dict[str, str]:
    """Environment for the rerun CLI with its XDG folders in tmp_path."""
    env = dict(os.environ)
    for var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME", "XDG_STATE_HOME"):
        (tmp_path / "xdg" / var).mkdir(parents=True, exist_ok=True)
        env[var] = str(tmp_path / "xdg" / var)
    env["HOME"] = str(tmp_path / "xdg")
    return env
