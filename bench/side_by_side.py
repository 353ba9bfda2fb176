#!/usr/bin/env python3
"""Side-by-side run of LAMMPS and dem_lammps_run on the chute benchmark (data.chute) or the paper's scenes.

--scene chute (the default) runs data.chute with each contact law (hooke: gran/hooke/history,
hertz: gran/hertz/history, both with in.hooke's numbers: kn 2e5, kt 2/7 kn, gamma_n 50, dampflag
0, mu 0.5, dt 1e-4, chute 26 degrees, type 2 frozen). --scene paper3d runs the paper's 3D scene
(8000 Hertz spheres on a rough base, 18.6 d x 9.3 d, about 40 d deep) from a flowing state,
study/runs/3d-22's checkpoint, under the LAMMPS-parametrised laws of the paper's 3d-hertz (law
hertz) and 3d-linear (law hooke); --scene paper2d the paper's 2D scene (10 000 disks on a row of 2 d
disks, L_x = 100 d, about 100 d deep) from a flowing state, study/runs/2d-22's checkpoint, under
that of 2d-linear (law hooke). Both states are the study's final states at 22 degrees, flows the
driver's detector judged steady (both drifted a little while they averaged). Each paper scene is
written by `chute export --lammps-law` (a config that starts from the checkpoint): the data file
both programs read and the LAMMPS input, whose pair style, time step and gravity give dem_lammps_run
its numbers, so both run one law (LAMMPS's gran/*/history, base held by fix freeze). It is the
paper's law but for the spin lever (R, not |r12|/2) and m_eff at base contacts
(docs/lammps_export.md). A data file carries no contact history: both programs start every contact
afresh. --scene takes a list (chute,paper3d,paper2d: all in one invocation).

For each scene and law it runs, in a temporary directory (or --keep):

  check run   both programs 1 step with per-atom dumps at steps 0 and 1 (%.17g);
  timed run   both programs --steps steps without dumps, alternating; the median of --repeat clean
              runs is reported, clean meaning other processes held at most --foreign-max cores
              during the run (from /proc/stat minus our children's CPU time).

and checks that both simulated the same thing:

  (a) step-0 forces of the mobile atoms agree: max_i |f_ours_i - f_lammps_i| / max_i |f_lammps_i|
      <= --force-tol (1e-9). Frozen atoms are skipped: fix freeze zeroes their force in LAMMPS.
      At step 0 there is no shear history yet, so these are normal forces and gravity only;
  (b) translational kinetic energy after `steps` steps agrees to --ke-tol (1e-3) relative.
      LAMMPS's thermo `ke` (thermo_modify norm no; the exports' c_ke_mobile) sums all atoms; the
      frozen ones are at rest, so it equals our sum over mobile atoms;
  (c) step-1 forces and torques of the mobile atoms agree to --force-tol (same metric as (a)):
      after one step every contact has a shear displacement, so this tests the tangential law.

Also printed, not checked: a per-atom metric max_i |df_i| / max(|f_lammps_i|, mean_j |f_lammps_j|)
(the floor keeps nearly force-free atoms from dominating), and the rotational kinetic energies.

Our rebuild test runs in the mean flow's frame by default (--frame flow, kernel/primitives/flow_profile.hpp):
with the same skin it keeps the same contacts at every step as LAMMPS's lab-frame test, and
rebuilds about 6 times less often on data.chute; --frame lab gives the lab-frame test.

LAMMPS runs at its best configuration on each scene by default, as a ratio quoted against a peer
must be (--sweep-first measures it in the invocation, and times ours at each skin too, so that each
program runs at its own best skin): LAMMPS_BEST[scene, law], the fastest of newton on/off x skin
0.1/0.2/0.3 at 2 MPI processes by --lammps-sweep (bench/README.md gives the measurement); in.hooke
itself has newton off and skin 0.1. --newton and --lammps-skin set every scene's. The skin is a
parameter of the neighbour list, not of the physics: --lammps-skin sets LAMMPS's, --our-skin ours
(in.hooke's 0.1 by default), --skin both (refused under --sweep-first). Every contact is found at
any skin, so the checks apply unchanged. The throughput table names each side's configuration.

--lammps-sweep times LAMMPS alone in each of newton on/off x the skins of --sweep-skins, in
--repeat rounds whose order rotates, and prints the median loop time of each (no checks).
--json FILE writes the table (and the LAMMPS version, the configurations, the host) as JSON.

Throughput counts every atom, frozen or not, as LAMMPS does: atoms * steps / loop seconds, where
the loop time excludes setup (LAMMPS's "Loop time"; our "Loop time" likewise).

Usage:  python3 bench/side_by_side.py [--scene chute,paper3d,paper2d] [--data FILE] [--steps 1000] [--laws hooke,hertz]
            [--np 2] [--threads 2] [--repeat 1] [--foreign-max 0.1] [--newton on] [--frame flow]
            [--lammps-skin S] [--our-skin S] [--skin S] [--json FILE] [--keep DIR]
        python3 bench/side_by_side.py --lammps-sweep [--scene ...] [--sweep-skins 0.1,0.2,0.3] [--repeat 3]
Exit status: 0 all checks pass, 1 a physics check failed, 2 usage, 3 a program failed.
"""

import argparse
import json
import math
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PAIR_STYLE = {"hooke": "gran/hooke/history", "hertz": "gran/hertz/history"}

# LAMMPS's best configuration (newton, skin) for each scene and law at 2 MPI processes on the
# project's current host kind (the sweep bench/README.md gives; --sweep-first measures it afresh
# on any host).
LAMMPS_BEST = {("chute", "hooke"): ("on", 0.1), ("chute", "hertz"): ("on", 0.1),
               ("paper3d", "hooke"): ("on", 0.2), ("paper3d", "hertz"): ("on", 0.2),
               ("paper2d", "hooke"): ("on", 0.3)}
