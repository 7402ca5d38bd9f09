"""Parameters of the features stage: one validated, JSON-serialisable record."""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from hsitool.errors import OptionError
from hsitool.params import at_least, choice, freeze, opt, positive, to_plain

__all__ = [
    "GOAL_MODES",
    "RESAMPLE_MODES",
    "RISKS",
    "SCENARIOS",
    "SCENARIO_VARIABLES",
    "SPEED_SOURCES",
    "THETA_WRAPS",
    "FeatureParams",
    "SubsampleStep",
    "parse_subsample",
    "rate_from_step",
]

#: The string choices, each listed once: the Literal type (mypy checks calls) and its values
#: (the CLI's choices and the object's checks).
Scenario = Literal["human-goal", "moving-obstacles"]
GoalMode = Literal["hindsight", "online"]
ThetaWrap = Literal["2pi", "pi"]
Risk = Literal["paper", "thor-code", "sim-code"]
SpeedSource = Literal["auto", "positions", "source"]
#: how the resampler fills grid points between observations (hsitool.features.resample)
ResampleMode = Literal["hold", "interpolate"]
SCENARIOS: tuple[str, ...] = typing.get_args(Scenario)
GOAL_MODES: tuple[str, ...] = typing.get_args(GoalMode)
THETA_WRAPS: tuple[str, ...] = typing.get_args(ThetaWrap)
RISKS: tuple[str, ...] = typing.get_args(Risk)
SPEED_SOURCES: tuple[str, ...] = typing.get_args(SpeedSource)
RESAMPLE_MODES: tuple[str, ...] = typing.get_args(ResampleMode)
SUBSAMPLE_KINDS = ("none", "static", "entropy-static", "entropy-dynamic", "entropy-fft")

#: The variables each scenario hands to causal discovery (and that entropy subsampling looks at).
SCENARIO_VARIABLES: dict[str, tuple[str, ...]] = {
    "human-goal": ("theta_g", "d_g", "v"),
    "moving-obstacles": ("d_g", "v", "risk"),
}


@dataclass(frozen=True)
class SubsampleStep:
    """One subsampling step: ``kind`` with its window size / step and entropy threshold."""

    kind: str
    size: int = 0
    threshold: float = 0.0

    def __str__(self) -> str:
        if self.kind == "none":
            return "none"
        if self.kind == "static":
            return f"static:{self.size}"
        if self.kind == "entropy-fft":
            return f"entropy-fft:{self.threshold:g}"
        return f"{self.kind}:{self.size},{self.threshold:g}"


def parse_subsample(spec: str) -> tuple[SubsampleStep, ...]:
    """Parse ``none | static:K | entropy-static:W,THR | entropy-dynamic:MINW,THR |
    entropy-fft:THR``; steps may be chained with ``+`` (e.g. ``static:10+entropy-dynamic:250,0.05``,
    the authors' THÖR setting), each applied to the samples the previous one kept."""
    steps = []
    for part in spec.strip().split("+"):
        kind, _, arg = part.strip().partition(":")
        kind = kind.strip().lower()
        if kind not in SUBSAMPLE_KINDS:
            raise OptionError(
                "subsample",
                f"{spec!r}: unknown mode {kind!r} (one of {', '.join(SUBSAMPLE_KINDS)})",
            )
        try:
            if kind == "none":
                if arg:
                    raise ValueError("takes no argument")
                continue
            if kind == "static":
                step = SubsampleStep(kind, size=int(arg))
            elif kind == "entropy-fft":
                step = SubsampleStep(kind, threshold=float(arg))
            else:
                size_s, thr_s = arg.split(",")
                step = SubsampleStep(kind, size=int(size_s), threshold=float(thr_s))
        except ValueError as err:
            raise OptionError("subsample", f"{spec!r}: bad argument for {kind} ({err})") from err
        if kind != "entropy-fft" and step.size < 1:
            raise OptionError("subsample", f"{spec!r}: size must be >= 1")
        if kind.startswith("entropy") and not (
            step.threshold > 0 and math.isfinite(step.threshold)
        ):
            raise OptionError("subsample", f"{spec!r}: threshold must be > 0")
        steps.append(step)
    return tuple(steps)


