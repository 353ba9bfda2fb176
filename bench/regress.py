#!/usr/bin/env python3
"""Performance regression check of two builds, or of the work tree against the stored baseline.

  regress.sh BASE [HEAD]          build both (HEAD: the work tree, uncommitted changes included),
                                  run them interleaved, print the table; exit 1 if slower
  regress.sh --baseline           the work tree against bench/baselines/<host kind>-t<threads>.json
  regress.sh --refresh-baseline [REF]   rewrite that baseline from REF (default: the work tree)

Both builds come from bench/worktree_build.py (a git worktree each under build-bench/, only the
benchmark targets, ccache when installed). Each round runs every selected benchmark of each
build once, one repetition, the order alternating (A B, B A, A B, ...) so that a slow spell of the
shared host falls on both; bench/verdict.py turns the rounds into a speedup, an interval and a
noise threshold measured from the same rounds, and a verdict per benchmark.

Exit status: 0 nothing slower beyond noise, 1 something slower, 2 usage, 3 a build or run failed.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import bench_runs  # noqa: E402
import verdict  # noqa: E402
import worktree_build  # noqa: E402

BASELINE_DIR = os.path.join(HERE, "baselines")


def log(message):
    print(message, file=sys.stderr, flush=True)


def baseline_path(threads):
    return os.path.join(BASELINE_DIR, f"{bench_runs.host_kind()}-t{threads}.json")


def format_time(ms):
    """Per-row unit so that sub-millisecond stages keep their digits."""
    if ms < 1.0:
        return f"{ms * 1e3:.4g} us"
    return f"{ms:.4g} ms"


def short_name(name):
    return name[:-len("/real_time")] if name.endswith("/real_time") else name


def run_context(source, args):
    """Context added to every result JSON of `source`'s binaries (they add the build's own)."""
    return {"ref": source.label.replace(",", " ").replace("=", " "), "source_commit": source.head,
            "uncommitted_changes": "true" if source.dirty else "false", "runner": "bench/regress.py",
            "rounds": str(args.rounds), "compared_clock": args.clock}


def build_side(source, cmake_args, targets, args):
    build_dir = worktree_build.build(source, tuple(cmake_args), targets, args.jobs)
    return {t: os.path.join(build_dir, "bench", t) for t in targets if t.startswith("bench_")}, build_dir


def run_rounds(sides, benchmark_set, args):
    """sides: {side name: (binaries {target: path}, context)}; returns {side: {benchmark: [ms per round]}},
    the contexts each binary wrote, and the order of each round (True: the first side ran first)."""
    names = list(sides)
    times = {side: {} for side in names}
    contexts = {side: {} for side in names}
    order_first = []
    for r in range(args.rounds):
        order = names if r % 2 == 0 else names[::-1]
        order_first.append(order[0] == names[0])
        for side in order:
            binaries, context = sides[side]
            for target, pattern in benchmark_set.items():
                got, _rows, written = bench_runs.run_binary(binaries[target], pattern, args.threads, args.min_time,
                                                            context, clock=args.clock)
                contexts[side][target] = written
                for name, ms in got.items():
                    times[side].setdefault(name, []).append(ms)
        load = bench_runs.load_average()
        log(f"round {r + 1}/{args.rounds} done (load average {load[0]:.2f})")
    return times, contexts, order_first


def compare(base_times, head_times, paired, args):
    common = [n for n in base_times if n in head_times]
    rows = []
    for name in common:
        a, b = base_times[name], head_times[name]
        if paired:
            c = verdict.paired(a, b, level=args.level, family=len(common))
        else:
            c = verdict.unpaired(a, b, level=args.level, family=len(common))
        rows.append((name, c))
    missing = sorted(set(base_times) ^ set(head_times))
    return rows, missing


def print_table(rows, missing, base_label, head_label, args):
    level = args.level
    print(f"\nbase: {base_label}\nhead: {head_label}")
    print(f"times: median {args.clock} time per iteration over {args.rounds} rounds, {args.threads} thread(s)")
    print(f"speedup = base time / head time (> 1: head faster); interval: {100 * level:.0f} % bootstrap over the rounds;"
          f"\nnoise: the largest speed change that back-to-back runs of one build show as often as 1 - {level:g}"
          f" / {len(rows)} benchmarks")
    width = max([len("benchmark")] + [len(short_name(n)) for n, _ in rows])
    header = f"{'benchmark':{width}s} {'base':>10s} {'head':>10s} {'speedup':>8s} {'interval':>15s} {'noise':>7s}  verdict"
    print(header)
    print("-" * len(header))
    for name, c in rows:
        interval = f"{c.interval[0]:.3f}-{c.interval[1]:.3f}"
        print(f"{short_name(name):{width}s} {format_time(c.base_ms):>10s} {format_time(c.head_ms):>10s} "
              f"{c.speedup:8.3f} {interval:>15s} {100 * c.noise:6.1f}%  {c.verdict}")
    for name in missing:
        print(f"{short_name(name):{width}s} (only in one build: not compared)")
    slower = [n for n, c in rows if c.verdict == verdict.SLOWER]
    faster = [n for n, c in rows if c.verdict == verdict.FASTER]
    print(f"\n{len(faster)} faster, {len(slower)} slower beyond noise, {len(rows) - len(faster) - len(slower)} within noise")
    return slower


def write_json_atomically(path, data):
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=directory, delete=False, suffix=".json") as f:
        json.dump(data, f, indent=1, sort_keys=True)
        f.write("\n")
    os.chmod(f.name, 0o644)
    os.replace(f.name, path)


def lammps_ratios(build_dir, args):
    """Runs bench/side_by_side.py on a build's dem_lammps_run; returns {law: ours/LAMMPS}."""
    with tempfile.TemporaryDirectory() as scratch:
        out = os.path.join(scratch, "side_by_side.json")
        # side_by_side's own 2 MPI processes against 2 threads, not --threads
        cmd = [sys.executable, os.path.join(HERE, "side_by_side.py"), "--dem",
               os.path.join(build_dir, "tools", "dem_lammps_run"), "--data", bench_runs.chute_data_path(),
               "--steps", str(args.lammps_steps), "--repeat", "3", "--json", out]
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if proc.returncode != 0:
            raise bench_runs.RunFailure(f"side_by_side.py exited with {proc.returncode}:\n{proc.stdout[-2000:]}")
        with open(out) as f:
            result = json.load(f)
    return result


