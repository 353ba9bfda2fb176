"""The paper-size study carried from machine to machine: its plan, the state of each run, the
background scheduler, and saving and restoring the state in the repository (tools/study.py's
status, resume, stop, save, progress and scheduler commands; docs/results.md).

study/plan.toml lists the runs and chains in the order they start. Live run directories are
runs/study/<name> (not committed); `save` copies each run's checkpoint (xz), thinned time series
(xz), metadata, config, profiles and derived tables into study/runs/<name>, so that a commit
carries the state. `resume` restores a saved checkpoint into runs/study/<name> when the live one
is missing or older, and starts the scheduler: a detached process (its own session, nice 19) that
keeps `slots` chute runs going, `threads` threads each, and forwards SIGTERM to them (each
checkpoints and exits). All chute commands run in the repository with relative paths, so that no
machine's paths end up in the saved configs.

Units: the paper's (d = m = g = 1); steps of dt.
"""

from __future__ import annotations

import datetime
import fcntl
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import chute_analysis as ca  # noqa: E402

np = ca.np

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = {"3d": REPO / "examples" / "paper-3d-hertz.toml", "2d": REPO / "examples" / "paper-2d-linear.toml"}
SWEEP_OWNED = ("run.tilt=", "output.directory=", "scene.start=", "scene.data_file=")


class UsageError(Exception):
    pass


def find_chute(given: str | None) -> str:
    """--chute (which must be an executable file), else $CHUTE, the in-tree build, `chute` on PATH."""
    if given:
        if Path(given).is_file() and os.access(given, os.X_OK):
            return given
        raise UsageError(f"--chute {given}: not an executable file")
    for candidate in (os.environ.get("CHUTE"), str(REPO / "build" / "tools" / "chute" / "chute")):
        if candidate and Path(candidate).is_file() and os.access(candidate, os.X_OK):
            return candidate
    found = shutil.which("chute")
    if not found:
        raise UsageError("no chute binary: build it (cmake --build BUILD --target chute) and pass --chute PATH")
    return found


def with_sets(sets: list[str]) -> list[str]:
    out = []
    for s in sets:
        out += ["--set", s]
    return out


STUDY = REPO / "study"
LIVE = REPO / "runs" / "study"
SAVED_SERIES_EVERY = 1000   # steps between the rows of the committed time series (1 in 10 samples)
STOP_WAIT_SECONDS = 300


@dataclass
class Unit:
    """One chute run of the study: a plan run or one step of a chain."""

    name: str
    scene: str
    tilt: float
    sets: list
    purpose: str
    source: str | None = None        # the run whose final state it starts from
    chain: str | None = None
    role: str = "run"                # run | lower | raise | hold
    index: int = 0


@dataclass
class Chain:
    name: str
    scene: str
    source: str
    lower: list
    raise_: list
    sets: list
    purpose: str
    until: str = "stopped"
    hold_tilt: float | None = None   # a fixed-length run from the stopped state at this tilt
    hold_steps: int = 0
    then_sets: list = field(default_factory=list)  # the raised steps' own, after the chain's sets


@dataclass
class Plan:
    slots: int
    threads: int
    nice: int
    checkpoint_every: dict
    order: list                      # Unit or Chain, in the plan's order
    path: Path
    max_steps: dict | None = None    # per scene, for fresh runs (a unit's own sets override it)
    flow_frame: bool = False         # run.flow_frame for every run, fresh or resumed
    max_speed: dict | None = None    # per scene, run.max_speed for every run, fresh or resumed

    def units(self) -> list:
        out = []
        for item in self.order:
            out += chain_units(item) if isinstance(item, Chain) else [item]
        return out


def raised_runs(plan: Plan) -> list:
    """The plan runs that start from another run's final flowing state at a higher tilt with no
    sets of their own: flows raised from a flow. They belong to the tilt series above theta_r (the
    phi(theta) fits, the theta_max bracket), not to the loose-start theta_r bracket."""
    units = {u.name: u for u in plan.units()}
    return [u for u in units.values() if u.role == "run" and u.source in units and not u.sets
            and not units[u.source].sets and u.tilt > units[u.source].tilt]


def chain_units(c: Chain) -> list:
    out = [Unit(f"{c.name}-{k + 1:02d}-t{t:04.1f}", c.scene, float(t), c.sets, c.purpose, None, c.name, "lower", k)
           for k, t in enumerate(c.lower)]
    out += [Unit(f"{c.name}-up-{k + 1:02d}-t{t:04.1f}", c.scene, float(t), c.sets + c.then_sets, c.purpose, None,
                 c.name, "raise", k) for k, t in enumerate(c.raise_)]
    if c.hold_tilt is not None:
        held = ['run.mode="fixed"', f"run.steps={c.hold_steps}", "run.average_steps=2000000"]
        out.append(Unit(f"{c.name}-hold-t{c.hold_tilt:04.1f}", c.scene, float(c.hold_tilt), c.sets + held, c.purpose,
                        None, c.name, "hold", 0))
    return out


def read_plan(path: Path) -> Plan:
    """The plan at `path`; any fault in it is a UsageError naming the file and the entry."""
    if not path.is_file():
        raise UsageError(f"{path}: no study plan")
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"{path}: {e}") from None
    try:
        order = plan_entries(doc, path)
        check_sources(order, path)
        return plan_with_header(doc.get("study", {}), order, path)
    except (KeyError, TypeError, ValueError, AttributeError) as e:  # a value of the wrong kind
        raise UsageError(f"{path}: malformed plan ({type(e).__name__}: {e})") from None


def number(entry: dict, key: str, where: str, path: Path) -> float:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UsageError(f"{path}: {where}: {key} must be a number, found {value!r}")
    if key == "tilt" and not is_tilt(value):
        raise UsageError(f"{path}: {where}: tilt must be in [0, 90) degrees, found {value!r}")
    return float(value)


RUN_KEYS = {"name", "scene", "tilt", "sets", "from", "purpose"}
CHAIN_KEYS = {"name", "scene", "from", "tilts", "until", "then", "then_sets", "sets", "hold", "purpose"}
HOLD_KEYS = {"tilt", "steps"}
STUDY_KEYS = {"slots", "threads", "nice", "flow_frame", "checkpoint_every", "max_steps", "max_speed"}


def known_keys(entry: dict, allowed: set, where: str, path: Path) -> None:
    """A key the plan does not know is a typo the study would otherwise ignore."""
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise UsageError(f"{path}: {where}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} "
                         f"(known: {', '.join(sorted(allowed))})")


def is_tilt(value) -> bool:
    """A tilt the driver accepts: a number in [0, 90) degrees."""
    return not isinstance(value, bool) and isinstance(value, (int, float)) and 0 <= value < 90


def tilt_list(entry: dict, key: str, where: str, path: Path, at_least_one: bool = False) -> list:
    value = entry.get(key, [])
    if not isinstance(value, list) or not all(is_tilt(t) for t in value) or (at_least_one and not value):
        need = "a list of at least one tilt" if at_least_one else "a list of tilts"
        raise UsageError(f"{path}: {where}: {key} must be {need} (numbers in [0, 90) degrees), found {value!r}")
    return [float(t) for t in value]


def entry_order(doc: dict, path: Path) -> list:
    """The kinds of the plan's entries in the file's order: TOML keeps [[run]] and [[chain]] in
    separate arrays, so the order is read from their header lines. A line counts as a header when
    the text before it is whole TOML holding as many entries of its kind as headers came before (so
    not inside a multi-line string or array); a plan whose entries cannot all be found so (an inline
    array) is refused."""
    lines = path.read_text().splitlines()
    order = []
    for i, line in enumerate(lines):
        text = line.strip()
        if not (text.startswith("[[") and "]]" in text):
            continue
        kind = text[2:text.index("]]")].strip().strip("\"'")
        if kind not in ("run", "chain"):
            continue
        try:
            before = tomllib.loads("\n".join(lines[:i]))
        except tomllib.TOMLDecodeError:
            continue  # inside a multi-line value
        if len(before.get(kind, [])) == order.count(kind):
            order.append(kind)
    for kind in ("run", "chain"):
        entries = doc.get(kind, [])
        if not isinstance(entries, list) or order.count(kind) != len(entries):
            raise UsageError(f"{path}: write each {kind} as its own [[{kind}]] table: the plan's order is the order "
                             f"of those header lines (found {order.count(kind)} for "
                             f"{len(entries) if isinstance(entries, list) else 'no list of'} {kind} entries)")
    return order


