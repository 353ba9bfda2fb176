#!/usr/bin/env python3
"""Tests of the regression verdict (bench/verdict.py) and of bench/regress.py's rounds and table.

The timings are stand-ins with a known truth: a host load that drifts from run to run and falls
on both builds alike, per-run jitter, and a chosen true ratio between the builds. A known slowdown
must be flagged and a null pair (the same code on both sides) must not; the noise threshold must
come from the rounds (wider for noisier rounds), so the same true change is flagged on quiet
rounds and left as noise on noisy ones. End to end, stand-in benchmark binaries (scripts that
write Google Benchmark JSON) go through regress.py's interleaved rounds, table and exit decision.
Run: python3 tests/bench/test_ab_benchmarks.py (CTest: bench_tools_py).
"""

import io
import math
import os
import random
import stat
import sys
import tempfile
from contextlib import redirect_stdout

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "bench"))
import regress  # noqa: E402
import verdict  # noqa: E402

failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def rounds(true_ratio, jitter, drift, n=10, seed=0):
    """Interleaved rounds as regress.py runs them (A B, B A, ...): a load factor that drifts from
    run slot to run slot (AR(1), shared by whichever build runs then), times per-run jitter."""
    rng = random.Random(seed)
    load, base, head = 0.0, [], []
    for r in range(n):
        slots = []
        for _ in range(2):
            load = 0.7 * load + rng.gauss(0.0, drift)
            slots.append(math.exp(load))
        t_base = 10.0 * rng.lognormvariate(0.0, jitter)
        t_head = 10.0 * true_ratio * rng.lognormvariate(0.0, jitter)
        first, second = slots
        if r % 2 == 0:
            base.append(t_base * first), head.append(t_head * second)
        else:
            head.append(t_head * first), base.append(t_base * second)
    return base, head


def verdicts(true_ratio, jitter, drift, trials, family=1, seed=0, compare=verdict.paired):
    out = []
    for k in range(trials):
        base, head = rounds(true_ratio, jitter, drift, seed=seed + k)
        out.append(compare(base, head, family=family, resamples=1000, seed=k).verdict)
    return out


