"""Figures of the causal stage (matplotlib, headless, object API: no global backend state).

- :func:`draw_graph`: the causal graph in the paper's style (Castri et al. 2022, Fig. 3/4):
  arrow width proportional to the cross-link strength, node border width proportional to the
  auto-link strength, the numbers written on links and nodes.
- :func:`draw_nmae`: NMAE bars per variable and their mean, causal vs non-causal.
- :func:`draw_trace`: actual values vs both predictions over the test part.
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

__all__ = ["draw_graph", "draw_nmae", "draw_trace"]

CAUSAL_COLOUR = "#1f77b4"
NON_CAUSAL_COLOUR = "#ff7f0e"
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
            f"{x.strength:.2f}" + (f" (lag {x.lag})" if graph.tau_max > 1 else "")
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
        "arrow width ~ cross-link strength; node border ~ auto-link strength",
        ha="center",
        fontsize=8,
        color="#555555",
    )
    _save(fig, path)


def draw_nmae(
    nmae: Mapping[str, tuple[float, float]],
    mean: tuple[float, float],
    path: str | Path,
    *,
    title: str = "NMAE (lower is better)",
) -> None:
    """Grouped bars: per variable ``(causal, non_causal)`` NMAE, plus the mean."""
    labels = [*nmae, "mean"]
    causal = [nmae[k][0] for k in nmae] + [mean[0]]
    non_causal = [nmae[k][1] for k in nmae] + [mean[1]]
    fig = _figure(1.6 + 1.1 * len(labels), 3.8)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(labels))
    w = 0.38
    for offset, values, name, colour in (
        (-w / 2, non_causal, "non-causal", NON_CAUSAL_COLOUR),
        (w / 2, causal, "causal", CAUSAL_COLOUR),
    ):
        bars = ax.bar(x + offset, values, w, label=name, color=colour)
        for bar, v in zip(bars, values, strict=True):
            if math.isfinite(v):
                ax.annotate(
                    f"{v:.3f}",
                    (bar.get_x() + w / 2, bar.get_height()),
                    ha="center",
                    va="bottom",
                    fontsize=8,
                )
    ax.set_xticks(x, labels)
    ax.set_ylabel("NMAE")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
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
) -> None:
    """Actual series and both predictions against time."""
    fig = _figure(8.0, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, actual, color="black", linewidth=1.2, label="actual")
    ax.plot(t, non_causal, color=NON_CAUSAL_COLOUR, linewidth=1.0, label="non-causal")
    ax.plot(t, causal, color=CAUSAL_COLOUR, linewidth=1.0, linestyle="--", label="causal")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(variable)
    ax.set_title(f"{variable}: actual vs predicted {subtitle}".strip(), fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path)
