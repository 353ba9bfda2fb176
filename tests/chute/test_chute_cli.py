#!/usr/bin/env python3
"""The chute command line as a user meets it: exit codes, --version, warnings, signals during setup
and during the run, hostile LAMMPS data files, the overlap guards, dumps that LAMMPS reads back,
the ParaView series and the time-series plot.

usage: test_chute_cli.py CHUTE DEM_LAMMPS_RUN SOURCE_DIR
Each check runs in seconds; `lmp` (Debian's lammps) is used where installed, skipped otherwise.
"""
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ElementTree
from pathlib import Path

CHUTE, LAMMPS_RUN, SOURCE = sys.argv[1], sys.argv[2], Path(sys.argv[3])
failures = []

# A 3D chute small enough to set up and run in a second: 200 spheres on a 6 x 6 base.
SMALL_3D = ["--set", "scene.length_x=6", "--set", "scene.length_y=6", "--set", "scene.flowing=200",
            "--set", "run.steps=200", "--set", "run.average_steps=0", "--set", "output.progress_every=100"]


def check(name, condition, detail=""):
    print(("ok   " if condition else "FAIL ") + name + ("" if condition else f": {detail}"))
    if not condition:
        failures.append(name)


def run(*args, timeout=60):
    """The finished process; one still running after `timeout` seconds is killed and reported
    with return code None (a refusal that did not come is a failure, not a hang)."""
    try:
        return subprocess.run(list(args), capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as e:
        return subprocess.CompletedProcess(list(args), None, e.stdout or "", f"timed out after {timeout} s")


def cli_exit_codes(work):
    r = run(CHUTE, "run", "--no-such-flag")
    check("an unknown flag exits 1", r.returncode == 1, f"exit {r.returncode}")
    r = run(CHUTE, "run", "--stop-after", "-5", "--set", f"output.directory={work}/negative", timeout=10)
    check("--stop-after -5 is refused with exit 1", r.returncode == 1 and "stop-after" in r.stderr,
          f"exit {r.returncode}: {r.stderr.strip()}")
    r = run(CHUTE, "export", str(SOURCE / "examples" / "quickstart.toml"), "--to", str(work / "many-steps"), "--steps",
            "99999999999999999999", timeout=10)
    check("export --steps beyond a 64-bit step count is refused, not clamped", r.returncode == 1 and "--steps" in r.stderr
          and not (work / "many-steps").exists(), f"exit {r.returncode}: {r.stderr.strip()}")
    r = run(CHUTE)
    check("no subcommand exits 1", r.returncode == 1, f"exit {r.returncode}")
    r = run(CHUTE, "rnu", "x.toml")
    check("a misspelt command is named with the commands there are",
          r.returncode == 1 and "'rnu' is not a command" in r.stderr and "resume" in r.stderr, r.stderr)
    (work / "no-checkpoint").mkdir()
    r = run(CHUTE, "resume", str(work / "no-checkpoint"))
    check("resume of a run directory without a checkpoint names the checkpoint it looked for",
          r.returncode == 1 and "no-checkpoint/checkpoint.bin" in r.stderr, f"exit {r.returncode}: {r.stderr.strip()}")
    r = run(CHUTE, "--version")
    check("--version names the commit and the build", r.returncode == 0 and "commit" in r.stdout and "build:" in r.stdout,
          r.stdout + r.stderr)
    r = run(CHUTE, "config", "--set", "measure.overlap_guard=1.0", "--set", f"output.directory={work}/guard-one")
    check("measure.overlap_guard = 1 is refused naming the key", r.returncode == 1 and "measure.overlap_guard" in r.stderr,
          r.stderr)
    check("... and leaves no directory", not (work / "guard-one").exists())
    empty = work / "empty.toml"
    empty.write_text("# nothing set\n")
    r = run(CHUTE, "config", str(empty))
    check("an empty config is run with a warning", r.returncode == 0 and "sets no key" in r.stderr, r.stderr)
    r = run(CHUTE, "config", "--set", "scene.dimension=3", "--set", "scene.base_diameter=1")
    check("scene.base_diameter in 3D is said to have no effect", "base_diameter has no effect" in r.stderr, r.stderr)


def signal_during_setup(work):
    # 400 000 spheres take tens of seconds to place: a signal must end the setup at once.
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        out = work / f"setup-{sig.name}"
        p = subprocess.Popen([CHUTE, "run", "--set", "scene.flowing=400000", "--set", "scene.length_x=80",
                              "--set", "scene.length_y=80", "--set", f"output.directory={out}"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(1.0)
        sent = time.monotonic()
        p.send_signal(sig)
        try:
            _, err = p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()
            check(f"{sig.name} during setup ends it promptly", False, "still running 10 s later")
            continue
        took = time.monotonic() - sent
        check(f"{sig.name} during setup ends it promptly with exit 130 and a message",
              p.returncode == 130 and "interrupted during setup" in err and took < 5,
              f"exit {p.returncode} after {took:.1f} s: {err.strip()[-200:]}")


def started_run(out, steps):
    """A SMALL_3D run of `steps` steps into `out`, in the background, once it has begun its time
    series (or ended, or 60 s passed)."""
    p = subprocess.Popen([CHUTE, "run", *SMALL_3D, "--set", f"run.steps={steps}", "--set", f"output.directory={out}"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "timeseries.csv").exists() and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.1)
    return p


def sighup_during_run(work):
    out = work / "hup"
    p = started_run(out, 2000000)
    time.sleep(0.5)
    p.send_signal(signal.SIGHUP)
    _, err = p.communicate(timeout=60)
    check("SIGHUP during the run checkpoints and exits 130 like SIGTERM",
          p.returncode == 130 and (out / "checkpoint.bin").exists(), f"exit {p.returncode}: {err.strip()[-200:]}")


def hostile_data_files(work):
    hostile = work / "hostile.data"
    hostile.write_text("LAMMPS data\n\n2000000000 atoms\n2 atom types\n0 10 xlo xhi\n0 10 ylo yhi\n0 10 zlo zhi\n\n"
                       "Atoms # sphere\n\n1 1 1 1 5 5 5\n")
    start = time.monotonic()
    r = run(LAMMPS_RUN, "--data", str(hostile), "--steps", "10", timeout=10)
    check("a data header claiming 2e9 atoms is refused at once (dem_lammps_run)",
          r.returncode == 1 and "2000000000 atoms" in r.stderr and time.monotonic() - start < 5, r.stderr)
    r = run(CHUTE, "run", "--set", "scene.start=data-file", "--set", f"scene.data_file={hostile}",
            "--set", f"output.directory={work}/hostile-run")
    check("... and by chute run", r.returncode == 1 and "need at least" in r.stderr, r.stderr)
    r = run(CHUTE, "run", "--set", "scene.flowing=100000000", "--set", f"output.directory={work}/huge", timeout=10)
    check("10^8 flowing spheres are refused at once with the memory they need",
          r.returncode == 1 and "of memory" in r.stderr and "GB" in r.stderr, r.stderr)

    overlapping = work / "overlap.data"
    overlapping.write_text("LAMMPS data\n\n2 atoms\n2 atom types\n0 10 xlo xhi\n0 10 ylo yhi\n0 10 zlo zhi\n\n"
                           "Atoms # sphere\n\n1 1 1 1 5 5 5\n2 1 1 1 5.1 5 5\n")
    r = run(LAMMPS_RUN, "--data", str(overlapping), "--steps", "10", "--frozen-type", "0")
    check("dem_lammps_run refuses a 0.9 d overlap in its data file with exit 3",
          r.returncode == 3 and "overlap" in r.stderr, f"exit {r.returncode}: {r.stderr}")


def snapshots_and_plots(work):
    out = work / "snapshots-run"
    r = run(CHUTE, "run", *SMALL_3D, "--set", "output.snapshot_every=100", "--set", f"output.directory={out}")
    check("a small 3D run with snapshots finishes", r.returncode == 0, r.stderr)
    dumps = sorted((out / "snapshots").glob("*.dump"))
    check("two dumps are written", len(dumps) == 2, str(dumps))
    if not dumps:
        return
    lines = dumps[-1].read_text().splitlines()
    header = lines.index(next(l for l in lines if l.startswith("ITEM: ATOMS")))
    names = lines[header].split()[2:]
    ids = sorted(int(l.split()[0]) for l in lines[header + 1:])
    check("dump ids start at 1 and are contiguous", ids[0] == 1 and ids == list(range(1, len(ids) + 1)), str(ids[:3]))
    check("dump has radius and image columns", all(c in names for c in ("radius", "ix", "iy", "iz")), str(names))
    pvd = out / "snapshots" / "series.pvd"
    check("series.pvd lists the VTU snapshots in step order", pvd.exists())
    if pvd.exists():
        files = [d.get("file") for d in ElementTree.parse(pvd).getroot().iter("DataSet")]
        check("... both of them", files == sorted(p.name for p in (out / "snapshots").glob("*.vtu")), str(files))

    png = out / "timeseries.png"
    r = run(sys.executable, str(SOURCE / "tools" / "chute" / "plot_timeseries.py"), str(out), "-o", str(png))
    check("plot_timeseries.py draws the time series as a PNG",
          r.returncode == 0 and png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", r.stderr)

    lmp = shutil.which("lmp")
    if lmp is None:
        print("skip LAMMPS read_dump: no lmp")
        return
    export = work / "export"
    r = run(CHUTE, "export", str(out / "config.toml"), "--to", str(export), "--steps", "1")
    check("the run's config exports to LAMMPS", r.returncode == 0, r.stderr)
    (export / "in.read").write_text(
        "units lj\natom_style sphere\nboundary p p m\ncomm_modify vel yes\n"
        f"read_data {export / 'data.scene'}\n"
        f"read_dump {dumps[-1]} 200 x y z vx vy vz ix iy iz box no replace yes\n")
    r = run(lmp, "-in", str(export / "in.read"), "-log", "none", timeout=60)
    n = len(ids)
    check("LAMMPS read_dump reads the dump back, replacing every atom",
          r.returncode == 0 and f"{n} atoms replaced" in r.stdout and "0 atoms purged" in r.stdout,
          (r.stdout + r.stderr)[-600:])


def two_runs_one_directory(work):
    """Two processes writing one run directory: the second is refused (exit 1, the first's pid
    named); the first, stopped, resumes there, its lock released with it."""
    out = work / "shared-dir"
    first = started_run(out, 400000)
    second = run(CHUTE, "run", *SMALL_3D, "--set", "run.tilt=22", "--set", f"output.directory={out}", timeout=60)
    check("a second run into a directory a live run writes is refused with exit 1, naming the holder",
          second.returncode == 1 and f"in use by another chute run (pid {first.pid})" in second.stderr,
          f"exit {second.returncode}: {second.stderr.strip()[-300:]}")
    first.send_signal(signal.SIGTERM)
    first.communicate(timeout=60)
    resumed = run(CHUTE, "resume", str(out / "checkpoint.bin"), "--set", "run.steps=400000", timeout=5)
    check("... and the first, stopped, resumes there (its lock died with it)",
          resumed.returncode in (0, None) and "in use" not in resumed.stderr, resumed.stderr.strip()[-300:])
    r = run(CHUTE, "export", str(SOURCE / "examples" / "quickstart.toml"), "--to", str(work / "huge-export"),
            "--set", "scene.flowing=100000000", timeout=20)
    check("export refuses a scene too large for the memory, as run does", r.returncode == 1 and "needs about" in r.stderr,
          f"exit {r.returncode}: {r.stderr.strip()[-300:]}")


def progress_after_resume(work):
    """A resumed run's plain progress lines fall on multiples of output.progress_every, as a fresh
    run's do, not on the resume's step plus multiples. Resumed by naming its run directory, which
    stands for the directory's checkpoint."""
    out = work / "progress"
    run(CHUTE, "run", *SMALL_3D, "--set", "run.steps=2000", "--set", f"output.directory={out}", "--stop-after", "700")
    r = run(CHUTE, "resume", str(out), "--set", "output.progress_every=500")
    steps = [int(line.split()[1].split("/")[0]) for line in r.stdout.splitlines() if line.startswith("step ")]
    check("a resumed run's progress lines fall on multiples of progress_every",
          r.returncode == 0 and steps == [1000, 1500, 2000], f"exit {r.returncode}: {steps}")


def cut_time_series(work):
    """A resume whose time series ends before its checkpoint says so, rather than leaving a gap
    unnamed; one whose series is whole says nothing."""
    out = work / "cut-series"
    run(CHUTE, "run", *SMALL_3D, "--set", "run.steps=2000", "--set", f"output.directory={out}", "--stop-after", "1000")
    whole = run(CHUTE, "resume", str(out / "checkpoint.bin"), "--stop-after", "1100")
    check("a resume of a whole time series warns of nothing", whole.returncode == 130 and "warning" not in whole.stderr,
          whole.stderr.strip()[-300:])
    lines = (out / "timeseries.csv").read_text().splitlines(keepends=True)
    (out / "timeseries.csv").write_text("".join(lines[:7]))  # the units, the header and 5 rows
    cut = run(CHUTE, "resume", str(out / "checkpoint.bin"), "--stop-after", "1200")
    check("a resume of a series cut before the checkpoint names the gap",
          cut.returncode == 130 and "ends at step 500, before the checkpoint's step 1100" in cut.stderr,
          f"exit {cut.returncode}: {cut.stderr.strip()[-300:]}")
    stub = work / "stub.bin"
    stub.write_bytes((out / "checkpoint.bin").read_bytes()[:5])  # cut inside its magic
    cut_export = run(CHUTE, "export", str(stub), "--to", str(work / "stub-export"))
    check("export names a checkpoint cut inside its magic as truncated",
          cut_export.returncode == 1 and "truncated" in cut_export.stderr,
          f"exit {cut_export.returncode}: {cut_export.stderr.strip()[-300:]}")
    elsewhere = work / "refused-elsewhere"
    refused = run(CHUTE, "resume", str(out / "checkpoint.bin"), "--set", f"output.directory={elsewhere}",
                  "--set", "run.steps=1000")
    check("a resume refused after creating its new directory leaves no directory behind",
          refused.returncode == 1 and "run.steps = 1000 is behind it" in refused.stderr and not elsewhere.exists(),
          f"exit {refused.returncode}, exists {elsewhere.exists()}: {refused.stderr.strip()[-300:]}")


def address_space_limit(work):
    """A scene that fits the machine but not the process's address-space limit (ulimit -v) is
    refused at once, naming the memory, and leaves no directory."""
    import resource
    limit = 400 << 20

    def limited():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    out = work / "limited"
    r = subprocess.run([CHUTE, "run", str(SOURCE / "examples" / "quickstart.toml"), "--set", "scene.flowing=500000",
                        "--set", f"output.directory={out}"], capture_output=True, text=True, timeout=60,
                       preexec_fn=limited)
    check("a scene beyond ulimit -v is refused with exit 1 before anything is built",
          r.returncode == 1 and "needs about" in r.stderr and not out.exists(),
          f"exit {r.returncode}: {r.stderr.strip()[-300:]}")


def bound_threads_keep_their_places(work):
    """Bound threads (OMP_PROC_BIND, or OMP_PLACES alone) get a CPU each, and the spin bound still
    applies. (The programs re-execute themselves to bound libgomp's spinning; libgomp has by then
    bound the first thread to one CPU, which a re-executed program would inherit as its whole
    mask.)"""
    if len(os.sched_getaffinity(0)) < 2:
        print("skip bound threads: this process may use one CPU")
        return
    lattice = work / "lattice.data"
    atoms = [f"{k + 1} 1 1 1 {0.6 + 1.2 * (k % 10)} {0.6 + 1.2 * (k // 10 % 10)} {0.6 + 1.2 * (k // 100)}" for k in range(2000)]
    lattice.write_text("LAMMPS data\n\n2000 atoms\n2 atom types\n0 12 xlo xhi\n0 12 ylo yhi\n0 30 zlo zhi\n\n"
                       "Atoms # sphere\n\n" + "\n".join(atoms) + "\n")
    programs = (("chute", [CHUTE, "run", *SMALL_3D, "--set", "run.threads=2", "--set", f"output.directory={work}/bound"]),
                ("dem_lammps_run", [LAMMPS_RUN, "--data", str(lattice), "--steps", "10", "--frozen-type", "0"]))
    for binding in ({"OMP_PROC_BIND": "true"}, {"OMP_PLACES": "threads"}):
        env = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY", "OMP_PLACES",
                                                                "OMP_PROC_BIND", "GOMP_CPU_AFFINITY")}
        env.update(binding, OMP_NUM_THREADS="2", OMP_DISPLAY_AFFINITY="true", OMP_DISPLAY_ENV="verbose",
                   OMP_AFFINITY_FORMAT="bound-thread %n on %A", DEM_FIXED_THREADS="1")
        for name, args in programs:
            shutil.rmtree(work / "bound", ignore_errors=True)
            r = subprocess.run(args, capture_output=True, text=True, timeout=60, env=env)
            lines = (r.stdout + r.stderr).splitlines()
            cpus = {line.split(" on ")[1].strip() for line in lines if line.startswith("bound-thread ")}
            spins = [line.split("=")[1].strip() for line in lines if line.strip().startswith("GOMP_SPINCOUNT")]
            setting = " ".join(f"{k}={v}" for k, v in binding.items())
            check(f"{name} under {setting} runs its two threads on two CPUs with the spin bound",
                  r.returncode == 0 and len(cpus) == 2 and spins[-1:] == ["'10000'"],
                  f"exit {r.returncode}, CPUs {sorted(cpus)}, GOMP_SPINCOUNT {spins}: {r.stderr.strip()[-300:]}")


def main():
    work = Path(tempfile.mkdtemp(prefix="dem-test-chute-cli-"))
    try:
        cli_exit_codes(work)
        hostile_data_files(work)
        snapshots_and_plots(work)
        sighup_during_run(work)
        two_runs_one_directory(work)
        address_space_limit(work)
        cut_time_series(work)
        progress_after_resume(work)
        bound_threads_keep_their_places(work)
        signal_during_setup(work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if failures:
        print(f"{len(failures)} failed: {', '.join(failures)}")
        return 1
    print("all passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
