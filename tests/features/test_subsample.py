"""Subsampling: static exactness, fpcmci's entropy rule, windows, and the report."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import entropy as scipy_entropy

from hsitool.errors import OptionError
from hsitool.features import compute_features, load_features
from hsitool.features.params import FeatureParams, parse_subsample
from hsitool.features.store import REPORT_NAME
from hsitool.features.subsample import optimal_sampling, row_codes, subsample_segment, windows_for


def fpcmci_reference(window: np.ndarray, thres: float) -> list[int]:
    """A literal transcription of fpcmci's MovingWindow.optimal_sampling (rounded input)."""

    def ent(rows: np.ndarray) -> float:
        counts: dict[tuple[float, ...], int] = {}
        for r in rows:
            counts[tuple(r)] = counts.get(tuple(r), 0) + 1
        return float(scipy_entropy([c / len(rows) for c in counts.values()], base=2))

    t_len = len(window)
    full = ent(window)
    old_step = 0
    sub = list(range(t_len))
    old = list(range(t_len))
    converged = False
    for n in range(math.floor(t_len / 2), 1, -1):
        step = int(t_len / n)
        if step == old_step:
            continue
        old_step = step
        old = sub
        sub = list(range(0, t_len, step))
        h = ent(window[sub])
        if full != 0 and abs(h - full) / full >= thres:
            converged = True
            break
    return old if converged else sub


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("thr", [0.02, 0.05, 0.2])
def test_entropy_rule_matches_fpcmci(seed: int, thr: float) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 300))
    values = np.column_stack(
        [np.cumsum(rng.normal(0, 0.05, n)), np.sin(np.arange(n) / 7), rng.integers(0, 3, n)]
    )
    kept, h_in, h_out = optimal_sampling(row_codes(values), thr)
    assert kept.tolist() == fpcmci_reference(np.round(values, 1), thr)
    if h_in > 0:
        assert abs(h_out - h_in) / h_in < thr  # the kept subsample loses less than the threshold


def test_static_mode_is_exact(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    t = np.round(np.r_[np.arange(0, 10, 0.1), np.arange(15, 20, 0.1)], 6)  # two segments
    log = log_factory({"a": {"t": t, "x": np.sin(t), "y": np.cos(t)}}, goals=[("G", 0, 0, 0.2)])
    compute_features(log, tmp_path / "f", FeatureParams(subsample="static:7"))
    df = load_features(tmp_path / "f").to_pandas()
    for _seg, part in df.groupby("segment"):
        pos = np.arange(len(part))
        assert np.array_equal(part.kept.to_numpy(), pos % 7 == 0)
    kept_only = load_features(tmp_path / "f", only_kept=True)
    assert kept_only.num_rows == int(df.kept.sum())


def test_entropy_modes_end_to_end_respect_the_threshold(log_factory, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(5)
    t = np.round(np.arange(0, 120, 0.1), 6)
    # slow wander with a pause: low-entropy stretches the subsampler can thin out
    x = np.cumsum(rng.normal(0, 0.01, len(t))) + np.where(t > 60, 5.0, t / 12)
    y = np.where((t > 30) & (t < 50), 2.0, np.sin(t / 20))
    log = log_factory({"a": {"t": t, "x": x, "y": y}}, goals=[("G", 5, 2, 0.5), ("H", 0, 0, 0.5)])
    for spec, thr in (
        ("entropy-static:200,0.05", 0.05),
        ("entropy-dynamic:150,0.1", 0.1),
        ("entropy-fft:0.05", 0.05),
        ("static:10+entropy-dynamic:20,0.05", 0.05),
    ):
        out = tmp_path / spec.replace(":", "_").replace(",", "_").replace("+", "_")
        s = compute_features(log, out, FeatureParams(subsample=spec, median_window=10))
        rep = load_report(out)
        assert 0 < s.kept < s.samples
        last = rep[rep.step == rep.step.max()]
        assert last.kept.sum() == s.kept
        assert (last.relative_loss.dropna() < thr).all()
        if spec.startswith("entropy-dynamic"):
            assert (rep.samples_in >= 150).all()


def load_report(out: Path):  # type: ignore[no-untyped-def]
    import pandas as pd

    return pd.read_parquet(out / REPORT_NAME)


def test_windows() -> None:
    step = parse_subsample("entropy-fft:0.1")[0]
    n = 400
    sine = np.sin(2 * np.pi * np.arange(n) / 40)[:, None]  # period 40 samples
    wins = windows_for(step, sine, 0.1)
    assert wins[0] == (0, 20)  # ceil(1 / (2 f) / Ts) = half a period
    assert wins[-1][1] == n
    static = windows_for(parse_subsample("entropy-static:150,0.1")[0], sine, 0.1)
    assert static == [(0, 150), (150, 300), (300, 400)]
    level = np.r_[np.zeros(100), np.full(100, 5.0), np.zeros(100)][:, None]
    dyn = windows_for(parse_subsample("entropy-dynamic:30,0.1")[0], level, 0.1)
    assert dyn == [(0, 100), (100, 200), (200, 300)]  # Pelt finds the level changes


def test_report_rows_and_specs() -> None:
    t = np.arange(50) * 0.1
    values = np.column_stack([np.arange(50) % 5, np.zeros(50)]).astype(float)
    kept, rows = subsample_segment(values, t, parse_subsample("entropy-static:25,0.05"), 0.1)
    assert [r["samples_in"] for r in rows] == [25, 25]
    assert sum(r["kept"] for r in rows) == kept.sum()
    for spec in ("static:0", "entropy-static:10", "entropy-foo:1", "entropy-fft:-1"):
        with pytest.raises(OptionError, match="subsample"):
            parse_subsample(spec)
    assert parse_subsample("none") == ()
