"""Parameters of causal discovery and prediction: one frozen, validated record each.

The same objects are built by ``hsitool discover`` / ``predict``, ``pipeline``, ``batch`` and
run files, so one log gives the same graph and metrics through every entry point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hsitool.causal.citests import TEST_NAMES
from hsitool.causal.regress import GP_KINDS
from hsitool.causal.sampling import auto_max_samples
from hsitool.errors import OptionError
from hsitool.params import at_least, choice, freeze, opt, positive

__all__ = [
    "DEFAULT_MIN_STRENGTH",
    "DEFAULT_RESAMPLES",
    "REALTIME_MAX_SAMPLES",
    "DiscoverParams",
    "PredictParams",
    "WindowParams",
]


#: ``max_samples="realtime"``: caps under which a window update of ``hsitool watch`` stays below
#: a 10 s step on one core (bench/bench_online.py: gpdc-fast 5000 samples ~7 s CPU, 14 400 ~30
#: s); other tests keep their ``auto`` cap.
REALTIME_MAX_SAMPLES = {"gpdc-fast": 5000}
#: the most link-confidence resamples (each one a whole discovery: 10 000 is days of CPU)
MAX_RESAMPLES = 10_000
#: the most interval resamples over agents (each one a mean of a few numbers)
MAX_CI_RESAMPLES = 1_000_000

#: stability resamples by default: 3 seeded reruns on all samples, a link kept when 2 of them
#: select it (docs/causal.md, "Stable links"). One run let the test seed decide (ETH seq_eth: 5
#: or 6 links per seed; the simulator's human-goal log: d_g -> v at p 0.000 or 0.850 on the same
#: data); half-subsamples lost the simulator's true links (1 of 4 kept on its 60 s log); 5 or
#: more reruns cost more and did not make the real sets' graphs more stable (their undecided
#: links are selected by about half of the seeds)
DEFAULT_RESAMPLES = 3
#: effect-size floor by default, in the test's measure (GPDC: distance correlation of the
#: residuals, whose null mean is ~0.02 at T = 4000): measured on the real sets and the
#: simulator (docs/causal.md, "Sparse links")
DEFAULT_MIN_STRENGTH = 0.05


def _count_or_auto(name: str, value: int | str) -> int | str:
    """``"auto"`` / ``"realtime"``, or a whole number >= 0 (a numeric string is converted)."""
    if isinstance(value, str) and value not in ("auto", "realtime"):
        try:
            value = int(value)
        except ValueError:
            raise OptionError(
                name, f"{value!r}: a whole number, 'auto', 'realtime' or 0 (= all)"
            ) from None
    if not isinstance(value, str):
        at_least(name, value, 0)
    return value


#: ``strict`` of discovery and prediction: one meaning, one text.
_STRICT_HELP = (
    "Stop at the first unusable agent (no goal-defined sample, too short, a constant "
    "variable); by default such agents are left out and counted by reason."
)


@dataclass(frozen=True)
class DiscoverParams:
    """Every parameter of :func:`hsitool.causal.discover` (recorded in graph.json's params).

    Defaults follow Castri et al. (2022): lag exactly 1, alpha 0.05, with caps that keep a run
    on real data in minutes (``max_samples="auto"``, see
    :data:`hsitool.causal.sampling.AUTO_MAX_SAMPLES`) and agents whose series are unusable (no
    goal-defined sample, too short, constant) left out and counted (``strict`` stops).
    """

    variables: tuple[str, ...] | None = field(
        default=None,
        metadata=opt("Comma-separated variables (default: the scenario's).", flag="--vars"),
    )
    test: str = field(
        default="gpdc-fast",
        metadata=opt(
            "Independence test: gpdc-fast (GPDC's decisions, 50-100x faster), gpdc "
            "(tigramite's, the reference), parcorr, cmiknn.",
            choices=TEST_NAMES,
        ),
    )
    tau_min: int = field(default=1, metadata=opt("Smallest lag [samples] (>= 1)."))
    tau_max: int = field(default=1, metadata=opt("Largest lag [samples]."))
    alpha: float = field(default=0.05, metadata=opt("Significance level of the MCI step."))
    pc_alpha: float = field(default=0.05, metadata=opt("Significance level of the PC step."))
    agents: tuple[str, ...] | None = field(
        default=None, metadata=opt("Comma-separated agent ids (default: all).")
    )
    only_kept: bool = field(
        default=True,
        metadata=opt("Use only rows kept by subsampling, or all rows.", flag="--only-kept/--all"),
    )
    forbid: tuple[str, ...] = field(
        default=(), metadata=opt("Forbid a link SRC->DST (repeat).", repeat=True)
    )
    require: tuple[str, ...] = field(
        default=(), metadata=opt("Require a link SRC->DST (repeat).", repeat=True)
    )
    resamples: int = field(
        default=DEFAULT_RESAMPLES,
        metadata=opt(
            "Seeded resamples on which each link's selection frequency is measured (reruns "
            "on all samples, or subsamples: --resample-fraction); the graph keeps the links "
            "selected in at least --min-frequency of them (0 = one run decides)."
        ),
    )
    resample_fraction: float = field(
        default=1.0,
        metadata=opt(
            "Share (0-1] of the blocks in one resample: 1 = every resample is all samples "
            "with its own test seed; 0.5 = stability selection's half-subsamples (blocks over "
            "agents and time, without replacement; weak on short logs)."
        ),
    )
    min_frequency: float = field(
        default=0.6,
        metadata=opt("Share of the resamples [0-1] that must select a link for the graph."),
    )
    min_strength: float = field(
        default=DEFAULT_MIN_STRENGTH,
        metadata=opt(
            "Effect size: smallest |strength| of a selected link, in the test's measure "
            "(GPDC: distance correlation of the residuals; ParCorr: partial correlation)."
        ),
    )
    bootstrap: int = field(
        default=0,
        metadata=opt(
            "Former name of --resamples (N > 0 sets it; resamples no longer repeat rows)."
        ),
    )
    block_length: int = field(default=20, metadata=opt("Resample block length [samples]."))
    seed: int = field(default=0, metadata=opt("Random seed."))
    train_fraction: float | None = field(
        default=None,
        metadata=opt(
            "Discover on the training rows of predict's split only (time blocks, "
            "docs/causal.md): the share of blocks that train, as predict's (pipeline: "
            "predict's); default: all rows."
        ),
    )
    standardise: bool = field(default=True, metadata=opt("z-score variables (pooled) first."))
    min_length: int = field(default=10, metadata=opt("Shortest usable series [samples]."))
    max_samples: int | str = field(
        default="auto",
        metadata=opt(
            "Cap on the time steps analysed (a stratified sample of a larger log): N, 'auto' "
            "(by the test's cost: gpdc 500, cmiknn 2000, gpdc-fast 20000, parcorr 1000000), "
            "'realtime' (auto, but at most 5000 for gpdc-fast: ~7 s CPU per update; watch's "
            "default) or 0 (= all)."
        ),
    )
    strict: bool = field(default=False, metadata=opt(_STRICT_HELP))

    def __post_init__(self) -> None:
        freeze(self)
        choice("test", self.test, TEST_NAMES)
        if isinstance(self.tau_min, int) and self.tau_min < 1:
            raise OptionError(
                "tau_min", "must be at least 1: contemporaneous links are not supported"
            )
        at_least("tau_min", self.tau_min, 1)
        at_least("tau_max", self.tau_max, self.tau_min)
        if not (isinstance(self.alpha, int | float) and 0 < self.alpha < 1):
            raise OptionError("alpha", f"{self.alpha!r}: must lie in (0, 1)")
        if not (isinstance(self.pc_alpha, int | float) and 0 < self.pc_alpha <= 1):
            raise OptionError("pc_alpha", f"{self.pc_alpha!r}: must lie in (0, 1]")
        at_least("bootstrap", self.bootstrap, 0, MAX_RESAMPLES)
        at_least("resamples", self.resamples, 0, MAX_RESAMPLES)
        if not (isinstance(self.min_frequency, int | float) and 0 <= self.min_frequency <= 1):
            raise OptionError("min_frequency", f"{self.min_frequency!r}: must lie in [0, 1]")
        if not (
            isinstance(self.resample_fraction, int | float) and 0 < self.resample_fraction <= 1
        ):
            raise OptionError(
                "resample_fraction", f"{self.resample_fraction!r}: must lie in (0, 1]"
            )
        if not (isinstance(self.min_strength, int | float) and self.min_strength >= 0):
            raise OptionError("min_strength", f"{self.min_strength!r}: must be >= 0")
        at_least("block_length", self.block_length, 2)
        at_least("min_length", self.min_length, 2)
        at_least("seed", self.seed, 0)
        tf = self.train_fraction
        if tf is not None and not (isinstance(tf, int | float) and 0 < tf < 1):
            raise OptionError("train_fraction", f"{tf!r}: must lie in (0, 1)")
        object.__setattr__(self, "max_samples", _count_or_auto("max_samples", self.max_samples))
        if self.variables is not None and len(set(self.variables)) != len(self.variables):
            raise OptionError("variables", f"repeated variable in {list(self.variables)}")

    @property
    def n_resamples(self) -> int:
        """The resolved number of resamples (``bootstrap``, the former name, wins when set)."""
        return self.bootstrap or self.resamples

    @property
    def sample_cap(self) -> int | None:
        """The resolved ``max_samples``: a number of time steps, or None for all."""
        if self.max_samples in ("auto", "realtime"):
            auto = auto_max_samples(self.test)
            if self.max_samples == "realtime":
                return min(auto, REALTIME_MAX_SAMPLES.get(self.test, auto))
            return auto
        return int(self.max_samples) or None


@dataclass(frozen=True)
class PredictParams:
    """Every parameter of :func:`hsitool.causal.predict` (recorded in metrics.json's params).

    ``max_train`` = 2000 by default: the GP's hyper-parameters are fitted on a 500-row
    subsample and the GP is then conditioned on up to ``max_train`` rows with one O(n^3)
    Cholesky (about a second at 2000), so the larger cap costs little and uses more of a real
    log; 0 uses every training row. ``max_test`` caps the test origins (0 = all),
    ``ci_resamples`` is the
    number of bootstrap resamples over agents for the 95 % intervals.
    ``only_kept`` / ``agents`` default to the values the graph was discovered with.
    """

    train_fraction: float = field(
        default=0.7,
        metadata=opt(
            "Share of the log's time blocks used for training (the rest, spread over the "
            "whole log, is tested; docs/causal.md)."
        ),
    )
    horizon: int = field(
        default=1,
        metadata=opt("Largest number of steps [samples] rolled forward: NMAE for 1..H steps."),
    )
    max_train: int = field(
        default=2000,
        metadata=opt("Training rows the GP is conditioned on (evenly spaced; 0 = all)."),
    )
    max_test: int = field(
        default=200_000,
        metadata=opt("Test origins above which every k-th series is tested (0 = all)."),
    )
    gp: str = field(
        default="exact",
        metadata=opt("Regressor: exact (scikit-learn GPR) or fast.", choices=GP_KINDS),
    )
    seed: int = field(default=0, metadata=opt("Random seed."))
    ci_resamples: int = field(
        default=1000,
        metadata=opt("Bootstrap resamples (over agents) for the 95 % intervals of NMAE."),
    )
    only_kept: bool | None = field(
        default=None,
        metadata=opt(
            "Use only rows kept by subsampling, or all rows (default: as discovered).",
            flag="--only-kept/--all",
        ),
    )
    agents: tuple[str, ...] | None = field(
        default=None,
        metadata=opt("Comma-separated agent ids (default: as discovered)."),
    )
    strict: bool = field(default=False, metadata=opt(_STRICT_HELP))

    def __post_init__(self) -> None:
        freeze(self)
        tf = self.train_fraction
        if not (isinstance(tf, int | float) and 0 < tf < 1):
            raise OptionError("train_fraction", f"{tf!r}: must lie in (0, 1)")
        at_least("horizon", self.horizon, 1)
        choice("gp", self.gp, GP_KINDS)
        at_least("max_train", self.max_train, 0)
        if self.max_train == 1:
            raise OptionError("max_train", "1: must be at least 2 (or 0 = all)")
        at_least("seed", self.seed, 0)
        at_least("max_test", self.max_test, 0)
        at_least("ci_resamples", self.ci_resamples, 0, MAX_CI_RESAMPLES)

    @property
    def test_cap(self) -> int | None:
        """The resolved ``max_test``: a number of test origins, or None for all."""
        return self.max_test or None

    @property
    def train_cap(self) -> int | None:
        """The resolved ``max_train``: a number of rows, or None for all."""
        return self.max_train or None


@dataclass(frozen=True)
class WindowParams:
    """Sliding-window discovery beside the whole-log graph (``window`` None: off); see
    :mod:`hsitool.causal.window`."""

    window: float | None = field(
        default=None,
        metadata=opt(
            "Also discover per sliding window of this many seconds [s] (graphs.parquet, "
            "windows.parquet, drift.png)."
        ),
    )
    step: float = field(
        default=10.0, metadata=opt("Seconds between window starts [s] (with --window).")
    )
    min_samples: int = field(
        default=100,
        metadata=opt(
            "Skip (and report) windows with fewer usable samples.", flag="--window-min-samples"
        ),
    )

    def __post_init__(self) -> None:
        freeze(self)
        positive("window", self.window, " of seconds")
        positive("step", self.step, " of seconds")
        at_least("min_samples", self.min_samples, 1)
