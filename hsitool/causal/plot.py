"""Figures of the causal stage (matplotlib, headless, object API: no global backend state).

- :func:`draw_graph`: the causal graph in the paper's style (Castri et al. 2022, Fig. 3/4):
  arrow width proportional to the cross-link strength, node border width proportional to the
  auto-link strength, the numbers written on links and nodes.
- :func:`draw_nmae`: NMAE bars (95 % intervals) per variable and their mean, causal,
  non-causal, persistence and constant velocity.
- :func:`draw_horizon`: NMAE against the number of steps rolled forward.
- :func:`draw_trace`: actual values vs the predictions over the test part.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hsitool.atomic import atomic_path
from hsitool.causal.graph import CausalGraph

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["FAMILIES", "draw_graph", "draw_horizon", "draw_nmae", "draw_trace"]

CAUSAL_COLOUR = "#1f77b4"
NON_CAUSAL_COLOUR = "#ff7f0e"
PERSISTENCE_COLOUR = "#7f7f7f"
CV_COLOUR = "#2ca02c"
_NODE_R = 0.2


def _figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> None:
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})


def _layout(names: Sequence[str]) -> dict[str, tuple[float, float]]:
    import networkx as nx

    g = nx.DiGraph()
    g.add_nodes_from(names)
    if len(names) == 1:
        return {names[0]: (0.0, 0.0)}
    pos = nx.circular_layout(g, scale=1.0)
    return {n: (float(pos[n][0]), float(pos[n][1])) for n in names}


def _frequency_note(graph: CausalGraph) -> str:
    sel = graph.params.get("selection") or {}
    kinds = {"stability-selection": "subsamples", "seeded-reruns": "seeded reruns"}
    if sel.get("method") not in kinds:
        return ""
    return (
        f"\nf = selection frequency over {sel['resamples']} {kinds[sel['method']]} "
        f"(kept: f >= {sel['min_frequency']}, |strength| >= {sel['min_strength']})"
    )


def draw_graph(graph: CausalGraph, path: str | Path, *, title: str | None = None) -> None:
    """Write ``graph.png``: nodes on a circle, lagged cross links as weighted arrows."""
    from matplotlib.patches import Circle, FancyArrowPatch

    fig = _figure(5.5, 5.5)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_position((0.04, 0.08, 0.92, 0.84))
    pos = _layout(graph.variables)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    half = max(max(xs) - min(xs), max(ys) - min(ys)) / 2 + 0.5
    cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    points_per_unit = 0.92 * 5.5 * 72 / (2 * half)
    shrink = _NODE_R * points_per_unit + 2
    max_cross = max([abs(x.strength) for x in graph.links] + [1e-9])
    pairs: dict[tuple[str, str], list[Any]] = {}
    for link in graph.links:
        pairs.setdefault((link.source, link.target), []).append(link)
    for (src, dst), links in sorted(pairs.items()):
        strongest = max(links, key=lambda x: abs(x.strength))
        (x1, y1), (x2, y2) = pos[src], pos[dst]
        rad = 0.18 if (dst, src) in pairs else 0.08
        width = 1.0 + 7.0 * abs(strongest.strength) / max_cross
        arrow = FancyArrowPatch(
            (x1, y1),
            (x2, y2),
            connectionstyle=f"arc3,rad={rad}",
            arrowstyle="-|>",
            mutation_scale=10 + 1.5 * width,
            linewidth=width,
            color="#404040",
            shrinkA=shrink,
            shrinkB=shrink,
            zorder=1,
        )
        ax.add_patch(arrow)
        mx = (x1 + x2) / 2 + 0.5 * rad * (y2 - y1)
        my = (y1 + y2) / 2 - 0.5 * rad * (x2 - x1)
        text = ", ".join(
            f"{x.strength:.2f}"
            + (f" (lag {x.lag})" if graph.tau_max > 1 else "")
            + ("" if x.confidence is None else f" f{x.confidence:.1f}")
            for x in sorted(links, key=lambda x: x.lag)
        )
        ax.text(
            mx,
            my,
            text,
            ha="center",
            va="center",
            fontsize=9,
            zorder=3,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.85},
        )
    for name in graph.variables:
        x, y = pos[name]
        auto = graph.autodependency.get(name)
        border = 1.0 + 8.0 * abs(auto.strength) if auto else 1.0
        ax.add_patch(
            Circle(
                (x, y),
                _NODE_R,
                facecolor="#dbe9f6" if auto else "#f2f2f2",
                edgecolor="#08306b" if auto else "#999999",
                linewidth=border,
                linestyle="-" if auto else "--",
                zorder=2,
            )
        )
        ax.text(x, y + 0.05, name, ha="center", va="center", fontsize=11, weight="bold", zorder=4)
        label = f"{auto.strength:.2f}" if auto else "-"
        ax.text(x, y - 0.08, label, ha="center", va="center", fontsize=9, zorder=4)
    ax.set_xlim(cx - half, cx + half)
    ax.set_ylim(cy - half, cy + half)
    ax.set_aspect("equal")
    ax.axis("off")
    lags = (
        f"lag {graph.tau_min}"
        if graph.tau_min == graph.tau_max
        else f"lags {graph.tau_min}-{graph.tau_max}"
    )
    ax.set_title(
        title or f"PCMCI ({graph.test}), {lags}, alpha {graph.alpha}",
        fontsize=10,
    )
    fig.text(
        0.5,
        0.03,
        "arrow width ~ cross-link strength; node border ~ auto-link strength"
        + _frequency_note(graph),
        ha="center",
        fontsize=8,
        color="#555555",
    )
    _save(fig, path)


#: display order, label and colour of the predictor families
FAMILIES: tuple[tuple[str, str, str], ...] = (
    ("causal", "causal", CAUSAL_COLOUR),
    ("non_causal", "non-causal", NON_CAUSAL_COLOUR),
    ("persistence", "persistence", PERSISTENCE_COLOUR),
    ("constant_velocity", "constant velocity", CV_COLOUR),
)

Estimate = tuple[float, float, float]  # value, 95 % low, 95 % high (NaN: none)


def draw_nmae(
    nmae: Mapping[str, Mapping[str, Estimate]],
    mean: Mapping[str, Estimate],
    path: str | Path,
    *,
    title: str = "NMAE, 1 step ahead (lower is better; bars: 95 % bootstrap over agents)",
) -> None:
    """Grouped bars with error bars: per variable and for the mean, one bar per family."""
    labels = [*nmae, "mean"]
    rows = [nmae[k] for k in nmae] + [mean]
    families = [f for f in FAMILIES if any(f[0] in r for r in rows)]
    fig = _figure(2.0 + 1.6 * len(labels), 4.0)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(labels))
    w = 0.8 / max(1, len(families))
    for i, (key, name, colour) in enumerate(families):
        est = [r.get(key, (math.nan,) * 3) for r in rows]
        values = np.array([e[0] for e in est], dtype=float)
        low = np.array([e[1] for e in est], dtype=float)
        high = np.array([e[2] for e in est], dtype=float)
        ok = np.isfinite(low) & np.isfinite(high)
        yerr = np.vstack([np.where(ok, values - low, 0), np.where(ok, high - values, 0)])
        offset = (i - (len(families) - 1) / 2) * w
        bars = ax.bar(
            x + offset,
            np.nan_to_num(values),
            w,
            yerr=np.maximum(yerr, 0),
            capsize=2,
            label=name,
            color=colour,
        )
        for bar, v in zip(bars, values, strict=True):
            if math.isfinite(v):
                ax.annotate(
                    f"{v:.3f}",
                    (bar.get_x() + w / 2, bar.get_height()),
                    ha="center",
                    va="bottom",
                    fontsize=6,
                    rotation=90,
                    xytext=(0, 2),
                    textcoords="offset points",
                )
    ax.set_xticks(x, labels)
    ax.set_ylabel("NMAE")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    _save(fig, path)


def draw_horizon(
    curves: Mapping[str, Mapping[str, Sequence[Estimate]]],
    path: str | Path,
) -> None:
    """NMAE against steps ahead, one panel per variable, one line (and 95 % band) per family."""
    names = list(curves)
    fig = _figure(3.2 * max(1, len(names)), 3.4)
    for i, v in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1)
        for key, label, colour in FAMILIES:
            est = curves[v].get(key)
            if not est:
                continue
            steps = np.arange(1, len(est) + 1)
            val = np.array([e[0] for e in est], dtype=float)
            if not np.isfinite(val).any():
                continue
            lo = np.array([e[1] for e in est], dtype=float)
            hi = np.array([e[2] for e in est], dtype=float)
            ax.plot(steps, val, marker="o", markersize=3, color=colour, label=label)
            if np.isfinite(lo).all() and np.isfinite(hi).all():
                ax.fill_between(steps, lo, hi, color=colour, alpha=0.15, linewidth=0)
        ax.set_xlabel("steps ahead")
        ax.set_title(v, fontsize=10)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_ylabel("NMAE")
            ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def draw_trace(
    t: np.ndarray,
    actual: np.ndarray,
    causal: np.ndarray,
    non_causal: np.ndarray,
    path: str | Path,
    *,
    variable: str,
    subtitle: str = "",
    baselines: Mapping[str, np.ndarray] | None = None,
) -> None:
    """Actual series and the predictions (both GPs and any ``baselines`` by family key)."""
    fig = _figure(8.0, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, actual, color="black", linewidth=1.2, label="actual")
    for key, label, colour in FAMILIES[2:]:
        values = (baselines or {}).get(key)
        if values is not None and np.isfinite(values).any():
            ax.plot(t, values, color=colour, linewidth=0.8, linestyle=":", label=label)
    ax.plot(t, non_causal, color=NON_CAUSAL_COLOUR, linewidth=1.0, label="non-causal")
    ax.plot(t, causal, color=CAUSAL_COLOUR, linewidth=1.0, linestyle="--", label="causal")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(variable)
    ax.set_title(f"{variable}: actual vs predicted {subtitle}".strip(), fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path)
