"""Small raw files in the real source formats, with the states a converter must produce.

Each writer returns ``(path, expected)`` where ``expected`` holds the rows (t, agent_id, kind,
x, y, z[, vx, vy, heading]) in SI units that the MCAP must contain.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

Expected = dict[str, list]


def _empty() -> Expected:
    return {k: [] for k in ("t", "agent_id", "kind", "x", "y", "z", "vx", "vy", "heading")}


def _add(exp: Expected, t: float, aid: str, kind: str, xyz, v=(np.nan, np.nan, np.nan)) -> None:
    exp["t"].append(float(t))
    exp["agent_id"].append(aid)
    exp["kind"].append(kind)
    for name, value in zip(("x", "y", "z"), xyz, strict=True):
        exp[name].append(float(value))
    for name, value in zip(("vx", "vy", "heading"), v, strict=True):
        exp[name].append(float(value))


THOR_BODIES = {  # body -> number of markers
    "L_frame": 1,
    "Helmet_1": 2,
    "Helmet_2": 3,
    "Helmet_3": 2,
    "Citi_1": 2,
    "Velodyne": 1,
}


def write_thor_tsv(
    path: Path, n_frames: int = 60, seed: int = 0, keep_bodies: bool = False
) -> tuple[Path, Expected]:
    """A Qualisys marker TSV (10 header lines, mm, 0.000 = missing marker), 100 Hz."""
    rng = np.random.default_rng(seed)
    run = path.stem
    names = []
    for body, k in THOR_BODIES.items():
        for m in range(1, k + 1):
            names.append(f"{body} - {m}")
    header = [
        f"NO_OF_FRAMES\t{n_frames}",
        "NO_OF_CAMERAS\t10",
        f"NO_OF_MARKERS\t{len(names)}",
        "FREQUENCY\t100",
        "NO_OF_ANALOG\t0",
        "ANALOG_FREQUENCY\t0",
        "DESCRIPTION\t--",
        "TIME_STAMP\t2019-03-25, 11:50:56.436\t12345.678",
        "DATA_INCLUDED\t3D",
        "MARKER_NAMES\t" + "\t".join(names),
        "Frame\tTime\t" + "\t".join(f"{n} {a}" for n in names for a in "XYZ"),
    ]
    exp = _empty()
    lines = []
    centre = {b: rng.uniform(-5000, 5000, 3) for b in THOR_BODIES}
    for f in range(n_frames):
        t = f / 100.0
        row = [str(f + 1), f"{t:.5f}"]
        for body, k in THOR_BODIES.items():
            centre[body] = centre[body] + rng.normal(0, 10, 3)
            marks = np.round(centre[body] + rng.normal(0, 50, (k, 3)), 3)
            missing = rng.random(k) < 0.3
            if f % 7 == 3:
                missing[:] = True  # the whole body lost at some frames
            for j in range(k):
                vals = (0.0, 0.0, 0.0) if missing[j] else marks[j]
                row += [f"{v:.3f}" for v in vals]
            kept = keep_bodies or body not in ("L_frame", "Velodyne", "Helmet_1")
            if kept and (~missing).any():
                mean = marks[~missing].mean(axis=0) / 1000.0
                kind = (
                    "robot"
                    if body.startswith("Citi")
                    else "object"
                    if body in ("L_frame", "Velodyne")
                    else "human"
                )
                _add(exp, t, f"thor/{run}/{body}", kind, mean)
        lines.append("\t".join(row))
    path.write_text("\n".join(header + lines) + "\n")
    return path, exp


def write_thor_mat(path: Path, n_frames: int = 50, seed: int = 1) -> tuple[Path, Expected]:
    """A THÖR MAT file: struct with RigidBodies.Name / Positions (bodies x 3 x N mm, NaN lost)."""
    import scipy.io

    rng = np.random.default_rng(seed)
    bodies = ["L_frame", "Helmet_1", "Helmet_2", "Helmet_5", "Velodyne", "Citi_1"]
    pos = rng.uniform(-6000, 6000, (len(bodies), 3, n_frames))
    lost = rng.random((len(bodies), n_frames)) < 0.2
    pos[np.repeat(lost[:, None, :], 3, axis=1)] = np.nan
    run = path.stem
    scipy.io.savemat(
        path,
        {
            run: {
                "Frames": n_frames,
                "FrameRate": 100.0,
                "RigidBodies": {"Name": np.array(bodies, dtype=object), "Positions": pos},
            }
        },
    )
    exp = _empty()
    for f in range(n_frames):
        for j, body in enumerate(bodies):
            if body in ("L_frame", "Velodyne", "Helmet_1") or lost[j, f]:
                continue
            kind = "robot" if body == "Citi_1" else "human"
            _add(exp, f / 100.0, f"thor/{run}/{body}", kind, pos[j, :, f] / 1000.0)
    return path, exp


MAGNI_BODIES = [
    ("Helmet_2", "Carrier-Box"),
    ("Helmet_6", "Visitors-Alone"),
    ("DARKO_Robot", "Robot"),
    ("LO1", "LO"),
]


def write_magni_csv(path: Path, n_frames: int = 40, seed: int = 2) -> tuple[Path, Expected]:
    """A THÖR-MAGNI CSV: 16 header rows, markers, centroids, rotations; duplicate frames."""
    rng = np.random.default_rng(seed)
    names = [b for b, _ in MAGNI_BODIES]
    header = [
        f"FILE_ID,{path.stem}",
        "MODALITIES_WITH_UNITS,Mocap[mm],Eyetracking[px]",
        "N_FRAMES," + str(n_frames),
        "N_MARKERS,4",
        f"N_BODIES,{len(names)}",
        "BODY_NAMES," + ",".join(names),
        "BODY_ROLES," + ",".join(r for _, r in MAGNI_BODIES),
        "N_EYETRACKERS,0",
        "EYETRACKER_NAMES,",
        "MARKER_NAMES," + ",".join(f"{b} - 1" for b in names),
        "TIME_STAMP,2022-05-12 10:00:00",
        "SCENARIO,SC1A",
        "RUN,1",
        "DATE,120522",
        "FREQUENCY,100",
        "COORDINATE_FRAME,mocap",
    ]
    assert len(header) == 16
    cols = ["Frame", "Time"]
    for b in names:
        cols += [f"{b} - 1 {a}" for a in "XYZ"]
    for b in names:
        cols += [f"{b} Centroid_{a}" for a in "XYZ"]
    for b in names:
        cols += [f"{b} R{i}" for i in range(9)]
    cols += ["Helmet_2 Gaze_X", "Helmet_2 Gaze_Y"]
    exp = _empty()
    lines = []
    run = path.stem.replace("THOR-Magni_", "")
    kinds = {"Helmet_2": "human", "Helmet_6": "human", "DARKO_Robot": "robot", "LO1": "object"}
    for f in range(n_frames):
        t = round(f / 100.0, 2)
        cents = rng.uniform(-8000, 8000, (len(names), 3)).round(3)
        missing = rng.random(len(names)) < 0.2
        row = [str(f + 1), f"{t:.2f}"]
        row += [f"{v:.3f}" for c in cents for v in c + 10]
        for j in range(len(names)):
            row += ["", "", ""] if missing[j] else [f"{v:.3f}" for v in cents[j]]
        row += ["0.5"] * (9 * len(names)) + ["", ""]
        line = ",".join(row)
        lines.append(line)
        if f % 9 == 4:
            lines.append(line)  # a duplicate Frame row
        for j, b in enumerate(names):
            if not missing[j]:
                _add(exp, t, f"thor-magni/{run}/{b}", kinds[b], cents[j] / 1000.0)
    path.write_text("\n".join([*header, ",".join(cols), *lines]) + "\n")
    return path, exp


def write_atc_csv(path: Path, n_frames: int = 80, seed: int = 3) -> tuple[Path, Expected]:
    """An ATC day file: no header; time, id, x, y, z [mm], v [mm/s], motion, facing [rad]."""
    rng = np.random.default_rng(seed)
    date = "".join(c for c in path.stem if c.isdigit())[:8]
    exp = _empty()
    lines = []
    t = 1351651200.0
    for f in range(n_frames):
        t = round(t + rng.uniform(0.025, 0.04), 3)
        for pid in rng.permutation([9350100, 9350101, 9350102 + f // 40])[: rng.integers(1, 4)]:
            x, y, z = (int(v) for v in rng.integers(-40000, 40000, 3))
            v = round(float(rng.uniform(0, 2000)), 3)
            a = round(float(rng.uniform(-3.1, 3.1)), 4)
            h = round(float(rng.uniform(-3.1, 3.1)), 4)
            lines.append(f"{t:.3f},{pid},{x},{y},{z},{v},{a},{h}")
            vel = (v / 1000 * np.cos(a), v / 1000 * np.sin(a), h)
            _add(exp, t, f"atc/{date}/{pid}", "human", (x / 1000, y / 1000, z / 1000), vel)
    path.write_text("\n".join(lines) + "\n")
    return path, exp


def write_obsmat(path: Path, n_frames: int = 30, seed: int = 4) -> tuple[Path, Expected]:
    """ETH obsmat style: whitespace, no header, frame ped x z y vx vz vy, CRLF, %e numbers."""
    rng = np.random.default_rng(seed)
    exp = _empty()
    lines = []
    for f in range(n_frames):
        frame = 780 + 6 * f
        for ped in (1, 2, 3)[: 1 + f % 3]:
            x, y, vx, vy = rng.uniform(-10, 10, 4)
            vals = [frame, ped, x, 0.0, y, vx, 0.0, vy]
            lines.append("".join(f"   {v:.7e}" for v in vals))
            _add(
                exp,
                frame * 0.4 / 6,
                f"eth/seq/{ped}",
                "human",
                (float(f"{x:.7e}"), float(f"{y:.7e}"), 0.0),
                (float(f"{vx:.7e}"), float(f"{vy:.7e}"), np.nan),
            )
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode())
    return path, exp