def plan_entries(doc: dict, path: Path) -> list:
    """The plan's runs and chains, in the file's order."""
    known_keys(doc, {"study", "run", "chain"}, "the plan", path)
    order, names = [], set()

    def set_list(entry, name, key):
        sets = entry.get(key, [])
        if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
            raise UsageError(f"{path}: {name}: {key} must be a list of strings, found {sets!r}")
        for s in sets:
            if "=" not in s:
                raise UsageError(f"{path}: {name}: {key} {s!r}: expected table.key=value")
            if s.startswith(SWEEP_OWNED):
                raise UsageError(f"{path}: {name}: {key} {s!r}: a key the study sets itself")
        return sets

    def named(entry, kind, allowed):
        name = entry.get("name")
        if not isinstance(name, str) or not name or "/" in name or name in names:
            raise UsageError(f"{path}: a {kind} needs a unique name without '/', found {name!r}")
        known_keys(entry, allowed, f"{kind} {name}", path)
        if entry.get("scene") not in EXAMPLES:
            raise UsageError(f"{path}: {name}: scene must be one of {sorted(EXAMPLES)}")
        sets = set_list(entry, name, "sets")
        names.add(name)
        return name, sets

    runs, chains = iter(doc.get("run", [])), iter(doc.get("chain", []))
    for kind in entry_order(doc, path):
        if kind == "run":
            e = next(runs)
            name, sets = named(e, "run", RUN_KEYS)
            order.append(Unit(name, e["scene"], number(e, "tilt", name, path), sets, e.get("purpose", ""),
                              e.get("from")))
        else:
            e = next(chains)
            name, sets = named(e, "chain", CHAIN_KEYS)
            if not isinstance(e.get("from"), str):
                raise UsageError(f"{path}: chain {name}: from must name the run whose final state it lowers")
            hold = e.get("hold")
            if hold is not None and (not isinstance(hold, dict) or not hold):
                raise UsageError(f"{path}: {name}: hold must be {{ tilt, steps }}, found {hold!r}")
            hold = hold or {}
            known_keys(hold, HOLD_KEYS, f"{name}: hold", path)
            # The hold averages its last 2e6 steps, which the driver wants below its run.steps.
            if hold and (not isinstance(hold.get("steps"), int) or hold["steps"] <= 2000000 or hold["steps"] % 2000000):
                raise UsageError(f"{path}: {name}: hold needs steps, a multiple of 2000000 above it")
            c = Chain(name, e["scene"], e["from"], tilt_list(e, "tilts", f"chain {name}", path, at_least_one=True),
                      tilt_list(e, "then", f"chain {name}", path), sets, e.get("purpose", ""),
                      e.get("until", "stopped"), number(hold, "tilt", f"{name}: hold", path) if hold else None,
                      int(hold.get("steps", 0)) if hold else 0, set_list(e, name, "then_sets"))
            if c.then_sets and not c.raise_:
                raise UsageError(f"{path}: {name}: then_sets without then")
            if c.until != "stopped":
                raise UsageError(f"{path}: {name}: until must be \"stopped\"")
            order.append(c)
            for u in chain_units(c):
                names.add(u.name)
    return order


def check_sources(order: list, path: Path) -> None:
    """Each `from` names another plan run of the same scene that starts from a loose packing."""
    plain_runs = {item.name: item for item in order if isinstance(item, Unit)}
    for item in order:
        kind = "chain" if isinstance(item, Chain) else "run"
        if item.source is None:
            continue
        if not isinstance(item.source, str):
            raise UsageError(f"{path}: {kind} {item.name}: from must be a run's name, found {item.source!r}")
        origin = plain_runs.get(item.source)
        if origin is None or origin is item:
            raise UsageError(f"{path}: {kind} {item.name}: from {item.source!r} is not another [[run]] of the plan "
                             "(chain steps cannot be sources)")
        if origin.source is not None:
            raise UsageError(f"{path}: {kind} {item.name}: from {item.source!r}, which itself starts from "
                             f"{origin.source!r}: a source must start from a loose packing")
        if origin.scene != item.scene:
            raise UsageError(f"{path}: {kind} {item.name}: from {item.source!r}, a {origin.scene} run, not {item.scene}")


def plan_with_header(head: dict, order: list, path: Path) -> Plan:
    """The [study] table's settings around the entries."""
    if not isinstance(head, dict):
        raise UsageError(f"{path}: [study] must be a table")
    known_keys(head, STUDY_KEYS, "[study]", path)
    for key in ("slots", "threads", "nice"):
        if key in head and (isinstance(head[key], bool) or not isinstance(head[key], int)):
            raise UsageError(f"{path}: study.{key} must be a whole number, found {head[key]!r}")
    every, longest = head.get("checkpoint_every", {}), head.get("max_steps", {})
    for key, table in (("checkpoint_every", every), ("max_steps", longest)):
        if not isinstance(table, dict) or any(k not in EXAMPLES or not isinstance(v, int) or v <= 0
                                              for k, v in table.items()):
            raise UsageError(f"{path}: study.{key} must map scenes ({', '.join(sorted(EXAMPLES))}) to positive "
                             f"step counts, e.g. {{ 3d = 50000, 2d = 50000 }}, found {table!r}")
    if not isinstance(head.get("flow_frame", False), bool):
        raise UsageError(f"{path}: study.flow_frame must be true or false")
    speeds = head.get("max_speed", {})
    if not isinstance(speeds, dict) or any(k not in EXAMPLES or not isinstance(v, (int, float)) or v <= 0
                                           for k, v in speeds.items()):
        raise UsageError(f"{path}: study.max_speed must map scenes ({', '.join(sorted(EXAMPLES))}) to positive speeds")
    return Plan(int(head.get("slots", 2)), int(head.get("threads", 1)), int(head.get("nice", 19)),
                {"3d": int(every.get("3d", 200000)), "2d": int(every.get("2d", 200000))}, order, path,
                {k: int(v) for k, v in longest.items()}, head.get("flow_frame", False),
                {k: float(v) for k, v in speeds.items()})


# --- what each run's directory says


@dataclass
class RunState:
    unit: Unit
    where: str = ""                  # live | saved | ""
    status: str = "not started"      # not started | running | interrupted | finished | failed
    flow_state: str = ""
    steps: int = 0
    phase: str = ""
    steady_at: int = 0
    max_steps: int = 0               # run.max_steps, or a fixed run's run.steps
    average_steps: int = 0
    fixed: bool = False              # run.mode = "fixed": it ends at max_steps, its average inside them
    steps_per_second: float = math.nan
    ke_per_particle: float = math.nan
    pid: int | None = None
    note: str = ""
    window_steps: int = 0
    windows: list = field(default_factory=list)  # the detector's windows: KE/N, error, flux, error
    has_checkpoint: bool = False     # live, or saved compressed: a run can start from its state


FAILED_MARK = "study-failed"   # in a live run directory: the scheduler starts the run no more


def failure_note(directory: Path) -> str:
    return (f"{(directory / FAILED_MARK).read_text().strip()}; to retry, fix the cause and delete "
            f"{os.path.relpath(directory / FAILED_MARK, REPO)}")


def live_dir(unit: Unit, live: Path) -> Path:
    return live / unit.name


def saved_dir(unit: Unit, study: Path) -> Path:
    return study / "runs" / unit.name