def print_lammps(results):
    print("\nside by side with LAMMPS on data.chute (bench/side_by_side.py; ours/LAMMPS atom-steps/s)")
    for side, result in results.items():
        config = result["configuration"]
        ratios = ", ".join(f"{case} {r['ratio']:.2f}" for case, r in result["cases"].items())
        print(f"  {side}: {ratios}   [LAMMPS: {config['lammps']}; ours: {config['ours']}]")


# Two threads' times follow where the host puts the vCPUs as much as the code (bench/README.md).
MANY_THREADS_NOTE = ("note: times on more than one thread follow where the host placed the vCPUs, which can change "
                     "between two runs of one build; two builds measured in the same rounds (regress.sh BASE HEAD) "
                     "take that out, a stored baseline does not")


def refresh_baseline(args):
    if args.threads > 1:
        log("regress: no baseline is stored for more than one thread: " + MANY_THREADS_NOTE.removeprefix("note: "))
        return 2
    source = worktree_build.resolve_ref(args.base) if args.base else worktree_build.snapshot_work_tree()
    if source.dirty:
        log("warning: the baseline is taken from a work tree with uncommitted changes")
    binaries, _ = build_side(source, args.head_cmake_arg, tuple(args.benchmark_set), args)
    times, contexts, _ = run_rounds({"baseline": (binaries, run_context(source, args))}, args.benchmark_set, args)
    context = contexts["baseline"][next(iter(args.benchmark_set))]
    keep = ("git_commit", "git_dirty", "source_commit", "uncommitted_changes", "compiler", "cxx_flags", "omp_threads",
            "cpu_model", "cpu_avx512f", "num_cpus", "mhz_per_cpu", "caches", "library_version", "date")
    data = {"host_kind": bench_runs.host_kind(), "threads": args.threads, "clock": args.clock, "set": args.set,
            "min_time": args.min_time,
            "rounds": args.rounds, "load_average_after": list(bench_runs.load_average()),
            "context": {k: v for k, v in context.items() if k in keep},
            "times_ms": {short_name(n): [float(f"{t:.5g}") for t in ts] for n, ts in times["baseline"].items()}}
    path = baseline_path(args.threads)
    write_json_atomically(path, data)
    print(f"wrote {path} ({len(times['baseline'])} benchmarks, {args.rounds} rounds, {source.describe()})")
    return 0


