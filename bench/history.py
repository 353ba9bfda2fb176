#!/usr/bin/env python3
"""Measures the key benchmarks of several commits and stores one small JSON per commit.

  history.py COMMIT... [--rounds 3] [--threads 1] [--min-time 0.2] [--out-dir bench/history]

Each commit is built by bench/worktree_build.py (bench_chute only, ccache). Then every round
runs the chute benchmarks (BM_ChuteStep/{hooke,hertz,hooke_flow,hertz_flow}/1: whole steps on
data.chute) of every commit once, the commits' order rotating from round to round, so that the
host's slow spells spread over all commits instead of falling on a few. The stored file,
OUT_DIR/<commit>.json, holds the commit's date and subject, the host kind, the clock, and per
benchmark the median time and throughput (atom-steps/s) of the rounds with their range.
bench/plot_history.py draws them. A commit whose build or run fails is reported and skipped.
Exit status 0 all stored, 2 usage, 3 something failed.
"""

import argparse
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import bench_runs  # noqa: E402
import regress  # noqa: E402
import worktree_build  # noqa: E402

TARGET = "bench_chute"
PATTERN = bench_runs.BENCHMARK_SETS["chute"][TARGET]
RATE_COUNTERS = ("atom_steps_per_s", "items_per_second", "items/s")  # the name changed over the history


def throughput(row, clock):
    """atom-steps per second by `clock`: the binary's rate counter is per real second."""
    rate = next((row[k] for k in RATE_COUNTERS if k in row), None)
    if rate is None:
        return None
    return rate * row["real_time"] / row[f"{clock}_time"]


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("commits", nargs="+")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--clock", choices=["cpu", "real"])
    parser.add_argument("--min-time", type=float, default=0.2)
    parser.add_argument("--jobs", type=int)
    parser.add_argument("--out-dir", default=os.path.join(HERE, "history"))
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.threads < 1:
        parser.error("--rounds and --threads must be at least 1")
    clock = args.clock or bench_runs.default_clock(args.threads)
    failed = []
    builds = {}
    for ref in args.commits:
        try:
            source = worktree_build.resolve_ref(ref)
            build_dir = worktree_build.build(source, (), (TARGET,), args.jobs)
            builds[source.commit] = (source, os.path.join(build_dir, "bench", TARGET))
        except worktree_build.BuildFailure as e:
            print(f"history: {ref}: {e}", file=sys.stderr)
            failed.append(ref)
    commits = list(builds)
    times = {c: {} for c in commits}
    rates = {c: {} for c in commits}
    contexts = {}
    for r in range(args.rounds):
        for c in commits[r % len(commits):] + commits[:r % len(commits)]:
            source, binary = builds[c]
            try:
                got, rows, context = bench_runs.run_binary(binary, PATTERN, args.threads, args.min_time,
                                                           {"source_commit": c, "runner": "bench/history.py"}, clock=clock)
            except bench_runs.RunFailure as e:
                print(f"history: {source.label}: {e}", file=sys.stderr)
                continue
            contexts[c] = context
            for name, ms in got.items():
                times[c].setdefault(regress.short_name(name), []).append(ms)
                rate = throughput(rows[name], clock)
                if rate is not None:
                    rates[c].setdefault(regress.short_name(name), []).append(rate)
        print(f"round {r + 1}/{args.rounds} done (load average {bench_runs.load_average()[0]:.2f})", file=sys.stderr)
    for c in commits:
        if not times[c]:
            failed.append(builds[c][0].label)
            continue
        date, subject = worktree_build.git("show", "-s", "--format=%cI%n%s", c).split("\n", 1)
        ctx = contexts[c]
        data = {"commit": c, "date": date, "subject": subject[:200], "host_kind": bench_runs.host_kind(),
                "threads": args.threads, "clock": clock, "rounds": args.rounds,
                "context": {k: ctx[k] for k in ("compiler", "cxx_flags", "cpu_model", "library_build_type", "date")
                            if k in ctx},
                "benchmarks": {}}
        for name, ts in times[c].items():
            entry = {"time_ms": float(f"{statistics.median(ts):.5g}"), "time_ms_range": [float(f"{min(ts):.5g}"),
                                                                                          float(f"{max(ts):.5g}")]}
            if rates[c].get(name):
                rs = rates[c][name]
                entry["atom_steps_per_s"] = float(f"{statistics.median(rs):.5g}")
                entry["atom_steps_per_s_range"] = [float(f"{min(rs):.5g}"), float(f"{max(rs):.5g}")]
            data["benchmarks"][name] = entry
        regress.write_json_atomically(os.path.join(args.out_dir, f"{c[:10]}.json"), data)
        print(f"stored {c[:10]} {subject[:70]}")
    if failed:
        print(f"history: failed: {' '.join(failed)}", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
