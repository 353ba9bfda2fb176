#!/usr/bin/env python3
"""CI smoke run of the benchmark binaries: each one once, one repetition of one iteration, on
its smallest case, not timed and no verdict on speed. Checks that each runs, writes JSON, and
that the JSON's context names the commit, dirty flag, compiler, flags, thread count and CPU.

  smoke.py BUILD_DIR

bench_gather and bench_clock hold benchmarks only on AVX-512 builds; elsewhere they must still
run and exit 0. Exit status 0 all ran, 1 one failed or wrote too little, 2 usage.
"""

import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import bench_runs  # noqa: E402

CONTEXT_KEYS = ("git_commit", "git_dirty", "compiler", "cxx_flags", "omp_threads", "cpu_model", "caches")
# binary -> (filter of its smallest case, whether it must hold at least one benchmark on this host)
SMOKE = dict({t: (f, True) for t, f in bench_runs.BENCHMARK_SETS["smoke"].items()},
             bench_gather=("/2000$", False), bench_clock=("/none$", False))


def smoke(binary, pattern, required):
    with tempfile.TemporaryDirectory() as scratch:
        out = os.path.join(scratch, "smoke.json")
        cmd = [binary, f"--benchmark_filter={pattern}", "--benchmark_min_time=0", "--benchmark_repetitions=1",
               f"--benchmark_out={out}", "--benchmark_out_format=json"]
        env = dict(os.environ, DEM_CHUTE_DATA=bench_runs.chute_data_path())
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if proc.returncode != 0:
            return f"exited with status {proc.returncode}:\n{proc.stdout[-1500:]}"
        text = open(out).read() if os.path.isfile(out) else ""
        if not text.strip():
            if required:
                return "wrote no JSON"
            print(f"ok   {os.path.basename(binary)}: ran; no benchmark on this build (AVX-512 only)")
            return None
        data = json.loads(text)
    rows = [r for r in data.get("benchmarks", []) if not r.get("error_occurred")]
    errors = [r["name"] for r in data.get("benchmarks", []) if r.get("error_occurred")]
    if errors:
        return f"benchmarks failed: {', '.join(errors)}"
    if required and not rows:
        return f"the filter {pattern!r} selected no benchmark"
    missing = [k for k in CONTEXT_KEYS if k not in data.get("context", {})]
    if missing:
        return f"the JSON's context lacks {', '.join(missing)}"
    print(f"ok   {os.path.basename(binary)}: {len(rows)} benchmark(s), commit {data['context']['git_commit'][:10]}")
    return None


def main(argv):
    if len(argv) != 1 or not os.path.isdir(argv[0]):
        print("usage: smoke.py BUILD_DIR", file=sys.stderr)
        return 2
    failures = 0
    for target, (pattern, required) in SMOKE.items():
        binary = os.path.join(argv[0], "bench", target)
        problem = f"{binary} is not built" if not os.access(binary, os.X_OK) else smoke(binary, pattern, required)
        if problem:
            print(f"FAIL {target}: {problem}")
            failures += 1
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