IN_HOOKE_SKIN = 0.1
SWEEP_SKINS = "0.1,0.2,0.3"  # --sweep-skins' default

LAMMPS_INPUT = """\
# Generated by bench/side_by_side.py: in.hooke with pair style {pair_style}.
units       lj
atom_style  sphere
boundary    p p fs
newton      ${{newton}}
comm_modify vel yes
read_data   "{data}"
pair_style  {pair_style} {kn!r} NULL {gamma_n!r} NULL {mu!r} 0
pair_coeff  * *
neighbor    ${{skin}} bin
neigh_modify every 1 delay 0
timestep    {dt!r}
group       base type 2
group       flowing subtract all base
neigh_modify exclude group base base
fix         g all gravity 1.0 chute {angle!r}
fix         hold base freeze
fix         move flowing nve/sphere
compute     rot all erotate/sphere
thermo_style custom step atoms ke c_rot
thermo_modify norm no format float %.15g
thermo      {thermo}
{dumps}run         ${{steps}}
"""

LAMMPS_DUMPS = """\
dump        d all custom 1 {pattern} id type x y z vx vy vz fx fy fz tqx tqy tqz
dump_modify d sort id format float %.17g
"""


# The paper's scenes: the flowing state each starts from (a run directory holding checkpoint.bin.xz or
# checkpoint.bin and its config.toml, whose tilt is kept) and, per law, the preset of ours whose
# LAMMPS-parametrised law is run.
PAPER_SCENES = {
    "paper3d": {"dimension": 3, "state": os.path.join(REPO, "study", "runs", "3d-22"),
                "laws": {"hertz": "3d-hertz", "hooke": "3d-linear"}},
    "paper2d": {"dimension": 2, "state": os.path.join(REPO, "study", "runs", "2d-22"),
                "laws": {"hooke": "2d-linear"}},
}
SCENES = ("chute", *PAPER_SCENES)


class Failure(Exception):
    """A program did not run or wrote something unreadable (exit status 3)."""


