#!/usr/bin/env bash
# Runs the stage and chute benchmarks of build/ at 1 and 2 threads, one JSON file per binary and
# thread count (every result's context names the commit, dirty flag, compiler, flags, threads, CPU).
#   bench/run_benchmarks.sh OUT_PREFIX [extra Google Benchmark flags]
# e.g. bench/run_benchmarks.sh results/main  ->  results/main-stages-t1.json, results/main-chute-t2.json, ...
# Each benchmark is repeated 5 times (every repetition and the mean, median and standard deviation
# are kept). To compare two commits use bench/regress.sh, which alternates the two builds.
# Google Benchmark 1.7.1 (Debian bookworm) wants --benchmark_min_time as a plain number (0.1, not 0.1s).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
prefix="${1:?usage: run_benchmarks.sh OUT_PREFIX [benchmark flags]}"
shift
mkdir -p "$(dirname "$prefix")"
export DEM_CHUTE_DATA="${DEM_CHUTE_DATA:-$repo/../shared/reference/lammps-chute/data.chute}"
for threads in 1 2; do
  for binary in stages chute; do
    OMP_NUM_THREADS=$threads OMP_PROC_BIND=true "$repo/build/bench/bench_$binary" \
      --benchmark_repetitions=5 --benchmark_display_aggregates_only=true \
      --benchmark_out="$prefix-$binary-t$threads.json" --benchmark_out_format=json "$@"
  done
done