def in_this_checkout(pid: int) -> bool:
    """Whether pid runs in this repository (the scheduler and its chute runs start there): a pid
    file copied from, or outliving, another checkout's study must not name that study's process."""
    try:
        return Path(os.readlink(f"/proc/{pid}/cwd")).resolve() == REPO.resolve()
    except OSError:
        return False


def process_alive(pid: int, word: str) -> bool:
    """True when pid is a live process of this checkout whose command line contains `word`."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return False
    return word in cmdline and in_this_checkout(pid)


def chute_alive(pid: int, directory: Path) -> bool:
    """True when pid is a live chute run or resume of this run directory (a pid file outlives a
    reboot, and the pid may since belong to another process, even another run)."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return False
    rel = os.path.relpath(directory, REPO)
    return (bool(argv) and Path(argv[0]).name == "chute"
            and any(a in (f"output.directory={rel}", f"{rel}/checkpoint.bin", rel, f"{rel}/") for a in argv)
            and in_this_checkout(pid))


def read_pid(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def last_series_row(path: Path) -> dict[str, str] | None:
    """The last complete line of a time series, read from its end, by the column names of its
    header (the line that starts with "step,")."""
    try:
        with path.open("rb") as f:
            head = f.read(4096).decode(errors="replace").splitlines()
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 4096))
            lines = f.read().decode(errors="replace").splitlines()
    except OSError:
        return None
    names = next((line.split(",") for line in head if line.startswith("step,")), None)
    if names is None:
        return None
    for line in reversed(lines[:-1] if lines and not lines[-1].endswith("\n") else lines):
        cells = line.split(",")
        if len(cells) == len(names) and cells[0].isdigit():
            return dict(zip(names, cells))
    return None


def run_state(unit: Unit, live: Path, study: Path) -> RunState:
    s = RunState(unit)
    here, saved = live_dir(unit, live), saved_dir(unit, study)
    s.has_checkpoint = (here / "checkpoint.bin").exists() or (saved / "checkpoint.bin.xz").exists()
    if (here / "metadata.json").exists() or (here / "checkpoint.bin").exists():
        s.where, directory = "live", here
    elif (saved / "metadata.json").exists():
        s.where, directory = "saved", saved
    else:
        pid = read_pid(here / "chute.pid")
        if pid is not None and chute_alive(pid, here):
            s.pid, s.status, s.where = pid, "running", "live"  # still building its scene
        elif (here / FAILED_MARK).exists():  # refused before it wrote anything: not to be retried blindly
            s.status, s.where, s.note = "failed", "live", failure_note(here)
        return s
    meta = {}
    try:
        meta = json.loads((directory / "metadata.json").read_text())
    except (OSError, json.JSONDecodeError):
        pass
    summary = meta.get("summary", {})
    config = {}
    try:
        config = tomllib.loads(meta.get("config", "")) if meta.get("config") else {}
    except tomllib.TOMLDecodeError:
        pass
    s.fixed = config.get("run", {}).get("mode") == "fixed"
    s.max_steps = int(config.get("run", {}).get("steps" if s.fixed else "max_steps", 0))
    s.average_steps = int(config.get("run", {}).get("average_steps", 0))
    s.window_steps = int(config.get("run", {}).get("window_steps", 0))
    s.status = meta.get("status", "unknown")
    s.flow_state = summary.get("flow_state", "")
    s.steps = int(summary.get("steps") or 0)
    s.steady_at = int(summary.get("steady_at_step") or 0)
    info = directory / "study.json"
    if info.exists():
        try:
            extra = json.loads(info.read_text())
            s.phase = extra.get("phase", "")
            s.steps = max(s.steps, int(extra.get("step", 0)))
            s.steady_at = s.steady_at or int(extra.get("steady_at_step", 0))
            s.flow_state = s.flow_state if s.status == "finished" else extra.get("detector_state", s.flow_state)
            s.ke_per_particle = float(extra.get("last_window_ke", math.nan))
            s.windows = extra.get("window_means", [])
        except (OSError, ValueError, json.JSONDecodeError):
            pass
    if s.where == "live":
        row = last_series_row(here / "timeseries.csv")
        if row is not None:
            s.steps = max(s.steps, int(row["step"]))
            s.steps_per_second = float(row.get("steps_per_second", "nan"))
            if "kinetic_per_particle" in row:
                s.ke_per_particle = float(row["kinetic_per_particle"])  # the latest sample, not a window mean
        pid = read_pid(here / "chute.pid")
        if pid is not None and chute_alive(pid, here):
            s.pid, s.status = pid, "running"
        elif s.status == "running":
            s.status = "interrupted"   # killed without a word: the last checkpoint continues it
        if (here / FAILED_MARK).exists():
            s.status, s.note = "failed", failure_note(here)
    elif s.status in ("running", "interrupted"):
        s.status = "resumable"     # a saved state in mid-run: `resume` continues it
    if s.status == "finished" and s.flow_state:
        s.flow_state = judged_state(directory, s.steps)
    return s


JUDGED_KEYS = ("judged_flow", "judged_rule", "judged_at_step")   # judged_state's cache in study.json


def judged_state(directory: Path, steps: int) -> str:
    """The finished run's flow state after the drift check (chute_analysis.Run.flow_state), kept in
    study.json so that the time series is read once, not at every look."""
    info_path = directory / "study.json"
    info = {}
    try:
        info = json.loads(info_path.read_text()) if info_path.exists() else {}
    except (OSError, json.JSONDecodeError):
        info = {}
    if (info.get("judged_at_step") == steps and info.get("judged_rule") == ca.FLOW_STATE_RULE
            and info.get("judged_flow")):
        return info["judged_flow"]
    try:
        state = ca.read_run(directory).flow_state
    except (OSError, ValueError, KeyError) as e:
        return f"unreadable ({type(e).__name__})"
    info.pop("judged_state", None)  # the cache's key before judged_rule
    info.update({"judged_flow": state, "judged_rule": ca.FLOW_STATE_RULE, "judged_at_step": steps})
    try:
        write_json_atomically(info_path, info)
    except OSError:
        pass  # a read-only checkout: judged again next time
    return state


BLOCKED = "blocked: "   # the start of a reason that no further running of the study removes


def final_state_ready(name: str, states: dict, flowing: bool) -> tuple[bool, str]:
    """Whether run `name` has finished with a final state another run can start from; `flowing`:
    one that still flows (not stopped)."""
    s = states.get(name)
    if s is None:
        return False, f"{BLOCKED}{name} is not in the plan"
    if s.status == "failed":
        return False, f"{BLOCKED}{name} failed"
    if s.status != "finished":
        return False, f"waits for {name} ({s.status})"
    if s.flow_state in ca.ABOVE_THETA_MAX or (flowing and s.flow_state == "stopped"):
        return False, f"{BLOCKED}{name} ended {s.flow_state}: no flowing state to start from"
    if not s.has_checkpoint:
        return False, f"{BLOCKED}{name} finished without its final state kept (no checkpoint)"
    return True, ""


def source_ready(name: str, states: dict) -> tuple[bool, str]:
    """Whether run `name` has finished flowing (its final state can start a lowered run)."""
    return final_state_ready(name, states, flowing=True)


