#!/usr/bin/env bash
# A profile-guided build in build-pgo/ (or the directory given): an instrumented build of chute
# and dem_lammps_run, a training run of the workloads users time (data.chute with both LAMMPS
# laws, the paper's 3D Hertz cell started from the study's committed 22-degree state, the lowering
# chain's source, which `study.py save` always keeps, and the 2D cell from the 2D chain's source;
# 1 and 2 threads), then the build from that
# profile, and a check that its 3D trajectories keep every bit at 1 and 2 threads
# (tests/regression/test_pinned_trajectories.cpp; the profile changes inlining, and with it where
# GCC may fuse a multiply and an add). The default build (tools/build.sh) does not use it:
# docs/performance.md gives what it buys.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
dir="$(mkdir -p "${1:-$repo/build-pgo}" && cd "${1:-$repo/build-pgo}" && pwd)"
launcher=()
if command -v ccache >/dev/null; then
  export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$repo}"
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
fi
# The pinned trajectories are of data.chute, at the path the test reads.
data="$repo/../shared/reference/lammps-chute/data.chute"
if [ ! -f "$data" ]; then
  echo "build_pgo: no data.chute at $data: it trains the build and checks its bits" >&2
  exit 1
fi
configure() { cmake -S "$repo" -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DDEM_PGO="$1" "${launcher[@]}" >/dev/null; }

echo "build_pgo: instrumented build in $dir"
configure generate
rm -rf "$dir/pgo-profile"
cmake --build "$dir" --parallel "$(nproc)" --target chute dem_lammps_run

train="$(mktemp -d)"
trap 'rm -rf "$train"' EXIT
for law in hooke hertz; do
  for threads in 1 2; do
    echo "build_pgo: training on data.chute, $law, $threads thread(s)"
    OMP_NUM_THREADS=$threads "$dir/tools/dem_lammps_run" --data "$data" --law "$law" --steps 400 --flow-frame >/dev/null
  done
done
# train_chute NAME CONFIG STATE: the chute driver on CONFIG from the study's committed STATE
# (a run directory under study/runs), 3000 steps at 22 degrees, at 1 and 2 threads.
train_chute() {
  xz -dc "$repo/study/runs/$3/checkpoint.bin.xz" > "$train/$3.bin"
  for threads in 1 2; do
    echo "build_pgo: training on $1 (study/runs/$3), $threads thread(s)"
    "$dir/tools/chute/chute" run "$repo/examples/$2" --set 'scene.start="checkpoint"' \
      --set "scene.checkpoint=\"$train/$3.bin\"" --set run.tilt=22 --set 'run.mode="fixed"' --set run.steps=3000 \
      --set run.average_steps=1000 --set run.threads=$threads --set output.snapshot_every=0 \
      --set "output.directory=\"$train/run-$3-$threads\"" >/dev/null
  done
}
train_chute "the paper's 3D cell" paper-3d-hertz.toml 3d-22
train_chute "the paper's 2D cell" paper-2d-linear.toml 2d-22

echo "build_pgo: optimised build from the profile"
configure use
cmake --build "$dir" --parallel "$(nproc)" --target chute dem_lammps_run test_pinned_trajectories
for threads in 1 2; do
  echo "build_pgo: the pinned trajectories at $threads thread(s)"
  log="$train/pinned-$threads.log"
  OMP_NUM_THREADS=$threads "$dir/tests/regression/test_pinned_trajectories" >"$log" 2>&1 || { cat "$log"; exit 1; }
  # The test's own messages when it checks nothing (not doctest's "0 skipped" summary).
  if grep -qE 'data.chute not found at .*: skipped|nothing pinned' "$log"; then
    cat "$log"
    echo "build_pgo: the bits were not checked (above)" >&2
    exit 1
  fi
done
echo "build_pgo: done: $dir/tools/chute/chute, $dir/tools/dem_lammps_run"
