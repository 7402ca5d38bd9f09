"""Goal sets: built-in ones from the literature, or a CSV file ``id,x,y,radius``.

Built-ins (DESIGN.md §1, converted from millimetres to metres):

* ``thor-exp1``: the five goals the authors used for THÖR Experiment 1 (Qualisys world frame);
* ``atc``: the three goals used for ATC file ``atc-20121114.csv``, radius 2 m each.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pcsv

from hsitool.errors import InputError
from hsitool.ingest.common import unit_scale
from hsitool.ingest.schema import GOAL_SCHEMA

__all__ = ["BUILTIN_GOALS", "load_goals"]

#: name -> rows (id, x [mm], y [mm], radius [m]).
BUILTIN_GOALS: dict[str, list[tuple[str, float, float, float]]] = {
    "thor-exp1": [
        ("G1", 3915.15, 6649.11, 2.0),
        ("G2", 6000.0, 3543.81, 0.75),
        ("G3", 1930.0, -4020.0, 2.0),
        ("G4", -4700.0, -4700.0, 2.0),
        ("G5", -207.612, 3875.55, 1.5),
    ],
    "atc": [
        ("G1", 46264.0, -20022.0, 2.0),
        ("G2", -14220.0, -9931.0, 2.0),
        ("G3", -10184.0, 22708.0, 2.0),
    ],
}


def _builtin(name: str) -> pa.Table:
    rows = BUILTIN_GOALS[name]
    return pa.table(
        {
            "goal_id": [r[0] for r in rows],
            "x": [r[1] * 0.001 for r in rows],
            "y": [r[2] * 0.001 for r in rows],
            "radius": [r[3] for r in rows],
        },
        schema=GOAL_SCHEMA,
    )


def load_goals(spec: str | Path, *, units: str = "m") -> pa.Table:
    """Goals as a :data:`GOAL_SCHEMA` table (metres).

    ``spec`` is a built-in name (``thor-exp1``, ``atc``) or a CSV file with a header naming
    ``id`` (or ``goal_id``), ``x``, ``y`` and ``radius``; ``units`` (m, cm, mm) applies to all
    three lengths of the file.
    """
    if isinstance(spec, str) and spec in BUILTIN_GOALS:
        return _builtin(spec)
    path = Path(spec)
    if not path.is_file():
        names = ", ".join(sorted(BUILTIN_GOALS))
        raise InputError(path, f"no such goals file (built-in goal sets: {names})")
    scale = unit_scale(units)
    if path.stat().st_size == 0:
        raise InputError(path, "empty goals file", line=1)
    try:
        table = pcsv.read_csv(path)
    except (pa.ArrowInvalid, OSError) as err:
        raise InputError(path, f"cannot read goals CSV ({err})", line=1) from err
    cols = {c.strip().lower(): c for c in table.column_names}
    if "goal_id" in cols and "id" not in cols:
        cols["id"] = cols["goal_id"]
    for need in ("id", "x", "y", "radius"):
        if need not in cols:
            raise InputError(
                path, f"missing column {need!r} (need id,x,y,radius)", line=1, field=need
            )
    out: dict[str, pa.Array] = {"goal_id": table.column(cols["id"]).cast(pa.string())}
    for name in ("x", "y", "radius"):
        col = table.column(cols[name])
        if not (pa.types.is_integer(col.type) or pa.types.is_floating(col.type)):
            raise InputError(path, "non-numeric values", line=2, field=name)
        if col.null_count:
            row = next(i for i, v in enumerate(col.to_pylist()) if v is None)
            raise InputError(path, "missing value", line=row + 2, field=name)
        out[name] = col.cast(pa.float64()).to_numpy() * scale
    ids = out["goal_id"]
    if ids.null_count:
        raise InputError(path, "missing goal id", field="id")
    return pa.table(out, schema=GOAL_SCHEMA)
