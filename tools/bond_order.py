#!/usr/bin/env python3
"""Triangular order of 2D chute states: psi_6 of the mobile disks in the bulk (the summary's band,
chute_analysis.BulkRegion: 4 d above the base top to 6 d below the surface), for each state given:
a checkpoint (a run's checkpoint.bin, or the study's saved checkpoint.bin.xz) or a LAMMPS data
file (`chute export <run>/checkpoint.bin --to <dir>` writes one). Prints the bulk area fraction
beside it, so order and density can be told apart. Exit status 1 if any state could not be read.

    /usr/bin/python3 tools/bond_order.py runs/study/2d-22/checkpoint.bin study/runs/*/checkpoint.bin.xz ...
"""
import argparse
import math
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
import chute_analysis as ca  # noqa: E402


def state_order(path: Path, cutoff: float) -> ca.BulkOrder | None:
    """The bulk order of one state, a checkpoint (by its magic, or .xz) or a data file."""
    with path.open("rb") as f:
        checkpoint = path.suffix == ".xz" or f.read(8) == b"DEM-CKPT"
    if checkpoint:
        return ca.checkpoint_order(ca.read_checkpoint(path), cutoff)
    d = ca.read_lammps_disks(path)
    return ca.bulk_order(d.x, d.height, d.diameter, d.kind != 1, d.length_x, cutoff)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("states", nargs="+", help="checkpoints (.bin, .bin.xz) or LAMMPS data files of 2D states")
    ap.add_argument("--cutoff", type=float, default=1.15, help="neighbour distance, in mobile diameters (> 0)")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.cutoff) and args.cutoff > 0.0):
        ap.error(f"--cutoff must be a positive distance, not {args.cutoff}")
    print("| state | bulk disks | area fraction | mean abs(psi_6) | abs(mean psi_6) | 6 neighbours | abs(psi_6) > 0.8 |")
    print("|---|---|---|---|---|---|---|")
    failed = 0
    for name in args.states:
        path = Path(name)
        try:
            order = state_order(path, args.cutoff)
        except (OSError, ValueError, KeyError) as e:
            print(f"bond_order: {path}: {e}" if str(path) not in str(e) else f"bond_order: {e}", file=sys.stderr)
            failed += 1
            continue
        if order is None:
            print(f"bond_order: {path}: no bulk (pile too thin)", file=sys.stderr)
            failed += 1
            continue
        print(f"| {path.parent.name} | {order.disks} | {order.area_fraction:.3f} | {order.local:.3f} | "
              f"{order.global_:.3f} | {order.six:.2f} | {order.high:.2f} |")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