def busy_cpu_seconds():
    """CPU seconds all processes have used since boot (Linux /proc/stat; steal counts as used)."""
    try:
        with open("/proc/stat") as f:
            jiffies = [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    return (sum(jiffies) - jiffies[3] - jiffies[4]) / os.sysconf("SC_CLK_TCK")


def children_cpu_seconds():
    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime


def run(cmd, cwd, env_extra, log_path):
    """Runs cmd; returns its output and the foreign load during the run: CPU seconds that other
    processes used per wall second (0.5 = another program held half a core on average)."""
    env = dict(os.environ)
    env.update(env_extra)
    busy0, mine0, wall0 = busy_cpu_seconds(), children_cpu_seconds(), time.monotonic()
    with open(log_path, "w") as log:
        proc = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        log.write(proc.stdout)
    busy1, mine1, wall1 = busy_cpu_seconds(), children_cpu_seconds(), time.monotonic()
    if proc.returncode != 0:
        tail = "\n".join(proc.stdout.splitlines()[-15:])
        raise Failure(f"{' '.join(cmd)} exited with status {proc.returncode} (log {log_path}):\n{tail}")
    foreign = float("nan")
    if busy0 is not None and busy1 is not None:
        foreign = max(0.0, (busy1 - busy0) - (mine1 - mine0)) / max(wall1 - wall0, 1e-9)
    return proc.stdout, foreign


def parse_lammps(out, log_path):
    thermo, loop = {}, None
    in_thermo = False
    for line in out.splitlines():
        words = line.split()
        if words[:2] == ["Step", "Atoms"]:
            in_thermo = True
            continue
        if in_thermo:
            try:
                step, _atoms, ke, rot = int(words[0]), int(words[1]), float(words[2]), float(words[3])
                thermo[step] = (ke, rot)
                continue
            except (ValueError, IndexError):
                in_thermo = False
        m = re.match(r"Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms", line)
        if m:
            loop = (float(m.group(1)), int(m.group(3)), int(m.group(4)))
    if not thermo or loop is None:
        raise Failure(f"no thermo output or loop time in the LAMMPS log {log_path}")
    return thermo, loop


def parse_ours(out, log_path):
    thermo, loop = {}, None
    for line in out.splitlines():
        words = line.split()
        if len(words) == 3 and words[0].isdigit():
            thermo[int(words[0])] = (float(words[1]), float(words[2]))
        m = re.match(r"Loop time: (\S+) s for (\d+) steps with (\d+) atoms", line)
        if m:
            loop = (float(m.group(1)), int(m.group(2)), int(m.group(3)))
    if not thermo or loop is None:
        raise Failure(f"no thermo output or loop time in the dem_lammps_run log {log_path}")
    return thermo, loop


def read_dump(path):
    """Returns (step, periodic lengths (x, y, z; None for a non-periodic axis), {id: {column: value}})
    of a dump custom text file."""
    try:
        with open(path) as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise Failure(f"cannot read dump {path}: {e}")
    try:
        step = int(lines[lines.index("ITEM: TIMESTEP") + 1])
        bounds = next(i for i, l in enumerate(lines) if l.startswith("ITEM: BOX BOUNDS"))
        flags = lines[bounds].split()[3:6]
        lengths = [float(lines[bounds + 1 + a].split()[1]) - float(lines[bounds + 1 + a].split()[0]) for a in range(3)]
        periodic = [length if flag == "pp" else None for flag, length in zip(flags, lengths)]
        header = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
        names = lines[header].split()[2:]
        atoms = {}
        for l in lines[header + 1:]:
            values = l.split()
            row = dict(zip(names, map(float, values)))
            atoms[int(values[0])] = row
    except (ValueError, IndexError, StopIteration) as e:
        raise Failure(f"malformed dump {path}: {e}")
    return step, periodic, atoms


def compare_vectors(ours, lammps, prefix, periodic=None):
    """Mobile atoms only (LAMMPS type 1). prefix 'f' compares fx fy fz, 'tq' tqx tqy tqz, '' x y z
    (then periodic = the periodic length of each axis, None if open: LAMMPS wraps positions only
    when it rebuilds its neighbour list)."""
    if set(ours) != set(lammps):
        raise Failure(f"the dumps hold different atom ids ({len(ours)} vs {len(lammps)})")
    keys = [prefix + a for a in "xyz"]
    max_diff = max_ref = 0.0
    worst_id = None
    diffs, refs = {}, {}
    for i, row in lammps.items():
        if int(row["type"]) != int(ours[i]["type"]):
            raise Failure(f"atom {i} is type {int(ours[i]['type'])} in ours, {int(row['type'])} in LAMMPS")
        if int(row["type"]) != 1:
            continue
        delta = [ours[i][k] - row[k] for k in keys]
        if periodic:
            delta = [d - length * round(d / length) if length else d for d, length in zip(delta, periodic)]
        d = math.sqrt(sum(x * x for x in delta))
        r = math.sqrt(sum(row[k] ** 2 for k in keys))
        diffs[i], refs[i] = d, r
        if d > max_diff:
            max_diff, worst_id = d, i
        max_ref = max(max_ref, r)
    floor = statistics.fmean(refs.values())
    # A scene without contacts has no torques at all: an absolute difference is then all there is.
    per_atom = max(diffs[i] / max(refs[i], floor) if max(refs[i], floor) > 0 else diffs[i] for i in diffs)
    return {"global": max_diff / max_ref if max_ref > 0 else max_diff, "per_atom": per_atom,
            "max_diff": max_diff, "max_ref": max_ref, "floor": floor, "worst_id": worst_id, "atoms": len(diffs)}


class Case:
    """One scene under one law, as both programs run it: LAMMPS runs an input in `directory` (its
    steps, newton and skin given by -var), dem_lammps_run reads `data` with the options `ours`."""

    def __init__(self, scene, law, directory, data, ours, input_text):
        self.scene, self.law, self.directory, self.data, self.ours = scene, law, directory, data, ours
        self.input_text = input_text  # a function: dump block ("" for none) -> the LAMMPS input
        self.label = law if scene == "chute" else f"{scene} {law}"
        self.newton, self.lammps_skin = LAMMPS_BEST[scene, law]  # main() applies --newton, --lammps-skin
        self.our_skin = None  # main() sets it: --our-skin, or the fastest of our_sweep

    def write_input(self, name, dump_pattern=None):
        dumps = LAMMPS_DUMPS.format(pattern=dump_pattern) if dump_pattern else ""
        with open(os.path.join(self.directory, name), "w") as f:
            f.write(self.input_text(dumps))
        return name


def chute_case(args, law, workdir):
    """data.chute with in.hooke's numbers (LAMMPS_INPUT) and pair style `law`."""
    def text(dumps):
        return LAMMPS_INPUT.format(pair_style=PAIR_STYLE[law], data=args.data, kn=args.kn, gamma_n=args.gamma_n,
                                   mu=args.mu, dt=args.dt, angle=args.angle, thermo=100, dumps=dumps)
    ours = ["--law", law, "--kn", repr(args.kn), "--gamma-n", repr(args.gamma_n), "--mu", repr(args.mu),
            "--dt", repr(args.dt), "--angle", repr(args.angle)]
    return Case("chute", law, workdir, args.data, ours, text)


def read_checkpoint_state(state, scene, into):
    """The flowing state's checkpoint, unpacked into `into` (once; kept while the source is not
    newer), and the tilt of the run that wrote it (its config.toml)."""
    config = os.path.join(state, "config.toml")
    packed, plain = os.path.join(state, "checkpoint.bin.xz"), os.path.join(state, "checkpoint.bin")
    source = packed if os.path.isfile(packed) else plain
    if not os.path.isfile(source) or not os.path.isfile(config):
        raise Failure(f"{scene}: no flowing state in {state} (checkpoint.bin[.xz] and config.toml)")
    try:
        with open(config, "rb") as f:
            tilt = float(tomllib.load(f)["run"]["tilt"])
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as e:
        raise Failure(f"{config}: no run.tilt ({e})")
    target = os.path.join(into, "checkpoint.bin")
    if source == plain:
        return plain, tilt
    if not os.path.isfile(target) or os.path.getmtime(target) < os.path.getmtime(source):
        os.makedirs(into, exist_ok=True)
        with open(target + ".tmp", "wb") as out:
            if subprocess.run(["xz", "-dc", source], stdout=out).returncode != 0:
                raise Failure(f"xz could not unpack {source}")
        os.replace(target + ".tmp", target)
    return target, tilt


def parse_exported_input(path):
    """The pair style, its coefficients and the time step of an in.scene written by `chute export
    --lammps-law`, and the text itself."""
    try:
        with open(path) as f:
            text = f.read()
    except OSError as e:
        raise Failure(f"cannot read {path}: {e}")
    # gran/{hooke,hertz}/history Kn Kt gamma_n gamma_t xmu dampflag (dampflag 1 iff gamma_t > 0, as ours)
    pair = re.search(r"^pair_style\s+gran/(hooke|hertz)/history (\S+) (\S+) (\S+) (\S+) (\S+) [01]$", text, re.M)
    dt = re.search(r"^timestep\s+(\S+)$", text, re.M)
    if not pair or not dt or "fix           hold base freeze" not in text:
        raise Failure(f"{path}: not an export of a LAMMPS-parametrised law (pair style, timestep, fix freeze)")
    return {"law": pair.group(1), "kn": pair.group(2), "kt": pair.group(3), "gamma_n": pair.group(4),
            "gamma_t": pair.group(5), "mu": pair.group(6), "dt": dt.group(1), "text": text}


def paper_case(args, scene, law, workdir):
    """The paper's scene `scene` from its flowing state, exported with the LAMMPS-parametrised law of
    the preset PAPER_SCENES gives `law`."""
    spec = PAPER_SCENES[scene]
    scene_dir = os.path.join(workdir, scene)
    os.makedirs(scene_dir, exist_ok=True)
    state = getattr(args, f"{scene}_state") or spec["state"]
    checkpoint, tilt = read_checkpoint_state(state, scene, scene_dir)
    print(f"{scene}: from the state in {state} (tilt {tilt:g})", flush=True)
    config = os.path.join(scene_dir, f"{law}.toml")
    with open(config, "w") as f:
        # json.dumps quotes a path as a TOML basic string reads it.
        f.write(f'[scene]\ndimension = {spec["dimension"]}\nstart = "checkpoint"\ncheckpoint = {json.dumps(checkpoint)}\n\n'
                f'[contact]\npreset = "{spec["laws"][law]}"\n\n[run]\ntilt = {tilt!r}\n')
    export_dir = os.path.join(scene_dir, law)
    run([args.chute, "export", config, "--to", export_dir, "--lammps-law"], scene_dir, {},
        os.path.join(scene_dir, f"log.export.{law}"))
    exported = parse_exported_input(os.path.join(export_dir, "in.scene"))
    if exported["law"] != law:
        raise Failure(f"{scene}: the export of {spec['laws'][law]} has pair style {exported['law']}, expected {law}")
    run_line = "run           ${steps}\n"
    if exported["text"].count(run_line) != 1:
        raise Failure(f"{export_dir}/in.scene: expected one line {run_line!r}")

    def text(dumps):
        return exported["text"].replace(run_line, dumps + run_line)
    ours = ["--dimension", str(spec["dimension"]), "--law", law, "--kn", exported["kn"], "--kt", exported["kt"],
            "--gamma-n", exported["gamma_n"], "--gamma-t", exported["gamma_t"], "--mu", exported["mu"],
            "--dt", exported["dt"], "--angle", repr(tilt)]
    return Case(scene, law, export_dir, os.path.join(export_dir, "data.scene"), ours, text)


def lammps_cmd(args, case, input_name, steps):
    variables = ["-var", "steps", str(steps), "-var", "newton", case.newton, "-var", "skin", repr(case.lammps_skin)]
    cmd = [args.lmp, "-in", input_name, "-log", "none", *variables]
    return ["mpirun", "--allow-run-as-root", "-np", str(args.np), *cmd] if args.np > 0 else cmd


def ours_cmd(args, case, steps, extra=()):
    return [args.dem, "--data", case.data, *case.ours, "--steps", str(steps), "--skin", repr(case.our_skin),
            "--frozen-type", "2", "--thermo", "100", *(["--flow-frame"] if args.frame == "flow" else []), *extra]


def side_by_side(args, case):
    lmp_env = {"OMP_NUM_THREADS": "1"}
    our_env = {"OMP_NUM_THREADS": str(args.threads)}
    result = {"label": case.label, "scene": case.scene, "law": case.law,
              "lammps_configuration": lammps_configuration(args, case),
              "our_configuration": our_configuration(args, case),
              "lammps_newton": case.newton, "lammps_skin": case.lammps_skin, "our_skin": case.our_skin}
    tag = case.label.replace(" ", ".")
    workdir = case.directory

    # Check run: one step, dumps at steps 0 and 1.
    name = case.write_input(f"in.check.{tag}", dump_pattern=f"lammps.{tag}.*.dump")
    run(lammps_cmd(args, case, name, 1), workdir, lmp_env, os.path.join(workdir, f"log.check.lammps.{tag}"))
    first, last = os.path.join(workdir, f"ours.{tag}.0.dump"), os.path.join(workdir, f"ours.{tag}.1.dump")
    run(ours_cmd(args, case, 1, ["--dump-first", first, "--dump-last", last]), workdir, our_env,
        os.path.join(workdir, f"log.check.ours.{tag}"))
    for step, ours_path in ((0, first), (1, last)):
        s_l, periodic, lammps = read_dump(os.path.join(workdir, f"lammps.{tag}.{step}.dump"))
        s_o, _, ours = read_dump(ours_path)
        if s_l != step or s_o != step:
            raise Failure(f"dump steps {s_l} (LAMMPS) and {s_o} (ours), expected {step}")
        result[f"force{step}"] = compare_vectors(ours, lammps, "f")
        if step == 1:
            result["torque1"] = compare_vectors(ours, lammps, "tq")
            result["position1"] = compare_vectors(ours, lammps, "", periodic=periodic)

    # Timed runs, no dumps, alternating LAMMPS and ours. A run during which other processes held
    # more than --foreign-max cores is kept but not counted as clean; the runs go on until each
    # program has --repeat clean runs or 3 * --repeat runs are done. The first run of each gives
    # the thermo series (both programs are deterministic at a fixed process or thread count).
    name = case.write_input(f"in.run.{tag}")
    runs = {"lammps": [], "ours": []}  # (seconds, foreign cores)
    for k in range(3 * args.repeat):
        clean = {p: sum(1 for _, f in v if not f > args.foreign_max) for p, v in runs.items()}
        if min(clean.values()) >= args.repeat:
            break
        if clean["lammps"] < args.repeat or k < args.repeat:
            log = os.path.join(workdir, f"log.run.lammps.{tag}.{k}")
            out, foreign = run(lammps_cmd(args, case, name, args.steps), workdir, lmp_env, log)
            thermo, (seconds, _steps, atoms) = parse_lammps(out, log)
            result.setdefault("lammps_thermo", thermo)
            result.setdefault("atoms", atoms)
            runs["lammps"].append((seconds, foreign))
        if clean["ours"] < args.repeat or k < args.repeat:
            log = os.path.join(workdir, f"log.run.ours.{tag}.{k}")
            out, foreign = run(ours_cmd(args, case, args.steps), workdir, our_env, log)
            thermo, (seconds, _steps, atoms_ours) = parse_ours(out, log)
            result.setdefault("our_thermo", thermo)
            if atoms_ours != result["atoms"]:
                raise Failure(f"LAMMPS ran {result['atoms']} atoms, ours {atoms_ours}")
            runs["ours"].append((seconds, foreign))
    for program, v in runs.items():
        good = [t for t, f in v if not f > args.foreign_max]
        # Median of the clean runs (the machine is shared and noisy; the best is printed too).
        result[f"{program}_seconds"] = statistics.median(good or [t for t, _ in v])
        result[f"{program}_best"] = min(good or [t for t, _ in v])
        result[f"{program}_clean"] = len(good)
        result[f"{program}_all"] = v
    return result


def lammps_configuration(args, case):
    if args.sweep_first:
        best = " (the fastest of this invocation's sweep)"
    else:
        best = " (LAMMPS_BEST: the Zen 5 host kind's best at 2 processes)" if (args.np, case.newton, case.lammps_skin) == (2, *LAMMPS_BEST[case.scene, case.law]) else ""
    processes = f"{args.np} MPI processes" if args.np > 0 else "1 process (no mpirun)"
    return f"{args.lmp_version}, {processes}, newton {case.newton}, skin {case.lammps_skin:g}{best}"


def our_configuration(args, case):
    swept = " (the fastest of this invocation's sweep)" if args.our_sweep else ""
    return f"dem_lammps_run, {args.threads} OpenMP threads, {args.frame}-frame rebuild test, skin {case.our_skin:g}{swept}"


def lammps_version(args):
    """LAMMPS's version line, e.g. "LAMMPS 7 Jan 2022" (from `lmp -h`)."""
    try:
        out = subprocess.run([args.lmp, "-h"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             timeout=60).stdout
    except (OSError, subprocess.TimeoutExpired):
        return "LAMMPS (version unknown)"
    m = re.search(r"LAMMPS \((\d+ \w+ \d{4})", out) or re.search(r"Simulator - (\d+ \w+ \d{4}(?: - Update \d+)?)", out)
    return f"LAMMPS {m.group(1)}" if m else "LAMMPS (version unknown)"


def host_context():
    model = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            model = next((l.split(":", 1)[1].strip() for l in f if l.startswith("model name")), model)
    except OSError:
        pass
    return {"cpu_model": model, "num_cpus": os.cpu_count(), "load_average": list(os.getloadavg())}


def write_json(path, data):
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=directory, delete=False, suffix=".json") as f:
        json.dump(data, f, indent=1)
    os.chmod(f.name, 0o644)
    os.replace(f.name, path)


def round_ratios(r):
    """ours/LAMMPS throughput of each round in which both ran (LAMMPS seconds / our seconds)."""
    return [tl / to for (tl, _), (to, _) in zip(r["lammps_all"], r["ours_all"])]


def configurations(results, key):
    """One program's configuration (key: "lammps_configuration" or "our_configuration"), once if
    every case ran the same, else per case."""
    distinct = list(dict.fromkeys(r[key] for r in results))
    if len(distinct) == 1:
        return distinct[0]
    return "; ".join(f"{r['label']}: {r[key]}" for r in results)


def ke_relative(r, steps):
    """|KE_ours - KE_LAMMPS| / KE_LAMMPS after `steps` steps (nan without both thermo rows)."""
    if steps not in r["lammps_thermo"] or steps not in r["our_thermo"]:
        return float("nan")
    ke_l, ke_o = r["lammps_thermo"][steps][0], r["our_thermo"][steps][0]
    return abs(ke_o - ke_l) / abs(ke_l)


def results_json(args, results):
    cases = {}
    for r in results:
        work = r["atoms"] * args.steps
        ratios = round_ratios(r)
        cases[r["label"]] = {"scene": r["scene"], "law": r["law"], "atoms": r["atoms"], "steps": args.steps,
                             "lammps_seconds": r["lammps_seconds"], "ours_seconds": r["ours_seconds"],
                             "lammps_clean": r["lammps_clean"], "ours_clean": r["ours_clean"],
                             "lammps_runs": r["lammps_all"], "ours_runs": r["ours_all"],
                             "ratio": (work / r["ours_seconds"]) / (work / r["lammps_seconds"]),
                             "round_ratio_range": [min(ratios), max(ratios)],
                             "lammps_configuration": r["lammps_configuration"],
                             "our_configuration": r["our_configuration"],
                             "lammps_newton": r["lammps_newton"], "lammps_skin": r["lammps_skin"],
                             "our_skin": r["our_skin"],
                             "checks": {**{k: r[k]["global"] for k in ("force0", "force1", "torque1")},
                                        "ke_rel": ke_relative(r, args.steps)}}
    # "cases" holds every scene and law, keyed by its label ("hooke" for data.chute, "paper3d hertz", ...).
    return {"lammps_version": args.lmp_version, "np": args.np, "threads": args.threads, "frame": args.frame,
            "configuration": {"lammps": configurations(results, "lammps_configuration"),
                              "ours": configurations(results, "our_configuration")},
            "host": host_context(), "cases": cases}


def sweep(args, cases, configs, time_one, name, title):
    """Each case at each of `configs`, --repeat rounds whose order rotates; `time_one(case, config,
    k)` runs one and returns its loop seconds, `name(config)` labels a config. Prints the median
    seconds under `title` (every run in brackets, the fastest of each case starred); returns the
    fastest config of each case's label and every run's seconds keyed "name label"."""
    seconds = {(c, case.label): [] for c in configs for case in cases}
    for k in range(args.repeat):
        for c in configs[k % len(configs):] + configs[:k % len(configs)]:
            for case in cases:
                seconds[(c, case.label)].append(time_one(case, c, k))
        print(f"round {k + 1}/{args.repeat} done (load average {os.getloadavg()[0]:.2f})", flush=True)
    print(f"\n{title}, {args.steps} steps, median of {args.repeat} rounds (seconds; every run in brackets)")
    labels = [case.label for case in cases]
    best = {label: min(configs, key=lambda c: statistics.median(seconds[(c, label)])) for label in labels}
    for c in configs:
        cells = []
        for label in labels:
            ts = seconds[(c, label)]
            mark = " *" if best[label] == c else ""
            cells.append(f"{label} {statistics.median(ts):7.3f}{mark} [{', '.join(f'{t:.2f}' for t in ts)}]")
        print(f"  {name(c)} " + "   ".join(cells))
    print("  * the fastest of each scene and law")
    return best, {f"{' '.join(name(c).split())} {label}": seconds[(c, label)] for c in configs for label in labels}


def lammps_sweep(args, cases):
    """LAMMPS alone, newton on/off x each skin of --sweep-skins: the fastest (newton, skin) of each
    case's label and every run's seconds (sweep)."""
    def time_one(case, config, k):
        case.newton, case.lammps_skin = config
        tag = case.label.replace(" ", ".")
        name = case.write_input(f"in.sweep.{tag}")
        log = os.path.join(case.directory, f"log.sweep.{tag}.{k}")
        out, _foreign = run(lammps_cmd(args, case, name, args.steps), case.directory, {"OMP_NUM_THREADS": "1"}, log)
        return parse_lammps(out, log)[1][0]
    processes = f"{args.np} MPI processes" if args.np > 0 else "1 process (no mpirun)"
    configs = [(newton, skin) for newton in ("on", "off") for skin in args.sweep_skins]
    return sweep(args, cases, configs, time_one, lambda c: f"newton {c[0]:3s} skin {c[1]:<5g}",
                 f"{args.lmp_version}, {processes}")


def our_sweep(args, cases):
    """Ours alone at each skin of --sweep-skins, as lammps_sweep times LAMMPS: the skin is a
    parameter of both neighbour lists, so each program runs at its own best. The fastest skin of
    each case's label and every run's seconds (sweep)."""
    def time_one(case, skin, k):
        case.our_skin = skin
        log = os.path.join(case.directory, f"log.sweep.ours.{case.label.replace(' ', '.')}.{k}")
        out, _foreign = run(ours_cmd(args, case, args.steps), case.directory, {"OMP_NUM_THREADS": str(args.threads)},
                            log)
        return parse_ours(out, log)[1][0]
    return sweep(args, cases, list(args.sweep_skins), time_one, lambda skin: f"skin {skin:<5g}",
                 f"ours, {args.threads} OpenMP threads")


def report(args, results):
    ok = True
    w = max(6, *(len(r["label"]) for r in results))
    print(f"\nphysics checks ({args.steps} steps; forces and torques: mobile atoms, "
          f"max_i |d_i| / max_i |ref_i|, tolerance {args.force_tol:g}; KE tolerance {args.ke_tol:g})")
    for r in results:
        label = r["label"]
        for key, what in (("force0", "step-0 force"), ("force1", "step-1 force"), ("torque1", "step-1 torque")):
            c = r[key]
            passed = c["global"] <= args.force_tol
            ok &= passed
            print(f"  {label:{w}s} {what:14s} {'ok  ' if passed else 'FAIL'} global {c['global']:.3e}  "
                  f"per-atom {c['per_atom']:.3e} (floor {c['floor']:.3g})  max|d| {c['max_diff']:.3e} at id "
                  f"{c['worst_id']}  max|ref| {c['max_ref']:.4g}  ({c['atoms']} atoms)")
        p = r["position1"]
        print(f"  {label:{w}s} step-1 position     max|dx| {p['max_diff']:.3e}")
        steps = args.steps
        if steps not in r["lammps_thermo"] or steps not in r["our_thermo"]:
            print(f"  {label:{w}s} no thermo output at step {steps}")
            ok = False
            continue
        (ke_l, rot_l), (ke_o, rot_o) = r["lammps_thermo"][steps], r["our_thermo"][steps]
        ke_rel = ke_relative(r, steps)
        rot_rel = abs(rot_o - rot_l) / abs(rot_l) if rot_l else float("nan")
        passed = ke_rel <= args.ke_tol
        ok &= passed
        ke0_l, ke0_o = r["lammps_thermo"][0][0], r["our_thermo"][0][0]
        print(f"  {label:{w}s} KE step 0          LAMMPS {ke0_l:.10g}  ours {ke0_o:.10g}  rel {abs(ke0_o - ke0_l) / ke0_l:.2e}")
        print(f"  {label:{w}s} KE step {steps:<7d}{'ok  ' if passed else 'FAIL'} LAMMPS {ke_l:.10g}  ours {ke_o:.10g}  "
              f"rel {ke_rel:.2e}")
        print(f"  {label:{w}s} rot KE step {steps:<3d} LAMMPS {rot_l:.10g}  ours {rot_o:.10g}  rel {rot_rel:.2e} "
              f"(not checked)")
        worst = max(abs(r["our_thermo"][s][0] - r["lammps_thermo"][s][0]) / r["lammps_thermo"][s][0]
                    for s in r["lammps_thermo"] if s in r["our_thermo"])
        print(f"  {label:{w}s} KE series       max rel difference over the thermo steps {worst:.2e}")

    print(f"\nthroughput ({args.steps} steps; LAMMPS: {configurations(results, 'lammps_configuration')}; ours: {configurations(results, 'our_configuration')}; "
          f"median of up to {args.repeat} clean runs (of every run where none was clean), clean = other processes "
          f"held <= {args.foreign_max:g} cores; "
          f"range: the ratio of each round, LAMMPS and ours back to back)")
    print(f"  {'case':{w}s} {'atoms':>6s} {'LAMMPS s':>9s} {'ours s':>9s} {'LAMMPS atom-steps/s':>20s} "
          f"{'ours atom-steps/s':>18s} {'ours/LAMMPS':>11s} {'range':>13s}")
    for r in results:
        work = r["atoms"] * args.steps
        rl, ro = work / r["lammps_seconds"], work / r["ours_seconds"]
        best = (work / r["ours_best"]) / (work / r["lammps_best"])
        ratios = round_ratios(r)
        print(f"  {r['label']:{w}s} {r['atoms']:6d} {r['lammps_seconds']:9.3f} {r['ours_seconds']:9.3f} {rl:20.4g} "
              f"{ro:18.4g} {ro / rl:11.2f} {min(ratios):6.2f}-{max(ratios):<6.2f}   (best runs: {best:.2f})")
        for program, label in (("lammps", "LAMMPS"), ("ours", "ours")):
            runs = ", ".join(f"{t:.3f} s ({f:.2f})" for t, f in r[f"{program}_all"])
            warn = "" if r[f"{program}_clean"] else "  NO CLEAN RUN: timing distorted by other processes"
            print(f"  {'':{w}s} {label} runs (foreign cores): {runs}{warn}")
    return ok


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default="chute",
                        help=f"scenes, separated by commas, among {', '.join(SCENES)} (default chute: data.chute)")
    parser.add_argument("--data", default=os.path.join(REPO, "..", "shared", "reference", "lammps-chute", "data.chute"),
                        help="the chute scene's data file")
    parser.add_argument("--paper3d-state", help="a run directory (checkpoint.bin[.xz], config.toml) to start paper3d from "
                                                "(default study/runs/3d-22)")
    parser.add_argument("--paper2d-state", help="a run directory (checkpoint.bin[.xz], config.toml) to start paper2d from "
                                                "(default study/runs/2d-22)")
    parser.add_argument("--chute", default=os.path.join(REPO, "build", "tools", "chute", "chute"),
                        help="the chute driver (exports the paper's scenes)")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--laws", default="hooke,hertz", help="laws, each run on every scene that has it "
                                                                "(paper2d: hooke only)")
    parser.add_argument("--np", type=int, default=2, help="MPI processes for LAMMPS (0: run lmp without mpirun)")
    parser.add_argument("--threads", type=int, default=2, help="OpenMP threads for dem_lammps_run")
    parser.add_argument("--repeat", type=int, default=1, help="clean timed runs per program; the median is reported")
    parser.add_argument("--foreign-max", type=float, default=0.1,
                        help="a timed run is clean if other processes held at most this many cores during it")
    parser.add_argument("--newton", choices=["on", "off"],
                        help="LAMMPS newton setting of every scene (default: LAMMPS_BEST, each scene's and law's best; in.hooke: off)")
    parser.add_argument("--lmp", default="lmp")
    parser.add_argument("--dem", default=os.path.join(REPO, "build", "tools", "dem_lammps_run"))
    parser.add_argument("--keep", help="directory to keep inputs, logs and dumps in (default: a removed temp dir)")
    parser.add_argument("--force-tol", type=float, default=1e-9)
    parser.add_argument("--ke-tol", type=float, default=1e-3)
    parser.add_argument("--kn", type=float, default=2e5)
    parser.add_argument("--gamma-n", type=float, default=50.0)
    parser.add_argument("--mu", type=float, default=0.5)
    parser.add_argument("--dt", type=float, default=1e-4)
    parser.add_argument("--angle", type=float, default=26.0)
    parser.add_argument("--skin", type=float, help="neighbour skin of both programs")
    parser.add_argument("--lammps-skin", type=float,
                        help="LAMMPS's neighbour skin of every scene (default: LAMMPS_BEST, each scene's and law's best; in.hooke: 0.1)")
    parser.add_argument("--our-skin", type=float, help=f"our neighbour skin (default {IN_HOOKE_SKIN:g}, in.hooke's; "
                                                       "under --sweep-first, the fastest of the sweep unless given)")
    parser.add_argument("--lammps-sweep", action="store_true",
                        help="time LAMMPS alone at newton on/off x --sweep-skins and print the table")
    parser.add_argument("--sweep-first", action="store_true",
                        help="run the --lammps-sweep first, and ours at each skin of --sweep-skins, then compare "
                             "each program at each scene's and law's fastest configuration of that sweep (this "
                             "host's best, measured in this invocation)")
    parser.add_argument("--sweep-skins",
                        help="the skins --lammps-sweep and --sweep-first time (default 0.1,0.2,0.3)")
    parser.add_argument("--json", help="also write the results as JSON to this file")
    parser.add_argument("--frame", choices=["flow", "lab"], default="flow",
                        help="our rebuild test: in the mean flow's frame (default) or LAMMPS's lab-frame test; "
                             "the same contacts at every step either way")
    args = parser.parse_args()
    args.data = os.path.abspath(args.data)
    # The programs run in the scenes' directories: a relative path must not depend on that.
    args.dem, args.chute = (os.path.abspath(p) if os.sep in p else p for p in (args.dem, args.chute))
    args.keep, args.paper3d_state, args.paper2d_state = (os.path.abspath(p) if p else p
                                                         for p in (args.keep, args.paper3d_state, args.paper2d_state))
    for name in ("skin", "lammps_skin", "our_skin"):
        if getattr(args, name) is not None and not getattr(args, name) > 0.0:
            parser.error(f"--{name.replace('_', '-')} must be positive (got {getattr(args, name)})")
    if args.sweep_first and args.skin is not None:
        parser.error("--sweep-first sweeps both skins: drop --skin (--our-skin fixes ours alone)")
    lammps_skin_given = args.lammps_skin is not None
    args.lammps_skin = args.lammps_skin if lammps_skin_given else args.skin
    args.our_sweep = args.sweep_first and args.our_skin is None
    args.our_skin = args.our_skin if args.our_skin is not None else args.skin if args.skin is not None else IN_HOOKE_SKIN
    skins_given = args.sweep_skins is not None
    args.sweep_skins = args.sweep_skins if skins_given else SWEEP_SKINS
    try:
        args.sweep_skins = [float(x) for x in args.sweep_skins.split(",") if x]
    except ValueError:
        parser.error(f"--sweep-skins: numbers separated by commas (got {args.sweep_skins})")
    laws = list(dict.fromkeys(l for l in args.laws.split(",") if l))
    scenes = list(dict.fromkeys(x for x in args.scene.split(",") if x))
    args.sweep_skins = list(dict.fromkeys(args.sweep_skins))
    if skins_given and not (args.sweep_first or args.lammps_sweep):
        print("side_by_side: --sweep-skins applies to --sweep-first and --lammps-sweep only; ignored", file=sys.stderr)
    bad = [l for l in laws if l not in PAIR_STYLE]
    if bad or not laws or args.steps < 1 or args.repeat < 1 or args.threads < 1 or args.np < 0:
        parser.error(f"need laws among {', '.join(PAIR_STYLE)} (got {args.laws}), steps, repeat, threads >= 1")
    if not scenes or any(x not in SCENES for x in scenes):
        parser.error(f"--scene: scenes among {', '.join(SCENES)} (got {args.scene})")
    pairs = [(x, l) for x in scenes for l in laws if x == "chute" or l in PAPER_SCENES[x]["laws"]]
    if not pairs:
        parser.error(f"no scene of {args.scene} has a law of {args.laws}")
    if any(x != "chute" for x in scenes) and not os.access(args.chute, os.X_OK):
        parser.error(f"{args.chute} is not built (the paper's scenes are exported by it): "
                     f"cmake --build {REPO}/build --target chute, or pass --chute")
    if not args.sweep_skins or not all(x > 0.0 for x in args.sweep_skins):
        parser.error(f"--sweep-skins: one or more positive skins (got {args.sweep_skins or 'none'})")
    if args.sweep_first and (args.newton or lammps_skin_given or args.lammps_sweep):
        parser.error("--sweep-first chooses LAMMPS's newton and skin itself: drop --newton, --lammps-skin, --lammps-sweep")
    if "chute" in scenes and not os.path.isfile(args.data):
        parser.error(f"data file {args.data} not found (pass --data)")
    if not args.lammps_sweep and not os.access(args.dem, os.X_OK):
        parser.error(f"{args.dem} is not built: cmake -S {REPO} -B {REPO}/build -G Ninja && ninja -C {REPO}/build")
    if shutil.which(args.lmp) is None:
        parser.error(f"LAMMPS executable {args.lmp} not found")

    args.lmp_version = lammps_version(args)
    workdir = args.keep or tempfile.mkdtemp(prefix="side_by_side.")
    os.makedirs(workdir, exist_ok=True)
    print(f"work directory {workdir}")
    try:
        cases = [chute_case(args, law, workdir) if scene == "chute" else paper_case(args, scene, law, workdir)
                 for scene, law in pairs]
        for case in cases:
            print(f"{case.label}: {case.data}")
        if args.lammps_sweep:
            _best, sweep_seconds = lammps_sweep(args, cases)
            if args.json:
                write_json(args.json, {"lammps_version": args.lmp_version, "np": args.np, "steps": args.steps,
                                       "host": host_context(), "seconds": sweep_seconds})
            return 0
        best, sweep_seconds = lammps_sweep(args, cases) if args.sweep_first else ({}, {})
        our_best, our_sweep_seconds = our_sweep(args, cases) if args.our_sweep else ({}, {})
        for case in cases:
            case.our_skin = our_best.get(case.label, args.our_skin)
            if case.label in best:
                case.newton, case.lammps_skin = best[case.label]
            if args.newton:
                case.newton = args.newton
            if args.lammps_skin:
                case.lammps_skin = args.lammps_skin
            print(f"LAMMPS, {case.label}: {lammps_configuration(args, case)}")
            print(f"ours, {case.label}: {our_configuration(args, case)}")
        results = [side_by_side(args, case) for case in cases]
        ok = report(args, results)
        if args.json:
            out = results_json(args, results)
            if args.sweep_first:
                out["lammps_sweep_seconds"] = sweep_seconds
            if args.our_sweep:
                out["our_sweep_seconds"] = our_sweep_seconds
            write_json(args.json, out)
    except Failure as e:
        print(f"side_by_side: {e}", file=sys.stderr)
        return 3
    finally:
        if not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)
    print("\nall checks passed" if ok else "\nA PHYSICS CHECK FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
