#!/usr/bin/env bash
# Configures and builds the project (Release) into build/. Uses ccache when it is installed (paths
# taken relative to the checkout, so clones of the repository share the cache).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
launcher=()
if command -v ccache >/dev/null; then
  export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$repo}"
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
fi
cmake -S "$repo" -B "$repo/build" -G Ninja -DCMAKE_BUILD_TYPE=Release "${launcher[@]}" >/dev/null
cmake --build "$repo/build" --parallel "$(nproc)"
