"""PCMCI split per target variable, so that its independence tests can run as parallel tasks.

PCMCI's two steps are separable by target ``j``: the PC step for ``j`` tests only links into
``j``, and the MCI test of ``i -> j`` conditions on the parents of ``j`` and of ``i`` (all known
once every PC step is done). So discovery with a ``map_fn`` runs

1. ``run_pc_stable`` with link assumptions holding only the links into ``j``, for every ``j``
   (parallel) -> the parents of every variable;
2. ``run_mci(parents=<all parents>)`` restricted to target ``j`` the same way, for every ``j``
   (parallel);

and merges column ``j`` of ``graph`` / ``val_matrix`` / ``p_matrix`` from task ``j``. No FDR
correction is applied (as in the serial run; one would go after the merge).

The split gives the serial result exactly when the test draws nothing from its random state in
an order-dependent way: ParCorr, GPDC and gpdc-fast (analytic; the null distribution is drawn
once per sample size, which is the same for every test of a run). ``cmiknn``'s shuffle test
draws per test, so it always runs serially (:data:`SPLIT_TESTS`).

Tasks are picklable :class:`PcmciJob` values (arrays, names, test name, seed) and module-level
functions; each builds its own tigramite ``DataFrame`` and test. ``map_fn`` is any callable
like the builtin ``map`` (``map_fn(fn, items)`` -> iterable of results in order); see
:func:`client_map` for a ``distributed.Client``.
"""

from __future__ import annotations

import dataclasses
import logging
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hsitool.causal.citests import make_test
from hsitool.causal.data import to_dataframe
from hsitool.errors import CausalError
from hsitool.threads import pinned

__all__ = ["SPLIT_TESTS", "MapFn", "PcmciJob", "client_map", "mci_target", "pc_target", "run_pcmci"]

log = logging.getLogger(__name__)

MapFn = Callable[[Callable[[Any], Any], Iterable[Any]], Iterable[Any]]
"""``map_fn(fn, items)`` -> ``fn(item)`` for every item, in order (like the builtin ``map``)."""

Assumptions = dict[int, dict[tuple[int, int], str]]
Parents = dict[int, list[tuple[int, int]]]
Matrices = tuple[np.ndarray, np.ndarray, np.ndarray]

SPLIT_TESTS: frozenset[str] = frozenset({"gpdc", "gpdc-fast", "parcorr"})


@dataclass(frozen=True)
class PcmciJob:
    """Everything one PCMCI run (or one target's share of it) needs; picklable."""

    datasets: tuple[np.ndarray, ...]
    variables: tuple[str, ...]
    test: str
    seed: int
    tau_min: int
    tau_max: int
    pc_alpha: float
    alpha: float
    assumptions: Assumptions
    target: int | None = None  # None: all targets
    parents: Parents | None = None  # phase 2: the parents of every variable

    def for_target(self, j: int, parents: Parents | None = None) -> PcmciJob:
        """This job restricted to the links into ``j``."""
        return dataclasses.replace(self, target=j, parents=parents)

    def link_assumptions(self) -> Assumptions:
        """The assumptions of the links this job tests (only into ``target`` when set)."""
        if self.target is None:
            return self.assumptions
        return {
            j: (dict(links) if j == self.target else {}) for j, links in self.assumptions.items()
        }


def client_map(client: Any, *, pure: bool = False) -> MapFn:
    """A ``map_fn`` running each item as a task of a ``distributed.Client`` (then gathered);
    ``pure`` is ``client.map``'s (False: every call is a new task)."""

    def map_fn(fn: Callable[[Any], Any], items: Iterable[Any]) -> list[Any]:
        futures = client.map(fn, list(items), pure=pure)
        return list(client.gather(futures))

    return map_fn


def _pcmci(job: PcmciJob) -> Any:
    from tigramite.pcmci import PCMCI

    return PCMCI(
        dataframe=to_dataframe(job.datasets, job.variables),
        cond_ind_test=make_test(job.test, seed=job.seed),
        verbosity=0,
    )


def _tested(assumptions: Assumptions) -> Assumptions:
    # a required link ('-->') is a fixed parent in the PC step yet still tested in MCI
    # (tigramite would give it p = 0, value = 1 untested)
    return {j: {k: "-?>" for k in links} for j, links in assumptions.items()}


