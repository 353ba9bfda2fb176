#!/usr/bin/env python3
"""Tests of the regression tooling: bench/ab_benchmarks.py and bench/compare_benchmarks.sh.

The benchmark binaries are stand-ins (small Python scripts that write Google Benchmark JSON with
chosen times), so the check is of the tooling's decisions: a real slowdown is flagged, noise with
a higher median is not, single runs keep the plain threshold, and the merge gives the median of
the rounds. Run: python3 tests/bench/test_ab_benchmarks.py (CTest: bench_tools_py).
"""

import json
import os
import stat
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "bench"))
import ab_benchmarks  # noqa: E402

COMPARE = os.path.join(REPO, "bench", "compare_benchmarks.sh")
AB = os.path.join(REPO, "bench", "ab_benchmarks.py")
failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def row(name, time, repetitions=1, index=0):
    return {"name": name, "run_name": name, "run_type": "iteration", "repetitions": repetitions,
            "repetition_index": index, "threads": 1, "iterations": 10, "real_time": time, "cpu_time": time,
            "time_unit": "ms", "items_per_second": 1e3 / time}


def bench_file(path, times_by_name):
    """A benchmark JSON with every time as a repetition, plus the median aggregate when repeated."""
    benchmarks = []
    for name, times in times_by_name.items():
        benchmarks += [row(name, t, len(times), k) for k, t in enumerate(times)]
        if len(times) > 1:
            median = row(name, sorted(times)[len(times) // 2], len(times))
            median.update(name=f"{name}_median", run_type="aggregate", aggregate_name="median")
            del median["repetition_index"]
            benchmarks.append(median)
    with open(path, "w") as f:
        json.dump({"context": {"date": "test", "num_cpus": 2}, "benchmarks": benchmarks}, f)


def compare(tmp, base, new):
    bench_file(os.path.join(tmp, "base.json"), base)
    bench_file(os.path.join(tmp, "new.json"), new)
    proc = subprocess.run(["bash", COMPARE, os.path.join(tmp, "base.json"), os.path.join(tmp, "new.json")],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return proc.returncode, proc.stdout


def fake_binary(tmp, name, times):
    """An executable that writes one repetition per call, taking its times in turn."""
    counter = os.path.join(tmp, f"{name}.count")
    path = os.path.join(tmp, name)
    with open(path, "w") as f:
        f.write(f"""#!/usr/bin/env python3
import json, sys
times = {times!r}
try:
    k = int(open({counter!r}).read())
except FileNotFoundError:
    k = 0
open({counter!r}, "w").write(str(k + 1))
out = [a.split("=", 1)[1] for a in sys.argv if a.startswith("--benchmark_out=")][0]
row = {row("BM_Step/32000", 1.0)!r}
row["real_time"] = row["cpu_time"] = times[k % len(times)]
json.dump({{"context": {{"date": "test"}}, "benchmarks": [row]}}, open(out, "w"))
""")
    os.chmod(path, os.stat(path).st_mode | stat.S_IEXEC)
    return path


def main():
    steady = [10.0, 10.1, 9.9, 10.0, 10.05, 9.95, 10.0, 10.1, 9.9]
    with tempfile.TemporaryDirectory() as tmp:
        # A 30 % slowdown in every repetition: flagged, with its U test.
        code, out = compare(tmp, {"BM_A": steady}, {"BM_A": [1.3 * t for t in steady]})
        check(code == 1 and "SLOWER by 30.0%: BM_A_median" in out, "a clear slowdown is flagged")
        # The same sample apart from three slow outliers: the median moves by 1 %, nothing flagged.
        code, out = compare(tmp, {"BM_A": steady}, {"BM_A": steady[:6] + [14.0, 15.0, 16.0]})
        check(code == 0, "outliers that leave the median alone are not flagged")
        # Two samples that interleave (the new one a little slower in the middle): median +6 %,
        # but the U test cannot tell them apart, so it is reported as noise.
        wide = [8.0, 12.0, 9.0, 11.0, 10.0, 13.0, 7.0, 10.5, 9.5]
        code, out = compare(tmp, {"BM_A": wide}, {"BM_A": [8.1, 12.1, 9.1, 11.1, 10.6, 13.1, 7.1, 10.7, 9.6]})
        check(code == 0 and "not beyond the noise" in out, "a higher median within the noise is reported, not flagged")
        # Single runs (no repetitions, no U test): the plain threshold.
        code, out = compare(tmp, {"BM_A": [10.0]}, {"BM_A": [11.0]})
        check(code == 1 and "SLOWER by 10.0%: BM_A" in out, "single runs are judged on the threshold alone")
        code, out = compare(tmp, {"BM_A": [10.0]}, {"BM_A": [10.4]})
        check(code == 0, "single runs within the threshold pass")

        # The merge: rounds become repetitions, followed by their median.
        rounds = [{"context": {}, "benchmarks": [row("BM_B", t)]} for t in (12.0, 10.0, 30.0, 11.0, 10.5)]
        merged = ab_benchmarks.merge_rounds(rounds)["benchmarks"]
        check([r["repetition_index"] for r in merged[:5]] == [0, 1, 2, 3, 4], "rounds become repetitions 0..4")
        check(merged[5]["name"] == "BM_B_median" and merged[5]["real_time"] == 11.0 and
              merged[5]["items_per_second"] == 1e3 / 11.0, "the median aggregate of time and counters")
        try:
            ab_benchmarks.merge_rounds([rounds[0], {"context": {}, "benchmarks": []}])
            check(False, "a round missing a benchmark is refused")
        except ab_benchmarks.Failure as e:
            check("round 1 has 0 results for BM_B" in str(e), "a round missing a benchmark is refused")

        # End to end with stand-in binaries: the new one is 20 % slower with jitter.
        base = fake_binary(tmp, "base_bench", [10.0, 10.2, 9.8, 10.1, 9.9])
        new = fake_binary(tmp, "new_bench", [12.0, 12.3, 11.8, 12.1, 11.9])
        prefix = os.path.join(tmp, "out", "ab")
        proc = subprocess.run([sys.executable, AB, base, new, prefix, "--rounds", "5", "--", "--benchmark_filter=x"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        check(proc.returncode == 1 and "SLOWER by 20.0%: BM_Step/32000_median" in proc.stdout,
              "ab_benchmarks flags the slower stand-in")
        with open(prefix + "-new.json") as f:
            check(len(json.load(f)["benchmarks"]) == 6, "ab_benchmarks writes five repetitions and the median")
        proc = subprocess.run([sys.executable, AB, base, base, prefix, "--rounds", "4"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        check(proc.returncode == 0, "a binary against itself is not flagged")
        proc = subprocess.run([sys.executable, AB, base, os.path.join(tmp, "missing"), prefix],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        check(proc.returncode == 2 and "not an executable" in proc.stdout, "a missing binary is a usage error")
        proc = subprocess.run([sys.executable, AB, base, new, prefix, "--rounds", "1"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        check(proc.returncode == 2, "one round is refused (no U test)")
    print(f"{len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