MEDIAN_SECONDS = 0.1
#: ``rate="auto"``: logs faster than this are resampled to it (the paper's THÖR processing
#: keeps every 10th 100 Hz sample); slower logs keep their rate.
AUTO_RATE_MAX_HZ = 10.0


def rate_from_step(step: float) -> float:
    """The sampling rate [Hz] of a median time step [s], to 6 significant digits: float time
    stamps 0.1 s apart give 10.000000000000002 Hz, which is 10 Hz (the rate a log's metadata
    states), whichever rows the step was measured on (the online features: the first chunk)."""
    return float(f"{1.0 / step:.6g}")


def _rate(value: float | str | None) -> float | str:
    if value is None:  # the library's old spelling of "log"
        return "log"
    if value in ("auto", "log"):
        return value
    try:
        rate = float(value)
    except (TypeError, ValueError):
        raise OptionError("rate", f"{value!r}: a number of Hz, 'auto' or 'log'") from None
    if not 0 < rate <= 1e9:  # NaN fails both
        raise OptionError("rate", f"{value!r}: a positive number of Hz, at most 1e9 (1 ns steps)")
    return rate


@dataclass(frozen=True)
class FeatureParams:
    """Every parameter of :func:`hsitool.features.compute_features` (recorded in the manifest).

    ``rate``: ``"auto"`` resamples logs faster than 10 Hz to 10 Hz and keeps slower ones,
    ``"log"`` keeps the log's rate (the source frame rate or the median sampling step), a number
    is a rate in Hz. ``max_gap`` None: max(5 sample periods, 0.5 s). Both are resolved before
    processing (:meth:`resolved`).
    """

    scenario: Scenario = field(
        default="human-goal",
        metadata=opt(
            "human-goal (theta_g, d_g, v) or moving-obstacles (d_g, v, VO risk).",
            choices=SCENARIOS,
        ),
    )
    goal_source: str = field(
        default="log",
        metadata=opt(
            "Goals of the features: 'log' (stored in the MCAP by ingest), 'auto' (mined from "
            "the tracks) or a goals CSV id,x,y,radius [m]."
        ),
    )
    goal_mode: GoalMode = field(
        default="hindsight",
        metadata=opt("hindsight (the authors') or online (past only).", choices=GOAL_MODES),
    )
    theta_wrap: ThetaWrap = field(
        default="2pi",
        metadata=opt("theta_g range: 2pi = [0, 2pi), pi = (-pi, pi].", choices=THETA_WRAPS),
    )
    risk: Risk = field(
        default="paper",
        metadata=opt("VO risk variant (see docs/features.md).", choices=RISKS),
    )
    eta0: float = field(
        default=1.5, metadata=opt("Interaction range [m]: obstacles farther add no risk.")
    )
    safety_radius: float = field(default=0.5, metadata=opt("VO safety radius [m] (paper variant)."))
    obstacle_range: float = field(
        default=10.0, metadata=opt("Search range for the closest agent [m] (at most 100).")
    )
    rate: float | str = field(
        default="auto",
        metadata=opt(
            "Resampling rate [Hz]: a number, 'auto' (logs faster than 10 Hz at 10 Hz) or "
            "'log' (the log's rate)."
        ),
    )
    resample: ResampleMode = field(
        default="hold",
        metadata=opt(
            "Grid points between observations: hold (the last observation at or before, the "
            "backward slope; no look-ahead) or interpolate (linear, uses the next observation).",
            choices=RESAMPLE_MODES,
        ),
    )
    max_gap: float | None = field(
        default=None,
        metadata=opt("Longest gap [s] bridged by interpolation (default max(5 periods, 0.5 s))."),
    )
    max_segment: int = field(
        default=100_000, metadata=opt("Longest segment [samples] held at once.", hidden=True)
    )
    speed_source: SpeedSource = field(
        default="auto",
        metadata=opt(
            "v from positions (median filter), the source velocity, or auto.",
            choices=SPEED_SOURCES,
        ),
    )
    median_window: int | None = field(
        default=None,
        metadata=opt("Median filter length [samples] for v (default: 0.1 s of samples)."),
    )
    subsample: str = field(
        default="none",
        metadata=opt(
            "none | static:K | entropy-static:W,THR | entropy-dynamic:MINW,THR | "
            "entropy-fft:THR; chain with '+'."
        ),
    )
    agents: tuple[str, ...] | None = field(
        default=None, metadata=opt("Comma-separated agent ids (default: all).")
    )
    chunk_rows: int = field(
        default=65_536, metadata=opt("Rows per read chunk (bounds memory).", hidden=True)
    )
    block_seconds: float = field(
        default=10.0, metadata=opt("Seconds of tracks processed at once.", hidden=True)
    )
    auto_goal_count: int = field(
        default=8, metadata=opt("Most goals mined by --goal-source auto.", hidden=True)
    )
    online_min_speed: float = field(
        default=0.2, metadata=opt("Online goals: slowest heading speed [m/s].", hidden=True)
    )
    online_heading_window: float = field(
        default=1.0, metadata=opt("Online goals: heading window [s].", hidden=True)
    )
    steps: tuple[SubsampleStep, ...] = field(default=(), compare=False, init=False)

    def __post_init__(self) -> None:
        freeze(self)
        choice("scenario", self.scenario, SCENARIOS)
        choice("goal_mode", self.goal_mode, GOAL_MODES)
        choice("resample", self.resample, RESAMPLE_MODES)
        choice("theta_wrap", self.theta_wrap, THETA_WRAPS)
        choice("risk", self.risk, RISKS)
        choice("speed_source", self.speed_source, SPEED_SOURCES)
        for name in ("eta0", "safety_radius", "obstacle_range"):
            positive(name, getattr(self, name), " of metres")
        if self.obstacle_range > 100:
            raise OptionError("obstacle_range", "must be at most 100 m")
        object.__setattr__(self, "rate", _rate(self.rate))
        positive("max_gap", self.max_gap, " of seconds")
        positive("block_seconds", self.block_seconds, " of seconds")
        at_least("max_segment", self.max_segment, 2)
        at_least("chunk_rows", self.chunk_rows, 1)
        at_least("median_window", self.median_window, 1)
        at_least("auto_goal_count", self.auto_goal_count, 1)
        if isinstance(self.goal_source, Path):
            object.__setattr__(self, "goal_source", str(self.goal_source))
        object.__setattr__(self, "steps", parse_subsample(self.subsample))

    @property
    def variables(self) -> tuple[str, ...]:
        """The scenario's variables."""
        return SCENARIO_VARIABLES[self.scenario]

    def rate_for(self, log_rate: float) -> float:
        """The analysis rate for a log sampled at ``log_rate`` Hz."""
        if self.rate == "log":
            return log_rate
        if self.rate == "auto":
            return AUTO_RATE_MAX_HZ if log_rate > AUTO_RATE_MAX_HZ * 1.01 else log_rate
        return float(self.rate)

    def resolved(self, rate: float, max_gap: float) -> FeatureParams:
        """A copy with the rate, gap bound and median window fixed.

        The default median window spans 0.1 s, the authors' 10 samples at THÖR's 100 Hz, in
        samples of the analysis rate (1, i.e. no filter, at 5 or 10 Hz).
        """
        window = self.median_window or max(1, round(MEDIAN_SECONDS * rate))
        return dataclasses.replace(self, rate=rate, max_gap=max_gap, median_window=window)

    def to_json(self) -> dict[str, Any]:
        """Parameters as plain JSON values (for the manifest)."""
        out = to_plain(self)
        if self.goal_source not in ("log", "auto"):
            out["goal_source"] = str(Path(self.goal_source))
        return out
