"""Writes liftoff_replay.csv, the detector's view of two committed study runs (study/runs/3d-22 and
3d-26, the paper's 3D cell at 22 and 26 degrees) for test_steady_state's replay: per detector
window (5e5 steps), ten block means of KE/N and of the mass flux from the saved time series (thinned
to every 1000 steps), and the packing fractions next to the base and in the bulk at the block
centres, interpolated linearly in step between the run's base_layer.csv rows (one per checkpoint).

    /usr/bin/python3 tests/chute/data/extract_liftoff_replay.py > tests/chute/data/liftoff_replay.csv
"""
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "tools"))
import chute_analysis as ca  # noqa: E402

WINDOW, BLOCKS = 500000, 10

print("# replay of study/runs/<run> for the steady-state detector (tests/chute/data/extract_liftoff_replay.py)")
print("run,window,step,ke_per_particle,mass_flux,phi_base_layer,phi_bulk")
for run in ("3d-22", "3d-26"):
    series = ca.read_timeseries(REPO / "study" / "runs" / run / "timeseries.csv.xz")
    layer = ca.read_base_layer(REPO / "study" / "runs" / run / "base_layer.csv")
    step = series["step"]
    for w in range(int(step.max()) // WINDOW):
        for b in range(BLOCKS):
            lo = w * WINDOW + b * WINDOW // BLOCKS
            hi = lo + WINDOW // BLOCKS
            use = (step > lo) & (step <= hi)
            centre = 0.5 * (lo + hi)
            base = np.interp(centre, layer["step"], layer["phi_base_layer"])
            bulk = np.interp(centre, layer["step"], layer["phi_bulk"])
            print(f"{run},{w + 1},{hi},{series['kinetic_per_particle'][use].mean():.5g},"
                  f"{series['mass_flux'][use].mean():.5g},{base:.4f},{bulk:.4f}")
