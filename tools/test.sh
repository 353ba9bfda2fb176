#!/usr/bin/env bash
# The test command: install, build, run every CTest suite (unit and regression, at 1 and 2 threads).
# Slow physics runs are labelled `physics` and run separately: ctest --test-dir build -L physics
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
bash "$repo/tools/install_deps.sh"
bash "$repo/tools/build.sh"
ctest --test-dir "$repo/build" --output-on-failure -LE physics -j 1
