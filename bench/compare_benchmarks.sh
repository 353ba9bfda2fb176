#!/usr/bin/env bash
# Regression check between two benchmark JSON files with Google Benchmark's own compare.py
# (Debian package libbenchmark-tools), then flags every benchmark whose median real time grew by
# more than the threshold. Exit status 1 if any did.
#   bench/compare_benchmarks.sh BASELINE.json CONTENDER.json [threshold, default 0.05]
set -euo pipefail
baseline="${1:?usage: compare_benchmarks.sh BASELINE.json CONTENDER.json [threshold]}"
contender="${2:?usage: compare_benchmarks.sh BASELINE.json CONTENDER.json [threshold]}"
threshold="${3:-0.05}"
compare=/usr/share/benchmark/compare.py
[ -f "$compare" ] || { echo "compare_benchmarks: $compare not found (apt-get install libbenchmark-tools)" >&2; exit 2; }
report="$(mktemp)"
trap 'rm -f "$report"' EXIT
# Debian's python3 carries scipy for compare.py's U test.
/usr/bin/python3 "$compare" -a --no-color -d "$report" benchmarks "$baseline" "$contender"
/usr/bin/python3 - "$report" "$threshold" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))
threshold = float(sys.argv[2])
slower = []
for row in rows:
    for m in row.get("measurements", []):
        # Only the median aggregate (or single runs when there are no repetitions).
        name = row["name"]
        if row.get("run_type") == "aggregate" and not name.endswith("_median"):
            continue
        if m["time"] > threshold:
            slower.append((name, m["time"]))
for name, change in slower:
    print(f"SLOWER by {100 * change:.1f}%: {name}")
print(f"{len(slower)} benchmark(s) slower than the threshold of {100 * threshold:.0f}%")
sys.exit(1 if slower else 0)
PY
