"""Fitted forecasters: the causal and non-causal one-step models rolled forward by sampling,
and the goal-blended constant velocity.

**Training rows** (the features of the training agents, hindsight goals, every row): series cut
at goal switches (:func:`hsitool.causal.panel.load_panel`), taken at a stride of ``s`` features
steps so that one model step is one forecast step (``s = step x features rate``; the real data
sets are at 2.5 Hz and 0.4 s, ``s = 1``). The one-step models are those of ``hsitool predict``
(:func:`hsitool.causal.stepmodel.fit_step_model`: causal = the graph's parents at their lags,
non-causal = every variable at lags ``1..L``; increment targets, the persistence gate), each
with the robust standard deviation of its one-step residuals on the validation rows as the
noise of its predictive distribution.

**Rollout** (:class:`Rollout`): per sample a goal from the posterior; the model's window is
built from the position history relative to that goal (``theta_g``, ``d_g``) and the speed
history (``v``); each step every variable is drawn from its model (mean + residual noise, angles
wrapped); ``position="speed"`` moves the sampled ``v x step`` towards the point the sampled
``(theta_g, d_g)`` gives, ``"polar"`` jumps to that point. Inside a goal's radius the sample
stops (chance learnt from the training rows) or takes the next goal by the learnt transitions.

**Goal-blended constant velocity** (``cv_goal``): the observed heading ``phi`` turns towards the
sampled goal by ``beta wrap(theta_g - phi)`` per step (plus residual noise), speed held;
``beta`` is fitted by least squares on the training rows (0 = constant velocity).
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from hsitool.causal.baselines import wrap_angle
from hsitool.causal.graph import CausalGraph
from hsitool.causal.stepmodel import ANGLE_VARIABLES, StepModel, fit_step_model
from hsitool.causal.uncertainty import wrap_diff
from hsitool.errors import ForecastError
from hsitool.forecast.goals import GoalModel
from hsitool.forecast.residual import ResidualModel, cv_base, fit_residual
from hsitool.forecast.sormean import INDUCING, SoRMean, fast_means

__all__ = ["FORECAST_VARIABLES", "INDUCING", "Fitted", "Rollout", "fast_means", "fit_models"]

log = logging.getLogger(__name__)

#: the variables a rollout needs (positions follow from them)
FORECAST_VARIABLES = ("theta_g", "d_g", "v")
VALIDATION_SHARE = 0.2
MAX_VALIDATION = 2000
MIN_SPEED = 0.2


@dataclass
class Fitted:
    """The models fitted on one training set (one fold)."""

    names: list[str]
    depth: int
    theta_low: float
    causal: list[StepModel]
    non_causal: list[StepModel]
    sigma_causal: np.ndarray
    sigma_non_causal: np.ndarray
    beta: float
    sigma_heading: float
    n_train: int
    info: dict[str, object] = field(default_factory=dict)
    rollout_causal: list[StepModel] = field(default_factory=list)
    rollout_non_causal: list[StepModel] = field(default_factory=list)
    resid_causal: list[ResidualModel] = field(default_factory=list)
    resid_non_causal: list[ResidualModel] = field(default_factory=list)


def _thin(idx: np.ndarray, cap: int | None, seed: int) -> np.ndarray:
    from hsitool.causal.predict import _thin as thin

    return thin(idx, cap, seed)


def _stride(t: np.ndarray, starts: np.ndarray, step: float) -> int:
    dts = [np.diff(t[a:b]) for a, b in itertools.pairwise(starts) if b - a > 1]
    if not dts:
        raise ForecastError("training features: no series of two rows")
    dt = float(np.median(np.concatenate(dts)))
    s = max(1, round(step / dt))
    if abs(s * dt - step) > 0.05 * step:
        raise ForecastError(
            f"the features' step ({dt:g} s) does not divide the forecast step ({step:g} s): "
            f"compute features with --rate {1 / step:g} (or a multiple)"
        )
    return s


def _windows(values: np.ndarray, targets: np.ndarray, depth: int, s: int) -> np.ndarray:
    idx = targets[:, None] - s * (1 + np.arange(depth))[None, :]
    return np.asarray(values[idx])


def _residual_sigma(m: StepModel, w: np.ndarray, y: np.ndarray) -> float:
    if not len(y):
        return 0.0
    pred, _ = m.step(w)
    err = wrap_diff(y, pred) if m.target in m.angles else y - pred
    med = float(np.median(err))
    return float(1.4826 * np.median(np.abs(err - med)))


def fit_models(
    train: pa.Table,
    graph: CausalGraph,
    step: float,
    *,
    gp: str,
    max_train: int | None,
    seed: int,
    inducing: int = INDUCING,
) -> Fitted:
    """Fit both families and the goal-blended CV on the training features table."""
    from hsitool.causal.evaluation import ranges
    from hsitool.causal.panel import load_panel

    missing = [v for v in FORECAST_VARIABLES if v not in graph.variables]
    extra = [v for v in graph.variables if v not in FORECAST_VARIABLES]
    if missing or extra:
        raise ForecastError(
            f"the graph's variables {graph.variables}: forecasting needs exactly "
            f"{', '.join(FORECAST_VARIABLES)} (a human-goal graph)"
        )
    names = list(graph.variables)
    lags = max(1, graph.tau_max)
    depth = lags + 1
    p = load_panel(train, names, agents=None, only_kept=False, min_length=depth + 2)
    if p.aux is None:
        raise ForecastError("training features lack x, y, goal_x, goal_y")
    s = _stride(p.t, p.starts, step)
    first = p.starts[:-1] + s * depth
    end = p.starts[1:]
    n = np.maximum(end - first, 0)
    n_fit = np.ceil((1 - VALIDATION_SHARE) * n).astype(np.int64)
    fit_rows = ranges(first, first + n_fit)
    val_rows = ranges(first + n_fit, end)
    if len(fit_rows) < 10:
        raise ForecastError(f"only {len(fit_rows)} training rows: too few to fit the models")
    angles = frozenset(i for i, v in enumerate(names) if v in ANGLE_VARIABLES)
    theta_low = -math.pi if float(np.min(p.values[:, names.index("theta_g")])) < 0 else 0.0
    fit_idx = _thin(fit_rows, max_train, seed)
    val_idx = _thin(val_rows, MAX_VALIDATION, seed + 2)
    final_idx = _thin(np.sort(np.concatenate([fit_rows, val_rows])), max_train, seed + 3)

    def part(idx: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray]:
        return _windows(p.values, idx, depth, s), p.values[idx, j]

    parents = {v: [q for q in graph.parents(v) if q[1] <= lags] for v in names}
    index = {v: i for i, v in enumerate(names)}
    all_inputs = [(j, lag) for lag in range(1, lags + 1) for j in range(len(names))]
    causal: list[StepModel] = []
    non_causal: list[StepModel] = []
    resid: dict[str, list[ResidualModel]] = {"causal": [], "non_causal": []}
    base = {
        "fit": _bases(p, fit_idx, s, names, theta_low),
        "val": _bases(p, val_idx, s, names, theta_low),
    }
    for j, v in enumerate(names):
        args = {
            "angles": angles,
            "theta_low": theta_low,
            "gp": gp,
            "seed": seed,
            "fit": part(fit_idx, j),
            "validation": part(val_idx, j),
            "final": part(final_idx, j),
        }
        nc = fit_step_model(j, all_inputs, **args)  # type: ignore[arg-type]
        inputs = sorted(((index[a], lag) for a, lag in parents[v]), key=lambda q: (q[1], q[0]))
        c = nc if inputs == all_inputs else fit_step_model(j, inputs, **args)  # type: ignore[arg-type]
        causal.append(c)
        non_causal.append(nc)
        for fam, inp in (("causal", inputs), ("non_causal", all_inputs)):
            if fam == "non_causal" and inputs == all_inputs:
                resid[fam].append(resid["causal"][-1])
                continue
            rargs = {"angles": angles, "theta_low": theta_low, "gp": gp, "seed": seed}
            resid[fam].append(
                fit_residual(
                    j,
                    inp,
                    fit=(args["fit"][0], _resid(args["fit"][1], base["fit"][j], j in angles)),  # type: ignore[index]
                    validation=(
                        args["validation"][0],  # type: ignore[index]
                        _resid(args["validation"][1], base["val"][j], j in angles),  # type: ignore[index]
                    ),
                    **rargs,  # type: ignore[arg-type]
                )
            )
    wv = _windows(p.values, val_idx if len(val_idx) else fit_idx, depth, s)
    yv = p.values[val_idx if len(val_idx) else fit_idx]
    sig_c = np.array([_residual_sigma(m, wv, yv[:, j]) for j, m in enumerate(causal)])
    sig_n = np.array([_residual_sigma(m, wv, yv[:, j]) for j, m in enumerate(non_causal)])
    beta, sig_h = (0.0, 0.0) if p.aux is None else _fit_heading(p.aux, p.starts, s, step)
    info = {
        "stride": s,
        "lags": lags,
        "n_series": p.n_series,
        "n_train_rows": int(len(fit_rows) + len(val_rows)),
        "n_conditioned": len(final_idx),
        "residual_sigma": {
            "causal": dict(zip(names, sig_c.tolist(), strict=True)),
            "non_causal": dict(zip(names, sig_n.tolist(), strict=True)),
        },
        "fallback": {
            "causal": {v: m.fallback for v, m in zip(names, causal, strict=True)},
            "non_causal": {v: m.fallback for v, m in zip(names, non_causal, strict=True)},
        },
        "parents": {v: [[a, lag] for a, lag in parents[v]] for v in names},
        "beta": beta,
        "sigma_heading": sig_h,
    }
    fitted = Fitted(
        names, depth, theta_low, causal, non_causal, sig_c, sig_n, beta, sig_h, len(fit_rows), info
    )
    if inducing:
        for r in {id(r): r for rs in resid.values() for r in rs}.values():
            if type(getattr(r.regressor, "inner", None)).__name__ == "GaussianProcessRegressor":
                r.regressor = SoRMean(r.regressor, inducing)  # type: ignore[assignment]
    fitted.resid_causal, fitted.resid_non_causal = resid["causal"], resid["non_causal"]
    info["cv_residual"] = {
        fam: {
            v: {"fallback": r.fallback, "sigma": r.sigma, "validation_mae": r.validation}
            for v, r in zip(names, rs, strict=True)
        }
        for fam, rs in resid.items()
    }
    fitted.rollout_causal = fast_means(causal, inducing) if inducing else causal
    fitted.rollout_non_causal = fast_means(non_causal, inducing) if inducing else non_causal
    return fitted


def _bases(p: Any, idx: np.ndarray, s: int, names: list[str], theta_low: float) -> list[np.ndarray]:
    """Constant velocity's (theta_g, d_g, v) for target rows ``idx``, in ``names`` order."""
    aux = p.aux
    theta, dist, v = cv_base(
        aux[idx - s, :2],
        aux[idx - 2 * s, :2],
        aux[idx, 2:4],
        p.values[idx - s, names.index("v")],
        theta_low,
    )
    by = {"theta_g": theta, "d_g": dist, "v": v}
    return [by[n] for n in names]


