"""hsitool.causal: PCMCI causal discovery and causal vs non-causal GPR prediction.

Library API (pure functions over Arrow tables / NumPy arrays, plus ``run_*`` wrappers that
read a features folder and write an output folder):

- :func:`discover` / :func:`run_discover` -> :class:`CausalGraph` (graph.json, graph.png, graph.md)
- :func:`predict` / :func:`run_predict` -> :class:`PredictionResult` (metrics.json, metrics.md,
  traces.parquet, nmae.png, trace_<var>.png)

tigramite, scikit-learn and matplotlib are imported only when used.
"""

from typing import Any

from hsitool.causal.citests import TEST_NAMES
from hsitool.causal.discover import discover, parse_link, run_discover
from hsitool.causal.graph import AutoLink, CausalGraph, Link
from hsitool.causal.metrics import mae, nmae, rmse
from hsitool.causal.predict import PredictionResult, VariableResult, predict, run_predict

__all__ = [
    "TEST_NAMES",
    "AutoLink",
    "CausalGraph",
    "FastGPDC",
    "FastGPRegressor",
    "Link",
    "PredictionResult",
    "VariableResult",
    "discover",
    "mae",
    "nmae",
    "parse_link",
    "predict",
    "rmse",
    "run_discover",
    "run_predict",
]


def __getattr__(name: str) -> Any:
    """``FastGPDC`` / ``FastGPRegressor`` on first use (they import tigramite / scikit-learn)."""
    if name == "FastGPDC":
        from hsitool.causal.fastgpdc import FastGPDC

        return FastGPDC
    if name == "FastGPRegressor":
        from hsitool.causal.fastgp import FastGPRegressor

        return FastGPRegressor
    raise AttributeError(f"module 'hsitool.causal' has no attribute {name!r}")
