"""Causal discovery: tigramite PCMCI over the agents' series, with optional bootstrap confidence.

Defaults follow Castri et al. (2022): GPDC with analytic significance, lag exactly 1
(``tau_min = tau_max = 1``), ``alpha = 0.05``, no contemporaneous links. Every agent segment is
a separate dataset of a multiple-dataset tigramite ``DataFrame``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from hsitool.causal.checks import check_inputs
from hsitool.causal.data import (
    SeriesSet,
    build_series,
    cap_samples,
    default_variables,
    load_table,
    scenario_of,
    select_rows,
)
from hsitool.causal.graph import AutoLink, CausalGraph, Link
from hsitool.causal.parallel import MapFn, run_pcmci
from hsitool.causal.params import DiscoverParams
from hsitool.causal.sampling import SampledTable, sample_features
from hsitool.causal.stability import half_subsample, rerun_seeds, selection_frequency
from hsitool.errors import CausalError, OptionError
from hsitool.params import to_plain
from hsitool.threads import pinned

__all__ = ["discover", "parse_link", "run_discover"]

log = logging.getLogger(__name__)

#: columns read beside the variables for the motion check (hsitool.causal.checks)
_MOTION = ("x", "y")


def parse_link(spec: str) -> tuple[str, str]:
    """``"SRC->DST"`` as ``(SRC, DST)``."""
    parts = spec.split("->")
    if len(parts) != 2 or not parts[0].strip() or not parts[1].strip():
        raise OptionError("link", f"bad link '{spec}': expected SRC->DST, e.g. v->d_g")
    return parts[0].strip(), parts[1].strip()


def _pairs(
    specs: Sequence[str | tuple[str, str]], variables: Sequence[str], what: str
) -> set[tuple[str, str]]:
    out: set[tuple[str, str]] = set()
    for spec in specs:
        src, dst = parse_link(spec) if isinstance(spec, str) else spec
        for name in (src, dst):
            if name not in variables:
                raise OptionError(what, f"{src}->{dst}: '{name}' is not one of {variables}")
        out.add((src, dst))
    return out


def _link_assumptions(
    variables: Sequence[str],
    tau_min: int,
    tau_max: int,
    forbid: set[tuple[str, str]],
    require: set[tuple[str, str]],
) -> dict[int, dict[tuple[int, int], str]]:
    assumptions: dict[int, dict[tuple[int, int], str]] = {}
    for j, target in enumerate(variables):
        assumptions[j] = {}
        for i, source in enumerate(variables):
            if (source, target) in forbid:
                continue
            mark = "-->" if (source, target) in require else "-?>"
            for tau in range(tau_min, tau_max + 1):
                assumptions[j][(i, -tau)] = mark
    return assumptions


@pinned
def discover(
    data: pa.Table | str | Path,
    params: DiscoverParams | None = None,
    *,
    scenario: str | None = None,
    map_fn: MapFn | None = None,
) -> CausalGraph:
    """Discover the lagged causal graph of a features table (or features folder).

    ``params`` are the :class:`~hsitool.causal.params.DiscoverParams` (None: the defaults).
    ``variables`` default to the scenario's (features manifest, else guessed from the columns).
    ``forbid`` / ``require`` take ``"SRC->DST"`` links (all lags in range); a required link is
    always reported, with its measured strength and p-value. ``bootstrap = N`` reruns PCMCI on N
    seeded two-level block-bootstrap resamples (see :func:`block_bootstrap`) and gives each link
    the share of resamples in which it is significant. ``max_samples`` caps the time steps
    analysed (evenly spread blocks; GPDC costs ~T^3). The result is a pure function of the data
    and the parameters.

    ``map_fn`` (``map``-like, e.g. :func:`hsitool.causal.parallel.client_map` of a Dask client)
    runs each PCMCI step as one task per target variable (:mod:`hsitool.causal.parallel`);
    the graph is the same as without it.

    Unusable agents are left out and counted by reason in ``params["data"]``
    (``skipped_by_reason``); ``strict`` makes the first one an error. See
    :func:`~hsitool.causal.data.build_series`.
    """
    p = params or DiscoverParams()
    tau_min, tau_max = p.tau_min, p.tau_max
    min_length = max(p.min_length, 2 * tau_max + 2)
    if scenario is None and not isinstance(data, pa.Table):
        scenario = scenario_of(data)
    max_samples = p.sample_cap
    sample = _sample(data, p.variables, scenario, p.agents, p.only_kept, max_samples, p.seed)
    if sample is not None:
        table = sample.table
    else:
        table = _as_table(data, p.variables, scenario, p.agents, p.only_kept)
    if p.train_fraction is not None:  # predict's training rows only (hsitool.causal.split)
        from hsitool.causal.split import blocks_of, training_rows

        table = training_rows(table, blocks_of(data, p.train_fraction))
    names = list(p.variables) if p.variables else default_variables(scenario, table.column_names)
    left_out, checks = check_inputs(table, names)
    names = [n for n in names if n not in left_out]
    series = build_series(
        table,
        names,
        min_length=min_length,
        standardise=p.standardise,
        strict=p.strict,
    )
    series = cap_samples(series, max_samples)
    forbid_set = _pairs(p.forbid, names, "forbid")
    require_set = _pairs(p.require, names, "require")
    if forbid_set & require_set:
        raise OptionError(
            "require", f"links both forbidden and required: {sorted(forbid_set & require_set)}"
        )
    assumptions = _link_assumptions(names, tau_min, tau_max, forbid_set, require_set)
    run: dict[str, Any] = dict(
        test=p.test, tau_min=tau_min, tau_max=tau_max, pc_alpha=p.pc_alpha, alpha=p.alpha
    )
    log.info(
        "PCMCI (%s) on %d series, %d samples, variables %s",
        p.test,
        len(series.series),
        series.n_samples,
        ", ".join(names),
    )
    frequency = None
    reruns = p.n_resamples > 0 and p.resample_fraction >= 1.0
    if not reruns:
        found, val, pval = run_pcmci(
            [s.values for s in series.series],
            names,
            seed=p.seed,
            assumptions=assumptions,
            map_fn=map_fn,
            **run,
        )
    if p.n_resamples:
        draw = _resampler(data, p, names, scenario, min_length, series, sample is not None)
        seeds = (
            rerun_seeds(p.seed, p.n_resamples)
            if reruns
            else [p.seed + b + 1 for b in range(p.n_resamples)]
        )
        chosen = selection_frequency(
            draw,
            names,
            seeds,
            min_strength=p.min_strength,
            run=run,
            assumptions=assumptions,
            map_fn=map_fn,
            label="reruns" if reruns else "subsamples",
        )
        frequency = chosen.frequency
        if reruns:  # no separate whole-data run: the reruns' medians are the figures
            val, pval = chosen.strength, chosen.p_value
            found = np.asarray(pval < p.alpha)
    keep = _kept(found, val, frequency, p)
    params_doc: dict[str, Any] = {  # the parameters as given, then what they resolved to
        **to_plain(p),
        "scenario": scenario,
        "resolved": {
            "variables": names,
            "min_length": min_length,
            "max_samples": max_samples,
            "forbid": [f"{a}->{b}" for a, b in sorted(forbid_set)],
            "require": [f"{a}->{b}" for a, b in sorted(require_set)],
        },
        "data": series.summary(),
    }
    if sample is not None:
        params_doc["data"]["sample"] = sample.summary()
    if checks:
        params_doc["data"]["checks"] = checks
    params_doc["selection"] = _selection_doc(p, names, found, val, pval, frequency, keep)
    return _to_graph(names, keep, val, pval, frequency, require_set, params_doc)


def _sample(
    data: pa.Table | str | Path,
    variables: Sequence[str] | None,
    scenario: str | None,
    agents: Sequence[str] | None,
    only_kept: bool,
    max_samples: int | None,
    seed: int,
) -> SampledTable | None:
    """A stratified sample of a features folder larger than ``max_samples`` (else None)."""
    if max_samples is None or isinstance(data, pa.Table):
        return None
    names = list(variables) if variables else default_variables(scenario)
    return sample_features(
        data, names, max_samples, agents=agents, only_kept=only_kept, seed=seed, extra=_MOTION
    )


def _as_table(
    data: pa.Table | str | Path,
    variables: Sequence[str] | None,
    scenario: str | None,
    agents: Sequence[str] | None,
    only_kept: bool,
) -> pa.Table:
    if not isinstance(data, pa.Table):
        names = list(variables or default_variables(scenario or scenario_of(data)))
        from hsitool.features.store import open_features

        have = set(open_features(data).schema.names)
        extra = [c for c in _MOTION if c not in names and c in have]
        return load_table(data, [*names, *extra], agents=agents, only_kept=only_kept)
    if agents:
        absent = set(agents) - set(pc.unique(data.column("agent_id")).to_pylist())
        if absent:
            raise CausalError(f"no features for agents {sorted(absent)}")
    return select_rows(data, agents, only_kept)


def _resampler(
    data: pa.Table | str | Path,
    p: DiscoverParams,
    names: list[str],
    scenario: str | None,
    min_length: int,
    series: SeriesSet,
    capped: bool,
) -> Callable[[int], list[np.ndarray]]:
    """``draw(b)``: the datasets of resample ``b``: all of them (reruns, ``resample_fraction``
    1) or that share of the blocks, no repeated row (subsamples).

    Under the sample cap of a features folder every resample (but a rerun's first) draws a
    fresh stratified sample (seeded by ``seed`` and ``b``), so the frequencies also cover the
    variation between samples that one seed's sample hides.
    """

    def draw(b: int) -> list[np.ndarray]:
        rng = np.random.default_rng([p.seed, b, 22])
        source = series
        rerun = p.resample_fraction >= 1.0
        if capped and not (rerun and b == 0):  # a rerun's first resample is the seed's sample
            fresh = _sample(
                data, names, scenario, p.agents, p.only_kept, p.sample_cap, p.seed * 7919 + b + 1
            )
            if fresh is not None:
                rows = fresh.table
                if p.train_fraction is not None:  # the same training rows as the full run
                    from hsitool.causal.split import blocks_of, training_rows

                    rows = training_rows(rows, blocks_of(data, p.train_fraction))
                with _quiet():
                    source = build_series(
                        rows,
                        names,
                        min_length=min_length,
                        standardise=p.standardise,
                        strict=False,
                        warn=False,
                    )
        if rerun:
            return [x.values for x in source.series]
        return half_subsample(
            source, rng, block=p.block_length, min_length=min_length, fraction=p.resample_fraction
        )

    return draw


@contextmanager
def _quiet() -> Iterator[None]:
    sampling_log = logging.getLogger("hsitool.causal.sampling")
    level = sampling_log.level
    sampling_log.setLevel(logging.WARNING)
    try:
        yield
    finally:
        sampling_log.setLevel(level)


def _kept(
    found: np.ndarray, val: np.ndarray, frequency: np.ndarray | None, p: DiscoverParams
) -> np.ndarray:
    """The links the graph keeps: selected in ``min_frequency`` of the resamples, or (without
    resamples) significant with ``|strength| >= min_strength`` in the one run."""
    if frequency is None:
        return np.asarray(found & (np.abs(val) >= p.min_strength))
    return np.asarray(frequency >= p.min_frequency - 1e-12)


def _selection_doc(
    p: DiscoverParams,
    names: list[str],
    found: np.ndarray,
    val: np.ndarray,
    pval: np.ndarray,
    frequency: np.ndarray | None,
    keep: np.ndarray,
) -> dict[str, Any]:
    """How links were chosen, and every candidate left out (significant in the whole-data run
    or selected in some resample) with its figures and the reason."""
    left_out: list[dict[str, Any]] = []
    for i, source in enumerate(names):
        for j, target in enumerate(names):
            for tau in range(p.tau_min, p.tau_max + 1):
                freq = None if frequency is None else float(frequency[i, j, tau])
                if keep[i, j, tau] or not (found[i, j, tau] or (freq or 0.0) > 0):
                    continue
                strength = float(val[i, j, tau])
                if frequency is not None:
                    reason = f"selected in {freq:.2f} of the resamples (< {p.min_frequency})"
                elif abs(strength) < p.min_strength:
                    reason = f"|strength| {abs(strength):.3f} < {p.min_strength}"
                else:
                    reason = "not significant"
                left_out.append(
                    {
                        "source": source,
                        "target": target,
                        "lag": tau,
                        "strength": strength,
                        "p_value": float(pval[i, j, tau]),
                        "frequency": freq,
                        "significant": bool(found[i, j, tau]),
                        "reason": reason,
                    }
                )
    return {
        "method": (
            "single-run"
            if frequency is None
            else "seeded-reruns"
            if p.resample_fraction >= 1.0
            else "stability-selection"
        ),
        "resamples": p.n_resamples,
        "fraction": p.resample_fraction,
        "block": p.block_length,
        "min_frequency": p.min_frequency,
        "min_strength": p.min_strength,
        "left_out": left_out,
    }


def _to_graph(
    names: list[str],
    found: np.ndarray,
    val: np.ndarray,
    pval: np.ndarray,
    frequency: np.ndarray | None,
    require: set[tuple[str, str]],
    params: dict[str, Any],
) -> CausalGraph:
    tau_min, tau_max = int(params["tau_min"]), int(params["tau_max"])
    links: list[Link] = []
    auto: dict[str, AutoLink] = {}
    for j, target in enumerate(names):
        for i, source in enumerate(names):
            best: AutoLink | None = None
            for tau in range(tau_min, tau_max + 1):
                if not (found[i, j, tau] or (source, target) in require):
                    continue
                conf = None if frequency is None else float(frequency[i, j, tau])
                strength, p = float(val[i, j, tau]), float(pval[i, j, tau])
                if i != j:
                    links.append(Link(source, target, tau, strength, p, conf))
                elif best is None or abs(strength) > abs(best.strength):
                    best = AutoLink(tau, strength, p, conf)
            if best is not None:
                auto[target] = best
    return CausalGraph(
        variables=names,
        tau_min=tau_min,
        tau_max=tau_max,
        test=str(params["test"]),
        alpha=float(params["alpha"]),
        links=links,
        autodependency=auto,
        params=params,
    )


def run_discover(
    features_dir: str | Path,
    out_dir: str | Path,
    params: DiscoverParams | None = None,
    *,
    map_fn: MapFn | None = None,
    force: bool = False,
) -> CausalGraph:
    """:func:`discover` on a features folder; writes graph.json, graph.png, graph.md, manifest.

    ``params`` are the :class:`DiscoverParams` (None: the defaults).

    ``map_fn`` is passed to :func:`discover` (where the tests run; not recorded in the graph).
    The folder is written whole or not at all (:func:`hsitool.atomic.atomic_dir`); an existing
    folder that is not a discover output is refused unless ``force`` (:mod:`hsitool.outputs`).
    """
    from hsitool.atomic import atomic_dir
    from hsitool.causal.plot import draw_graph
    from hsitool.causal.report import graph_markdown
    from hsitool.integrity import output_hashes
    from hsitool.manifest import write_manifest
    from hsitool.outputs import folder_output, guard

    features_dir = Path(features_dir)
    guard([folder_output(out_dir, "discover")], [features_dir], force=force)
    graph = discover(features_dir, params, map_fn=map_fn)
    with atomic_dir(out_dir) as tmp:
        graph.write(tmp / "graph.json")
        draw_graph(graph, tmp / "graph.png")
        (tmp / "graph.md").write_text(graph_markdown(graph))
        write_manifest(
            tmp,
            stage="discover",
            params=graph.params,
            inputs=[features_dir],
            extra={
                "outputs": ["graph.json", "graph.png", "graph.md"],
                "sha256": output_hashes(tmp, ["graph.json"]),  # checked on read
            },
        )
    log.info("graph: %d links -> %s", len(graph.links), Path(out_dir) / "graph.json")
    return graph
