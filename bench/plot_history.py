#!/usr/bin/env python3
"""Draws the throughput of the key benchmarks per commit from bench/history/*.json (history.py).

  plot_history.py [--dir bench/history] [--out bench/history/history.png]

One line per benchmark, commits in the order of their commit dates along x (labelled by short
sha), the median atom-steps/s of the rounds with the rounds' range as error bars. Files from
another host kind than the first are left out (their numbers would not be comparable), and so
said. Exit status 0 drawn, 2 nothing to draw.
"""

import argparse
import glob
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def load(directory):
    runs = []
    for path in sorted(glob.glob(os.path.join(directory, "*.json"))):
        with open(path) as f:
            data = json.load(f)
        if "commit" in data and "benchmarks" in data:
            runs.append(data)
    return sorted(runs, key=lambda d: d["date"])


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dir", default=os.path.join(HERE, "history"))
    parser.add_argument("--out", default=os.path.join(HERE, "history", "history.png"))
    args = parser.parse_args(argv)
    runs = load(args.dir)
    if not runs:
        print(f"plot_history: no history files in {args.dir}", file=sys.stderr)
        return 2
    kind = runs[0]["host_kind"]
    other = [r["commit"][:10] for r in runs if r["host_kind"] != kind]
    if other:
        print(f"plot_history: left out {len(other)} file(s) of other host kinds: {' '.join(other)}", file=sys.stderr)
    runs = [r for r in runs if r["host_kind"] == kind]

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({n for r in runs for n, b in r["benchmarks"].items() if "atom_steps_per_s" in b})
    fig, ax = plt.subplots(figsize=(max(7.0, 0.6 * len(runs) + 3.0), 4.5))
    x = list(range(len(runs)))
    for name in names:
        xs, ys, lo, hi = [], [], [], []
        for k, r in enumerate(runs):
            b = r["benchmarks"].get(name)
            if not b or "atom_steps_per_s" not in b:
                continue
            y = b["atom_steps_per_s"] / 1e6
            xs.append(k)
            ys.append(y)
            lo.append(y - b["atom_steps_per_s_range"][0] / 1e6)
            hi.append(b["atom_steps_per_s_range"][1] / 1e6 - y)
        ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=name.replace("BM_ChuteStep/", "chute "))
    ax.set_xticks(x)
    ax.set_xticklabels([f"{r['commit'][:7]}\n{r['date'][5:10]}" for r in runs], fontsize=7)
    ax.set_xlabel("commit (oldest left; commit date)")
    first = runs[0]
    ax.set_ylabel(f"M atom-steps/s ({first['clock']} time)")
    ax.set_title(f"data.chute (32 000 spheres), {first['threads']} thread(s), host {kind}\n"
                 f"median of {first['rounds']} interleaved rounds, bars: their range", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    tmp = args.out + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, args.out)
    print(f"wrote {args.out} ({len(runs)} commits, {len(names)} benchmarks)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
