"""The round-3 fault sweep (issue 26): generated cases, each one command line run in a fresh
process forked from a clean server (bounded in time), judged by what it did to the files around it.

Classes (every case of a class is generated from the lists below, never listed by hand):

* ``output``: every writing command x every output slot (main and secondary outputs) x every
  output kind that must be refused (devices, FIFOs, sockets, inputs and their links, foreign
  files and folders, a user's file that looks like hsitool's);
* ``artefact``: every reader of an artefact x every damage of that artefact kind (features part
  files, graph.json, metrics.json, traces.parquet);
* ``input``: every command that reads a path x every special or endless input (FIFO, an endless
  device, a socket, a folder, a 50 MB single-line text);
* ``runfile``: every field of every stage's parameter object x values of the wrong kind, absurd
  sizes, deep nesting, undecodable bytes;
* ``ros``: tf transforms with non-finite or non-unit rotations;
* ``writers``: two pipelines into one output folder at once;
* ``disk``: a full disk under the Rerun writers (viz, watch).

Outcomes: ``clean`` (the expected result: a refusal is exit 2 and one ``hsitool: error:`` line),
``silent damage`` (a protected file changed, a damaged artefact was used with exit 0, a
temporary was left), ``traceback`` (a traceback, another exit code or a many-line error), ``hang``
(no end within the case's time-out).

Run the whole sweep and print the table: ``python tests/faults/sweep.py [--class NAME]``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hsitool.causal.params import DiscoverParams, PredictParams
from hsitool.features.params import FeatureParams

OUTCOMES = ("clean", "silent damage", "traceback", "hang")


# -- the inputs every case reads (copied into the case folder when a case may change them) -----


@dataclass(frozen=True)
class Env:
    root: Path
    raw: Path  # THÖR TSV (20 s, 2 walkers, 10 Hz)
    goals: Path  # its goals CSV
    log: Path  # its MCAP
    feat: Path  # its features folder
    graph: Path  # its discover folder (graph.json)
    pred: Path  # its predict folder (metrics.json, traces.parquet)
    feat_other: Path  # features of another run (seed 1)
    feat_obst: Path  # features of a moving-obstacles run
    csv: Path  # a small generic CSV
    long_line: Path  # a 50 MB text file of one line


def make_env(root: Path) -> Env:
    """Small real inputs made by hsitool itself (a few seconds)."""
    from hsitool.causal import run_discover, run_predict
    from hsitool.features import compute_features
    from hsitool.sim import goals_csv_path, simulate, write_goals_csv, write_mcap, write_thor_tsv

    root.mkdir(parents=True, exist_ok=True)
    result = simulate("human-goal", seed=0, n_agents=2, duration=20.0, rate=10.0)
    raw = Path(write_thor_tsv(result, root / "run.tsv"))
    log = Path(write_mcap(result, root / "run.mcap"))
    goals = write_goals_csv(result, goals_csv_path(raw))
    compute_features(log, root / "feat")
    run_discover(root / "feat", root / "graph", DiscoverParams(test="parcorr"))
    run_predict(
        root / "feat", root / "graph" / "graph.json", root / "pred", PredictParams(max_train=50)
    )
    other = simulate("human-goal", seed=1, n_agents=2, duration=20.0, rate=10.0)
    compute_features(write_mcap(other, root / "other.mcap"), root / "feat_other")
    obst = simulate("moving-obstacles", seed=0, n_agents=2, duration=20.0, rate=10.0)
    compute_features(
        write_mcap(obst, root / "obst.mcap"),
        root / "feat_obst",
        FeatureParams(scenario="moving-obstacles"),
    )
    csv = root / "tracks.csv"
    csv.write_text("t,id,x,y\n" + "".join(f"{k / 10},a,{k / 10},0\n" for k in range(50)))
    long_line = root / "long.csv"
    with open(long_line, "wb") as fh:
        fh.write(b"t,id,x,y" + b",pad" * (50 * 1024 * 1024 // 4))
    return Env(
        root,
        raw,
        goals,
        log,
        root / "feat",
        root / "graph",
        root / "pred",
        root / "feat_other",
        root / "feat_obst",
        csv,
        long_line,
    )


def copy_inputs(env: Env, case: Path) -> dict[str, Path]:
    """A private copy of the inputs a case may point its outputs at."""
    out: dict[str, Path] = {}
    for key in ("raw", "log", "feat", "graph"):
        src: Path = getattr(env, key)
        dest = case / "in" / key / src.name
        dest.parent.mkdir(parents=True)
        if src.is_dir():
            shutil.copytree(src, dest)
        else:
            shutil.copy2(src, dest)
        out[key] = dest
    out["goals"] = out["raw"].with_name(env.goals.name)
    shutil.copy2(env.goals, out["goals"])
    return out


def snapshot(*roots: Path) -> dict[str, tuple[str, int, str]]:
    """Every entry below ``roots``: kind, mode and content hash (links not followed)."""
    out: dict[str, tuple[str, int, str]] = {}
    for root in roots:
        if not os.path.lexists(root):
            continue
        entries = [root] if root.is_symlink() or not root.is_dir() else [root, *root.rglob("*")]
        for p in sorted(entries):
            st = p.lstat()
            if stat.S_ISLNK(st.st_mode):
                out[str(p)] = ("link", st.st_mode, os.readlink(p))
            elif stat.S_ISDIR(st.st_mode):
                out[str(p)] = ("dir", st.st_mode, "")
            elif stat.S_ISREG(st.st_mode):
                out[str(p)] = ("file", st.st_mode, hashlib.sha256(p.read_bytes()).hexdigest())
            else:
                out[str(p)] = ("node", st.st_mode, str(st.st_rdev))
    return out


# -- a case --------------------------------------------------------------------------------


@dataclass
class Plan:
    """What one case runs and what it must not change."""

    argv: list[str] | list[list[str]]  # one command line, or several run at once
    protect: list[Path]
    expect: str = "refuse"  # refuse: exit 2, one line; either: exit 0 or a refusal
    match: str = ""  # a refusal's line must hold this
    timeout: float = 30.0
    check: Callable[[], str | None] | None = None  # after the run: a damage found, or None
    no_temporaries: Path | None = None  # a folder that must hold no hsitool temporary after


@dataclass(frozen=True)
class Case:
    cls: str
    name: str
    make: Callable[[Env, Path], Plan | None]  # None: does not apply
    slow: bool = False


@dataclass
class Result:
    case: Case
    outcome: str
    detail: str = ""
    seconds: float = 0.0


# -- running a command line in a clean forked process ---------------------------------------


def _child(argv: list[str], err_path: str) -> None:
    os.setpgid(0, 0)
    fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 2)
    null = os.open(os.devnull, os.O_RDWR)
    os.dup2(null, 0)
    os.dup2(null, 1)
    sys.argv = ["hsitool", "-q", *argv]
    from hsitool.cli import main

    try:
        main()
        code = 0
    except SystemExit as stop:
        code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    sys.stderr.flush()
    os._exit(code)


_CTX: Any = None
#: imported once by the fork server, so that each case's process starts warm
PRELOAD = [
    "hsitool.cli",
    "hsitool.causal.discover",
    "hsitool.causal.predict",
    "hsitool.features.compute",
    "hsitool.ingest.convert",
    "hsitool.pipeline",
    "hsitool.runfile",
    "pyarrow.dataset",
    "pyarrow.parquet",
]


def _context() -> Any:
    global _CTX
    if _CTX is None:
        _CTX = multiprocessing.get_context("forkserver")
        _CTX.set_forkserver_preload(PRELOAD)
    return _CTX


def run_many(argvs: list[list[str]], folder: Path, timeout: float) -> list[tuple[int, str]]:
    """Run the command lines at once, each in its own process group; (exit code, stderr) each,
    code -9 for a run that did not end within ``timeout`` seconds (it is killed)."""
    ctx = _context()
    procs = []
    for k, argv in enumerate(argvs):
        err = folder / f"stderr.{k}"
        p = ctx.Process(target=_child, args=(argv, str(err)), daemon=False)
        p.start()
        procs.append((p, err))
    deadline = time.monotonic() + timeout
    out = []
    for p, err in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        hung = p.is_alive()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(p.pid, signal.SIGKILL)  # the run and anything it started
        p.join()
        text = err.read_text(errors="replace") if err.exists() else ""
        out.append((-9 if hung else int(p.exitcode or 0), text))
        with contextlib.suppress(FileNotFoundError):
            err.unlink()
    return out


def _temporaries(folder: Path) -> list[str]:
    from hsitool.atomic import final_of_temp

    if not folder.is_dir():
        return []
    return sorted(
        p.name for p in folder.iterdir() if final_of_temp(p) != p or p.name.endswith(".tmp")
    )


def _judge(plan: Plan, code: int, err: str) -> tuple[str, str]:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    one_line = code == 2 and len(lines) == 1 and lines[0].startswith("hsitool: error: ")
    if code == -9:
        return "hang", f"no end within {plan.timeout:.0f} s"
    if "Traceback" in err or code not in (0, 2) or (code == 2 and not one_line):
        tail = lines[-1] if lines else ""
        return "traceback", f"exit {code}: {tail[:160]}"
    if plan.expect == "refuse" and code == 0:
        return "silent damage", "accepted (exit 0)"
    if one_line and plan.match and plan.match not in lines[0]:
        return "traceback", f"unclear error (no {plan.match!r}): {lines[0][:160]}"
    return "clean", lines[0][:160] if lines else ""


def run_case(case: Case, env: Env, folder: Path) -> Result:
    """Prepare, run and judge one case in ``folder`` (an empty folder of its own)."""
    started = time.monotonic()
    plan = case.make(env, folder)
    if plan is None:
        return Result(case, "n/a")
    before = snapshot(*plan.protect)
    argvs = plan.argv if plan.argv and isinstance(plan.argv[0], list) else [plan.argv]
    runs = run_many(typing.cast(list[list[str]], argvs), folder, plan.timeout)
    outcomes = [_judge(plan, code, err) for code, err in runs]
    worst = max(
        outcomes, key=lambda o: {"clean": 0, "traceback": 1, "silent damage": 2}.get(o[0], 3)
    )
    outcome, detail = worst
    if outcome != "hang":
        after = snapshot(*plan.protect)
        changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
        damage = plan.check() if plan.check is not None else None
        left = _temporaries(plan.no_temporaries) if plan.no_temporaries else []
        if changed:
            outcome, detail = "silent damage", f"changed {Path(changed[0]).name}: {detail}"
        elif damage:
            outcome, detail = "silent damage", damage
        elif left:
            outcome, detail = "silent damage", f"left {left[0]}"
    return Result(case, outcome, detail, time.monotonic() - started)


# -- class output: every command x every output slot x every output kind --------------------


@dataclass(frozen=True)
class Slot:
    """One output path of one command: ``argv(inputs, path, case)``; ``inputs`` the keys of
    the inputs the command reads; ``folder`` whether the output is a folder."""

    name: str
    argv: Callable[[dict[str, Path], Path, Path], list[str]]
    inputs: tuple[str, ...]
    folder: bool = False
    kind: str = ""  # a recognisable hsitool kind (for the look-alike case)
    at: str = "out"  # the name of the faulty path in the case folder


WATCH = ["--test", "parcorr", "--window", "10", "--step", "5"]
PIPE = ["--test", "parcorr", "--no-viz", "--max-train", "50"]
SIM = ["simulate", "human-goal", "--duration", "20", "--rate", "10", "--n-agents", "2"]

SLOTS = (
    Slot("ingest -o", lambda i, p, c: ["ingest", "thor", str(i["raw"]), "-o", str(p)], ("raw",)),
    Slot("simulate -o", lambda i, p, c: [*SIM, "-f", "thor", "-o", str(p)], ()),
    Slot(
        "simulate goals",
        lambda i, p, c: [*SIM, "-f", "thor", "-o", str(p.with_name("s.tsv"))],
        (),
        kind="goals-csv",
        at="s_goals.csv",
    ),
    Slot("samples DIR", lambda i, p, c: ["samples", str(p.parent)], (), at="human_goal_thor.tsv"),
    Slot(
        "viz -o",
        lambda i, p, c: ["viz", str(i["log"]), "--features", str(i["feat"]), "-o", str(p)],
        ("log", "feat"),
    ),
    Slot(
        "viz --screenshot",
        lambda i, p, c: ["viz", str(i["log"]), "-o", str(c / "v.rrd"), "--screenshot", str(p)],
        ("log",),
    ),
    Slot("features -o", lambda i, p, c: ["features", str(i["log"]), "-o", str(p)], ("log",), True),
    Slot(
        "discover -o",
        lambda i, p, c: ["discover", str(i["feat"]), "-o", str(p), "--test", "parcorr"],
        ("feat",),
        True,
    ),
    Slot(
        "predict -o",
        lambda i, p, c: [
            "predict",
            str(i["feat"]),
            "--graph",
            str(i["graph"] / "graph.json"),
            "-o",
            str(p),
            "--max-train",
            "50",
        ],
        ("feat",),
        True,
    ),
    Slot(
        "forecast -o",
        lambda i, p, c: [
            "forecast",
            str(i["log"]),
            "-f",
            str(i["feat"]),
            "-g",
            str(i["graph"] / "graph.json"),
            "-o",
            str(p),
        ],
        ("log", "feat"),
        True,
    ),
    Slot(
        "whatif -o",
        lambda i, p, c: [
            "whatif",
            str(i["feat"]),
            "-g",
            str(i["graph"] / "graph.json"),
            "--do",
            "v*=0.5",
            "-o",
            str(p),
        ],
        ("feat",),
        True,
    ),
    Slot("recover -o", lambda i, p, c: ["recover", str(i["log"]), "-o", str(p)], ("log",)),
    Slot("watch -o", lambda i, p, c: ["watch", str(i["log"]), "-o", str(p), *WATCH], ("log",)),
    Slot(
        "watch --windows-out",
        lambda i, p, c: ["watch", str(i["log"]), "--windows-out", str(p), *WATCH],
        ("log", "feat"),
        True,
    ),
    Slot(
        "pipeline -o",
        lambda i, p, c: [
            "pipeline",
            str(i["raw"]),
            "-f",
            "thor",
            "--goals",
            str(i["goals"]),
            "-o",
            str(p),
            *PIPE,
        ],
        ("raw",),
        True,
    ),
    Slot(
        "batch -o",
        lambda i, p, c: ["batch", str(i["raw"]), "-f", "thor", "-o", str(p), "--stages", "ingest"],
        ("raw",),
        True,
    ),
)


def _chardev(p: Path) -> None:
    os.mknod(p, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a null device of the case's own


OutKind = Callable[[Path, Path, dict[str, Path], str, Slot], Path | None]


def _node(make: Callable[[Path], None]) -> OutKind:
    def kind(case: Path, p: Path, inp: dict[str, Path], key: str, slot: Slot) -> Path | None:
        make(p)
        return p

    return kind


def _link_to_device(case: Path, p: Path, inp: dict[str, Path], key: str, slot: Slot) -> Path:
    _chardev(case / "null0")
    p.symlink_to(case / "null0")
    return p


def _is_input(case: Path, p: Path, inp: dict[str, Path], key: str, slot: Slot) -> Path | None:
    return None if slot.at != "out" else inp[key]


def _hard_link(case: Path, p: Path, inp: dict[str, Path], key: str, slot: Slot) -> Path | None:
    if inp[key].is_dir() or slot.at != "out":
        return None
    os.link(inp[key], p)
    return p


def _symlink(case: Path, p: Path, inp: dict[str, Path], key: str, slot: Slot) -> Path | None:
    if slot.at != "out":
        return None
    p.symlink_to(inp[key])
    return p


def _foreign(case: Path, p: Path, inp: dict[str, Path], key: str, slot: Slot) -> Path:
    if slot.folder:
        p.mkdir()
        (p / "notes.txt").write_text("the user's own notes\n")
    else:
        p.write_text("the user's own data\n")
    return p


def _look_alike(case: Path, p: Path, inp: dict[str, Path], key: str, slot: Slot) -> Path | None:
    if slot.kind != "goals-csv":
        return None
    p.write_text("id,x,y,radius\nmy_door,1.5,2.5,0.4\n")  # the user's own goals, same header
    return p


OUTPUT_KINDS: dict[str, tuple[OutKind, bool]] = {  # kind -> (maker, per input)
    "char-device": (_node(_chardev), False),
    "fifo": (_node(os.mkfifo), False),
    "socket": (_node(lambda p: os.mknod(p, stat.S_IFSOCK | 0o666)), False),
    "symlink-to-device": (_link_to_device, False),
    "foreign": (_foreign, False),
    "look-alike": (_look_alike, False),
    "is-input": (_is_input, True),
    "hard-link-of-input": (_hard_link, True),
    "symlink-to-input": (_symlink, True),
}


def _output_case(slot: Slot, kind: str, key: str) -> Callable[[Env, Path], Plan | None]:
    def make(env: Env, case: Path) -> Plan | None:
        inp = copy_inputs(env, case)
        p = case / slot.at
        target = OUTPUT_KINDS[kind][0](case, p, inp, key, slot)
        if target is None:
            return None
        # a folder output keeps the user's files in it (pipeline and batch write beside them)
        kept = [target / "notes.txt"] if kind == "foreign" and slot.folder else [target]
        beside = kind == "foreign" and slot.name in ("pipeline -o", "batch -o")
        return Plan(
            slot.argv(inp, target, case),
            [case / "in", *kept],
            expect="either" if beside else "refuse",
            timeout=30.0,
        )

    return make


def output_cases() -> list[Case]:
    cases = []
    for slot in SLOTS:
        for kind, (_, per_input) in OUTPUT_KINDS.items():
            for key in slot.inputs if per_input else ("",):
                name = f"{slot.name} | {kind}" + (f" ({key})" if key else "")
                whole = kind == "foreign" and slot.name in ("pipeline -o", "batch -o")  # runs
                cases.append(Case("output", name, _output_case(slot, kind, key), slow=whole))
    return cases


# -- class artefact: every reader x every damage of its artefact -----------------------------


def _part(folder: Path) -> Path:
    return sorted((folder / "features").rglob("part-*.parquet"))[0]


def _flip_page(path: Path, column: int) -> None:
    """Flip one bit in the middle of the data of ``column`` (first row group)."""
    import pyarrow.parquet as pq

    meta = pq.ParquetFile(path).metadata.row_group(0).column(column)
    start = meta.data_page_offset
    at = start + meta.total_compressed_size * 2 // 3
    data = bytearray(path.read_bytes())
    data[at] ^= 0x10
    path.write_bytes(bytes(data))


def _flip_digit(path: Path, k: int) -> None:
    """Turn the k-th digit of a text file into another digit (the text stays valid)."""
    data = bytearray(path.read_bytes())
    digits = [i for i, b in enumerate(data) if 0x30 <= b <= 0x39]
    data[digits[(k * 7919) % len(digits)]] ^= 0x01
    path.write_bytes(bytes(data))


Damage = Callable[[Env, Path], None]  # damages the copy of the artefact folder


def _feature_damages() -> dict[str, Damage]:
    out: dict[str, Damage] = {}
    for col, name in ((0, "t"), (7, "x"), (11, "theta_g"), (13, "v")):
        out[f"bit flip in page of {name}"] = lambda env, f, col=col: _flip_page(_part(f), col)

    def other_run(env: Env, f: Path) -> None:
        shutil.copy2(_part(env.feat_other), _part(f).with_name("part-00099.parquet"))

    def other_dataset(env: Env, f: Path) -> None:
        d = f / "features" / "dataset=elsewhere"
        d.mkdir()
        shutil.copy2(_part(env.feat_other), d / "part-00000.parquet")

    def obstacles(env: Env, f: Path) -> None:
        shutil.copy2(_part(env.feat_obst), _part(f).with_name("part-00099.parquet"))

    def symlinked(env: Env, f: Path) -> None:
        _part(f).with_name("part-00099.parquet").symlink_to(_part(env.feat_other))

    def symlink_own(env: Env, f: Path) -> None:
        part = _part(f)
        moved = f.parent / "elsewhere.parquet"
        part.rename(moved)
        part.symlink_to(moved)

    def nesting(env: Env, f: Path) -> None:
        part = _part(f)
        (part.parent / "extra").mkdir()
        part.rename(part.parent / "extra" / part.name)

    out.update(
        {
            "part from another run": other_run,
            "part from another dataset": other_dataset,
            "part from a moving-obstacles run": obstacles,
            "symlinked foreign part": symlinked,
            "own part behind a symlink": symlink_own,
            "one extra nesting level": nesting,
        }
    )
    return out


READERS: dict[str, tuple[str, Callable[[Env, dict[str, Path], Path], list[str]]]] = {
    # name -> (artefact it reads, argv(env, artefact copies, case))
    "discover": (
        "features",
        lambda env, a, c: ["discover", str(a["feat"]), "-o", str(c / "o"), "--test", "parcorr"],
    ),
    "discover --window": (
        "features",
        lambda env, a, c: [
            "discover",
            str(a["feat"]),
            "-o",
            str(c / "o"),
            "--test",
            "parcorr",
            "--window",
            "10",
            "--step",
            "5",
        ],
    ),
    "predict": (
        "features",
        lambda env, a, c: [
            "predict",
            str(a["feat"]),
            "--graph",
            str(env.graph / "graph.json"),
            "-o",
            str(c / "o"),
            "--max-train",
            "50",
        ],
    ),
    "viz --features": (
        "features",
        lambda env, a, c: ["viz", str(env.log), "--features", str(a["feat"]), "-o", str(c / "v")],
    ),
    "predict --graph": (
        "graph",
        lambda env, a, c: [
            "predict",
            str(env.feat),
            "--graph",
            str(a["graph"] / "graph.json"),
            "-o",
            str(c / "o"),
            "--max-train",
            "50",
        ],
    ),
    "viz --graph": (
        "graph",
        lambda env, a, c: [
            "viz",
            str(env.log),
            "--graph",
            str(a["graph"] / "graph.json"),
            "-o",
            str(c / "v.rrd"),
        ],
    ),
    "viz --predictions": (
        "predictions",
        lambda env, a, c: [
            "viz",
            str(env.log),
            "--predictions",
            str(a["pred"]),
            "-o",
            str(c / "v.rrd"),
        ],
    ),
}


def _artefact_damages() -> dict[str, dict[str, Damage]]:
    def traces_flip(env: Env, f: Path) -> None:
        _flip_page(f / "traces.parquet", 3)

    return {
        "features": _feature_damages(),
        "graph": {
            f"digit changed in graph.json ({k})": (
                lambda env, f, k=k: _flip_digit(f / "graph.json", k)
            )
            for k in range(3)
        },
        "predictions": {
            **{
                f"digit changed in metrics.json ({k})": (
                    lambda env, f, k=k: _flip_digit(f / "metrics.json", k)
                )
                for k in range(2)
            },
            "bit flip in traces.parquet": traces_flip,
        },
    }


_ARTEFACT_KEY = {"features": "feat", "graph": "graph", "predictions": "pred"}


def _artefact_case(reader: str, damage: str) -> Callable[[Env, Path], Plan | None]:
    def make(env: Env, case: Path) -> Plan | None:
        kind, argv = READERS[reader]
        src = {"feat": env.feat, "graph": env.graph, "pred": env.pred}
        copies = {k: case / "art" / k for k in src}
        for k, s in src.items():
            shutil.copytree(s, copies[k], symlinks=True)
        _artefact_damages()[kind][damage](env, copies[_ARTEFACT_KEY[kind]])
        # discover reads the variables, not the positions: a flip in x changes nothing it uses
        unread = damage.endswith("page of x") and reader.startswith("discover")
        return Plan(
            argv(env, copies, case),
            [env.root],
            expect="either" if unread else "refuse",
            timeout=60.0,
        )

    return make


def artefact_cases() -> list[Case]:
    damages = _artefact_damages()
    return [
        Case(
            "artefact",
            f"{reader} | {damage}",
            _artefact_case(reader, damage),
            slow=damage.endswith("page of x") and reader.startswith("discover"),  # runs whole
        )
        for reader, (kind, _) in READERS.items()
        for damage in damages[kind]
    ]


# -- class input: every path-reading command x every special input --------------------------

INPUT_KINDS: dict[str, Callable[[Path], None]] = {
    "fifo": os.mkfifo,
    "endless device": lambda p: os.mknod(p, stat.S_IFCHR | 0o666, os.makedev(1, 5)),  # zero
    "socket": lambda p: os.mknod(p, stat.S_IFSOCK | 0o666),
    "folder": lambda p: p.mkdir(),
}

READS: dict[str, Callable[[Env, Path, Path], list[str]]] = {  # argv(env, input path, case)
    "info": lambda env, p, c: ["info", str(p)],
    "watch": lambda env, p, c: ["watch", str(p), *WATCH],
    "watch --follow --timeout 5": lambda env, p, c: [
        "watch",
        str(p),
        "--follow",
        "--timeout",
        "5",
        *WATCH,
    ],
    "pipeline --config": lambda env, p, c: [
        "pipeline",
        str(env.raw),
        "-o",
        str(c / "o"),
        "--config",
        str(p),
        "--print-config",
    ],
    "ingest csv": lambda env, p, c: [
        "ingest",
        "csv",
        str(p),
        "--time",
        "t",
        "--id",
        "id",
        "--x",
        "x",
        "--y",
        "y",
        "-o",
        str(c / "o.mcap"),
    ],
    "ingest thor": lambda env, p, c: ["ingest", "thor", str(p), "-o", str(c / "o.mcap")],
    "ingest atc": lambda env, p, c: ["ingest", "atc", str(p), "-o", str(c / "o.mcap")],
    "ingest thor --goals": lambda env, p, c: [
        "ingest",
        "thor",
        str(env.raw),
        "--goals",
        str(p),
        "-o",
        str(c / "o.mcap"),
    ],
    "features --goal-source": lambda env, p, c: [
        "features",
        str(env.log),
        "--goal-source",
        str(p),
        "-o",
        str(c / "f"),
    ],
    "recover": lambda env, p, c: ["recover", str(p), "-o", str(c / "o.mcap")],
    "viz": lambda env, p, c: ["viz", str(p), "-o", str(c / "v.rrd")],
}
TEXT_READS = ("ingest csv", "ingest thor", "ingest atc", "ingest thor --goals", "pipeline --config")


def _input_case(read: str, kind: str) -> Callable[[Env, Path], Plan | None]:
    def make(env: Env, case: Path) -> Plan | None:
        if kind == "50 MB single line":
            if read not in TEXT_READS:
                return None
            p = env.long_line
        else:
            p = case / "input"
            INPUT_KINDS[kind](p)
        return Plan(READS[read](env, p, case), [env.root], timeout=30.0)

    return make


def input_cases() -> list[Case]:
    return [
        Case("input", f"{read} | {kind}", _input_case(read, kind))
        for read in READS
        for kind in [*INPUT_KINDS, "50 MB single line"]
        if not (kind == "50 MB single line" and read not in TEXT_READS)
    ]


# -- class runfile: every field of every stage's parameters x bad values ---------------------


def _fields() -> list[tuple[str, str, Any]]:
    """(table, field, type hint) of every run-file field."""
    from hsitool.ingest.params import ingest_params
    from hsitool.runfile import STAGE_PARAMS

    out = []
    thor = type(ingest_params("thor", {}))
    for table, cls in [("ingest", thor), *STAGE_PARAMS.items()]:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.init:
                out.append((table, f.name, hints[f.name]))
    return out


def _wrong_values(hint: Any) -> dict[str, str]:
    """TOML values of a kind the field does not take."""
    text = str(hint)
    vals = {"a table": "{ a = 1 }", "a list of tables": "[{ a = 1 }]"}
    if "str" not in text and "Path" not in text and "Literal" not in text:
        vals["a string"] = '"abc"'
    if "bool" not in text:
        vals["a boolean"] = "true"
    if "int" in text and "float" not in text:
        vals["a fraction"] = "2.5"
    if "float" in text or "int" in text:
        vals["a date"] = "1979-05-27"
    return vals


ABSURD = {
    "discover.bootstrap = 1e9": ("discover", "bootstrap", "1e9"),
    "discover.bootstrap = 10**9": ("discover", "bootstrap", "1000000000"),
    "predict.ci_resamples = 1e12": ("predict", "ci_resamples", "1e12"),
    "predict.ci_resamples = 10**12": ("predict", "ci_resamples", "1000000000000"),
    "discover.alpha = 5": ("discover", "alpha", "5.0"),
    "discover.alpha = nan": ("discover", "alpha", "nan"),
    "features.eta0 = inf": ("features", "eta0", "inf"),
}


def _run_toml(table: str, key: str, value: str) -> str:
    body = {"ingest": ['format = "thor"']}
    body.setdefault(table, []).append(f"{key} = {value}")
    return "".join(f"[{t}]\n" + "\n".join(lines) + "\n" for t, lines in body.items())


def _runfile_case(text: bytes, suffix: str = ".toml", run: bool = False) -> Callable:
    def make(env: Env, case: Path) -> Plan:
        p = case / f"run{suffix}"
        p.write_bytes(text)
        argv = ["pipeline", str(env.raw), "-o", str(case / "o"), "--config", str(p)]
        return Plan(argv + ([*PIPE] if run else ["--print-config"]), [env.root], timeout=30.0)

    return make


def runfile_cases() -> list[Case]:
    cases = []
    for table, name, hint in _fields():
        for what, value in _wrong_values(hint).items():
            text = _run_toml(table, name, value).encode()
            cases.append(Case("runfile", f"{table}.{name} = {what}", _runfile_case(text)))
    for label, (table, key, value) in ABSURD.items():
        cases.append(Case("runfile", label, _runfile_case(_run_toml(table, key, value).encode())))
    cases.append(
        Case(
            "runfile",
            "discover.bootstrap = 10**9, run",
            _runfile_case(_run_toml("discover", "bootstrap", "1000000000").encode(), run=True),
        )
    )
    deep = '[ingest]\nformat = "thor"\n[features]\nagents = ' + "[" * 5000 + "]" * 5000
    special = {
        "binary bytes": bytes(range(256)) * 4,
        "Latin-1 text": '[ingest]\nformat = "thor"\ndataset = "caf\xe9"\n'.encode("latin-1"),
        "UTF-16 text": '[ingest]\nformat = "thor"\n'.encode("utf-16"),
        "deep array nesting": deep.encode(),
        "deep table nesting": (
            "[ingest]\nformat='thor'\n[features]\nx = " + "{a=" * 3000 + "1" + "}" * 3000
        ).encode(),
        "a scalar at the top": b'ingest = "thor"\n',
        "table where a value is": b'[ingest]\nformat = "thor"\n[ingest.goals]\na = 1\n',
    }
    for label, text in special.items():
        cases.append(Case("runfile", f"toml: {label}", _runfile_case(text)))
    json_special = {
        "binary bytes": bytes(range(256)) * 4,
        "Latin-1 text": '{"run": {"ingest": {"format": "thor", "dataset": "caf\xe9"}}}'.encode(
            "latin-1"
        ),
        "deep nesting": b'{"run": ' + b"[" * 100000 + b"]" * 100000 + b"}",
        "run is a list": b'{"run": [1, 2]}',
        "ingest is a string": b'{"run": {"ingest": "thor"}}',
        "features is a number": b'{"run": {"ingest": {"format": "thor"}, "features": 3}}',
    }
    for label, text in json_special.items():
        cases.append(Case("runfile", f"manifest.json: {label}", _runfile_case(text, ".json")))
    return cases


# -- class ros: tf transforms that are not rigid motions -------------------------------------

TF_FAULTS = {  # (translation x, rotation (x, y, z, w))
    "NaN quaternion": (1.0, (0.0, 0.0, math.nan, 1.0)),
    "infinite quaternion": (1.0, (0.0, 0.0, math.inf, 1.0)),
    "zero quaternion": (1.0, (0.0, 0.0, 0.0, 0.0)),
    "non-unit quaternion (norm 2)": (1.0, (0.0, 0.0, 0.0, 2.0)),
    "NaN translation": (math.nan, (0.0, 0.0, 0.0, 1.0)),
    "infinite translation": (math.inf, (0.0, 0.0, 0.0, 1.0)),
}


def _ros_case(fault: str, storage: str) -> Callable[[Env, Path], Plan]:
    def make(env: Env, case: Path) -> Plan:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from ingest.rosbag_support import T0, Msgs, person_msg, typestore, walkers, write_bag

        m = Msgs(typestore(storage == "ros1"), storage == "ros1")
        tx, (qx, qy, qz, qw) = TF_FAULTS[fault]
        items: list[tuple[str, str, float, Any]] = []
        for k in range(20):
            t = T0 + k * 0.1
            msg = m.tf(t, [("map", "odom", 1.0, 2.0, 0.0)])
            if k == 10:
                tr = msg.transforms[0].transform
                tr.translation.x = tx
                tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w = qx, qy, qz, qw
            items.append(("/tf", "tf2_msgs/msg/TFMessage", t, msg))
            people = person_msg(m, "people_msgs/msg/People", t, "odom", walkers(k))
            items.append(("/people_tracker", "people_msgs/msg/People", t + 0.01, people))
        bag = write_bag(case / "bag", storage, items)
        argv = ["ingest", "ros", str(bag), "-o", str(case / "o.mcap"), "--fixed-frame", "map"]
        return Plan(argv, [bag], match="/tf")

    return make


def ros_cases() -> list[Case]:
    return [
        Case("ros", f"{storage} | tf {fault}", _ros_case(fault, storage))
        for fault in TF_FAULTS
        for storage in ("ros1", "mcap")
    ]


# -- class writers: two pipelines into one output folder at once ----------------------------


def _consistent(out: Path) -> str | None:
    """The stages of a pipeline folder come from one input: features/ are of log.mcap (its
    manifest's input hash), and graph/ is what discovery finds on features/ (run again here:
    the stage manifests' own folder hashes do not survive pipeline's staging, which rewrites
    the paths in them)."""
    import tempfile

    from hsitool.causal import run_discover
    from hsitool.manifest import file_sha256

    if not (out / "manifest.json").is_file():
        return None  # nothing finished: nothing mixed
    try:
        feat = json.loads((out / "features" / "manifest.json").read_text())
        graph = json.loads((out / "graph" / "graph.json").read_text())
    except (OSError, ValueError) as err:
        return f"unreadable stage output ({err})"
    if feat["inputs"][0]["sha256"] != file_sha256(out / "log.mcap"):
        return "features/ are not of log.mcap"
    from hsitool.causal.params import DiscoverParams
    from hsitool.params import from_plain

    names = {f.name for f in dataclasses.fields(DiscoverParams)}
    params = {k: v for k, v in graph["params"].items() if k in names and v is not None}
    with tempfile.TemporaryDirectory() as tmp:
        p = from_plain(DiscoverParams, params)
        again = run_discover(out / "features", Path(tmp) / "g", p).to_dict()
    if (again["links"], again["autodependency"]) != (graph["links"], graph["autodependency"]):
        return "graph/ is not the graph of features/"
    return None


def _writers_case(env: Env, case: Path) -> Plan:
    from hsitool.sim import simulate, write_thor_tsv

    other = write_thor_tsv(
        simulate("human-goal", seed=3, n_agents=3, duration=30.0, rate=10.0), case / "b.tsv"
    )
    out = case / "out"
    argvs = [
        ["pipeline", str(src), "-f", "thor", "--goals", str(env.goals), "-o", str(out), *PIPE]
        for src in (env.raw, other)
    ]
    return Plan(argvs, [env.root], expect="either", timeout=240.0, check=lambda: _consistent(out))


def writers_cases() -> list[Case]:
    return [Case("writers", "two pipelines, one -o", _writers_case, slow=True)]


# -- class disk: a full disk under the Rerun writers ----------------------------------------


def _mount_small(target: Path) -> bool:
    target.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(target)],
        capture_output=True,
        check=False,
    )
    if proc.returncode != 0:
        return False
    with open(target / "filler", "wb") as fh, contextlib.suppress(OSError):
        fh.write(b"\0" * (56 * 1024))
    return True


def _disk_case(argv: Callable[[Env, Path], list[str]]) -> Callable[[Env, Path], Plan | None]:
    def make(env: Env, case: Path) -> Plan | None:
        full = case / "full"
        if not _mount_small(full):
            return None
        return Plan(
            argv(env, full / "out.rrd"),
            [env.root],
            match="no space left",
            timeout=60.0,
            no_temporaries=full,
        )

    return make


DISK = {
    "viz -o": lambda env, p: ["viz", str(env.log), "--features", str(env.feat), "-o", str(p)],
    "watch -o": lambda env, p: ["watch", str(env.log), "-o", str(p), *WATCH],
}


def disk_cases() -> list[Case]:
    return [Case("disk", f"{name} | full disk", _disk_case(argv)) for name, argv in DISK.items()]


def unmount_below(folder: Path) -> None:
    """Unmount the small file systems a disk case mounted below ``folder``."""
    for p in folder.rglob("full"):
        subprocess.run(["umount", "-l", str(p)], capture_output=True, check=False)


CLASSES: dict[str, Callable[[], list[Case]]] = {
    "output": output_cases,
    "artefact": artefact_cases,
    "input": input_cases,
    "runfile": runfile_cases,
    "ros": ros_cases,
    "writers": writers_cases,
    "disk": disk_cases,
}


def all_cases() -> list[Case]:
    return [c for make in CLASSES.values() for c in make()]


# -- the table -------------------------------------------------------------------------------


@dataclass
class Tally:
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(OUTCOMES, 0))

    def add(self, outcome: str) -> None:
        if outcome in self.counts:
            self.counts[outcome] += 1

    @property
    def cases(self) -> int:
        return sum(self.counts.values())


def table(results: list[Result]) -> str:
    tallies: dict[str, Tally] = {}
    for r in results:
        tallies.setdefault(r.case.cls, Tally()).add(r.outcome)
    head = "| class | cases | " + " | ".join(OUTCOMES) + " |"
    rows = [head, "|" + " --- |" * (len(OUTCOMES) + 2)]
    total = Tally()
    for cls, t in tallies.items():
        rows.append(
            f"| {cls} | {t.cases} | " + " | ".join(str(t.counts[o]) for o in OUTCOMES) + " |"
        )
        for o in OUTCOMES:
            total.counts[o] += t.counts[o]
    rows.append(
        f"| all | {total.cases} | " + " | ".join(str(total.counts[o]) for o in OUTCOMES) + " |"
    )
    return "\n".join(rows)


def main(argv: list[str]) -> int:
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--class", dest="classes", action="append", choices=list(CLASSES))
    ap.add_argument("--match", default="", help="only cases whose name holds this")
    ap.add_argument("--details", type=Path, help="write every case's outcome here (TSV)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="sweep-") as tmp:
        root = Path(tmp)
        env = make_env(root / "env")
        results = []
        for cls in args.classes or list(CLASSES):
            for k, case in enumerate(CLASSES[cls]()):
                if args.match not in case.name:
                    continue
                folder = root / "cases" / f"{cls}-{k}"
                folder.mkdir(parents=True)
                try:
                    r = run_case(case, env, folder)
                finally:
                    unmount_below(folder)
                    shutil.rmtree(folder, ignore_errors=True)
                results.append(r)
                print(
                    f"{r.outcome:13} {r.seconds:6.1f}s  {cls}: {case.name}  {r.detail}",
                    file=sys.stderr,
                    flush=True,
                )
        if args.details:
            with open(args.details, "w") as fh:
                for r in results:
                    fh.write(f"{r.case.cls}\t{r.case.name}\t{r.outcome}\t{r.detail}\n")
        print(table([r for r in results if r.outcome != "n/a"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
