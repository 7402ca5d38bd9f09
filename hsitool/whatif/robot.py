"""Physical interventions: the robot's track changed, the person's path re-timed, the VO risk
recomputed by the features code.

``robot.speed*=c`` replays every robot's recorded track ``c`` times as fast from the run's
start ``t0`` (its position at ``t`` is the recorded one at ``t0 + c (t - t0)``, its velocity
``c`` times the recorded one there); ``robot.distance+=d`` moves every robot ``d`` metres
farther from the person along their line of sight (velocity unchanged).

The person walks their recorded path at the run's speed: each recorded step plus
``(v_run - v_observed) dt`` along the path, the velocity's direction the recorded one, the goal
sequence the recorded one. The other people keep their recorded tracks. At each step the
person, the other agents and the changed robots form one layer of
:func:`hsitool.features.obstacles.annotate_obstacles` (closest obstacle, VO cone or triangle
of the features' variant, range ``eta0``), and :func:`hsitool.features.vo.risk_from_terms`
gives the risk with the run's speed ``v``. With no change the result is the features' risk.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from hsitool.errors import WhatIfError

__all__ = ["PathState", "RobotChange", "Scene"]

_GAP = 1.5  # a robot is absent where its nearest recorded sample is farther than this many steps


@dataclass(frozen=True)
class RobotChange:
    """The robot part of an intervention: time-warp factor and added distance [m]."""

    speed: float = 1.0
    distance: float = 0.0

    @property
    def identity(self) -> bool:
        """True when nothing changes."""
        return self.speed == 1.0 and self.distance == 0.0


@dataclass
class _Track:
    t: np.ndarray
    xy: np.ndarray
    v: np.ndarray


class Scene:
    """Every agent's recorded states on the features grid, and the features' VO settings."""

    def __init__(self, table: pa.Table, settings: Mapping[str, Any]) -> None:
        import pyarrow.compute as pc

        need = ["t", "agent_id", "kind", "x", "y", "vx", "vy"]
        missing = [c for c in need if c not in table.column_names]
        if missing:
            raise WhatIfError(f"robot interventions need the track columns {missing}")
        self.variant = str(settings.get("risk", "paper"))
        self.eta0 = float(settings.get("eta0", 1.5))
        self.radius = float(settings.get("safety_radius", 0.5))
        self.search_range = float(settings.get("obstacle_range", 10.0))
        enc = pc.dictionary_encode(table.column("agent_id").combine_chunks())
        self.ids = [str(a) for a in enc.dictionary.to_pylist()]
        code = np.asarray(enc.indices.to_numpy(), dtype=np.int64)
        kinds = np.array(table.column("kind").to_pylist(), dtype=object)
        cols = {
            c: np.asarray(table.column(c).to_numpy(zero_copy_only=False), np.float64)
            for c in need[3:]
        }
        t = np.asarray(table.column("t").to_numpy(), np.float64)
        ok = np.isfinite(cols["x"]) & np.isfinite(cols["y"])
        vel_ok = np.isfinite(cols["vx"]) & np.isfinite(cols["vy"])
        cols["vx"], cols["vy"] = (
            np.where(vel_ok, cols["vx"], 0.0),
            np.where(vel_ok, cols["vy"], 0.0),
        )
        n_ids = len(self.ids)
        kind_of = np.empty(n_ids, dtype=object)
        kind_of[code] = kinds
        self.eligible = np.array([k in ("human", "robot") for k in kind_of], dtype=bool)
        self.robot = np.array([k == "robot" for k in kind_of], dtype=bool)
        ut = np.unique(t[ok])
        steps = np.diff(ut)
        self.dt = float(np.min(steps[steps > 1e-9])) if len(steps) else 1.0
        self.t0 = float(ut[0]) if len(ut) else 0.0
        g = np.rint((t - self.t0) / self.dt).astype(np.int64)
        keep = ok & ~self.robot[code]
        order = np.flatnonzero(keep)[np.argsort(g[keep], kind="stable")]
        self._g = g[order]
        self._code = code[order]
        self._xy = np.column_stack([cols["x"][order], cols["y"][order]])
        self._v = np.column_stack([cols["vx"][order], cols["vy"][order]])
        self.robots: dict[int, _Track] = {}
        for q in np.flatnonzero(self.robot):
            rows = np.flatnonzero(ok & (code == q))
            rows = rows[np.argsort(t[rows], kind="stable")]
            self.robots[int(q)] = _Track(
                t[rows],
                np.column_stack([cols["x"][rows], cols["y"][rows]]),
                np.column_stack([cols["vx"][rows], cols["vy"][rows]]),
            )
        self._index = {a: i for i, a in enumerate(self.ids)}

    @classmethod
    def from_features(cls, data: str | Path | pa.Table) -> Scene:
        """The scene of a features folder (all rows, every agent; the VO settings from its
        manifest) or of a features table (the features' default settings)."""
        from hsitool.features.params import FeatureParams
        from hsitool.params import to_plain

        settings: dict[str, Any] = to_plain(FeatureParams())
        if isinstance(data, pa.Table):
            return cls(data, settings)
        from hsitool.features.store import load_features
        from hsitool.manifest import read_manifest

        manifest = read_manifest(data) or {}
        settings.update(manifest.get("params", {}))
        cols = ["t", "agent_id", "kind", "x", "y", "vx", "vy"]
        return cls(load_features(data, columns=cols, only_kept=False), settings)

    def codes(self, agent_ids: list[str]) -> np.ndarray:
        """Scene codes of agent ids (-1 for an agent the scene lacks)."""
        return np.array([self._index.get(a, -1) for a in agent_ids], dtype=np.int64)

    def robots_at(
        self, t: np.ndarray, t_origin: np.ndarray, focal_xy: np.ndarray, change: RobotChange
    ) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """Per robot: (code, present mask, positions, velocities) at times ``t`` of the runs."""
        out = []
        tau = t_origin + change.speed * (t - t_origin)
        for q, tr in self.robots.items():
            if not len(tr.t):
                continue
            pos = np.column_stack([np.interp(tau, tr.t, tr.xy[:, i]) for i in range(2)])
            vel = change.speed * np.column_stack(
                [np.interp(tau, tr.t, tr.v[:, i]) for i in range(2)]
            )
            near = np.clip(np.searchsorted(tr.t, tau), 1, max(len(tr.t) - 1, 1))
            gap = np.minimum(
                np.abs(tau - tr.t[near - 1]), np.abs(tr.t[np.minimum(near, len(tr.t) - 1)] - tau)
            )
            present = (tau >= tr.t[0] - 1e-9) & (tau <= tr.t[-1] + 1e-9) & (gap <= _GAP * self.dt)
            if change.distance:
                away = pos - focal_xy
                norm = np.hypot(away[:, 0], away[:, 1])
                unit = np.where(
                    norm[:, None] > 0, away / np.where(norm > 0, norm, 1.0)[:, None], 0.0
                )
                pos = pos + change.distance * unit
            out.append((q, present, pos, vel))
        return out

    def risk(
        self,
        t: np.ndarray,
        focal: np.ndarray,
        xy: np.ndarray,
        vel: np.ndarray,
        v: np.ndarray,
        t_origin: np.ndarray,
        change: RobotChange,
    ) -> np.ndarray:
        """The VO risk of ``n`` people (scene codes ``focal``) at times ``t`` with positions
        ``xy`` and velocities ``vel`` (n, 2), speed ``v``, the robots changed from ``t_origin``
        on; every other agent as recorded."""
        from hsitool.features.obstacles import annotate_obstacles
        from hsitool.features.samples import Samples
        from hsitool.features.vo import risk_from_terms

        n = len(t)
        g = np.rint((t - self.t0) / self.dt).astype(np.int64)
        lo = np.searchsorted(self._g, g, "left")
        cnt = np.searchsorted(self._g, g, "right") - lo
        layer = np.repeat(np.arange(n), cnt)
        within = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        rows = lo[layer] + within
        keep = self._code[rows] != focal[layer]
        layer, rows = layer[keep], rows[keep]
        parts_layer = [np.arange(n), layer]
        parts_code = [focal, self._code[rows]]
        parts_xy = [xy, self._xy[rows]]
        parts_v = [vel, self._v[rows]]
        for q, present, pos, rv in self.robots_at(t, t_origin, xy, change):
            idx = np.flatnonzero(present & (focal != q))
            parts_layer.append(idx)
            parts_code.append(np.full(len(idx), q, np.int64))
            parts_xy.append(pos[idx])
            parts_v.append(rv[idx])
        both = np.concatenate(parts_xy)
        speed = np.concatenate(parts_v)
        samples = Samples.of(
            k=np.concatenate(parts_layer),
            code=np.concatenate(parts_code),
            x=both[:, 0],
            y=both[:, 1],
            vx=speed[:, 0],
            vy=speed[:, 1],
        )
        annotate_obstacles(
            samples,
            self.eligible,
            variant=self.variant,
            eta0=self.eta0,
            radius=self.radius,
            search_range=self.search_range,
            dt=self.dt,
        )
        own = {name: col[:n] for name, col in samples.items()}
        interacting = (own["ob"] >= 0) & (own["ob_dist"] < self.eta0)
        return np.asarray(
            risk_from_terms(self.variant, v, interacting, own["d_op"], own["d_bp"], own["risk_sum"])
        )


class PathState:
    """The runs' people on their recorded paths, re-timed by the run's speed."""

    def __init__(self, xy: np.ndarray, starts: np.ndarray, series: np.ndarray) -> None:
        self.xy = xy
        seg = np.repeat(np.arange(len(starts) - 1), np.diff(starts))
        step = np.r_[0.0, np.hypot(*np.diff(xy, axis=0).T)]
        step[starts[:-1]] = 0.0
        self.step = step
        within = np.cumsum(step)
        within -= np.repeat(within[starts[:-1]], np.diff(starts))
        span = float(within.max()) + 1.0 if len(within) else 1.0
        self.offset = span
        self.s = within + seg * span  # monotonic over all series
        self.low = self.s[starts[:-1]][series]
        self.high = self.s[starts[1:] - 1][series]

    def start(self, origin: np.ndarray) -> np.ndarray:
        """Arc-length state of runs starting at rows ``origin`` (their position before it)."""
        return np.asarray(self.s[origin - 1])

    def advance(self, s: np.ndarray, rows: np.ndarray, extra: np.ndarray) -> np.ndarray:
        """``s`` moved by the recorded step to ``rows`` plus ``extra`` metres (kept on the
        path)."""
        return np.asarray(np.clip(s + self.step[rows] + extra, self.low, self.high))

    def position(self, s: np.ndarray) -> np.ndarray:
        """Positions (n, 2) at arc-length states ``s``."""
        return np.column_stack([np.interp(s, self.s, self.xy[:, i]) for i in range(2)])
