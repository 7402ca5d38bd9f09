"""gpdc-fast takes tigramite's GPDC decisions on the same samples of a real recording (ETH
seq_eth, ../shared/data/real; skipped when absent). Slow: tigramite's GPDC runs on 200 samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hsitool.causal import discover
from hsitool.causal.params import DiscoverParams
from hsitool.features.params import FeatureParams

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
if not REAL.is_dir():
    REAL = Path("/work/shared/data/real")
ETH = REAL / "eth_ucy" / "seq_eth" / "obsmat.txt"


@pytest.fixture(scope="module")
def eth_features(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not ETH.is_file():
        pytest.skip(f"real data absent: {ETH}")
    from hsitool.features import compute_features
    from hsitool.ingest import convert

    tmp = tmp_path_factory.mktemp("eth")
    convert(
        ETH,
        tmp / "eth.mcap",
        fmt="csv",
        sep="whitespace",
        time="0",
        id="1",
        x="2",
        y="4",
        vx="5",
        vy="7",
        time_scale=0.4 / 6,
        dataset="eth",
        run="seq_eth",
    )
    compute_features(tmp / "eth.mcap", tmp / "f", FeatureParams(goal_source="auto"))
    return tmp / "f"


@pytest.mark.slow
def test_fast_statistics_and_p_values_are_tigramites_on_real_samples(eth_features: Path) -> None:
    from tigramite.independence_tests.gpdc import GPDC

    from hsitool.causal.data import build_series, to_dataframe
    from hsitool.causal.fastgpdc import FastGPDC
    from hsitool.causal.sampling import sample_features

    names = ["theta_g", "d_g", "v"]
    sample = sample_features(eth_features, names, 200, seed=0)
    assert sample is not None
    series = build_series(sample.table, names, min_length=4, standardise=True, warn=False)
    df = to_dataframe([s.values for s in series.series], names)
    ref, fast = GPDC(significance="analytic", seed=0), FastGPDC(seed=0)
    ref.set_dataframe(df)
    fast.set_dataframe(df)
    # X, Y, Z of MCI tests on this data (a conditioned lagged cross link, an auto-link)
    for x, y, z in [
        ([(1, -1)], [(0, 0)], [(0, -1)]),
        ([(2, -1)], [(1, 0)], [(1, -1), (0, -1)]),
        ([(2, -1)], [(2, 0)], [(1, -1)]),
    ]:
        v_ref, p_ref = ref.run_test(x, y, z, tau_max=1)[:2]
        v_fast, p_fast = fast.run_test(x, y, z, tau_max=1)[:2]
        assert np.isclose(v_fast, v_ref, rtol=0, atol=1e-4), (x, y, z)
        assert abs(p_fast - p_ref) <= 0.004, (x, y, z)  # one null draw of 500 at most


@pytest.mark.slow
def test_same_links_as_tigramite_on_real_samples(eth_features: Path) -> None:
    options = dict(max_samples=200, seed=1, resamples=0, min_strength=0.0)
    ref = discover(eth_features, DiscoverParams(test="gpdc", **options))  # type: ignore[arg-type]
    fast = discover(eth_features, DiscoverParams(test="gpdc-fast", **options))  # type: ignore[arg-type]
    assert fast.params["data"]["n_samples"] == ref.params["data"]["n_samples"]
    assert fast.edges() == ref.edges()
    for a, b in zip(sorted(ref.links, key=str), sorted(fast.links, key=str), strict=True):
        assert abs(a.p_value - b.p_value) <= 0.004