def _resid(y: np.ndarray, base: np.ndarray, angle: bool) -> np.ndarray:
    return wrap_diff(y, base) if angle else y - base


def _fit_heading(aux: np.ndarray, starts: np.ndarray, s: int, step: float) -> tuple[float, float]:
    """``beta`` and the residual sigma of ``dphi = beta wrap(theta_g - phi)`` (module doc)."""
    xs, ys = [], []
    for a, b in itertools.pairwise(starts):
        pos, goal = aux[a:b, :2], aux[a:b, 2:]
        if len(pos) < 3 * s + 1:
            continue
        d = pos[s:] - pos[:-s]
        ok = np.hypot(d[:, 0], d[:, 1]) >= MIN_SPEED * step
        phi = np.arctan2(d[:, 1], d[:, 0])
        th = np.arctan2(goal[s:, 1] - pos[s:, 1], goal[s:, 0] - pos[s:, 0])
        nxt = slice(s, None)
        dphi = wrap_diff(phi[nxt], phi[:-s])
        x = wrap_diff(th[:-s], phi[:-s])
        good = ok[nxt] & ok[:-s]
        xs.append(x[good])
        ys.append(dphi[good])
    if not xs or not sum(len(x) for x in xs):
        return 0.0, 0.0
    x, y = np.concatenate(xs), np.concatenate(ys)
    beta = float(np.clip(np.dot(x, y) / max(float(np.dot(x, x)), 1e-12), 0.0, 1.0))
    r = y - beta * x
    return beta, float(1.4826 * np.median(np.abs(r - np.median(r))))


