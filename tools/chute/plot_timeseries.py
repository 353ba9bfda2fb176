#!/usr/bin/env python3
"""Draws a chute run's time series (timeseries.csv) as one PNG: kinetic energy per mobile particle,
mass flux per unit width, contacts and the largest overlap against time, each over the run, with
the averaging window shaded when metadata.json names one. The check docs/chute.md asks for before
trusting a deep run's averages: does the energy still drift?

usage: plot_timeseries.py RUN_DIR [-o FILE.png]     (default: RUN_DIR/timeseries.png)
"""
import argparse
import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PANELS = [("kinetic_per_particle", "KE / N  (m g d)"), ("mass_flux", "mass flux  (per unit width)"),
          ("contacts", "contacts"), ("max_overlap", "largest overlap  (d)")]


def read_series(path: Path) -> dict[str, list[float]]:
    with open(path) as f:
        rows = [line for line in f if not line.startswith("#")]
    reader = csv.DictReader(rows)
    columns: dict[str, list[float]] = {name: [] for name in reader.fieldnames or []}
    for row in reader:
        try:
            values = {k: float(v) for k, v in row.items()}
        except (TypeError, ValueError):
            continue  # a row cut short by a crash
        for k, v in values.items():
            columns[k].append(v)
    return columns


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("-o", "--output", type=Path)
    args = parser.parse_args()
    series_file = args.run_dir / "timeseries.csv"
    if not series_file.exists():
        print(f"plot_timeseries: {series_file} does not exist", file=sys.stderr)
        return 1
    s = read_series(series_file)
    if "kinetic_per_particle" not in s:  # a file from before that column
        print(f"plot_timeseries: {series_file} has no kinetic_per_particle column", file=sys.stderr)
        return 1
    if not s["time"]:
        print(f"plot_timeseries: {series_file} has no rows", file=sys.stderr)
        return 1
    window = None
    meta_file = args.run_dir / "metadata.json"
    if meta_file.exists():
        meta = json.loads(meta_file.read_text())
        start = (meta.get("summary") or {}).get("averaged_from_step")
        if start and s["step"]:
            dt = s["time"][-1] / s["step"][-1]
            window = (start * dt, s["time"][-1])
    fig, axes = plt.subplots(len(PANELS), 1, figsize=(8, 9), sharex=True)
    for ax, (name, label) in zip(axes, PANELS):
        ax.plot(s["time"], s[name], lw=0.8)
        ax.set_ylabel(label)
        if window:
            ax.axvspan(*window, color="0.9", zorder=0, label="averaging window")
    axes[0].set_title(str(args.run_dir))
    axes[-1].set_xlabel("time  (t_0 = sqrt(d/g))")
    fig.tight_layout()
    out = args.output or args.run_dir / "timeseries.png"
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
