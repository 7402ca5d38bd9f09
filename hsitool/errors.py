"""One exception hierarchy for user-facing errors.

Every error a user can cause (bad input file, bad option) derives from :class:`HsiError`; the CLI
turns it into one line on stderr and exit code 2. Each stage has its own subclass and re-raises
library errors ``from err`` so the cause stays attached for debugging.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "BatchError",
    "CausalError",
    "FeaturesError",
    "HsiError",
    "IngestError",
    "InputError",
    "VizError",
]


class HsiError(Exception):
    """Base of every user-facing hsitool error."""


class InputError(HsiError):
    """Bad input data: names the file and, where known, the line (1-based) and the field."""

    def __init__(
        self,
        path: str | Path,
        message: str,
        *,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.path = str(path)
        self.line = line
        self.field = field
        self.reason = message
        where = self.path
        if line is not None:
            where += f":{line}"
        if field is not None:
            where += f": field '{field}'"
        super().__init__(f"{where}: {message}")


class IngestError(HsiError):
    """Errors of the ingest stage (converters, MCAP reading and writing)."""


class FeaturesError(HsiError):
    """Errors of the features stage."""


class CausalError(HsiError):
    """Errors of causal discovery and prediction."""


class VizError(HsiError):
    """Errors of the Rerun visualisation stage."""


class BatchError(HsiError):
    """Errors of batch processing."""
