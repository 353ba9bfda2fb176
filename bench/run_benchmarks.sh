#!/usr/bin/env bash
# Runs the stage benchmarks at 1 and 2 threads and writes one JSON file per thread count.
#   bench/run_benchmarks.sh OUT_PREFIX [extra Google Benchmark flags]
# e.g. bench/run_benchmarks.sh results/main   ->  results/main-t1.json, results/main-t2.json
# Each benchmark is repeated 5 times; the JSON keeps every repetition (for compare.py's U test)
# and the mean, median and standard deviation. Compare medians: the machine is shared and noisy,
# and bench/ab_benchmarks.py, which alternates two builds, is the fairer comparison there.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
prefix="${1:?usage: run_benchmarks.sh OUT_PREFIX [benchmark flags]}"
shift
mkdir -p "$(dirname "$prefix")"
for threads in 1 2; do
  OMP_NUM_THREADS=$threads OMP_PROC_BIND=true "$repo/build/bench/bench_stages" \
    --benchmark_repetitions=5 --benchmark_display_aggregates_only=true \
    --benchmark_out="$prefix-t$threads.json" --benchmark_out_format=json "$@"
done
