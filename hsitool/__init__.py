"""hsitool: causal models of human spatial interaction from tracking logs.

Stages flow one way: ``ingest`` -> ``features`` -> ``causal`` -> ``viz``; ``batch`` runs them
over many logs. Heavy libraries (tigramite, dcor, rerun) are imported lazily by the stages.
"""

from hsitool.errors import HsiError

__version__ = "0.1.0"

__all__ = ["HsiError", "__version__"]