def against_baseline(args):
    path = baseline_path(args.threads)
    if not os.path.isfile(path):
        log(f"regress: no baseline for this host kind and thread count ({path}); "
            + (f"make one with bench/regress.sh --refresh-baseline --threads {args.threads}" if args.threads == 1 else
               "with more than one thread compare two builds in the same rounds: bench/regress.sh BASE [HEAD]"))
        return 2
    with open(path) as f:
        stored = json.load(f)
    if stored.get("clock", args.clock) != args.clock:
        log(f"note: the baseline holds {stored['clock']} times, so {stored['clock']} times are compared")
        args.clock = stored["clock"]
    source = worktree_build.snapshot_work_tree()
    binaries, build_dir = build_side(source, args.head_cmake_arg, tuple(args.benchmark_set), args)
    times, contexts, _ = run_rounds({"head": (binaries, run_context(source, args))}, args.benchmark_set, args)
    base_times = {n + "/real_time": ts for n, ts in stored["times_ms"].items()}
    if stored["set"] != args.set:
        log(f"note: the baseline holds the {stored['set']!r} set; only the benchmarks in both are compared")
    if stored["set"] != args.set:  # a subset on purpose: the baseline's other rows are not missing
        base_times = {n: ts for n, ts in base_times.items() if n in times["head"]}
    rows, missing = compare(base_times, times["head"], paired=False, args=args)
    ctx = stored["context"]
    base_label = (f"stored baseline {os.path.relpath(path)} (commit {ctx.get('source_commit', ctx.get('git_commit', '?'))[:10]}, "
                  f"{stored['rounds']} rounds, measured {ctx.get('date', '?')})")
    print("note: a stored baseline was measured at another time; a change in the host's load since is not taken out")
    if args.threads > 1:
        print(MANY_THREADS_NOTE)
    slower = print_table(rows, missing, base_label, source.describe(), args)
    finish(args, {"mode": "baseline", "baseline": path, "head": source.describe(), "head_context": contexts["head"],
                  "head_times_ms": times["head"], "rows": table_json(rows)})
    return 1 if slower else 0


def table_json(rows):
    return {short_name(n): {"base_ms": c.base_ms, "head_ms": c.head_ms, "speedup": c.speedup,
                            "interval": list(c.interval), "noise": c.noise, "verdict": c.verdict} for n, c in rows}


def finish(args, data):
    if args.out:
        data["load_average_after"] = list(bench_runs.load_average())
        write_json_atomically(args.out, data)
        log(f"wrote {args.out}")


def two_builds(args):
    base = worktree_build.resolve_ref(args.base)
    head = worktree_build.resolve_ref(args.head) if args.head else worktree_build.snapshot_work_tree()
    targets = tuple(args.benchmark_set) + (("dem_lammps_run",) if args.lammps else ())
    base_bins, base_dir = build_side(base, args.base_cmake_arg, targets, args)
    head_bins, head_dir = build_side(head, args.head_cmake_arg, targets, args)
    log(f"load average before the rounds: {' '.join(f'{x:.2f}' for x in bench_runs.load_average())}")
    times, contexts, order = run_rounds({"base": (base_bins, run_context(base, args)),
                                         "head": (head_bins, run_context(head, args))}, args.benchmark_set, args)
    rows = []
    common = [n for n in times["base"] if n in times["head"]]
    for name in common:
        rows.append((name, verdict.paired(times["base"][name], times["head"][name], level=args.level,
                                          family=len(common), base_first=order)))
    missing = sorted(set(times["base"]) ^ set(times["head"]))
    slower = print_table(rows, missing, base.describe() + cmake_note(args.base_cmake_arg),
                         head.describe() + cmake_note(args.head_cmake_arg), args)
    print(f"{args.rounds} rounds, {args.threads} thread(s), load average after: "
          f"{' '.join(f'{x:.2f}' for x in bench_runs.load_average())}")
    lammps = {}
    if args.lammps:
        lammps = {"base": lammps_ratios(base_dir, args), "head": lammps_ratios(head_dir, args)}
        print_lammps(lammps)
    finish(args, {"mode": "two builds", "base": base.describe(), "head": head.describe(), "contexts": contexts,
                  "times_ms": times, "base_first": order, "rows": table_json(rows), "lammps": lammps})
    return 1 if slower else 0