def resolve(plan: Plan, states: dict) -> dict:
    """For each unit: (runnable, source run or None, why not), which decides when a unit not yet
    started may start (one started goes on from its own checkpoint). A run with `from` starts once
    its source has finished flowing. Chains: a lowering step starts from the step before (the
    first from the chain's source) unless that one stopped; once a step stops, the lowering steps
    after it are not needed and the raising steps start from the stopped state, each from the one
    before. A step whose predecessor is blocked is blocked too."""
    out = {}

    def from_state(name: str, flowing: bool) -> tuple[bool, str]:
        ok, why = final_state_ready(name, states, flowing)
        if not ok and states[name].status == "not started" and out.get(name, (0, 0, ""))[2].startswith(BLOCKED):
            why = f"{BLOCKED}{name} is blocked"
        return ok, why

    for item in plan.order:
        if not isinstance(item, Chain):
            if item.source is None:
                out[item.name] = (True, None, "")
            else:
                ok, why = source_ready(item.source, states)
                out[item.name] = (ok, item.source if ok else None, why)
            continue
        steps = chain_units(item)
        lowering = [u for u in steps if u.role == "lower"]
        raising = [u for u in steps if u.role == "raise"]
        holding = [u for u in steps if u.role == "hold"]
        stopped_at = None
        previous = item.source
        for u in lowering:
            if stopped_at is not None:
                out[u.name] = (False, None, f"not needed: the chain stopped at {stopped_at}")
                continue
            ok, why = from_state(previous, flowing=previous == item.source)
            out[u.name] = (ok, previous if ok else None, why)
            s = states[u.name]
            if s.status == "finished" and s.flow_state == "stopped":
                stopped_at = u.name
            previous = u.name
        previous = stopped_at
        dead_end = all(states[u.name].status in ("finished", "failed") or out[u.name][2].startswith(BLOCKED)
                       for u in lowering)
        no_stop = f"{BLOCKED}no lowering step stopped" if dead_end else "waits for a lowering step that stops"
        for u in raising:
            if previous is None:
                out[u.name] = (False, None, no_stop)
                continue
            ok, why = from_state(previous, flowing=False)
            out[u.name] = (ok, previous if ok else None, why)
            previous = u.name
        for u in holding:
            if stopped_at is None:
                out[u.name] = (False, None, no_stop)
            else:
                ok, why = final_state_ready(stopped_at, states, flowing=False)
                out[u.name] = (ok, stopped_at if ok else None, why)
    return out


def all_states(plan: Plan, live: Path, study: Path) -> dict:
    return {u.name: run_state(u, live, study) for u in plan.units()}


# --- status


def settling_estimate(s: RunState) -> tuple[float, str] | None:
    """Steps from the run's last detector window until it should be steady, by an exponential fit
    of the last window means of KE/N and of flux (chute_analysis.relaxation; the slower of the
    two), with the fitted asymptotes. None without enough windows or a measured approach."""
    try:
        rows = np.asarray(s.windows, float).reshape(-1, 4)
    except ValueError:  # a study.json that is not what record() writes
        return None
    if s.window_steps <= 0 or len(rows) < 5:
        return None
    ends = s.window_steps * np.arange(1, len(rows) + 1, dtype=float)
    fits = {name: ca.relaxation(ends, rows[:, k], rows[:, k + 1]) for name, k in (("KE/N", 0), ("flux", 2))}
    if any(f is None for f in fits.values()):
        return None
    # The windows run from the run's first step (a chain step counts from 0 too); the estimate
    # counts from the last window's end.
    steps = max(f.steps_to_settle for f in fits.values()) - max(0, s.steps - int(ends[-1]))
    text = ", ".join(f"{name} -> {f.asymptote.value:.4g} +- {f.asymptote.error:.2g}, tau {f.tau.value:.2g} steps"
                     for name, f in fits.items())
    return max(steps, 0.0), text


def remaining_text(s: RunState) -> str:
    if s.status == "finished":
        return "0"
    if s.fixed and s.max_steps:
        return f"{steps_left(s):,} (a fixed run of {s.max_steps:,} steps)"
    if s.phase == "averaging" and s.steady_at:
        return f"{steps_left(s):,} (averaging)"
    if s.max_steps:
        bound = f"<= {max(0, s.max_steps - s.steps):,} (to max_steps; steady then +{s.average_steps:,} averaged)"
        estimate = settling_estimate(s) if s.phase in ("", "developing") else None
        if estimate is None:
            return bound
        steps, text = estimate
        return f"about {steps:.2g} to steady by a relaxation fit ({text}), then +{s.average_steps:,}; {bound}"
    return "?"


# One run on one core at the paper's size, two runs at once on an otherwise idle 2-core host of the
# project's current kind, with the flow-frame rebuild test and the profile-guided build, as
# docs/results.md gives them.
REFERENCE_RATE = {"3d": 3000, "2d": 5000}


def last_set(unit: Unit, keys: tuple) -> str | None:
    """The text of the unit's last set of one of `keys` (the driver takes the last value), else None."""
    value = None
    for s in unit.sets:
        key, _, text = s.partition("=")
        if key in keys:
            value = text
    return value


def last_set_steps(unit: Unit, keys: tuple, default: int) -> int:
    """The step count of the unit's last set of one of `keys`, else `default`."""
    text = last_set(unit, keys)
    return default if text is None else int(float(text))


def unit_is_fixed(unit: Unit) -> bool:
    """A fixed-length run (its last run.mode set is "fixed"): it ends at run.steps, averaged inside them."""
    return (last_set(unit, ("run.mode",)) or "").strip().strip('"\'') == "fixed"


def steps_left(s: RunState) -> int:
    """Steps to the end of a live run: a fixed run to its run.steps; else to the end of its
    averaging window or, before its steady verdict, to max_steps and a whole window after (the
    driver averages past max_steps), an upper bound."""
    if s.fixed:
        return max(0, s.max_steps - s.steps)
    if s.phase == "averaging" and s.steady_at:
        return max(0, s.steady_at + s.average_steps - s.steps)
    return max(0, s.max_steps + s.average_steps - s.steps)


def unit_max_steps(plan: Plan, unit: Unit) -> int:
    """max_steps of a run not started yet: its own set (a fixed run's run.steps), else the plan's
    for its scene (30e6)."""
    keys = ("run.max_steps", "run.steps") if unit_is_fixed(unit) else ("run.max_steps",)
    return last_set_steps(unit, keys, (plan.max_steps or {}).get(unit.scene, 30000000))


def unit_average_steps(unit: Unit) -> int:
    """run.average_steps of a run not started yet: its own set, else the examples' 2e6."""
    return last_set_steps(unit, ("run.average_steps",), 2000000)


def machine_hours(series: Path) -> float:
    """Hours of running behind a time series: the sum over its rows of the steps since the row
    before over the row's steps/s (the driver's rate of the last progress interval)."""
    if not series.exists():
        return 0.0
    try:
        t = ca.read_timeseries(series)
    except (OSError, ValueError):
        return 0.0
    step, rate = t["step"], t["steps_per_second"]
    gaps = np.diff(np.concatenate([[0.0], step]))
    use = rate > 0
    return float(np.sum(gaps[use] / rate[use]) / 3600.0)


def base_layer_text(directory: Path) -> str:
    """The last checkpoint's packing fraction next to the base and in the bulk (lift-off shows as
    the first falling more than 6 % below the second while KE/N rises: the driver's lifted_off)."""
    path = directory / "base_layer.csv"
    if not path.exists():
        return ""
    lines = path.read_text().splitlines()
    if len(lines) < 2:
        return ""
    cells = lines[-1].split(",")
    text = f"last checkpoint: phi base layer {float(cells[2]):.3f}, bulk {float(cells[3]):.3f}"
    if lines[0].endswith(BASE_LAYER_ORDER) and len(cells) == len(lines[0].split(",")):
        text += f", bulk |<psi_6>| {float(cells[5]):.2f}"
    return text