def _guarded(job: PcmciJob, step: Callable[[], Any]) -> Any:
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        try:
            result = step()
        except (ValueError, np.linalg.LinAlgError) as err:
            raise CausalError(f"PCMCI failed ({job.test}): {err}") from err
    if caught:
        log.debug("PCMCI: %d library warnings, first: %s", len(caught), caught[0].message)
    return result


def _matrices(results: dict[str, Any]) -> Matrices:
    graph = np.asarray(results["graph"]) == "-->"
    return graph, np.asarray(results["val_matrix"]), np.asarray(results["p_matrix"])


def _serial(job: PcmciJob) -> Matrices:
    pcmci = _pcmci(job)

    def step() -> dict[str, Any]:
        # run_pcmci = run_pc_stable + run_mci, split for the required links (see _tested)
        parents = pcmci.run_pc_stable(
            link_assumptions=job.assumptions,
            tau_min=job.tau_min,
            tau_max=job.tau_max,
            pc_alpha=job.pc_alpha,
        )
        results: dict[str, Any] = pcmci.run_mci(
            link_assumptions=_tested(job.assumptions),
            tau_min=job.tau_min,
            tau_max=job.tau_max,
            parents=parents,
            alpha_level=job.alpha,
        )
        return results

    return _matrices(_guarded(job, step))


@pinned
def pc_target(job: PcmciJob) -> list[tuple[int, int]]:
    """Phase 1 task: the PC-stable parents of ``job.target``."""
    if job.target is None:
        raise CausalError("pc_target needs a job restricted to one target")
    pcmci = _pcmci(job)
    parents = _guarded(
        job,
        lambda: pcmci.run_pc_stable(
            link_assumptions=job.link_assumptions(),
            tau_min=job.tau_min,
            tau_max=job.tau_max,
            pc_alpha=job.pc_alpha,
        ),
    )
    return [(int(i), int(tau)) for i, tau in parents[job.target]]


@pinned
def mci_target(job: PcmciJob) -> Matrices:
    """Phase 2 task: the MCI results (graph, val, p) with only column ``job.target`` tested."""
    if job.target is None or job.parents is None:
        raise CausalError("mci_target needs a job restricted to one target, with parents")
    pcmci = _pcmci(job)
    results = _guarded(
        job,
        lambda: pcmci.run_mci(
            link_assumptions=_tested(job.link_assumptions()),
            tau_min=job.tau_min,
            tau_max=job.tau_max,
            parents=job.parents,
            alpha_level=job.alpha,
        ),
    )
    return _matrices(results)


def _split(job: PcmciJob, map_fn: MapFn) -> Matrices:
    targets = sorted(job.assumptions)
    found = list(map_fn(pc_target, [job.for_target(j) for j in targets]))
    parents: Parents = dict(zip(targets, found, strict=True))
    columns = list(map_fn(mci_target, [job.for_target(j, parents) for j in targets]))
    graph, val, pval = (np.array(m, copy=True) for m in columns[0])
    for j, (g, v, p) in zip(targets, columns, strict=True):
        graph[:, j], val[:, j], pval[:, j] = g[:, j], v[:, j], p[:, j]
    return graph, val, pval


@pinned
def run_pcmci(
    datasets: Sequence[np.ndarray],
    variables: Sequence[str],
    *,
    test: str,
    seed: int,
    tau_min: int,
    tau_max: int,
    pc_alpha: float,
    alpha: float,
    assumptions: Assumptions,
    map_fn: MapFn | None = None,
) -> Matrices:
    """PCMCI (PC step, then MCI on every candidate link) -> (found, val_matrix, p_matrix).

    ``found[i, j, tau]`` is True for a significant link ``i(t - tau) -> j(t)``. With
    ``map_fn`` (and a test in :data:`SPLIT_TESTS`), each target's share of each step is a
    separate ``map_fn`` task; the result is the same.
    """
    job = PcmciJob(
        datasets=tuple(np.asarray(d) for d in datasets),
        variables=tuple(variables),
        test=test,
        seed=seed,
        tau_min=tau_min,
        tau_max=tau_max,
        pc_alpha=pc_alpha,
        alpha=alpha,
        assumptions=assumptions,
    )
    if map_fn is None:
        return _serial(job)
    if test not in SPLIT_TESTS:
        log.info("test %s draws per test from its random state: PCMCI runs serially", test)
        return _serial(job)
    return _split(job, map_fn)
