#!/usr/bin/env python3
"""Builds the benchmark binaries of a git ref (or of the work tree) in a worktree of its own.

  worktree_build.py REF|--work-tree [--cmake-arg ARG ...] [--target T ...] [--jobs N]

Each build lives in BUILD_ROOT/<key>/ (default build-bench/ in the repository, which .gitignore
ignores): a detached `git worktree` of the commit, configured Release with tests off and built
for the benchmark targets only (bench_chute, bench_stages), through ccache when it is installed.
The key is the commit's tree and the extra CMake arguments, so two refs with the same sources
share one build, and a later call only rebuilds what changed.

The work tree, dirty state and untracked files included, becomes a commit of its own first
(a temporary index, `git add -A`, `git commit-tree` on top of HEAD; no branch or stash is touched),
so it builds in the same layout as any ref.

ccache: objects are cached by path relative to CCACHE_BASEDIR, which defaults here to the
repository, so every worktree below it shares the cache (CCACHE_DIR and the rest pass through).
Prints the build directory on the last line of stdout. Exit status 0 built, 2 usage, 3 failed.
"""

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH_TARGETS = ("bench_chute", "bench_stages")


class BuildFailure(Exception):
    pass


def git(*args, env=None, cwd=REPO):
    proc = subprocess.run(["git", *args], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        raise BuildFailure(f"git {' '.join(args)}: {proc.stderr.strip()}")
    return proc.stdout.strip()


class Source:
    """A commit to build and how to name it: `label` as the user wrote it, `commit` the sha,
    `tree` its tree, `dirty` when it is the work tree with changes against HEAD."""

    def __init__(self, label, commit, dirty=False, head=None):
        self.label, self.commit, self.dirty = label, commit, dirty
        self.tree = git("rev-parse", f"{commit}^{{tree}}")
        self.head = head or commit  # the branch commit a work-tree snapshot sits on

    def describe(self):
        short = self.head[:10]
        return f"{self.label} ({short}{', uncommitted changes' if self.dirty else ''})"


def resolve_ref(ref):
    try:
        commit = git("rev-parse", "--verify", f"{ref}^{{commit}}")
    except BuildFailure:
        raise BuildFailure(f"{ref}: not a commit of this repository")
    return Source(ref, commit)


def snapshot_work_tree():
    """The work tree as a commit (HEAD itself when nothing differs)."""
    head = git("rev-parse", "HEAD")
    with tempfile.TemporaryDirectory() as scratch:
        index = os.path.join(scratch, "index")
        shutil.copyfile(git("rev-parse", "--path-format=absolute", "--git-path", "index"), index)
        env = dict(os.environ, GIT_INDEX_FILE=index)
        git("add", "-A", env=env)
        tree = git("write-tree", env=env)
    if tree == git("rev-parse", "HEAD^{tree}"):
        return Source("work tree", head)
    commit = git("commit-tree", tree, "-p", head, "-m", "work tree snapshot for a benchmark build")
    return Source("work tree", commit, dirty=True, head=head)


def build_key(source, cmake_args):
    extra = hashlib.sha1("\0".join(cmake_args).encode()).hexdigest()[:8] if cmake_args else "plain"
    return f"{source.tree[:12]}-{extra}"


def build(source, cmake_args=(), targets=BENCH_TARGETS, jobs=None, build_root=None, log=sys.stderr):
    """Builds `targets` of `source`; returns the CMake build directory."""
    build_root = build_root or os.path.join(REPO, "build-bench")
    worktree = os.path.join(build_root, build_key(source, cmake_args))
    if not os.path.isdir(os.path.join(worktree, ".git")) and not os.path.isfile(os.path.join(worktree, ".git")):
        os.makedirs(build_root, exist_ok=True)
        git("worktree", "prune")
        git("worktree", "add", "--detach", "--force", worktree, source.commit)
    build_dir = os.path.join(worktree, "build")
    env = dict(os.environ)
    env.setdefault("CCACHE_BASEDIR", REPO)
    configure = ["cmake", "-S", worktree, "-B", build_dir, "-G", "Ninja", "-DCMAKE_BUILD_TYPE=Release",
                 "-DDEM_BUILD_TESTS=OFF", *cmake_args]
    if shutil.which("ccache"):
        configure.append("-DCMAKE_CXX_COMPILER_LAUNCHER=ccache")
    steps = [configure, ["cmake", "--build", build_dir, "--target", *targets, "--parallel", str(jobs or os.cpu_count())]]
    print(f"building {source.describe()} in {worktree}", file=log, flush=True)
    for cmd in steps:
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if proc.returncode != 0:
            tail = "\n".join(proc.stdout.splitlines()[-20:])
            raise BuildFailure(f"{' '.join(cmd)} failed for {source.describe()}:\n{tail}")
    return build_dir


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ref", nargs="?", help="a commit, branch or tag")
    parser.add_argument("--work-tree", action="store_true", help="build the work tree as it is")
    parser.add_argument("--cmake-arg", action="append", default=[], help="an extra CMake argument (repeatable)")
    parser.add_argument("--target", action="append", help=f"a target (default {' '.join(BENCH_TARGETS)})")
    parser.add_argument("--jobs", type=int)
    args = parser.parse_args(argv)
    if bool(args.ref) == args.work_tree:
        parser.error("give a REF or --work-tree")
    try:
        source = snapshot_work_tree() if args.work_tree else resolve_ref(args.ref)
        print(build(source, args.cmake_arg, tuple(args.target or BENCH_TARGETS), args.jobs))
    except BuildFailure as e:
        print(f"worktree_build: {e}", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