def status(args) -> int:
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs).resolve(), Path(args.study).resolve()
    states = all_states(plan, live, study)
    ready = resolve(plan, states)
    scheduler = read_pid(live / "scheduler.pid")
    alive = scheduler is not None and process_alive(scheduler, "study.py")
    print(f"study plan {plan.path}: {len(states)} run{'' if len(states) == 1 else 's'}; scheduler "
          f"{'running (pid %d)' % scheduler if alive else 'not running'}; live runs in {live}, saved state in {study}")
    header = f"{'run':<22} {'tilt':>4} {'status':<19} {'flow':<12} {'steps':>11} {'steady at':>11} {'KE/N':>8} " \
             f"{'steps/s':>7} {'hours':>6}  remaining steps / note"
    print(header)
    print("-" * len(header))
    counts = {}
    for name, s in states.items():
        ok, source, why = ready.get(name, (True, None, ""))
        label = s.status
        if s.status == "not started":
            label = ("not needed" if why.startswith("not needed") else "blocked" if why.startswith(BLOCKED)
                     else "ready" if ok else "waiting")
        counts[label] = counts.get(label, 0) + 1
        note = s.note or (why if s.status == "not started" else remaining_text(s))
        layer = base_layer_text(live_dir(s.unit, live) if s.where == "live" else saved_dir(s.unit, study))
        if layer and s.status != "not started":
            note += f"; {layer}"
        if s.status == "not started" and ok and source:
            note = f"starts from {source}"
        if s.status == "not started" and ok and s.unit.sets:
            note += ("; " if note else "") + "sets " + ", ".join(s.unit.sets)
        where = "" if s.where in ("", "live") else " [saved]"
        steady = f"{s.steady_at:,}" if s.steady_at else "-"
        ke = f"{s.ke_per_particle:.4g}" if math.isfinite(s.ke_per_particle) else "-"
        sps = f"{s.steps_per_second:.0f}" if math.isfinite(s.steps_per_second) and s.status == "running" else "-"
        hours = "-"
        if s.status == "running" and math.isfinite(s.steps_per_second) and s.steps_per_second > 0:
            hours = f"{steps_left(s) / s.steps_per_second / 3600:.1f}"
        print(f"{name:<22} {s.unit.tilt:>4g} {label + where:<19} {s.flow_state or '-':<12} {s.steps:>11,} "
              f"{steady:>11} {ke:>8} {sps:>7} {hours:>6}  {note}")
    print("totals: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    hours = {}
    for name, s in states.items():
        if s.where == "live":
            hours[name] = machine_hours(live_dir(s.unit, live) / "timeseries.csv")
        elif s.where == "saved":
            try:
                hours[name] = float(json.loads((saved_dir(s.unit, study) / "study.json").read_text())
                                    .get("machine_hours", 0.0))
            except (OSError, ValueError):
                hours[name] = 0.0
    left = {}
    for name, st in states.items():
        ok, _, why = ready.get(name, (True, None, ""))
        if st.status in ("finished", "failed") or why.startswith(("not needed", BLOCKED)):
            continue
        longest = st.max_steps or unit_max_steps(plan, st.unit)
        averaged = 0 if st.fixed or unit_is_fixed(st.unit) else (st.average_steps or unit_average_steps(st.unit))
        left[st.unit.scene] = left.get(st.unit.scene, 0) + max(longest - st.steps, 0) + averaged
    if left:
        print("steps left, at most (each run to its max_steps, then averaged, a fixed run to its steps; chain steps "
              "after a stop not counted): "
              + "; ".join(f"{k.upper()} {v:.3g} = {v / REFERENCE_RATE[k] / 3600:.2g} run-hours at "
                          f"{REFERENCE_RATE[k]} steps/s" for k, v in sorted(left.items(), reverse=True)))
    if hours:
        listed = ", ".join(f"{n} {h:.2f}" for n, h in hours.items() if h > 0)
        print(f"run-hours so far (wall clock of each run, summed; a loaded machine gives each run a fraction of a "
              f"core): {sum(hours.values()):.2f} ({listed})")
    print("KE/N: translational kinetic energy per flowing particle (m g d), the latest sample of a live run, else "
          "the last detector window; hours: at the run's current steps/s, to the end of its averaging window or, "
          "before its steady verdict, to run.max_steps (an upper bound); a fixed run to its run.steps")
    for scene in sorted(EXAMPLES, reverse=True):
        tilts = {}
        for s in states.values():
            if s.unit.scene == scene and s.status != "not started":
                tilts.setdefault(s.unit.tilt, []).append(f"{s.unit.name}: {s.status}"
                                                         f"{', ' + s.flow_state if s.flow_state else ''}")
        done = "; ".join(f"{t:g}: " + ", ".join(v) for t, v in sorted(tilts.items())) or "nothing started"
        print(f"{scene.upper()} by tilt: {done}")
        print_brackets(plan, states, scene)
    return 0


def print_brackets(plan: Plan, states: dict, scene: str) -> None:
    """theta_r from the finished loose starts' final verdicts (plan runs without extra sets or a
    source), theta_max from theirs and the raised flows' (raised_runs), and theta_r by lowering
    from each chain's finished lowering steps."""
    verdicts = [(s.unit.tilt, s.flow_state) for s in states.values()
                if s.unit.scene == scene and s.unit.role == "run" and not s.unit.sets and s.unit.source is None
                and s.status == "finished"]
    raised = {u.name for u in raised_runs(plan)}
    raised_verdicts = [(s.unit.tilt, s.flow_state) for s in states.values()
                       if s.unit.scene == scene and s.unit.name in raised and s.status == "finished"]
    if verdicts or raised_verdicts:
        repose, largest, _ = ca.bracket_tilt_series(verdicts, raised_verdicts)
        print(f"{scene.upper()} from the finished loose starts' verdicts: theta_r in {repose.text()}; with the "
              f"raised flows', theta_max in {largest.text()} (above it: {' or '.join(ca.ABOVE_THETA_MAX)})")
    for chain in (c for c in plan.order if isinstance(c, Chain) and c.scene == scene):
        steps = [(u.tilt, states[u.name].flow_state) for u in chain_units(chain)
                 if u.role == "lower" and states[u.name].status == "finished"]
        if steps:
            bracket, _ = ca.bracket_lowering(steps)
            print(f"{scene.upper()} theta_r by lowering {chain.source} ({chain.name}, the paper's definition): "
                  f"{bracket.text()}")


# --- the derived record of a run (study.json, base_layer.csv, height_profiles.csv)


# height_profiles.csv: the layer in 2 d slices (chute_analysis.height_profile) at the first
# checkpoint past every multiple of PROFILE_EVERY steps and at a run's last one: the fronts through
# the layer (the 2D restart's dilation from the base up, the lowered flow's crystallising, a 3D
# base layer dilating before lift-off), 45-55 rows per profile in 2D and about 22 in 3D.
HEIGHT_PROFILES = "height_profiles.csv"
PROFILE_EVERY = 500000


def last_step_of(path: Path) -> int | None:
    """The step (first field) of a csv's last whole row (one that ends in a newline and reads as
    an integer), from the file's end; None without one."""
    if not path.exists():
        return None
    with path.open("rb") as f:
        size = f.seek(0, os.SEEK_END)
        f.seek(max(0, size - 4096))
        tail = f.read().decode(errors="replace")
    lines = [line for line in tail[:tail.rfind("\n") + 1].splitlines() if line.strip()]
    if size <= 4096:
        lines = lines[1:]  # the header
    for line in reversed(lines):
        try:
            return int(line.split(",")[0])
        except ValueError:
            continue
    return None


def append_rows(path: Path, header: str, rows: str) -> None:
    """Appends `rows` (lines ending in newlines) to a csv: the header first into a missing or empty
    file, and a newline first after a line cut short (which then reads as a short row, dropped)."""
    fresh = not path.exists() or path.stat().st_size == 0
    cut = False
    if not fresh:
        with path.open("rb") as f:
            f.seek(-1, os.SEEK_END)
            cut = f.read(1) != b"\n"
    with path.open("a") as f:
        f.write((header + "\n" if fresh else "\n" if cut else "") + rows)


def append_height_profile(directory: Path, c: "ca.Checkpoint") -> None:
    path = directory / HEIGHT_PROFILES
    last = last_step_of(path)
    due = last is None or c.step // PROFILE_EVERY > last // PROFILE_EVERY or (c.phase == "done" and c.step > last)
    if not due:
        return
    p = ca.height_profile(c)
    append_rows(path, ",".join(ca.HEIGHT_PROFILE_COLUMNS),
                "".join(f"{c.step},{z:.4g},{phi:.5g},{vx:.5g},{psi:.4g}\n"
                        for z, phi, vx, psi in zip(p["z"], p["phi"], p["vx"], p["psi6"])))


# base_layer.csv's columns; 2D runs add the triangular order of the bulk (chute_analysis.bulk_order):
# psi6_global = |mean psi_6| (one crystal orientation), psi6_local = mean |psi_6|.
BASE_LAYER_HEADER = ",".join(ca.BASE_LAYER_COLUMNS)
BASE_LAYER_ORDER = "," + ",".join(ca.BASE_LAYER_ORDER_COLUMNS)


def record(directory: Path, keep_series: bool = True) -> dict | None:
    """Reads the run's checkpoint and writes study.json (step, phase, detector verdict and window
    means) and, with keep_series, the run's series (append_series). Returns the record, or None
    without a checkpoint."""
    path = directory / "checkpoint.bin"
    if not path.exists():
        return None
    try:
        c = ca.read_checkpoint(path)
    except (OSError, ValueError, KeyError) as e:
        return {"error": str(e)}
    info = {"step": c.step, "phase": c.phase, "steady_at_step": c.steady_at_step,
            "averaging_from_step": c.averaging_from_step, "detector_state": c.detector_state,
            "windows": len(c.windows), "last_window_ke": float(c.windows[-1, 0]) if len(c.windows) else math.nan,
            "last_window_flux": float(c.windows[-1, 2]) if len(c.windows) else math.nan,
            "window_means": [[float(v) for v in row] for row in c.windows]}
    try:
        previous = json.loads((directory / "study.json").read_text())
        info.update({k: previous[k] for k in JUDGED_KEYS if k in previous})
    except (OSError, json.JSONDecodeError):
        pass
    write_json_atomically(directory / "study.json", info)
    if keep_series:
        append_series(directory, c)
    return info


def append_series(directory: Path, c: "ca.Checkpoint") -> None:
    """One row of base_layer.csv when the checkpoint's step is new (the packing fraction of the 2 d
    next to the base, for lift-off, and of the bulk; KE/N; in 2D the bulk's triangular order), and
    its height profile when one is due (append_height_profile)."""
    series = directory / "base_layer.csv"
    # The scheduler and `save` may record one run at once: one of them at a time appends.
    with (directory / "base_layer.csv.lock").open("a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        last = last_step_of(series)
        new_step = last is None or c.step > last
        if c.dimension == 2 and (new_step or series_lacks_order(series)):
            order = ca.checkpoint_order(c)
            measured = f",{order.global_:.4g},{order.local:.4g}" if order else ",nan,nan"
            add_order_columns(series, c.step, measured)
        if new_step:
            base_top, base_phi, bulk_phi = ca.layer_packing(c)
            vel = [c.columns[f"vel_{a}"] for a in "xyz"]
            mobile = ~c.columns["frozen"].astype(bool)
            ke = float(0.5 * sum(float(np.sum(c.columns["mass"][mobile] * v[mobile] ** 2)) for v in vel) / mobile.sum())
            row = f"{c.step},{base_top:.6g},{base_phi:.6g},{bulk_phi:.6g},{ke:.6g}"
            header = BASE_LAYER_HEADER
            if c.dimension == 2:
                header += BASE_LAYER_ORDER
                row += measured
            append_rows(series, header, row + "\n")
            append_height_profile(directory, c)


def series_lacks_order(series: Path) -> bool:
    if not series.exists():
        return False
    with series.open() as f:
        return f.readline().rstrip("\n") == BASE_LAYER_HEADER


def add_order_columns(series: Path, step: int, measured: str) -> None:
    """A 2D base_layer.csv begun without the order columns gets them: `measured` in the row of
    `step` (the checkpoint at hand), nan in the others (the checkpoints they came from are gone).
    Written aside and renamed, so a crash leaves the old file or the new one."""
    if not series_lacks_order(series):
        return
    lines = series.read_text().splitlines()
    rows = [line + (measured if line.split(",")[0] == str(step) else ",nan,nan") for line in lines[1:]]
    tmp = series.with_name(series.name + f".tmp.{os.getpid()}")
    tmp.write_text("\n".join([lines[0] + BASE_LAYER_ORDER] + rows) + "\n")
    os.replace(tmp, series)


def write_json_atomically(path: Path, value) -> None:
    tmp = path.with_name(path.name + f".tmp.{os.getpid()}")
    tmp.write_text(json.dumps(value, indent=1, allow_nan=True) + "\n")
    os.replace(tmp, path)


# --- the scheduler


def chute_command(plan: Plan, unit: Unit, source: str | None, live: Path, chute: str) -> list:
    here = live_dir(unit, live)
    rel = os.path.relpath(here, REPO)
    # What the plan sets for every run, fresh or resumed (a resume accepts each of these).
    every_run = ["--set", f"run.threads={plan.threads}", "--set", f"run.flow_frame={str(plan.flow_frame).lower()}",
                 "--set", f"output.checkpoint_every={plan.checkpoint_every[unit.scene]}"]
    # A run's own speed bound (its sets) is in its stored config after the start; the plan's
    # would overwrite it at every resume.
    own_speed = any(s.startswith("run.max_speed=") for s in unit.sets)
    if plan.max_speed and unit.scene in plan.max_speed and not own_speed:
        every_run += ["--set", f"run.max_speed={plan.max_speed[unit.scene]!r}"]
    if (here / "checkpoint.bin").exists():
        return [chute, "resume", f"{rel}/checkpoint.bin"] + every_run
    command = [chute, "run", os.path.relpath(EXAMPLES[unit.scene], REPO), "--set", f"run.tilt={unit.tilt:g}",
               "--set", f"output.directory={rel}"] + every_run
    if plan.max_steps and unit.scene in plan.max_steps:
        command += ["--set", f"run.max_steps={plan.max_steps[unit.scene]}"]
    if source is not None:
        src = os.path.relpath(live_dir(Unit(source, unit.scene, 0, [], ""), live) / "checkpoint.bin", REPO)
        command += ["--set", 'scene.start="checkpoint"', "--set", f'scene.checkpoint="{src}"']
    return command + with_sets(unit.sets)


class Scheduler:
    def __init__(self, plan: Plan, live: Path, study: Path, chute: str):
        self.plan, self.live, self.study, self.chute = plan, live, study, chute
        self.children: dict[str, subprocess.Popen] = {}
        self.stopping = False

    def log(self, text: str):
        line = f"{datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')} {text}"
        with (self.live / "study.log").open("a") as f:
            f.write(line + "\n")

    def on_signal(self, signum, _frame):
        self.stopping = True
        for child in self.children.values():
            if child.poll() is None:
                child.send_signal(signal.SIGTERM)

    def start(self, unit: Unit, source: str | None, state: RunState):
        here = live_dir(unit, self.live)
        if source is not None and not (here / "checkpoint.bin").exists():
            src = live_dir(Unit(source, unit.scene, 0, [], ""), self.live) / "checkpoint.bin"
            if not src.exists():
                restore_one(Unit(source, unit.scene, 0, [], ""), self.live, self.study)
        if state.status == "interrupted" and not (here / "checkpoint.bin").exists():
            n = 1
            while here.with_name(f"{here.name}.stale-{n}").exists():
                n += 1
            here.rename(here.with_name(f"{here.name}.stale-{n}"))
            self.log(f"{unit.name}: no checkpoint (killed before its first); moved aside, started again")
        command = chute_command(self.plan, unit, source, self.live, self.chute)
        self.log(f"{unit.name}: $ {' '.join(command)}")
        here.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, OMP_NUM_THREADS=str(self.plan.threads))
        with (here / "chute.log").open("a") as out:
            child = subprocess.Popen(command, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, env=env)
        (here / "chute.pid").write_text(f"{child.pid}\n")
        self.children[unit.name] = child

    def record(self, name: str):
        """The run's derived record; a failure is logged, never allowed to stop the scheduler."""
        try:
            record(self.live / name)
        except Exception as e:  # noqa: BLE001 - the scheduler must outlive any one bad file
            self.log(f"{name}: record failed ({type(e).__name__}: {e})")

    def reap(self):
        for name, child in list(self.children.items()):
            rc = child.poll()
            if rc is None:
                continue
            del self.children[name]
            here = self.live / name
            self.record(name)
            self.log(f"{name}: chute exited with {rc}")
            if rc not in (0, 130):
                (here / FAILED_MARK).write_text(f"chute exited with {rc} (see chute.log)\n")

    def loop(self):
        while True:
            self.reap()
            for name in self.children:
                self.record(name)
            if self.stopping:
                if not self.children:
                    return
                time.sleep(1)
                continue
            states = all_states(self.plan, self.live, self.study)
            ready = resolve(self.plan, states)
            for name, s in states.items():
                if len(self.children) >= self.plan.slots:
                    break
                ok, source, _ = ready[name]
                own = (live_dir(s.unit, self.live) / "checkpoint.bin").exists()  # started: goes on from its own
                if name in self.children or not (ok or own) or s.status in ("finished", "failed", "running"):
                    continue
                try:
                    self.start(s.unit, source, s)
                except (OSError, subprocess.SubprocessError, ValueError) as e:
                    self.log(f"{name}: could not start ({type(e).__name__}: {e})")
                    here = live_dir(s.unit, self.live)
                    here.mkdir(parents=True, exist_ok=True)
                    (here / FAILED_MARK).write_text(f"could not start: {e}\n")
            if not self.children:
                blocked = [f"{n} ({why})" for n, (ok, _, why) in ready.items()
                           if states[n].status == "not started" and why.startswith(BLOCKED)]
                failed = [n for n, st in states.items() if st.status == "failed"]
                self.log("nothing left to run" + (f"; failed: {', '.join(failed)}" if failed else "")
                         + (f"; blocked: {'; '.join(blocked)}" if blocked else ""))
                return
            for _ in range(60):
                if self.stopping or any(c.poll() is not None for c in self.children.values()):
                    break
                time.sleep(1)


def lower_priority(nice: int) -> None:
    """This process's nice, and its session's: with autogroup scheduling (Linux's default where
    /proc/self/autogroup exists) a new session is a group of its own, whose share of the cores is
    set by the group's nice, not by its processes': without it the study's runs took half of a
    busy machine whatever their own nice. Its chute runs inherit both."""
    os.nice(max(0, nice - os.nice(0)))
    group = Path("/proc/self/autogroup")
    if not group.exists() or os.getsid(0) != os.getpid():
        return  # no autogroup scheduling, or a session not ours to lower (a scheduler run by hand)
    for attempt in range(3):
        try:
            group.write_text(f"{nice}\n")
            return
        except BlockingIOError:  # the kernel rate-limits autogroup changes (EAGAIN)
            time.sleep(0.2)
        except OSError as e:
            print(f"study: cannot lower the session's autogroup priority ({e}); other work will share the cores "
                  "with the study", file=sys.stderr)
            return


def scheduler(args) -> int:
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs).resolve(), Path(args.study).resolve()
    live.mkdir(parents=True, exist_ok=True)
    lock = (live / ".scheduler.lock").open("w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        print("study: a scheduler is already running", file=sys.stderr)
        return 2
    lower_priority(plan.nice)
    (live / "scheduler.pid").write_text(f"{os.getpid()}\n")
    runner = Scheduler(plan, live, study, find_chute(args.chute))
    signal.signal(signal.SIGTERM, runner.on_signal)
    signal.signal(signal.SIGINT, runner.on_signal)
    runner.log(f"scheduler {os.getpid()} started: {plan.slots} slots, {plan.threads} thread(s) per run, "
               f"nice {plan.nice}")
    runner.loop()
    runner.log(f"scheduler {os.getpid()} {'stopped' if runner.stopping else 'done'}")
    return 0


# --- resume, stop, save


def restore_one(unit: Unit, live: Path, study: Path) -> str:
    """Copies a saved run into its live directory when the live one has no checkpoint or an older
    one. Returns what was done."""
    saved, here = saved_dir(unit, study), live_dir(unit, live)
    packed = saved / "checkpoint.bin.xz"
    if not packed.exists():
        return ""
    saved_step = json.loads((saved / "study.json").read_text()).get("step", 0) if (saved / "study.json").exists() else 0
    if (here / "checkpoint.bin").exists():
        try:
            live_step = ca.read_checkpoint(here / "checkpoint.bin", particles=False).step
        except (OSError, ValueError):
            live_step = -1
        if live_step >= saved_step:
            return ""
        aside = here.with_name(f"{here.name}.older-{live_step}")
        here.rename(aside)
    tmp = here.with_name(here.name + ".restoring")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for f in saved.iterdir():
        if f.name == "checkpoint.bin.xz":
            data = subprocess.run(["xz", "-dc", str(f)], check=True, capture_output=True).stdout
            (tmp / "checkpoint.bin").write_bytes(data)
        elif f.name == "timeseries.csv.xz":
            data = subprocess.run(["xz", "-dc", str(f)], check=True, capture_output=True).stdout
            (tmp / "timeseries.csv").write_bytes(data)
        elif f.is_file():
            shutil.copy2(f, tmp / f.name)
    ca.read_checkpoint(tmp / "checkpoint.bin", particles=False)  # refuse a damaged copy before using it
    tmp.rename(here)
    return f"{unit.name}: restored step {saved_step} from {saved}"


def resume(args) -> int:
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs).resolve(), Path(args.study).resolve()
    live.mkdir(parents=True, exist_ok=True)
    pid = read_pid(live / "scheduler.pid")
    if pid is not None and process_alive(pid, "study.py"):
        print(f"study: the scheduler is already running (pid {pid})")
        return 0
    for unit in plan.units():
        done = restore_one(unit, live, study)
        if done:
            print(done)
    find_chute(args.chute)
    command = [sys.executable, str(Path(__file__).resolve().with_name("study.py")), "scheduler", "--plan",
               str(Path(args.plan).resolve()),
               "--runs", str(live.resolve()), "--study", str(study.resolve())]
    if args.chute:
        command += ["--chute", str(Path(args.chute).resolve())]
    with (live / "scheduler.out").open("a") as out:
        child = subprocess.Popen(["nice", "-n", str(plan.nice)] + command, stdin=subprocess.DEVNULL, stdout=out,
                                 stderr=subprocess.STDOUT, start_new_session=True, cwd=REPO)
    print(f"scheduler started (pid {child.pid}, nice {plan.nice}, {plan.slots} runs at once, "
          f"{plan.threads} thread(s) each); `study.py status` shows the runs, `study.py stop` stops them")
    return 0


