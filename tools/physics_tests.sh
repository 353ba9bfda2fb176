#!/usr/bin/env bash
# The long physics runs (ctest label `physics`, minutes each, not part of CI): the deep static
# pile (Table I's linear and Hertz laws, and with a tangential dashpot), the accelerating flow,
# ten million steps of a flowing periodic chute. Run them on an idle machine; one thread each is
# fastest when the cores are shared.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
bash "$repo/tools/install_deps.sh"
bash "$repo/tools/build.sh"
ctest --test-dir "$repo/build" --output-on-failure -L physics -V
