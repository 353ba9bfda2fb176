#!/usr/bin/env python3
"""Checks that the project's folders include one way: each folder's files include only the
folders below it (docs/architecture.md). Exit 1 naming every include that goes up."""

import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# Each layer and the layers its files may include (itself included).
KERNEL = {"soa", "kernel/primitives", "kernel/models", "integrators", "kernel"}
LAYERS = {
    "soa": {"soa"},
    "kernel/primitives": {"soa", "kernel/primitives"},
    "kernel/models": {"soa", "kernel/models"},
    "integrators": {"soa", "kernel/primitives", "kernel/models", "integrators"},
    "kernel": KERNEL,
    "io": KERNEL | {"io"},
    "scenes": KERNEL | {"scenes"},
    "tools": KERNEL | {"io", "scenes", "tools"},
    # The benchmarks build their scenes from scenes/, never from the tests' support files.
    "bench": KERNEL | {"io", "scenes", "bench"},
    "tests": KERNEL | {"io", "scenes", "tools", "tests"},
}
INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"')


def layer_of(path: str) -> str | None:
    """The most specific layer a repository path lies in."""
    best = None
    for layer in LAYERS:
        if path == layer or path.startswith(layer + "/"):
            if best is None or len(layer) > len(best):
                best = layer
    return best


def main() -> int:
    bad = []
    for layer in LAYERS:
        for source in sorted((REPO / layer).rglob("*")):
            if source.suffix not in (".hpp", ".cpp") or layer_of(str(source.relative_to(REPO))) != layer:
                continue
            for number, line in enumerate(source.read_text().splitlines(), 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                target = m.group(1)
                if "/" not in target:  # a file beside this one
                    target = str((source.parent / target).relative_to(REPO))
                target_layer = layer_of(target)
                if target_layer is None:
                    bad.append(f"{source.relative_to(REPO)}:{number}: includes {m.group(1)}, outside every layer")
                elif target_layer not in LAYERS[layer]:
                    bad.append(f"{source.relative_to(REPO)}:{number}: {layer} includes {m.group(1)} ({target_layer})")
    for line in bad:
        print(line)
    print(f"{len(bad)} includes against the layers" if bad else "every include goes down or across")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