def stop(args) -> int:
    plan = read_plan(Path(args.plan))
    live = Path(args.runs).resolve()
    targets = []
    pid = read_pid(live / "scheduler.pid")
    if pid is not None and process_alive(pid, "study.py"):
        os.kill(pid, signal.SIGTERM)
        targets.append(("scheduler", pid, "study.py"))
    for unit in plan.units():
        cp = read_pid(live_dir(unit, live) / "chute.pid")
        if cp is not None and chute_alive(cp, live_dir(unit, live)):
            os.kill(cp, signal.SIGTERM)
            targets.append((unit.name, cp, "chute"))
    if not targets:
        print("study: nothing running")
        return 0
    deadline = time.time() + STOP_WAIT_SECONDS
    for name, p, word in targets:
        while process_alive(p, word) and time.time() < deadline:
            time.sleep(0.5)
        print(f"{name} (pid {p}): {'still running' if process_alive(p, word) else 'stopped'}")
    return 1 if any(process_alive(p, w) for _, p, w in targets) else 0


def xz_file(source: Path, target: Path, level: str = "-6") -> None:
    tmp = target.with_name(target.name + ".tmp")
    with tmp.open("wb") as out:
        subprocess.run(["xz", "-c", "-T1", level, str(source)], check=True, stdout=out)
    os.replace(tmp, target)


