#!/usr/bin/env python3
"""Triangular order of 2D chute states: psi_6 of the mobile disks in the bulk (the driver's rule,
chute_analysis.BulkRegion: 4 d above the base top to 6 d below the surface), for each LAMMPS data file given (`chute export <run>/checkpoint.bin
--to <dir>` writes one). Prints the bulk area fraction beside it, so order and density can be told
apart.

    /usr/bin/python3 tools/bond_order.py dir1/data.scene dir2/data.scene ...
"""
import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import chute_analysis as ca  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="+", help="LAMMPS data files of 2D states")
    ap.add_argument("--cutoff", type=float, default=1.15, help="neighbour distance, in mobile diameters")
    args = ap.parse_args(argv)
    print("| state | bulk disks | area fraction | mean abs(psi_6) | abs(mean psi_6) | 6 neighbours | abs(psi_6) > 0.8 |")
    print("|---|---|---|---|---|---|---|")
    for path in args.data:
        try:
            d = ca.read_lammps_disks(path)
        except (OSError, ValueError) as e:
            print(f"bond_order: {e}", file=sys.stderr)
            return 1
        mobile = d.kind == 1
        x, z, diameter = d.x[mobile], d.height[mobile], d.diameter[mobile]
        typical = float(np.median(diameter))
        psi, count = ca.hexatic_order(x, z, d.length_x, args.cutoff * typical)
        base_top = float(np.max(d.height[~mobile] + 0.5 * d.diameter[~mobile])) if (~mobile).any() else float(z.min())
        # Surface: the mean height of the top row's worth of disks.
        surface = float(np.sort(z)[-max(1, int(d.length_x / typical)):].mean())
        region = ca.BulkRegion()
        lo, hi = region.bounds(base_top, surface)
        bulk = region.mask(z, base_top, surface)
        if not bulk.any():
            print(f"bond_order: {path}: no bulk (pile too thin)", file=sys.stderr)
            return 1
        # Area fraction of the bulk band: disks whose centres lie in it, over its area.
        area = float(np.sum(math.pi / 4.0 * diameter[bulk] ** 2)) / (d.length_x * (hi - lo))
        a = np.abs(psi[bulk])
        print(f"| {Path(path).parent.name} | {int(bulk.sum())} | {area:.3f} | {a.mean():.3f} | "
              f"{abs(psi[bulk].mean()):.3f} | {(count[bulk] == 6).mean():.2f} | {(a > 0.8).mean():.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
