#!/usr/bin/env bash
# Speed with one core held by another process: a default (all cores) run against a 1-thread run,
# on the quick start (resumed from its checkpoint at step 20000) and on LAMMPS's data.chute
# (dem_lammps_run). The governor (tools/chute/thread_governor.hpp) should keep the ratio at or
# above 0.8. Not a CTest: it times things, and the answer depends on what else the machine runs.
#
# usage: tools/chute/busy_core_check.sh BUILD_DIR DATA_CHUTE [STEPS [LAMMPS_STEPS]]
# STEPS (default 200000) of the quick start and LAMMPS_STEPS (default 6000) of data.chute are timed;
# each run's first tenth of a second is on the full team, so a short stretch understates the ratio.
set -euo pipefail
build="$1"
data="$2"
steps="${3:-200000}"
lammps_steps="${4:-6000}"
repo="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mktemp -d /tmp/dem-busy-core-XXXXXX)"
chute="$build/tools/chute/chute"
lammps_run="$build/tools/dem_lammps_run"

"$chute" run "$repo/examples/quickstart.toml" --set "output.directory=$work/qs" --set output.snapshot_every=0 \
  --stop-after 20000 >/dev/null || test $? -eq 130

yes >/dev/null &
busy=$!
trap 'kill "$busy" 2>/dev/null; rm -rf "$work"' EXIT

quickstart() {  # threads -> steps/s of a resumed stretch of $steps steps
  local dir="$work/qs-$1-$RANDOM"
  env $2 "$chute" resume "$work/qs/checkpoint.bin" --set "output.directory=$dir" --stop-after $((20000 + steps)) \
    >/dev/null 2>&1 || true
  python3 -c "import json,sys; print(json.load(open('$dir/metadata.json'))['summary']['steps_per_second'])"
}

lammps() {  # environment -> atom-steps/s
  env $1 "$lammps_run" --data "$data" --steps "$lammps_steps" 2>/dev/null | sed -n 's/^Performance: \([0-9.e+]*\) atom-steps\/s/\1/p'
}

for attempt in 1 2; do
  one=$(quickstart 1 OMP_NUM_THREADS=1 | tail -1)
  all=$(quickstart all "" | tail -1)
  python3 -c "print(f'quickstart, one core busy: 1 thread {float($one):.0f} steps/s, default {float($all):.0f} steps/s, ratio {float($all)/float($one):.2f}')"
  [ "$attempt" = 1 ] || continue
  one=$(lammps OMP_NUM_THREADS=1)
  all=$(lammps "")
  python3 -c "print(f'data.chute, one core busy: 1 thread {float($one):.3g} atom-steps/s, default {float($all):.3g}, ratio {float($all)/float($one):.2f}')"
done
