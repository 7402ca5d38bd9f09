"""The one-command pipeline: ingest -> features -> discover -> predict -> viz (filled by issue 5)."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the ``pipeline`` command."""
