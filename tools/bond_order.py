#!/usr/bin/env python3
"""Triangular order of 2D chute states: psi_6 of the mobile disks in the bulk (the driver's rule,
chute_analysis.BulkRegion: 4 d above the base top to 6 d below the surface), for each LAMMPS data file given (`chute export <run>/checkpoint.bin
--to <dir>` writes one). Prints the bulk area fraction beside it, so order and density can be told
apart.

    /usr/bin/python3 tools/bond_order.py dir1/data.scene dir2/data.scene ...
"""
import argparse
import sys
from pathlib import Path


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
        order = ca.bulk_order(d.x, d.height, d.diameter, d.kind != 1, d.length_x, args.cutoff)
        if order is None:
            print(f"bond_order: {path}: no bulk (pile too thin)", file=sys.stderr)
            return 1
        print(f"| {Path(path).parent.name} | {order.disks} | {order.area_fraction:.3f} | {order.local:.3f} | "
              f"{order.global_:.3f} | {order.six:.2f} | {order.high:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
