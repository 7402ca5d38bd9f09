"""Parameters of the Rerun recording: one frozen, validated record."""

from __future__ import annotations

from dataclasses import dataclass, field

from hsitool.errors import OptionError
from hsitool.params import at_least, freeze, opt
from hsitool.viz.decimate import MAX_LOGGED_AGENTS, MAX_TRACK_ROWS

__all__ = ["VizParams"]


@dataclass(frozen=True)
class VizParams:
    """What :func:`hsitool.viz.write_recording` records (``start`` / ``end`` in seconds of the
    log's clock; None = the whole log)."""

    agents: tuple[str, ...] | None = field(
        default=None,
        metadata=opt("Comma-separated agent ids; the first is the selected agent."),
    )
    start: float | None = field(default=None, metadata=opt("Start [s, log clock]."))
    end: float | None = field(default=None, metadata=opt("End [s, log clock], exclusive."))
    max_track_rows: int = field(
        default=MAX_TRACK_ROWS,
        metadata=opt(
            "Record every k-th time step of a log with more states (rows) than this, so the "
            "viewer can hold it; 0 = all. Not applied with --agents/--start/--end."
        ),
    )
    max_series_agents: int = field(
        default=MAX_LOGGED_AGENTS,
        metadata=opt("Feature series of at most this many agents (most feature values); 0 = all."),
    )
    batch_rows: int = field(default=65_536, metadata=opt("Track rows read at once.", hidden=True))

    def __post_init__(self) -> None:
        freeze(self)
        if self.start is not None and self.end is not None and self.end <= self.start:
            raise OptionError("end", f"{self.end!r}: must be after start ({self.start!r})")
        at_least("batch_rows", self.batch_rows, 1)
        at_least("max_track_rows", self.max_track_rows, 0)
        at_least("max_series_agents", self.max_series_agents, 0)
