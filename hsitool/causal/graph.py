"""The discovered causal graph as a plain dataclass with an exact JSON round trip.

``graph.json``::

    {"variables": [...], "tau_min": 1, "tau_max": 1, "test": "gpdc", "alpha": 0.05,
     "links": [{"source": "v", "target": "d_g", "lag": 1, "strength": .., "p_value": ..,
                "confidence": ..|null}],
     "autodependency": {"v": {"lag": 1, "strength": .., "p_value": .., "confidence": ..}},
     "params": {...}}

``links`` holds cross links only (source != target); auto-links live in ``autodependency`` and
appear only when significant (or required).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hsitool.atomic import atomic_write_text
from hsitool.errors import CausalError, InputError

__all__ = ["AutoLink", "CausalGraph", "Link"]


def _num(value: Any) -> float:
    number = float(value)
    return number if math.isfinite(number) else 0.0


def _conf(value: Any) -> float | None:
    return None if value is None else float(value)


@dataclass(frozen=True)
class Link:
    """A lagged cross link ``source(t - lag) -> target(t)``."""

    source: str
    target: str
    lag: int
    strength: float
    p_value: float
    confidence: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON form of the link (its fields, in order)."""
        return asdict(self)


@dataclass(frozen=True)
class AutoLink:
    """A significant auto-link ``x(t - lag) -> x(t)`` (the strongest lag when several)."""

    lag: int
    strength: float
    p_value: float
    confidence: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON form of the auto-link (its fields, in order)."""
        return asdict(self)


@dataclass
class CausalGraph:
    """Variables, lagged cross links, auto-links and the parameters that produced them."""

    variables: list[str]
    tau_min: int
    tau_max: int
    test: str
    alpha: float
    links: list[Link] = field(default_factory=list)
    autodependency: dict[str, AutoLink] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)

    def edges(self) -> set[tuple[str, str]]:
        """The cross links as ``(source, target)`` pairs, whatever their lag."""
        return {(link.source, link.target) for link in self.links}

    def parents(self, target: str, *, lags: bool = False) -> list[tuple[str, int]]:
        """Parents of ``target`` as ``(variable, lag)``, in variable order, auto-link included.

        With ``lags=False`` an auto-link counts at its strongest lag only (as stored); every
        cross-link lag is listed.
        """
        if target not in self.variables:
            raise CausalError(f"'{target}' is not a variable of the graph ({self.variables})")
        found = {(link.source, link.lag) for link in self.links if link.target == target}
        if target in self.autodependency:
            found.add((target, self.autodependency[target].lag))
        order = {name: i for i, name in enumerate(self.variables)}
        return sorted(found, key=lambda p: (order[p[0]], p[1]))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (see the module docstring)."""
        return {
            "variables": list(self.variables),
            "tau_min": self.tau_min,
            "tau_max": self.tau_max,
            "test": self.test,
            "alpha": self.alpha,
            "links": [link.to_dict() for link in self.links],
            "autodependency": {k: v.to_dict() for k, v in self.autodependency.items()},
            "params": self.params,
        }

    def to_json(self) -> str:
        """Deterministic JSON text (stable key order, no timestamps)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"

    def write(self, path: str | Path) -> None:
        """Write ``graph.json`` atomically."""
        atomic_write_text(path, self.to_json())

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> CausalGraph:
        """Rebuild a graph from its JSON form; raises KeyError/TypeError/ValueError when bad."""
        if not isinstance(doc["variables"], list):
            raise TypeError("'variables' must be a list of names")
        variables = [str(v) for v in doc["variables"]]
        links = [
            Link(
                source=str(d["source"]),
                target=str(d["target"]),
                lag=int(d.get("lag", 1)),
                strength=_num(d.get("strength", 0.0)),
                p_value=_num(d.get("p_value", 0.0)),
                confidence=_conf(d.get("confidence")),
            )
            for d in doc.get("links", [])
        ]
        auto = {
            str(k): AutoLink(
                lag=int(d.get("lag", 1)),
                strength=_num(d.get("strength", 0.0)),
                p_value=_num(d.get("p_value", 0.0)),
                confidence=_conf(d.get("confidence")),
            )
            for k, d in dict(doc.get("autodependency", {})).items()
        }
        for name in [*(x.source for x in links), *(x.target for x in links), *auto]:
            if name not in variables:
                raise ValueError(f"link names unknown variable '{name}'")
        return cls(
            variables=variables,
            tau_min=int(doc.get("tau_min", 1)),
            tau_max=int(doc.get("tau_max", 1)),
            test=str(doc.get("test", "")),
            alpha=float(doc.get("alpha", 0.05)),
            links=links,
            autodependency=auto,
            params=dict(doc.get("params", {})),
        )

    @classmethod
    def read(cls, path: str | Path) -> CausalGraph:
        """Read ``graph.json``; a malformed file is an InputError naming it."""
        p = Path(path)
        if p.is_dir():
            p = p / "graph.json"
        try:
            doc = json.loads(p.read_text())
        except FileNotFoundError as err:
            raise InputError(p, "no such graph file") from err
        except json.JSONDecodeError as err:
            raise InputError(p, f"not JSON: {err.msg}", line=err.lineno) from err
        try:
            return cls.from_dict(doc)
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(p, f"not a causal graph: {err}") from err
