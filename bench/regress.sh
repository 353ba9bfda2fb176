#!/usr/bin/env bash
# Performance regression check in one command (bench/regress.py --help says everything):
#   bench/regress.sh BASE [HEAD]      two builds, interleaved rounds, one table; exit 1 if slower
#   bench/regress.sh --baseline       the work tree against this host kind's stored baseline
#   bench/regress.sh --refresh-baseline [REF]
set -euo pipefail
exec /usr/bin/python3 "$(dirname "$0")/regress.py" "$@"