def cmake_note(cmake_args):
    return f" [{' '.join(cmake_args)}]" if cmake_args else ""


def main(argv):
    parser = argparse.ArgumentParser(prog="bench/regress.sh", formatter_class=argparse.RawDescriptionHelpFormatter,
                                     description=__doc__)
    parser.add_argument("base", nargs="?", help="the base ref (with --refresh-baseline: the ref to measure)")
    parser.add_argument("head", nargs="?", help="the head ref (default: the work tree)")
    parser.add_argument("--baseline", action="store_true", help="compare the work tree against the stored baseline")
    parser.add_argument("--refresh-baseline", action="store_true", help="rewrite the stored baseline of this host kind")
    parser.add_argument("--set", choices=sorted(bench_runs.BENCHMARK_SETS), default="default",
                        help="default: data.chute and the stages at 32k particles (minutes); chute, stages: "
                             "either half of it; full: every size (an hour and more); smoke: one iteration of the "
                             "smallest cases")
    parser.add_argument("--rounds", type=int, default=10, help="interleaved rounds, at least 4 (default 10)")
    parser.add_argument("--threads", type=int, default=1, help="OMP_NUM_THREADS of the benchmarks (default 1)")
    parser.add_argument("--min-time", type=float, default=0.2,
                        help="Google Benchmark's --benchmark_min_time in seconds per benchmark and run (default 0.2)")
    parser.add_argument("--clock", choices=["cpu", "real"],
                        help="the time compared (default: cpu on 1 thread, where other processes' time is not "
                             "counted; real on more threads)")
    parser.add_argument("--level", type=float, default=0.95,
                        help="confidence of the intervals, between 0.5 and 1 (default 0.95)")
    parser.add_argument("--lammps", action="store_true",
                        help="also run bench/side_by_side.py on both builds (two builds only; data.chute from "
                             "DEM_CHUTE_DATA, else shared/reference/lammps-chute/ beside the repository)")
    parser.add_argument("--lammps-steps", type=int, default=1000, help="steps of each --lammps run (default 1000)")
    parser.add_argument("--base-cmake-arg", action="append", default=[], help="extra CMake argument of the base build")
    parser.add_argument("--head-cmake-arg", action="append", default=[],
                        help="extra CMake argument of the head build (e.g. -DDEM_BENCH_SLOWDOWN=10, test only)")
    parser.add_argument("--jobs", type=int, help="build jobs (default: the CPU count)")
    parser.add_argument("--out", help="also write the rounds and the table as JSON here")
    args = parser.parse_args(argv)
    if args.baseline and args.refresh_baseline:
        parser.error("--baseline and --refresh-baseline exclude each other")
    if args.baseline and (args.base or args.head):
        parser.error("--baseline compares the work tree: give no refs")
    if args.refresh_baseline and args.head:
        parser.error("--refresh-baseline takes at most one ref")
    if not (args.baseline or args.refresh_baseline or args.base):
        parser.error("give BASE [HEAD], --baseline or --refresh-baseline")
    if args.rounds < 4:
        parser.error("--rounds must be at least 4 (the noise is measured from back-to-back runs)")
    if args.threads < 1 or not args.min_time >= 0.0 or not 0.5 < args.level < 1.0:
        parser.error("--threads >= 1, --min-time >= 0 and 0.5 < --level < 1")
    if args.lammps and (args.baseline or args.refresh_baseline):
        parser.error("--lammps needs two builds")
    if args.lammps_steps < 1:
        parser.error("--lammps-steps must be at least 1")
    for ref in (args.base, args.head):
        if ref:
            try:
                worktree_build.resolve_ref(ref)
            except worktree_build.BuildFailure as e:
                parser.error(str(e))
    args.benchmark_set = bench_runs.BENCHMARK_SETS[args.set]
    args.clock = args.clock or bench_runs.default_clock(args.threads)
    if (args.lammps or "bench_chute" in args.benchmark_set) and not os.path.isfile(bench_runs.chute_data_path()):
        parser.error(f"data.chute not found at {bench_runs.chute_data_path()} (set DEM_CHUTE_DATA)")
    try:
        if args.refresh_baseline:
            return refresh_baseline(args)
        if args.baseline:
            return against_baseline(args)
        return two_builds(args)
    except (worktree_build.BuildFailure, bench_runs.RunFailure, ValueError) as e:
        log(f"regress: {e}")
        return 3


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