class Rollout:
    """Samples forward from observed grids; see the module docstring."""

    def __init__(
        self,
        fitted: Fitted,
        goals: GoalModel,
        step: float,
        position: str,
        noise: np.ndarray,
        uniform: np.ndarray,
    ) -> None:
        """``noise`` (N, steps, 4): standard normal draws (theta_g, d_g, v, heading);
        ``uniform`` (N, steps, 2): U(0, 1) draws of the goal switches (drawn per forecast, so
        a forecast does not depend on the others in its block)."""
        self.f, self.g, self.step, self.position = fitted, goals, step, position
        self.noise, self.uniform = noise, uniform

    def _next_goal(
        self, goal: np.ndarray, stopped: np.ndarray, pos: np.ndarray, h: int
    ) -> tuple[np.ndarray, np.ndarray]:
        g = self.g
        gxy = g.xy[goal]
        reached = ~stopped & (np.hypot(*(gxy - pos).T) < g.radius[goal])
        if not reached.any():
            return goal, stopped
        idx = np.flatnonzero(reached)
        cur = goal[idx]
        trans = g.transitions[cur]
        stop = (self.uniform[idx, h, 0] < g.stop[cur]) | (trans.sum(axis=1) <= 0)
        cdf = np.cumsum(trans, axis=1)
        u = self.uniform[idx, h, 1][:, None] * np.maximum(cdf[:, -1:], 1e-12)
        nxt = np.minimum((u > cdf).sum(axis=1), len(g.ids) - 1)
        goal, stopped = goal.copy(), stopped.copy()
        goal[idx[~stop]] = nxt[~stop]
        stopped[idx[stop]] = True
        return goal, stopped

    def causal(
        self,
        hist: np.ndarray,
        goal: np.ndarray,
        steps: int,
        *,
        causal: bool = True,
        residual: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sample paths from position histories ``hist`` (N, depth + 1, 2; index 0 = origin)
        towards ``goal`` codes (N,): positions (N, steps, 2) and goals (N, steps). With
        ``residual`` the CV-residual models (:mod:`hsitool.forecast.residual`) add to the
        constant-velocity step of the last two positions."""
        f = self.f
        models = f.rollout_causal if causal else f.rollout_non_causal
        sigma = f.sigma_causal if causal else f.sigma_non_causal
        res = f.resid_causal if causal else f.resid_non_causal
        if residual:
            sigma = np.array([r.sigma for r in res])
        jt, jd, jv = (f.names.index(v) for v in FORECAST_VARIABLES)
        pos = hist[:, : f.depth + 1].copy()
        speed = np.hypot(*(pos[:, :-1] - pos[:, 1:]).transpose(2, 0, 1)) / self.step
        pos = pos[:, : f.depth]
        n = len(goal)
        stopped = np.zeros(n, bool)
        out = np.empty((n, steps, 2))
        goals = np.empty((n, steps), np.int64)
        for h in range(steps):
            gxy = self.g.xy[goal][:, None, :]
            rel = gxy - pos
            w = np.empty((n, f.depth, len(f.names)))
            w[:, :, jt] = wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]), f.theta_low)
            w[:, :, jd] = np.hypot(rel[..., 0], rel[..., 1])
            w[:, :, jv] = speed
            new = np.empty((n, len(f.names)))
            if residual:
                base = cv_base(pos[:, 0], pos[:, 1], gxy[:, 0], speed[:, 0], f.theta_low)
                for j, b in zip((jt, jd, jv), base, strict=True):
                    new[:, j] = b + res[j].residual(w) + sigma[j] * self.noise[:, h, j]
            else:
                for j, m in enumerate(models):
                    mean, _ = m.step(w)
                    new[:, j] = mean + sigma[j] * self.noise[:, h, j]
            theta, dist = new[:, jt], np.maximum(new[:, jd], 0.0)
            v = np.maximum(new[:, jv], 0.0)
            target = gxy[:, 0] - dist[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
            if self.position == "polar":
                p_new = target
                v = np.hypot(*(p_new - pos[:, 0]).T) / self.step
            else:
                d = target - pos[:, 0]
                norm = np.hypot(d[:, 0], d[:, 1])
                last = pos[:, 0] - pos[:, 1]
                d = np.where((norm > 1e-9)[:, None], d, last)
                norm = np.hypot(d[:, 0], d[:, 1])
                unit = d / np.where(norm > 1e-9, norm, 1.0)[:, None]
                p_new = pos[:, 0] + (v * self.step)[:, None] * unit
            p_new = np.where(stopped[:, None], pos[:, 0], p_new)
            v = np.where(stopped, 0.0, v)
            pos = np.concatenate([p_new[:, None], pos[:, :-1]], axis=1)
            speed = np.concatenate([v[:, None], speed[:, :-1]], axis=1)
            out[:, h] = p_new
            goals[:, h] = goal
            goal, stopped = self._next_goal(goal, stopped, p_new, h)
        return out, goals

    def cv_goal(
        self, p0: np.ndarray, velocity: np.ndarray, goal: np.ndarray, steps: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Goal-blended constant velocity from origins ``p0`` (N, 2) with observed velocities
        (N, 2): positions (N, steps, 2) and goals (N, steps)."""
        f = self.f
        n = len(goal)
        phi = np.arctan2(velocity[:, 1], velocity[:, 0])
        spd = np.hypot(velocity[:, 0], velocity[:, 1])
        moving = spd >= MIN_SPEED
        pos = p0.copy()
        stopped = np.zeros(n, bool)
        out = np.empty((n, steps, 2))
        goals = np.empty((n, steps), np.int64)
        for h in range(steps):
            gxy = self.g.xy[goal]
            th = np.arctan2(gxy[:, 1] - pos[:, 1], gxy[:, 0] - pos[:, 0])
            turn = f.beta * wrap_diff(th, phi) + f.sigma_heading * self.noise[:, h, 3]
            phi = np.where(moving, phi + turn, phi)
            move = np.where(stopped, 0.0, spd * self.step)
            pos = pos + move[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])
            out[:, h] = pos
            goals[:, h] = goal
            goal, stopped = self._next_goal(goal, stopped, pos, h)
        return out, goals
