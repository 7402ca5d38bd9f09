"""``whatif``: factual and intervened runs of the fitted structural model (docs/whatif.md)."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from hsitool.causal.graph import CausalGraph
from hsitool.causal.panel import load_panel
from hsitool.errors import WhatIfError
from hsitool.params import to_plain
from hsitool.threads import pinned
from hsitool.whatif.data import RolloutData, Runs, load_rollout_data, make_runs
from hsitool.whatif.params import WhatIfParams
from hsitool.whatif.robot import PathState, RobotChange, Scene
from hsitool.whatif.scm import Hook, StructuralModel, fit_structural_model, roll
from hsitool.whatif.spec import Intervention

__all__ = ["WhatIfResult", "whatif"]

log = logging.getLogger(__name__)

#: residual rows the interventional noise is drawn from, at most
MAX_POOL = 20_000


@dataclass
class WhatIfResult:
    """Factual and intervened values of every run step: arrays (N, H, J) over the ``N`` =
    draws x runs, ``valid`` (N, H) marks the steps inside a run; positions (N, H, 2) when the
    features have tracks."""

    names: list[str]
    mode: str
    dt: float
    agent_ids: list[str]
    agent: np.ndarray  # (N,) agent code
    run: np.ndarray  # (N,) run index
    draw: np.ndarray  # (N,) noise draw
    t: np.ndarray  # (N, H) time of each step [s, log clock]
    valid: np.ndarray
    factual: np.ndarray
    intervened: np.ndarray
    xy_factual: np.ndarray | None
    xy_intervened: np.ndarray | None
    robot_factual: np.ndarray | None  # (N, H, 2) the first robot, NaN where absent
    robot_intervened: np.ndarray | None
    params: dict[str, Any]
    model: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def difference(self) -> np.ndarray:
        """``intervened - factual`` (angles wrapped), NaN outside the runs."""
        from hsitool.causal.stepmodel import ANGLE_VARIABLES
        from hsitool.causal.uncertainty import wrap_diff

        out = self.intervened - self.factual
        for j, n in enumerate(self.names):
            if n in ANGLE_VARIABLES:
                out[..., j] = wrap_diff(self.intervened[..., j], self.factual[..., j])
        return np.where(self.valid[..., None], out, np.nan)


def _robot_change(ivs: list[Intervention]) -> RobotChange | None:
    speed, distance = 1.0, 0.0
    for iv in ivs:
        if iv.target == "robot.speed":
            speed = iv.value
        elif iv.target == "robot.distance":
            distance = iv.value if iv.op == "+=" else -iv.value
    change = RobotChange(speed, distance)
    return None if not any(iv.on_robot for iv in ivs) else change


@dataclass
class _Context:
    """What the hooks of one batch of runs share."""

    model: StructuralModel
    rd: RolloutData
    rows: np.ndarray  # (N, H)
    origin: np.ndarray  # (N,)
    series: np.ndarray  # (N,)
    paths: PathState | None
    scene: Scene | None
    focal: np.ndarray | None  # scene code per run
    u_risk: np.ndarray | None  # (N, H): risk noise around the recomputed risk
    dt: float  # the rows' time step [s]


class _Mover:
    """Hook: moves the runs' people along their paths at the run's speed and, for robot
    interventions, writes the recomputed risk."""

    def __init__(self, ctx: _Context, change: RobotChange | None) -> None:
        self.ctx, self.change = ctx, change
        n, h = ctx.rows.shape
        self.xy = np.full((n, h, 2), np.nan)
        self.robot = np.full((n, h, 2), np.nan)
        self.s = ctx.paths.start(ctx.origin) if ctx.paths is not None else None
        names = ctx.model.names
        self.jv = names.index("v") if "v" in names else None
        self.jr = names.index("risk") if "risk" in names else None

    def __call__(self, k: int, buf: np.ndarray) -> None:
        ctx = self.ctx
        if ctx.paths is None or self.s is None or ctx.rd.track is None:
            return
        rows = ctx.rows[:, k]
        obs_vel = ctx.rd.track[rows, 2:4]
        if self.jv is not None:
            v_run = buf[:, -1, self.jv]
            extra = v_run - ctx.rd.values[rows, self.jv]  # the run's speed over the recorded
        else:
            v_run, extra = None, np.zeros(len(rows))
        self.s = ctx.paths.advance(self.s, rows, extra * ctx.dt)
        xy = ctx.paths.position(self.s)
        self.xy[:, k] = xy
        if ctx.scene is None or self.change is None or ctx.focal is None or self.jr is None:
            return
        speed = np.hypot(obs_vel[:, 0], obs_vel[:, 1])
        scale = np.where(
            speed > 0, np.maximum(speed + extra, 0.0) / np.where(speed > 0, speed, 1), 1
        )
        vel = obs_vel * scale[:, None]
        t = ctx.rd.t[rows]
        v = np.maximum(v_run, 0.0) if v_run is not None else np.hypot(vel[:, 0], vel[:, 1])
        t0 = ctx.rd.t[ctx.origin]
        risk = ctx.scene.risk(t, ctx.focal, xy, vel, v, t0, self.change)
        noise = ctx.u_risk[:, k] if ctx.u_risk is not None else 0.0
        buf[:, -1, self.jr] = risk + noise
        robots = ctx.scene.robots_at(t, t0, xy, self.change)
        if robots:
            _, present, pos, _ = robots[0]
            self.robot[:, k] = np.where(present[:, None], pos, np.nan)


class _Setter:
    """Hook: a variable intervention applied to the factual values of the same step."""

    def __init__(self, j: int, iv: Intervention, factual: np.ndarray) -> None:
        self.j, self.iv, self.factual = j, iv, factual

    def __call__(self, k: int, buf: np.ndarray) -> None:
        buf[:, -1, self.j] = self.iv.apply(self.factual[:, k, self.j])


@pinned
def whatif(
    data: pa.Table | str | Path,
    graph: CausalGraph | str | Path,
    params: WhatIfParams | None = None,
) -> WhatIfResult:
    """Fit the structural model of ``graph`` on ``data`` (a features folder or table) and run
    it factual and intervened (see docs/whatif.md); ``params`` are the :class:`WhatIfParams`
    (None: the defaults)."""
    prm = params or WhatIfParams()
    g = graph if isinstance(graph, CausalGraph) else CausalGraph.read(graph)
    names = list(g.variables)
    ivs = prm.interventions(names)
    change = _robot_change(ivs)
    if change is not None and "risk" not in names:
        raise WhatIfError("robot.* interventions act through the VO risk: the graph has no 'risk'")
    kept = bool(g.params.get("only_kept", True)) if prm.only_kept is None else prm.only_kept
    agents = prm.agents if prm.agents is not None else g.params.get("agents")
    lags = max(1, g.tau_max)
    depth = lags + 1
    panel = load_panel(
        data, names, agents=agents, only_kept=kept, min_length=depth + 2, seed=prm.seed
    )
    model = fit_structural_model(
        panel, g, gp=prm.gp, seed=prm.seed, max_train=prm.max_train or None
    )
    rd = load_rollout_data(
        data,
        names,
        agents=agents,
        only_kept=kept,
        start=prm.start,
        end=prm.end,
        min_length=depth + 1,
    )
    if model.low is not None and model.high is not None:  # the range covers the observed rows
        model.low = np.minimum(model.low, rd.values.min(axis=0))
        model.high = np.maximum(model.high, rd.values.max(axis=0))
    dt = float(np.median(np.diff(rd.t)[np.diff(rd.t) > 0])) if len(rd.t) > 1 else 1.0
    steps = round(prm.horizon / dt) if prm.horizon > 0 else 0
    runs = make_runs(rd, depth, steps)
    return _simulate(prm, g, model, rd, runs, ivs, change, dt, data)


def _simulate(
    prm: WhatIfParams,
    g: CausalGraph,
    model: StructuralModel,
    rd: RolloutData,
    runs: Runs,
    ivs: list[Intervention],
    change: RobotChange | None,
    dt: float,
    data: pa.Table | str | Path,
) -> WhatIfResult:
    names = model.names
    draws = prm.draws
    rows1, valid1 = runs.rows(), runs.valid()
    r1, h = rows1.shape
    tile = np.tile
    rows = tile(rows1, (draws, 1))
    origin, series = tile(runs.origin, draws), tile(runs.series, draws)
    history = tile(runs.history(rd.values, model.depth), (draws, 1, 1))
    scene = Scene.from_features(data) if change is not None else None
    paths = PathState(rd.track[:, :2], rd.starts, series) if rd.track is not None else None
    focal = scene.codes([rd.agent_ids[a] for a in rd.agent[series]]) if scene else None
    # the residual of every row with a full window (counterfactual noise and the draw pool)
    windowed = np.concatenate(
        [np.arange(a + model.depth, b) for a, b in zip(rd.starts[:-1], rd.starts[1:], strict=True)]
    ).astype(np.int64)
    resid = np.zeros_like(rd.values)
    resid[windowed] = model.residuals(rd.values, windowed)
    u_phys = np.zeros(len(rd.values))
    if scene is not None and rd.track is not None and focal is not None:
        codes = scene.codes([rd.agent_ids[a] for a in rd.agent[rd.series_of_rows()]])
        jr = names.index("risk")
        phys = scene.risk(
            rd.t[windowed],
            codes[windowed],
            rd.track[windowed, :2],
            rd.track[windowed, 2:4],
            rd.values[windowed, names.index("v")]
            if "v" in names
            else np.hypot(*rd.track[windowed, 2:4].T),
            rd.t[windowed],
            RobotChange(),
        )
        u_phys[windowed] = rd.values[windowed, jr] - phys
    if prm.mode == "counterfactual":
        pick = rows
    else:
        rng = np.random.default_rng(prm.seed)
        pool = (
            windowed if len(windowed) <= MAX_POOL else rng.choice(windowed, MAX_POOL, replace=False)
        )
        pick = pool[rng.integers(0, len(pool), size=rows.shape)]
    noise = resid[pick]
    ctx = _Context(
        model,
        rd,
        rows,
        origin,
        series,
        paths,
        scene,
        focal,
        u_phys[pick] if scene is not None else None,
        dt,
    )
    identity = RobotChange() if change is not None else None
    mover_f = _Mover(ctx, identity)
    factual = roll(model, history, noise, [mover_f])
    hooks: list[Hook] = [
        _Setter(names.index(iv.target), iv, factual)
        for iv in ivs
        if not iv.on_robot and iv.target != "risk"
    ]
    mover_i = _Mover(ctx, change)
    hooks.append(mover_i)
    hooks += [_Setter(names.index(iv.target), iv, factual) for iv in ivs if iv.target == "risk"]
    intervened = roll(model, history, noise, hooks)
    notes = []
    if prm.mode == "counterfactual":
        notes.append(
            "counterfactual: the noise of every step is the observed row's residual, so "
            "the factual run reproduces the observations"
        )
    else:
        notes.append(
            f"interventional mean: residuals drawn at random ({draws} draws per run), "
            "shared by the factual and intervened runs; the factual run is the model's"
        )
    return WhatIfResult(
        names=names,
        mode=prm.mode,
        dt=dt,
        agent_ids=rd.agent_ids,
        agent=rd.agent[series],
        run=tile(np.arange(r1), draws),
        draw=np.repeat(np.arange(draws), r1),
        t=rd.t[rows],
        valid=tile(valid1, (draws, 1)),
        factual=factual,
        intervened=intervened,
        xy_factual=mover_f.xy if paths is not None else None,
        xy_intervened=mover_i.xy if paths is not None else None,
        robot_factual=mover_f.robot if scene is not None else None,
        robot_intervened=mover_i.robot if scene is not None else None,
        params={
            **to_plain(prm),
            "variables": names,
            "graph_test": g.test,
            "dt": dt,
            "horizon_steps": h,
        },
        model=model.describe(),
        notes=notes,
        counts={
            "runs": r1,
            "draws": draws,
            "agents": len(set(rd.agent[runs.series].tolist())),
            "steps": int(valid1.sum()),
        },
    )
