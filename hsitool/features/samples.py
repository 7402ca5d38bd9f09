"""Resampled agent states as columns (struct of arrays), from the resampler to the writer.

A :class:`Samples` holds one NumPy array per field, all of one length. The resampler writes the
base fields (:data:`BASE_FIELDS`); the cross-agent step adds the obstacle and VO fields
(:data:`OBSTACLE_FIELDS`) once a time step is final; the segment writer hands the columns to
Arrow as they are. Taking rows or joining blocks works column by column (``np.take``,
``np.concatenate``), and nothing ever packs the fields into records (the 152-byte records of
the former structured dtype needed byte copies between every buffer and a transposition at the
end).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

import numpy as np

__all__ = ["BASE_FIELDS", "OBSTACLE_FIELDS", "Samples"]

#: The fields the resampler sets: name -> dtype.
BASE_FIELDS: dict[str, np.dtype] = {
    "code": np.dtype(np.int32),  # agent index (order of first appearance)
    "k": np.dtype(np.int64),  # grid index: t = origin + k * dt
    "seg": np.dtype(np.int32),  # segment number of the agent
    "x": np.dtype(np.float64),
    "y": np.dtype(np.float64),
    "vx": np.dtype(np.float64),
    "vy": np.dtype(np.float64),
}

#: The cross-agent fields: name -> (dtype, the "nothing known" value: no obstacle, NaN
#: geometry, 0 terms).
OBSTACLE_FIELDS: dict[str, tuple[np.dtype, float]] = {
    "ob": (np.dtype(np.int32), -1),  # closest obstacle's code, -1 when none within range
    "ob_dist": (np.dtype(np.float64), np.nan),
    "inside": (np.dtype(np.bool_), False),
    "d_op": (np.dtype(np.float64), 0.0),
    "d_bp": (np.dtype(np.float64), 0.0),
    "apex_x": (np.dtype(np.float64), np.nan),
    "apex_y": (np.dtype(np.float64), np.nan),
    "left_x": (np.dtype(np.float64), np.nan),
    "left_y": (np.dtype(np.float64), np.nan),
    "right_x": (np.dtype(np.float64), np.nan),
    "right_y": (np.dtype(np.float64), np.nan),
    # sim-code: the sum over obstacles within eta0 of exp(d_op + d_bp)
    "risk_sum": (np.dtype(np.float64), 0.0),
}


class Samples(Mapping[str, np.ndarray]):
    """Equal-length columns by field name (a read-only mapping; ``s[name] = values`` replaces a
    column, ``s[name][rows] = values`` writes into it)."""

    __slots__ = ("_cols", "_n")

    def __init__(self, cols: Mapping[str, np.ndarray]) -> None:
        self._cols = dict(cols)
        lengths = {len(c) for c in self._cols.values()}
        if len(lengths) > 1:
            raise ValueError(f"columns of different lengths {sorted(lengths)}")
        self._n = lengths.pop() if lengths else 0

    @classmethod
    def empty(cls, n: int = 0, *, obstacles: bool = False) -> Samples:
        """``n`` samples: base fields unset (``np.empty``), obstacle fields (if asked) blank."""
        cols = {name: np.empty(n, dtype) for name, dtype in BASE_FIELDS.items()}
        out = cls(cols)
        return out.with_obstacles() if obstacles else out

    @classmethod
    def of(cls, **cols: np.ndarray | Sequence[float]) -> Samples:
        """Samples from field values (cast to the declared dtypes); the base fields not given
        are zero, the obstacle fields are added blank."""
        n = len(next(iter(cols.values()))) if cols else 0
        base = {
            name: np.asarray(cols[name], dtype) if name in cols else np.zeros(n, dtype)
            for name, dtype in BASE_FIELDS.items()
        }
        out = cls(base).with_obstacles()
        for name, values in cols.items():
            if name not in base:
                out[name] = np.asarray(values)
        return out

    def __getitem__(self, name: str) -> np.ndarray:
        return self._cols[name]

    def __setitem__(self, name: str, values: np.ndarray) -> None:
        if len(values) != self._n:
            raise ValueError(f"{name}: {len(values)} values for {self._n} samples")
        dtype = BASE_FIELDS.get(name) or OBSTACLE_FIELDS.get(name, (None, 0))[0]
        self._cols[name] = np.asarray(values, dtype)

    def __iter__(self) -> Iterator[str]:
        return iter(self._cols)

    def __len__(self) -> int:
        return self._n

    @property
    def has_obstacles(self) -> bool:
        """The obstacle fields are present."""
        return "ob" in self._cols

    def with_obstacles(self) -> Samples:
        """These samples (the same arrays) with the obstacle fields added blank."""
        if self.has_obstacles:
            return self
        cols = dict(self._cols)
        for name, (dtype, blank) in OBSTACLE_FIELDS.items():
            cols[name] = np.full(self._n, blank, dtype)
        return Samples(cols)

    def take(self, rows: np.ndarray) -> Samples:
        """The samples at ``rows`` (indices or a boolean mask), every column copied."""
        if rows.dtype == np.bool_:
            rows = np.flatnonzero(rows)
        return Samples({name: col.take(rows) for name, col in self._cols.items()})

    @staticmethod
    def concat(parts: Sequence[Samples]) -> Samples:
        """The parts (same fields) one after the other; a single part is returned as it is."""
        if len(parts) == 1:
            return parts[0]
        names = list(parts[0])
        return Samples({name: np.concatenate([p[name] for p in parts]) for name in names})