def thinned_series(source: Path, target: Path, every: int) -> None:
    """The time series with one row per `every` steps (the units line and the header kept),
    written atomically."""
    tmp = target.with_name(target.name + ".tmp")
    with source.open() as f, tmp.open("w") as out:
        for line in f:
            head = line.split(",", 1)[0]
            if not head.isdigit():
                out.write(line)  # the units line ("# ...") and the header
            elif int(head) % every == 0 and line.endswith("\n"):
                out.write(line)
    os.replace(tmp, target)


def window_table(windows: list, config: dict) -> str:
    """windows.csv: the detector's window means of KE/N and flux over the whole run, with their
    block errors, as the checkpoint holds them (study.json's window_means): the numbers its
    verdicts were drawn from, whatever became of the time series (a restored run's is thinned).
    Window k ends at step (k + 1) window_steps (a run from another's state counts from 0)."""
    window = int(config.get("run", {}).get("window_steps", 500000))
    lines = ["window_end_step,ke_per_particle,ke_err,mass_flux,mass_flux_err"]
    lines += [f"{(k + 1) * window},{a:.6g},{b:.3g},{c:.6g},{d:.3g}" for k, (a, b, c, d) in enumerate(windows)]
    return "\n".join(lines) + "\n"


def checkpoint_sources(plan: Plan) -> set:
    """The runs whose final state another run starts from: each chain's source and its steps, and
    each run's `from`."""
    names = set()
    for item in plan.order:
        if item.source is not None:
            names.add(item.source)
        if isinstance(item, Chain):
            names.update(u.name for u in chain_units(item))
    return names


