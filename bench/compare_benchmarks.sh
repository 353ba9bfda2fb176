#!/usr/bin/env bash
# Regression check between two benchmark JSON files with Google Benchmark's own compare.py
# (Debian package libbenchmark-tools), then flags every benchmark whose median real time grew by
# more than the threshold, unless compare.py's U test over the repetitions finds the two samples
# alike (p >= alpha): on a shared machine a median moves by more than 5 % on noise alone. Files
# without repetitions (no U test) are judged on the single times. Exit status 1 if any is flagged.
#   bench/compare_benchmarks.sh BASELINE.json CONTENDER.json [threshold, default 0.05] [alpha, default 0.05]
set -euo pipefail
baseline="${1:?usage: compare_benchmarks.sh BASELINE.json CONTENDER.json [threshold] [alpha]}"
contender="${2:?usage: compare_benchmarks.sh BASELINE.json CONTENDER.json [threshold] [alpha]}"
threshold="${3:-0.05}"
alpha="${4:-0.05}"
compare=/usr/share/benchmark/compare.py
[ -f "$compare" ] || { echo "compare_benchmarks: $compare not found (apt-get install libbenchmark-tools)" >&2; exit 2; }
for f in "$baseline" "$contender"; do
  [ -f "$f" ] || { echo "compare_benchmarks: $f: no such file" >&2; exit 2; }
done
report="$(mktemp)"
trap 'rm -f "$report"' EXIT
# Debian's python3 carries scipy for compare.py's U test.
/usr/bin/python3 "$compare" -a --no-color --alpha "$alpha" -d "$report" benchmarks "$baseline" "$contender"
/usr/bin/python3 - "$report" "$threshold" "$alpha" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))
threshold, alpha = float(sys.argv[2]), float(sys.argv[3])
# The U test sits on the row of the repetitions, named without the aggregate's suffix.
utest = {row["name"]: row["utest"] for row in rows if row.get("utest")}
has_median = {row["name"][: -len("_median")] for row in rows if row.get("aggregate_name") == "median"}
slower, noise = [], []
for row in rows:
    name = row["name"]
    if row.get("run_type") == "aggregate":
        if row.get("aggregate_name") != "median":
            continue
        base = name[: -len("_median")]
    elif name in has_median or len(row.get("measurements", [])) != 1:
        continue  # repetitions are judged by their median
    else:
        base = name
    change = row["measurements"][0]["time"]
    if change <= threshold:
        continue
    p = utest.get(base, {}).get("time_pvalue")
    (noise if p is not None and p >= alpha else slower).append((name, change, p))
for name, change, p in slower:
    print(f"SLOWER by {100 * change:.1f}%: {name}" + (f" (U test p = {p:.3g})" if p is not None else ""))
for name, change, p in noise:
    print(f"slower by {100 * change:.1f}% but not beyond the noise (U test p = {p:.3g} >= {alpha:g}): {name}")
print(f"{len(slower)} benchmark(s) slower than the threshold of {100 * threshold:.0f}%")
sys.exit(1 if slower else 0)
PY
