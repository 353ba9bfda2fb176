#!/usr/bin/env bash
# The main job: install, build, run a short 3D chute on all cores and print its summary.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
bash "$repo/tools/install_deps.sh"
bash "$repo/tools/build.sh"
"$repo/build/tools/chute_demo" "$@"