def judged_keys(directory: Path, step: int) -> dict:
    """A finished run's cached verdict (judged_state) from its study.json, judged now if need be,
    to be saved with it: so that status on a fresh clone finds it and writes nothing into study/."""
    judged_state(directory, step)
    info = json.loads((directory / "study.json").read_text())
    return {k: info[k] for k in JUDGED_KEYS if k in info}


def run_config(run_dir: Path) -> dict:
    """The run's configuration as its metadata.json holds it ({} when unreadable)."""
    try:
        return tomllib.loads(json.loads((run_dir / "metadata.json").read_text()).get("config", ""))
    except (OSError, ValueError):
        return {}


def run_status(run_dir: Path) -> str:
    """The driver's status in a run directory's metadata.json ("" when unreadable)."""
    try:
        return json.loads((run_dir / "metadata.json").read_text()).get("status", "")
    except (OSError, json.JSONDecodeError):
        return ""


def save(args) -> int:
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs).resolve(), Path(args.study).resolve()
    total, report = 0, []
    sources = checkpoint_sources(plan)
    for unit in plan.units():
        here, saved = live_dir(unit, live), saved_dir(unit, study)
        if not (here / "checkpoint.bin").exists():
            continue
        info = record(here) or {}
        if "error" in info:
            report.append(f"{unit.name}: checkpoint unreadable ({info['error']}); not saved")
            continue
        old = saved / "study.json"
        saved_step = json.loads(old.read_text()).get("step", -1) if old.exists() else -1
        if saved_step > info.get("step", 0):
            report.append(f"{unit.name}: the saved state (step {saved_step}) is newer; kept")
            continue
        # A state restored and not run on since is kept as saved (unless it has finished since):
        # its live time series is the saved, thinned one, from which the windows and the hours
        # would otherwise be computed again.
        status_here = run_status(here)
        finished = status_here == "finished"
        if saved_step == info.get("step", 0) and run_status(saved) == status_here:
            report.append(f"{unit.name}: the saved state (step {saved_step}) is as new; kept")
            kept = json.loads(old.read_text())
            if finished and not all(k in kept for k in JUDGED_KEYS):
                kept.update(judged_keys(here, saved_step))  # saved before the verdict was cached
                write_json_atomically(old, kept)
            # windows.csv as it is written now (a state saved with an older one gains it), and the
            # live base_layer.csv (the same rows; a 2D one may have gained its order columns)
            for name in ("base_layer.csv", HEIGHT_PROFILES):
                if (here / name).exists():
                    shutil.copy2(here / name, saved / name)
            if kept.get("window_means"):
                (saved / "windows.csv").write_text(window_table(kept["window_means"], run_config(saved)))
            continue
        tmp = saved.with_name(saved.name + ".saving")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        # The checkpoint is replaced by rename, so a copy is always one whole checkpoint.
        shutil.copyfile(here / "checkpoint.bin", tmp / "checkpoint.bin")
        judged = judged_keys(here, info.get("step", 0)) if finished else {}
        info = record(tmp, keep_series=False) or info  # the series come from the live run, below
        info.update(judged)
        if args.all_checkpoints or not finished or unit.name in sources:
            xz_file(tmp / "checkpoint.bin", tmp / "checkpoint.bin.xz")
        else:
            info["checkpoint"] = "not kept: the run is finished and no run starts from it"
        (tmp / "checkpoint.bin").unlink()
        for name in ("metadata.json", "config.toml", "profiles.csv", "base_layer.csv", HEIGHT_PROFILES, "study.json"):
            if (here / name).exists() and not (name == "study.json"):
                shutil.copy2(here / name, tmp / name)
        info["machine_hours"] = machine_hours(here / "timeseries.csv")
        write_json_atomically(tmp / "study.json", info)
        if (here / "timeseries.csv").exists():
            thinned_series(here / "timeseries.csv", tmp / "timeseries.csv", SAVED_SERIES_EVERY)
            (tmp / "windows.csv").write_text(window_table(info.get("window_means", []), run_config(here)))
            xz_file(tmp / "timeseries.csv", tmp / "timeseries.csv.xz", "-9")
            (tmp / "timeseries.csv").unlink()
        if saved.exists():
            shutil.rmtree(saved)
        tmp.rename(saved)
        size = sum(f.stat().st_size for f in saved.iterdir())
        total += size
        report.append(f"{unit.name}: step {info.get('step', 0):,} saved, {size / 1e6:.2f} MB")
    for line in report:
        print(line)
    everything = sum(f.stat().st_size for f in study.rglob("*") if f.is_file())
    print(f"saved {total / 1e6:.2f} MB this time; {study} holds {everything / 1e6:.2f} MB")
    return 0


def progress(args) -> int:
    """A figure of every started run's KE/N and mass flux against steps (live runs, else the saved
    state), one row per dimension: how far each run is on its way to steady state."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs).resolve(), Path(args.study).resolve()
    series = {}
    for u in plan.units():
        for d, name in ((live_dir(u, live), "timeseries.csv"), (saved_dir(u, study), "timeseries.csv.xz")):
            if (d / name).exists():
                try:
                    config = tomllib.loads((d / "config.toml").read_text())
                    t = ca.read_timeseries(d / name)
                except (OSError, ValueError, KeyError):
                    continue
                flowing = float(ca.mobile_count(config))
                series[u.name] = (u, t["step"], t["kinetic_translational"] / flowing, t["mass_flux"])
                break
    if not series:
        print("study: no started run to plot", file=sys.stderr)
        return 1
    scenes = sorted({u.scene for u, *_ in series.values()}, reverse=True)
    fig, axes = plt.subplots(len(scenes), 2, figsize=(10, 3.8 * len(scenes)), squeeze=False)
    for row, scene in enumerate(scenes):
        for name, (u, step, ke, flux) in series.items():
            if u.scene != scene:
                continue
            axes[row, 0].plot(step / 1e6, ke, lw=0.8, label=f"{name} ({u.tilt:g} deg)")
            axes[row, 1].plot(step / 1e6, flux, lw=0.8, label=f"{name} ({u.tilt:g} deg)")
        axes[row, 0].set_ylabel("KE / N (m g d)")
        axes[row, 1].set_ylabel("mass flux (m / (d t_0), per unit width)" if scene == "3d" else "mass flux (m / t_0)")
        for ax in axes[row]:
            ax.set_xlabel("steps (millions)")
            ax.set_title(f"{scene.upper()} at the paper's size")
            ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    print(f"wrote {out}: {len(series)} runs")
    return 0
