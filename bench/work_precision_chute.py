#!/usr/bin/env python3
"""Work-precision panel (d): a flowing chute's bulk averages against a small-dt reference.

    /usr/bin/python3 bench/work_precision_chute.py --root runs/wp-chute \
        --csv docs/work_precision_chute.csv --png docs/work_precision_chute.png

One prepared state (3D Hertz, 6 d x 6 d, 400 spheres at 24 degrees, 3e5 steps of dt = 1e-4 from
a loose start) is continued for the same simulated time by each integrator at each dt, and once
by velocity Verlet at a quarter of the smallest dt (the reference). Every run averages the same
last stretch of time with the same number of samples, so the statistical error of each bulk
average is comparable across dt. Trajectories separate within a few time units (the flow is
chaotic), so a difference to the reference is a dt effect only where it exceeds the combined
block error; the plot shows both.

Cost is wall seconds per simulated time unit per particle, from the driver's steps/s.
Runs that finished are reused, so an interrupted sweep continues where it stopped.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SCENE = ["scene.dimension=3", 'contact.preset="3d-hertz"', "scene.length_x=6", "scene.length_y=6",
         "scene.flowing=400", "run.tilt=24", 'run.mode="fixed"', "output.snapshot_every=0"]
METRICS = [("bulk_packing_fraction", "bulk packing fraction"), ("mass_flux", "mass flux"),
           ("bulk_sigma_yy_over_sigma_zz", "sigma_yy / sigma_zz (bulk)")]
INTEGRATORS = {"verlet": "velocity-verlet", "gear3": "gear3"}
SAMPLE_TIME = 0.01  # time between samples, whatever the dt


def find_chute(given):
    for candidate in (given, os.environ.get("CHUTE"), REPO / "build" / "tools" / "chute" / "chute"):
        if candidate and Path(candidate).is_file():
            return str(candidate)
    sys.exit("work_precision_chute: no chute binary (build it, or pass --chute)")


def finished(directory):
    meta = directory / "metadata.json"
    if not meta.is_file():
        return None
    data = json.loads(meta.read_text())
    return data if data.get("status") == "finished" else None


def run(chute, directory, sets, threads):
    done = finished(directory)
    if done:
        return done
    if directory.exists():
        # A run stopped before it finished: start it again (runs here are minutes long).
        for child in sorted(directory.rglob("*"), reverse=True):
            child.unlink() if child.is_file() else child.rmdir()
        directory.rmdir()
    command = [chute, "run"] + [a for s in SCENE + sets + [f"run.threads={threads}",
                                                          f'output.directory="{directory}"']
                                 for a in ("--set", s)]
    print("$ " + " ".join(command), flush=True)
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    done = finished(directory)
    if not done:
        sys.exit(f"work_precision_chute: {directory} did not finish")
    return done


def continuation(checkpoint, integrator, dt, total_time, average_time):
    every = max(1, round(SAMPLE_TIME / dt))
    steps = round(total_time / dt)
    average = round(average_time / dt)
    block = 10 * every
    steps, average = block * round(steps / block), block * round(average / block)
    return ['scene.start="checkpoint"', f'scene.checkpoint="{checkpoint}"', f'run.integrator="{integrator}"',
            f"run.dt={dt!r}", "run.allow_large_dt=true", f"run.steps={steps}", f"run.average_steps={average}",
            f"measure.sample_every={every}", f"run.window_steps={block}", "output.checkpoint_every=0"]


def measured(meta, key):
    s = meta["summary"]
    return s[key], s[key + "_error"]


def sweep(args):
    chute = find_chute(args.chute)
    root = Path(args.root).resolve()
    root.mkdir(parents=True, exist_ok=True)
    prepare = root / "prepare"
    run(chute, prepare, ["run.steps=300000", "run.average_steps=0", "output.checkpoint_every=300000"], args.threads)
    checkpoint = prepare / "checkpoint.bin"
    dts = [float(x) for x in args.dts.split(",")]
    reference_dt = min(dts) / 4
    reference = run(chute, root / f"reference-verlet-{reference_dt:g}",
                    continuation(checkpoint, "velocity-verlet", reference_dt, args.time, args.average), args.threads)
    rows = []
    for short, integrator in INTEGRATORS.items():
        for dt in dts:
            meta = run(chute, root / f"{short}-{dt:g}", continuation(checkpoint, integrator, dt, args.time, args.average),
                       args.threads)
            particles = meta["particles"]
            cost = 1.0 / (meta["summary"]["steps_per_second"] * dt * particles)
            for key, _ in METRICS:
                value, err = measured(meta, key)
                ref, ref_err = measured(reference, key)
                rows.append({"scene": "chute", "law": "3d-hertz", "integrator": short, "dt": dt, "metric": key,
                             "value": value, "reference": ref, "error": abs(value - ref),
                             "statistical_error": math.hypot(err, ref_err), "cost_s_per_time_per_particle": cost})
    return rows, reference_dt


def write_csv(rows, path):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")


def plot(rows, reference_dt, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(METRICS), figsize=(16, 4.6))
    for ax, (key, title) in zip(axes, METRICS):
        for short, (marker, line, colour) in {"verlet": ("o", "-", "tab:red"), "gear3": ("s", "--", "tab:purple")}.items():
            pts = sorted((r for r in rows if r["metric"] == key and r["integrator"] == short), key=lambda r: -r["dt"])
            ax.errorbar([r["cost_s_per_time_per_particle"] for r in pts], [r["value"] - r["reference"] for r in pts],
                        yerr=[r["statistical_error"] for r in pts], marker=marker, linestyle=line, color=colour,
                        capsize=3, label=short + ", dt = " + ", ".join(f"{r['dt']:g}" for r in pts))
        ax.axhline(0.0, color="k", linewidth=0.8)
        ax.set_xscale("log")
        ax.set_title(f"(d) chute: {title}", fontsize=10)
        ax.set_xlabel("cost: s per time unit per particle")
        ax.set_ylabel(f"value - value(Verlet, dt = {reference_dt:g})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Work-precision (d): 3D Hertz chute, 400 spheres at 24 degrees, bulk averages against the small-dt "
                 "reference; error bars: combined block errors")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")


def table(rows):
    print("| integrator | dt | cost | " + " | ".join(f"{title}: diff (block error)" for _, title in METRICS) + " |")
    print("|---|---|---|" + "---|" * len(METRICS))
    for short in INTEGRATORS:
        for dt in sorted({r["dt"] for r in rows}, reverse=True):
            cells = {r["metric"]: r for r in rows if r["integrator"] == short and r["dt"] == dt}
            cost = next(iter(cells.values()))["cost_s_per_time_per_particle"]
            print(f"| {short} | {dt:g} | {cost:.3g} | " + " | ".join(
                f"{cells[k]['value'] - cells[k]['reference']:+.4f} ({cells[k]['statistical_error']:.4f})"
                for k, _ in METRICS) + " |")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", required=True, help="directory for the runs (reused when rerun)")
    parser.add_argument("--chute", default=None, help="the chute binary (default: $CHUTE, build/tools/chute/chute)")
    parser.add_argument("--dts", default="2e-4,1e-4,5e-5,2.5e-5")
    parser.add_argument("--time", type=float, default=110.0, help="simulated time of each continuation")
    parser.add_argument("--average", type=float, default=100.0, help="the last stretch of it that is averaged")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--csv", default=None)
    parser.add_argument("--png", default=None)
    args = parser.parse_args()
    if args.average > args.time:
        parser.error("--average exceeds --time")
    rows, reference_dt = sweep(args)
    if args.csv:
        write_csv(rows, args.csv)
    if args.png:
        plot(rows, reference_dt, args.png)
    table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
