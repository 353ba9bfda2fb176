#!/usr/bin/env python3
"""bench/side_by_side.py on the paper's scenes, end to end on a few steps: paper3d from the committed
flowing state (study/runs/3d-22) under both laws and paper2d under the linear one, each exported
by `chute export --lammps-law`, run by LAMMPS (serial) and dem_lammps_run, and every physics check
passing: forces of steps 0 and 1 and torques of step 1 to 1e-9 of LAMMPS's, kinetic energy after
the run to 1e-3; and the paper3d scene holds the checkpoint's positions. The 2D state is a small
2D chute (400 disks on L_x = 20 d, 20 000 steps from a loose start: the lower layers have landed,
so the contacts load the tangential law); the paper's 10 000-disk state takes far longer to build
than a test may. Timings are not looked at.

usage: test_side_by_side_paper.py CHUTE DEM_LAMMPS_RUN SOURCE_DIR
Skipped (exit 0) where `lmp` (Debian's lammps) is not installed.
"""
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHUTE, LAMMPS_RUN, SOURCE = sys.argv[1], sys.argv[2], Path(sys.argv[3])


def positions(data_file):
    """{atom id: (x, y, z) as written} of a data file's Atoms section."""
    lines = Path(data_file).read_text().splitlines()
    start, end = lines.index("Atoms # sphere") + 2, lines.index("Velocities") - 1
    return {int(l.split()[0]): tuple(l.split()[4:7]) for l in lines[start:end]}


def main():
    if shutil.which("lmp") is None:
        print("skip: no lmp")
        return 0
    with tempfile.TemporaryDirectory(prefix="side_by_side_paper.") as tmp:
        work = Path(tmp)
        small_2d = ["--set", "scene.flowing=400", "--set", "scene.length_x=20", "--set", "run.mode=fixed",
                    "--set", "run.steps=20000", "--set", "run.average_steps=0", "--set", "run.threads=1",
                    "--set", "scene.loose_packing_fraction=0.5", "--set", "output.checkpoint_every=0",
                    "--set", f"output.directory={work / 'state2d'}"]
        r = subprocess.run([CHUTE, "run", str(SOURCE / "examples" / "paper-2d-linear.toml"), *small_2d],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            print(f"FAIL building the 2D state: exit {r.returncode}\n{r.stdout}\n{r.stderr}")
            return 1
        cmd = [sys.executable, str(SOURCE / "bench" / "side_by_side.py"), "--scene", "paper3d,paper2d",
               "--laws", "hooke,hertz", "--steps", "20", "--repeat", "1", "--np", "0", "--threads", "2",
               "--foreign-max", "1e9", "--paper2d-state", str(work / "state2d"), "--chute", CHUTE,
               "--dem", LAMMPS_RUN, "--keep", str(work / "keep")]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
        print(r.stdout)
        print(r.stderr)
        failures = []
        if r.returncode != 0:
            failures.append(f"side_by_side.py exited {r.returncode}")
        for case in ("paper3d hooke", "paper3d hertz", "paper2d hooke"):
            for check in ("step-0 force   ok", "step-1 force   ok", "step-1 torque  ok", "KE step 20     ok"):
                if f"{case} {check}" not in r.stdout:
                    failures.append(f"no '{case} {check}'")
        # The scene benchmarked is the checkpoint's state: the export of a config that starts from the
        # checkpoint holds the positions of the checkpoint's own export.
        direct = work / "direct"
        r = subprocess.run([CHUTE, "export", str(work / "keep" / "paper3d" / "checkpoint.bin"), "--to", str(direct)],
                           capture_output=True, text=True, timeout=60)
        if r.returncode != 0:
            failures.append(f"chute export of the checkpoint exited {r.returncode}: {r.stderr}")
        elif positions(direct / "data.scene") != positions(work / "keep" / "paper3d" / "hertz" / "data.scene"):
            failures.append("paper3d's data.scene does not hold the checkpoint's positions")
        for failure in failures:
            print("FAIL " + failure)
        return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
