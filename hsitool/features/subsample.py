"""Subsampling of a segment's variables, following the authors' ``fpcmci`` package.

Entropy-based modes round the values to 1 decimal, split the series into windows (fixed size,
ruptures Pelt change points with an l2 cost, penalty 10 and a minimum size, or a size from the
FFT peak frequency ``ceil(1 / (2 f_peak) / Ts)``), and in each window compute the Shannon entropy
(base 2) of the joint histogram of the rounded row tuples. For n from T/2 down to 2 (step
``T // n``, each step tried once) take every step-th sample; stop at the first n whose entropy
differs from the window's by a relative amount >= the threshold and keep the previous (denser)
subsample; if none does, keep the sparsest one tried. ``static:K`` keeps every K-th sample.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from hsitool.features.params import SubsampleStep

__all__ = ["entropy", "optimal_sampling", "row_codes", "subsample_segment", "windows_for"]


def row_codes(values: np.ndarray) -> np.ndarray:
    """One integer per row: equal rows (after rounding to 1 decimal) share a code."""
    r = np.round(np.asarray(values, dtype=np.float64).reshape(len(values), -1), 1)
    r = np.where(np.isfinite(r), r, np.where(np.isnan(r), 1e300, np.sign(r) * 1e299))
    if len(r) == 0:
        return np.zeros(0, np.int64)
    _, inv = np.unique(r, axis=0, return_inverse=True)
    return inv.ravel().astype(np.int64)


def entropy(codes: np.ndarray) -> float:
    """Shannon entropy (bits) of the histogram of ``codes``."""
    if len(codes) == 0:
        return 0.0
    counts = np.bincount(codes)
    p = counts[counts > 0] / len(codes)
    return float(-(p * np.log2(p)).sum())


def optimal_sampling(codes: np.ndarray, threshold: float) -> tuple[np.ndarray, float, float]:
    """fpcmci's ``MovingWindow.optimal_sampling``: (kept indices, entropy of the window,
    entropy of the kept subsample)."""
    t_len = len(codes)
    full = entropy(codes)
    sub = np.arange(t_len)
    old = sub
    converged = False
    max_n = t_len // 2
    if max_n >= 2:
        ns = np.arange(max_n, 1, -1)
        steps = t_len // ns
        keep = np.ones(len(steps), bool)
        keep[1:] = steps[1:] != steps[:-1]
        for step in steps[keep].tolist():
            old = sub
            sub = np.arange(0, t_len, step)
            h = entropy(codes[sub])
            if full != 0 and abs(h - full) / full >= threshold:
                converged = True
                break
    chosen = old if converged else sub
    return chosen, full, entropy(codes[chosen])


def _static_windows(n: int, size: int) -> list[tuple[int, int]]:
    return [(a, min(a + size, n)) for a in range(0, n, max(size, 1))] or [(0, n)]


def _fft_size(values: np.ndarray, ts: float) -> int:
    from scipy.fft import rfft, rfftfreq
    from scipy.signal import find_peaks

    n = len(values)
    xf = rfftfreq(n, ts)
    sizes = []
    for col in np.nan_to_num(values.reshape(n, -1), nan=0.0).T:
        yf = np.abs(rfft(col))
        peaks, _ = find_peaks(yf)
        if len(peaks) == 0:
            continue
        top = peaks[np.argmax(yf[peaks])]
        sizes.append(math.ceil(1.0 / (2.0 * xf[top]) / ts))
    return max(1, min(sizes)) if sizes else n


def _dynamic_windows(values: np.ndarray, min_size: int) -> list[tuple[int, int]]:
    import ruptures as rpt

    n = len(values)
    if n < 2 * min_size:
        return [(0, n)]
    signal = np.nan_to_num(np.round(values.reshape(n, -1), 1), nan=0.0, posinf=0.0, neginf=0.0)
    try:
        bkps = rpt.Pelt(model="l2", min_size=min_size).fit(signal).predict(pen=10)
    except Exception:  # ruptures' BadSegmentationParameters and the like
        return [(0, n)]
    edges = [0, *[int(b) for b in bkps]]
    if edges[-1] != n:
        edges.append(n)
    return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


def windows_for(step: SubsampleStep, values: np.ndarray, ts: float) -> list[tuple[int, int]]:
    """The windows (start, end) a step splits ``values`` into."""
    n = len(values)
    if step.kind == "entropy-static":
        return _static_windows(n, step.size)
    if step.kind == "entropy-dynamic":
        return _dynamic_windows(values, step.size)
    if step.kind == "entropy-fft":
        return _static_windows(n, _fft_size(values, ts)) if n > 2 else [(0, n)]
    return [(0, n)]


def subsample_segment(
    values: np.ndarray, t: np.ndarray, steps: tuple[SubsampleStep, ...], ts: float
) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """Apply the steps in turn; return the ``kept`` mask and one report row per window."""
    n = len(values)
    idx = np.arange(n)
    report: list[dict[str, Any]] = []
    for number, step in enumerate(steps):
        vals = values[idx]
        codes = row_codes(vals)
        chosen: list[np.ndarray] = []
        if step.kind == "static":
            wins = [(0, len(idx))]
        else:
            wins = windows_for(step, vals, ts * (idx[1] - idx[0] if len(idx) > 1 else 1))
        for a, b in wins:
            wc = codes[a:b]
            if step.kind == "static":
                sel = np.arange(0, b - a, step.size)
                h_in, h_out = entropy(wc), entropy(wc[sel])
            else:
                sel, h_in, h_out = optimal_sampling(wc, step.threshold)
            chosen.append(a + sel)
            report.append(
                {
                    "step": number,
                    "mode": str(step),
                    "window_start": float(t[idx[a]]),
                    "window_end": float(t[idx[b - 1]]),
                    "samples_in": int(b - a),
                    "kept": len(sel),
                    "entropy_before": h_in,
                    "entropy_after": h_out,
                    "relative_loss": abs(h_out - h_in) / h_in if h_in > 0 else float("nan"),
                }
            )
        idx = idx[np.concatenate(chosen)] if chosen else idx[:0]
    kept = np.zeros(n, bool)
    kept[idx] = True
    return kept, report
