"""Running the benchmark binaries once and reading what they wrote (used by regress.py and
history.py).

A run is one invocation of one binary with one repetition of each selected benchmark; the result
is {benchmark name: real time per iteration in ms} plus the JSON's context block. The benchmark
sets name which benchmarks of which binary a run selects.

Google Benchmark 1.7.1 (Debian bookworm) takes --benchmark_min_time as a plain number of seconds;
the "0.2s" form came with 1.8 and is refused by 1.7.1.
"""

import json
import os
import platform
import re
import subprocess
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# binary -> benchmark filter. "default": data.chute itself and the stages at 32k (a few minutes
# for ten A/B rounds); "full": every benchmark at every size (an hour and more).
BENCHMARK_SETS = {
    "default": {
        "bench_chute": r"^BM_ChuteStep/(hooke|hertz|hooke_flow|hertz_flow)/1/",
        "bench_stages": r"^BM_(FullStep/hooke|FullStep/hertz|ForceLoop/hooke|ForceLoop/hertz|PairTableRebuild"
                        r"|Integration/lab|Integration/flow|CellGrid|Reorder)/32000/",
    },
    "chute": {"bench_chute": r"^BM_ChuteStep/(hooke|hertz|hooke_flow|hertz_flow)/1/"},
    "stages": {"bench_stages": r"^BM_(FullStep/hooke|FullStep/hertz|ForceLoop/hooke|ForceLoop/hertz|PairTableRebuild"
                               r"|Integration/lab|Integration/flow|Integration|CellGrid|Reorder)/32000/"},
    "full": {"bench_chute": r".", "bench_stages": r"."},
    # One iteration of the smallest case of each benchmark (CI's smoke run).
    "smoke": {"bench_chute": r"/1/", "bench_stages": r"/8000/"},
}


class RunFailure(Exception):
    pass


def chute_data_path():
    """data.chute for bench_chute: $DEM_CHUTE_DATA, else beside the repository."""
    path = os.environ.get("DEM_CHUTE_DATA") or os.path.join(REPO, "..", "shared", "reference", "lammps-chute",
                                                            "data.chute")
    return os.path.abspath(path)


def to_ms(value, unit):
    return value * {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[unit]


def default_clock(threads):
    """The time to compare. On one thread, the thread's CPU time: it does not count the time the
    host gave to other processes, which on a shared machine is most of the noise in real time. On
    more threads the main thread's CPU time misses the others' work, so real time."""
    return "cpu" if threads == 1 else "real"


def run_binary(binary, benchmark_filter, threads, min_time=0.2, context=None, out_path=None, clock="real"):
    """One repetition of every benchmark of `binary` that `benchmark_filter` selects.

    Returns (times {name: ms per iteration by `clock`, "real" or "cpu"}, rows {name: the JSON
    row}, context dict).
    `context` (key -> value, no commas or '=') is added to the JSON's context block.
    """
    if not os.access(binary, os.X_OK):
        raise RunFailure(f"{binary}: not an executable benchmark binary")
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), DEM_CHUTE_DATA=chute_data_path())
    with tempfile.TemporaryDirectory() as scratch:
        out = out_path or os.path.join(scratch, "run.json")
        cmd = [binary, f"--benchmark_filter={benchmark_filter}", "--benchmark_repetitions=1",
               f"--benchmark_min_time={min_time:g}", f"--benchmark_out={out}", "--benchmark_out_format=json"]
        if context:
            for key, value in context.items():
                if re.search(r"[,=]", f"{key}{value}"):
                    raise RunFailure(f"context {key}={value}: no commas or '=' allowed")
            cmd.append("--benchmark_context=" + ",".join(f"{k}={v}" for k, v in context.items()))
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if proc.returncode != 0:
            tail = "\n".join(proc.stdout.splitlines()[-10:])
            raise RunFailure(f"{' '.join(cmd)} exited with status {proc.returncode}:\n{tail}")
        try:
            with open(out) as f:
                data = json.load(f)
        except (OSError, ValueError) as e:
            raise RunFailure(f"{binary} wrote no readable JSON ({e})")
    rows = {r["name"]: r for r in data.get("benchmarks", []) if r.get("run_type", "iteration") == "iteration"}
    if not rows:
        raise RunFailure(f"{binary}: the filter {benchmark_filter!r} selected no benchmark")
    for name, r in rows.items():
        if r.get("error_occurred"):
            raise RunFailure(f"{binary}: {name} failed: {r.get('error_message', '')}")
    times = {name: to_ms(r[f"{clock}_time"], r["time_unit"]) for name, r in rows.items()}
    return times, rows, data.get("context", {})


def cpu_info():
    """(model name, flags) of the first CPU in /proc/cpuinfo."""
    model, flags = platform.processor() or "unknown", set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and model in ("unknown", "", platform.processor()):
                    model = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    return model, flags


def host_kind():
    """A key for the kind of host: CPU model, AVX-512 or not, CPU count (e.g. amd-epyc-avx2-2cpu),
    so a baseline is compared only with runs on the same kind of machine."""
    model, flags = cpu_info()
    slug = re.sub(r"[^a-z0-9]+", "-", model.lower()).strip("-") or "unknown"
    simd = "avx512" if "avx512f" in flags else ("avx2" if "avx2" in flags else "scalar")
    return f"{slug}-{simd}-{os.cpu_count()}cpu"


def load_average():
    try:
        return os.getloadavg()
    except OSError:
        return (float("nan"),) * 3