def test_paired():
    # One known case by hand: head 20 % slower every round, 1 % jitter.
    base = [10.0, 10.1, 9.9, 10.05, 9.95, 10.0, 10.1, 9.9]
    head = [12.0 * t / 10.0 * f for t, f in zip(base, [1.01, 0.99, 1.0, 1.01, 0.99, 1.0, 1.005, 0.995])]
    c = verdict.paired(base, head)
    check(c.verdict == verdict.SLOWER and abs(c.speedup - 1 / 1.2) < 0.01, "a 20 % slowdown is flagged, speedup 0.83")
    check(c.interval[0] <= c.speedup <= c.interval[1] and c.interval[1] < 1.0, "its interval holds it and excludes 1")
    c = verdict.paired(head, base)
    check(c.verdict == verdict.FASTER, "the same pair the other way round is faster")

    # Null pairs: the same code on both sides under a drifting load, 13 benchmarks judged together.
    null = verdicts(1.0, 0.02, 0.05, trials=40, family=13)
    check(null.count(verdict.NOISE) == 40, f"null pairs are within noise ({null.count(verdict.NOISE)}/40)")
    # A known 15 % slowdown under the same conditions is flagged (nearly) every time.
    slow = verdicts(1.15, 0.02, 0.05, trials=40, family=13)
    check(slow.count(verdict.SLOWER) >= 36, f"a 15 % slowdown is flagged ({slow.count(verdict.SLOWER)}/40)")
    check(verdict.FASTER not in slow, "a slowdown is never called faster")
    fast = verdicts(0.87, 0.02, 0.05, trials=40, family=13)
    check(fast.count(verdict.FASTER) >= 36, f"a 13 % speed-up is reported faster ({fast.count(verdict.FASTER)}/40)")

    # The threshold is measured: quiet rounds give a small one, noisy rounds a large one, and the
    # same true 6 % change is flagged on the first and left as noise on the second.
    quiet = [verdict.paired(*rounds(1.06, 0.003, 0.003, seed=k), resamples=1000) for k in range(20)]
    noisy = [verdict.paired(*rounds(1.06, 0.15, 0.1, seed=k), resamples=1000) for k in range(20)]
    q_noise = sorted(c.noise for c in quiet)[10]
    n_noise = sorted(c.noise for c in noisy)[10]
    check(q_noise < 0.02 < 0.1 < n_noise, f"noise measured from the rounds: quiet {q_noise:.3f}, noisy {n_noise:.3f}")
    check(sum(c.verdict == verdict.SLOWER for c in quiet) >= 18, "a 6 % slowdown is flagged on quiet rounds")
    check(sum(c.verdict == verdict.SLOWER for c in noisy) <= 4, "the same 6 % is mostly noise on noisy rounds")

    # The threshold comes from back-to-back runs of one build, not from the pairs: a pair whose
    # ratio is steady but whose builds' back-to-back runs jump is not called a change.
    base = [10.0, 14.0, 9.0, 15.0, 10.0, 14.0, 9.0, 15.0]
    head = [t * 1.05 for t in base]
    # order A B, B A, ...: back-to-back runs are head[0]/head[1], base[1]/base[2], ...
    c = verdict.paired(base, head)
    check(c.noise > 0.2, f"back-to-back jumps of 40-60 % give a large threshold ({100 * c.noise:.0f} %)")
    check(c.verdict == verdict.NOISE, "so a steady 5 % inside them is within noise")
    try:
        verdict.paired([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
        check(False, "fewer than four rounds are refused")
    except ValueError:
        check(True, "fewer than four rounds are refused")


def test_unpaired():
    rng = random.Random(3)
    base = [10.0 * rng.lognormvariate(0, 0.02) for _ in range(10)]
    same = [10.0 * rng.lognormvariate(0, 0.02) for _ in range(10)]
    slow = [11.5 * rng.lognormvariate(0, 0.02) for _ in range(10)]
    check(verdict.unpaired(base, slow, family=13).verdict == verdict.SLOWER, "baseline: a 15 % slowdown is flagged")
    check(verdict.unpaired(base, same, family=13).verdict == verdict.NOISE, "baseline: the same code is within noise")
    wide = [10.0 * rng.lognormvariate(0, 0.3) for _ in range(10)]
    wide_slow = [11.5 * rng.lognormvariate(0, 0.3) for _ in range(10)]
    check(verdict.unpaired(wide, wide_slow, family=13).verdict == verdict.NOISE,
          "baseline: 15 % inside 30 % scatter is within noise")


STAND_IN = """#!/usr/bin/env python3
import json, os, sys
times = {times!r}
count = {count!r}
k = int(open(count).read()) if os.path.exists(count) else 0
open(count, "w").write(str(k + 1))
out = [a.split("=", 1)[1] for a in sys.argv if a.startswith("--benchmark_out=")][0]
context = dict(kv.split("=", 1) for a in sys.argv if a.startswith("--benchmark_context=")
               for kv in a.split("=", 1)[1].split(","))
rows = []
for name, series in times.items():
    t = series[k % len(series)]
    rows.append({{"name": name + "/real_time", "run_type": "iteration", "real_time": t, "cpu_time": t,
                 "time_unit": "us", "iterations": 10}})
json.dump({{"context": context, "benchmarks": rows}}, open(out, "w"))
"""


def stand_in(directory, name, times):
    path = os.path.join(directory, name)
    with open(path, "w") as f:
        f.write(STAND_IN.format(times=times, count=os.path.join(directory, name + ".count")))
    os.chmod(path, os.stat(path).st_mode | stat.S_IEXEC)
    return path


class Args:
    rounds, threads, min_time, level, clock = 8, 1, 0.0, 0.95, "real"


def test_regress_end_to_end():
    base, head = rounds(1.25, 0.01, 0.03, n=8, seed=7)
    null_base, null_head = rounds(1.0, 0.01, 0.03, n=8, seed=8)
    # Each stand-in returns its series in call order; regress runs each side once per round.
    with tempfile.TemporaryDirectory() as tmp:
        a = stand_in(tmp, "base", {"BM_Slow": base, "BM_Same": null_base, "BM_OnlyBase": base})
        b = stand_in(tmp, "head", {"BM_Slow": head, "BM_Same": null_head})
        sides = {"base": ({"bench_x": a}, {"ref": "A"}), "head": ({"bench_x": b}, {"ref": "B"})}
        times, contexts, order = regress.run_rounds(sides, {"bench_x": "."}, Args())
        check(order == [True, False] * 4, "rounds alternate which build runs first")
        check(all(abs(x - y * 1e-3) < 1e-12 for x, y in zip(times["base"]["BM_Slow/real_time"], base)),
              "each round's time is read in ms from the JSON's own unit")
        check(contexts["head"]["bench_x"].get("ref") == "B", "the run's context reaches the result JSON")
        common = [n for n in times["base"] if n in times["head"]]
        rows = [(n, verdict.paired(times["base"][n], times["head"][n], family=len(common), base_first=order))
                for n in common]
        table = io.StringIO()
        with redirect_stdout(table):
            slower = regress.print_table(rows, sorted(set(times["base"]) ^ set(times["head"])), "A", "B", Args())
        text = table.getvalue()
        check(slower == ["BM_Slow/real_time"], "the table flags the slowed benchmark and only it")
        check("BM_Same" in text and "within noise" in text.split("BM_Same")[1].splitlines()[0],
              "the null benchmark's row says within noise")
        check("BM_OnlyBase (only in one build" in text, "a benchmark of one build only is named, not compared")
        check(" us " in text, "sub-millisecond times are printed in us, not as 0")


def main():
    test_paired()
    test_unpaired()
    test_regress_end_to_end()
    print(f"{len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
