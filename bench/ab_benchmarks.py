#!/usr/bin/env python3
"""A/B run of two builds' benchmarks on a shared, noisy machine, then the regression check.

  ab_benchmarks.py BASE_BINARY NEW_BINARY OUT_PREFIX [--rounds 9] [--threshold 0.05]
                   [--alpha 0.05] [-- Google Benchmark flags]

Two JSON files written at different times differ by the host's load as much as by the code: on
the project's VM, runs of one binary minutes apart have differed by 20 %. So each round here runs
both binaries once, one repetition each, alternating which goes first (A B, B A, ...), and a slow
spell of the host falls on both. The rounds are merged into OUT_PREFIX-base.json and
OUT_PREFIX-new.json as Google Benchmark writes repetitions (every repetition, then its median
aggregate), and bench/compare_benchmarks.sh compares them: a benchmark is flagged when its median
time grew by more than the threshold and the U test of compare.py finds the two samples different
(p < alpha). OMP_NUM_THREADS and the other environment pass through to both binaries.

Exit status: that of compare_benchmarks.sh (0: nothing slower, 1: something slower), 2 usage,
3 a benchmark binary failed.
"""

import argparse
import copy
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


class Failure(Exception):
    pass


def run_once(binary, flags, out_path):
    """One repetition of every selected benchmark of `binary`; returns its JSON."""
    cmd = [binary, "--benchmark_repetitions=1", f"--benchmark_out={out_path}", "--benchmark_out_format=json", *flags]
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if proc.returncode != 0:
        tail = "\n".join(proc.stdout.splitlines()[-10:])
        raise Failure(f"{' '.join(cmd)} exited with status {proc.returncode}:\n{tail}")
    with open(out_path) as f:
        return json.load(f)


def iterations(run):
    """The repetition rows of a run (not its aggregates)."""
    return [row for row in run["benchmarks"] if row.get("run_type", "iteration") == "iteration"]


def merge_rounds(rounds):
    """Merges single-repetition runs into one run of len(rounds) repetitions, with medians.

    Each benchmark's rows become repetitions 0..R-1 (in round order), followed by a median
    aggregate of real time, CPU time and every numeric counter, named and typed as Google
    Benchmark names its own aggregates, so compare.py pairs the medians and U-tests the rows.
    """
    if not rounds:
        raise Failure("no rounds to merge")
    names = [row["name"] for row in iterations(rounds[0])]
    merged = {"context": rounds[0]["context"], "benchmarks": []}
    for name in names:
        rows = []
        for k, run in enumerate(rounds):
            found = [r for r in iterations(run) if r["name"] == name]
            if len(found) != 1:
                raise Failure(f"round {k} has {len(found)} results for {name}, expected 1")
            row = copy.deepcopy(found[0])
            row["repetitions"] = len(rounds)
            row["repetition_index"] = k
            rows.append(row)
        median = copy.deepcopy(rows[0])
        median["name"] = f"{name}_median"
        median["run_type"] = "aggregate"
        median["aggregate_name"] = "median"
        median.pop("repetition_index", None)
        for key, value in rows[0].items():
            if isinstance(value, (int, float)) and not isinstance(value, bool) and key not in (
                    "repetitions", "repetition_index", "threads", "family_index", "per_family_instance_index"):
                median[key] = statistics.median(r[key] for r in rows)
        merged["benchmarks"].extend(rows)
        merged["benchmarks"].append(median)
    return merged


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="the baseline's benchmark binary")
    parser.add_argument("new", help="the contender's benchmark binary")
    parser.add_argument("out_prefix", help="writes OUT_PREFIX-base.json and OUT_PREFIX-new.json")
    parser.add_argument("--rounds", type=int, default=9, help="runs of each binary (default 9)")
    parser.add_argument("--threshold", type=float, default=0.05, help="median slowdown that counts (default 0.05)")
    parser.add_argument("--alpha", type=float, default=0.05, help="U test significance (default 0.05)")
    # Everything after "--" goes to both binaries.
    split = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:split])
    flags = argv[split + 1:]
    binaries = {"base": args.base, "new": args.new}
    if args.rounds < 2:
        parser.error("--rounds must be at least 2 (the U test needs two samples a side)")
    for binary in binaries.values():
        if not os.access(binary, os.X_OK):
            parser.error(f"{binary}: not an executable benchmark binary")
    out_dir = os.path.dirname(os.path.abspath(args.out_prefix))
    os.makedirs(out_dir, exist_ok=True)
    runs = {"base": [], "new": []}
    try:
        with tempfile.TemporaryDirectory() as scratch:
            for k in range(args.rounds):
                order = ("base", "new") if k % 2 == 0 else ("new", "base")
                for side in order:
                    runs[side].append(run_once(binaries[side], flags, os.path.join(scratch, f"{side}-{k}.json")))
                print(f"round {k + 1}/{args.rounds} done", file=sys.stderr)
        paths = {}
        for side, rounds in runs.items():
            merged = merge_rounds(rounds)
            paths[side] = f"{args.out_prefix}-{side}.json"
            # Written whole to a temporary file first, so an interrupted run leaves no partial JSON.
            with tempfile.NamedTemporaryFile("w", dir=out_dir, delete=False, suffix=".json") as f:
                json.dump(merged, f, indent=1)
            os.replace(f.name, paths[side])
    except Failure as e:
        print(f"ab_benchmarks: {e}", file=sys.stderr)
        return 3
    compare = os.path.join(HERE, "compare_benchmarks.sh")
    return subprocess.run(["bash", compare, paths["base"], paths["new"], str(args.threshold), str(args.alpha)]).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
