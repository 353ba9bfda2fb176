#!/usr/bin/env python3
"""The tilt study: the committed paper-size study, tilt sweeps, and the paper's figures.

  study.py status | resume | stop | save [--plan study/plan.toml] [--runs runs/study] [--study study]

status: every run of the plan (study/plan.toml), from the live run directories (runs/study/<name>)
and the committed state (study/runs/<name>): done, running, waiting (and for what), steps, steady
step, the last window's KE/N, steps/s and the hours left at that rate, per tilt. resume: restores
each saved checkpoint whose live copy is missing or older, then starts the scheduler, a detached
process (own session, nice 19) that keeps `slots` runs going with `threads` threads each, in the
plan's order, and records each run's checkpoints (study.json, base_layer.csv). stop: SIGTERM to
the scheduler and every live chute (each writes a checkpoint and exits), then waits. save: copies
each run's checkpoint (xz), its time series (1 row per 1000 steps, xz), window means, base-layer
series, metadata, config and profiles into study/runs/<name>; commit study/ to carry the study.

  study.py sweep --scene 3d|2d --tilts 20,22,24,26 --root runs/study-3d [--set key=value]...
                 [--chute PATH] [--hysteresis] [--dry-run]
  study.py figures --root runs/study-3d [--root2d runs/study-2d] --out docs/figures
                 [--base-margin 4] [--surface-margin 6] [--theta-r3d DEG[,ERR]] [--states steady,drifting_up,drifting_down,developing]

sweep: one run directory per tilt, root/tilt-XX.X, run with the paper's example config
(examples/paper-3d-hertz.toml or paper-2d-linear.toml) and `--set run.tilt=XX.X`. A directory that
holds a finished run is skipped; one that holds an interrupted (or killed) run with a checkpoint is
resumed with `chute resume`; one that holds a run killed before its first checkpoint is moved
aside to tilt-XX.X.stale-N and started again. So the sweep can be stopped (Ctrl-C, SIGTERM: the
driver checkpoints) and started again with the same command for as long as the study takes. Every
action is appended to root/sweep.log; a lock file keeps two sweeps off the same root.

sweep --hysteresis: the tilts in the order given, each run starting from the previous run's final
state, in root/step-NN-tilt-XX.X: the driver's `scene.start = "checkpoint"` carries particles,
velocities, spins and contact history into a fresh run at the new tilt (2D and 3D).

figures: reads every finished run below the roots (2D and 3D told apart by their metadata) and
writes into --out: fig1_profiles.png (phi(z), v_x(z)), fig2_tilt_dependence.png (bulk phi with the
fits of Eqs. 9-10, the normal stress anomaly, sigma_yy/sigma_zz; with --plan, the flows its chains
lowered, drawn open and fitted with the loose starts at theta_r by lowering), fig3_gap_angle.png (the
Mohr-Coulomb gap angle against height with exponential fits, and its surface and bulk values against
tilt), fig4_bagnold.png (shear rate against sigma_xz with Bagnold fits below the surface layer),
fig5_2d_order.png (2D: the triangular order |psi_6| and v_x of each run's last state against
height, from its checkpoint; a 2D run whose last state is one crystal, bulk |<psi_6>| at least
0.9, is a lattice rather than a dense flow and stays out of fig2 and the phi(theta) fits),
fig6_fronts.png (the layer through time, slice by slice: |psi_6| in 2D, phi in 3D, from each
run's height_profiles.csv, finished or not), and derived.csv / derived.md (every derived number with its error, the tilt fits, the brackets of
the angle of repose and of the largest stable tilt). tools/chute_analysis.py holds the analysis.

Units: d = m = g = 1 (velocities in sqrt(g d), stresses in m g / d^2, rates in sqrt(g / d));
angles in degrees.
Exit status: 0 done; 1 a run or a figure failed; 2 usage; 130 the sweep was interrupted.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import fcntl
import functools
import json
import math
import os
import signal
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
try:
    import chute_analysis as ca  # noqa: E402
except ModuleNotFoundError as missing:  # numpy and scipy: Debian's python3-numpy, python3-scipy
    sys.exit(f"study: {missing}; run it with the Python that has numpy and scipy (Debian's /usr/bin/python3, "
             "tools/install_deps.sh)")

from study_state import (EXAMPLES, LIVE, STUDY, SWEEP_OWNED, Chain, UsageError, chain_units,  # noqa: E402
                         find_chute, read_plan, with_sets)
import study_state  # noqa: E402

# Keys a resume accepts (docs/chute.md); the directory is the sweep's to choose.
RESUMABLE_PREFIXES = ("run.steps=", "run.max_steps=", "run.max_speed=", "run.threads=", "run.flow_frame=", "output.")


# ---------------------------------------------------------------------------------------------
# sweep


def parse_tilts(text: str) -> list[float]:
    try:
        tilts = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise UsageError(f"--tilts {text!r}: expected comma-separated degrees, e.g. 20,22,24,26") from None
    if not tilts or any(not 0 <= t < 90 for t in tilts):
        raise UsageError(f"--tilts {text!r}: each tilt must be in [0, 90)")
    return tilts


def tilt_name(tilt: float) -> str:
    return f"tilt-{tilt:04.1f}"


HELD = ("checkpoint.bin", "metadata.json", "timeseries.csv")


def directory_state(directory: Path) -> tuple[str, dict]:
    """'fresh', 'finished', 'resume' or 'stale' (a run without a checkpoint), and its metadata."""
    if not any((directory / f).exists() for f in HELD):
        return "fresh", {}
    meta = {}
    if (directory / "metadata.json").exists():
        try:
            meta = json.loads((directory / "metadata.json").read_text())
        except json.JSONDecodeError:
            meta = {}
    if meta.get("status") == "finished":
        return "finished", meta
    if (directory / "checkpoint.bin").exists():
        return "resume", meta
    return "stale", meta


def stored_tilt(directory: Path) -> float | None:
    config = directory / "config.toml"
    if not config.exists():
        return None
    return float(tomllib.loads(config.read_text())["run"]["tilt"])


class Sweep:
    """Runs one chute command at a time, forwarding SIGINT/SIGTERM so the driver checkpoints."""

    def __init__(self, root: Path, dry_run: bool):
        self.root, self.dry_run = root, dry_run
        self.child: subprocess.Popen | None = None
        self.stopping = False

    def on_signal(self, signum, _frame):
        self.stopping = True
        if self.child is not None and self.child.poll() is None:
            self.child.send_signal(signum)

    def log(self, text: str):
        line = f"{datetime.datetime.now().isoformat(timespec='seconds')} {text}"
        print(line, flush=True)
        if not self.dry_run:
            with (self.root / "sweep.log").open("a") as f:
                f.write(line + "\n")

    def execute(self, command: list[str]) -> int:
        self.log("$ " + " ".join(command))
        if self.dry_run:
            return 0
        self.child = subprocess.Popen(command)
        rc = self.child.wait()  # a signal runs on_signal, then the wait goes on (PEP 475)
        self.child = None
        return rc


def resume_overrides(sets: list[str]) -> tuple[list[str], list[str]]:
    """The --set values a resume accepts, and the others (the stored config decides those)."""
    kept = [s for s in sets if s.startswith(RESUMABLE_PREFIXES) and not s.startswith("output.directory=")]
    return kept, [s for s in sets if s not in kept]


def differing(sets: list[str], directory: Path) -> list[str]:
    """The table.key=value settings whose value differs from the run's stored config.toml."""
    config = directory / "config.toml"
    stored = tomllib.loads(config.read_text()) if config.exists() else {}
    out = []
    for s in sets:
        key, value = s.split("=", 1)
        table, _, name = key.partition(".")
        try:
            wanted = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            wanted = value  # the driver reads a bare word as a string
        if stored.get(table, {}).get(name) != wanted:
            out.append(s)
    return out


def sweep(args) -> int:
    tilts = parse_tilts(args.tilts)
    for s in args.set:
        if "=" not in s:
            raise UsageError(f"--set {s!r}: expected table.key=value")
        if s.startswith(SWEEP_OWNED):
            raise UsageError(f"--set {s!r}: the sweep sets this key itself")
    chute = find_chute(args.chute)
    root = Path(args.root)
    example = EXAMPLES[args.scene]
    if not args.dry_run:
        root.mkdir(parents=True, exist_ok=True)
        lock = (root / ".sweep.lock").open("w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UsageError(f"another sweep holds {root}/.sweep.lock") from None
    runner = Sweep(root, args.dry_run)
    signal.signal(signal.SIGINT, runner.on_signal)
    signal.signal(signal.SIGTERM, runner.on_signal)
    kept, dropped = resume_overrides(args.set)
    failures, previous = [], None
    for step, tilt in enumerate(tilts):
        if runner.stopping:
            break
        name = f"step-{step:02d}-{tilt_name(tilt)}" if args.hysteresis else tilt_name(tilt)
        directory = root / name
        state, meta = directory_state(directory)
        if state != "fresh":
            old = stored_tilt(directory)
            if old is not None and abs(old - tilt) > 1e-9:
                runner.log(f"{name}: holds a run at tilt {old:g}, not {tilt:g}; left alone")
                failures.append(name)
                previous = None
                continue
        if state == "stale":
            n = 1
            while directory.with_name(f"{name}.stale-{n}").exists():
                n += 1
            aside = directory.with_name(f"{name}.stale-{n}")
            runner.log(f"{name}: a run without a checkpoint (killed before its first one); moved to {aside.name}")
            if not args.dry_run:
                directory.rename(aside)
            state = "fresh"
        if state == "finished":
            summary = meta.get("summary", {})
            runner.log(f"{name}: finished ({summary.get('flow_state', '?')}: {summary.get('verdict', '')}); skipped")
            previous = directory
            continue
        if state == "resume":
            ignored = differing(dropped, directory)
            if ignored:
                runner.log(f"{name}: a resume keeps the stored config; ignored: {' '.join(ignored)}")
            command = [chute, "resume", str(directory / "checkpoint.bin")] + with_sets(kept)
        else:
            command = [chute, "run", str(example), "--set", f"run.tilt={tilt:g}", "--set",
                       f"output.directory={directory}"]
            if args.hysteresis and previous is not None:
                # The previous run's final state (particles, velocities, spins, contact history).
                command += ["--set", 'scene.start="checkpoint"', "--set",
                            f'scene.checkpoint="{previous / "checkpoint.bin"}"']
            elif args.hysteresis and step > 0:
                runner.log(f"{name}: the previous step did not finish; the loop stops here")
                failures.append(name)
                break
            command += with_sets(args.set)
        rc = runner.execute(command)
        if rc == 130 or runner.stopping:
            runner.log(f"{name}: interrupted (exit {rc}); run the same command again to resume")
            return 130
        if rc != 0:
            runner.log(f"{name}: chute exited with {rc} ({'the state went bad' if rc == 3 else 'an error'})")
            failures.append(name)
            previous = None
            if args.hysteresis:
                break
            continue
        previous = directory
    if failures:
        runner.log("failed: " + ", ".join(failures))
        return 1
    return 0


# ---------------------------------------------------------------------------------------------
# figures


def load_runs(roots: list[str], skipped: list[str]) -> list[ca.Run]:
    runs = []
    for root in roots:
        if not Path(root).is_dir():
            raise UsageError(f"{root}: not a directory")
        runs += ca.find_runs(root, skipped)
    return runs


def parse_measured(text: str | None) -> ca.Measured | None:
    if text is None:
        return None
    parts = text.split(",")
    try:
        return ca.Measured(float(parts[0]), float(parts[1]) if len(parts) > 1 else 0.0)
    except ValueError:
        raise UsageError(f"{text!r}: expected DEG or DEG,ERR") from None


def colours(n: int):
    import matplotlib.pyplot as plt
    cmap = plt.get_cmap("viridis")
    return [cmap(0.9 * k / max(n - 1, 1)) for k in range(n)]


def profile_band(ax, height, value, err, colour, label):
    """A depth profile, height on the vertical axis, with a shaded +- error band."""
    ok = ca.np.isfinite(height) & ca.np.isfinite(value)
    height, value, e = height[ok], value[ok], ca.np.nan_to_num(err[ok])
    ax.plot(value, height, color=colour, label=label, lw=1.2)
    ax.fill_betweenx(height, value - e, value + e, color=colour, alpha=0.25, lw=0)


@functools.lru_cache(maxsize=None)
def last_checkpoint(directory: Path):
    """A run's last state, its checkpoint live or saved (xz), read once per process; None without
    a readable one."""
    for name in ("checkpoint.bin", "checkpoint.bin.xz"):
        if (directory / name).exists():
            try:
                return ca.read_checkpoint(directory / name)
            except (OSError, ValueError, KeyError):
                return None
    return None


def order_profile(directory: Path):
    """A 2D run's last state in 1 d slices above the base top (chute_analysis.height_profile):
    (slice centres, mean |psi_6| of the mobile disks, with the base's disks as their neighbours
    too, mean v_x), over the slices that hold at least half a row of disks; None without a
    readable checkpoint or disks."""
    c = last_checkpoint(directory)
    if c is None or c.dimension != 2:
        return None
    mobile = ~c.columns["frozen"].astype(bool)
    if not mobile.any():
        return None
    p = ca.height_profile(c, width=1.0)
    used = p["count"] >= max(1.0, 0.5 * c.length_x / float(ca.np.median(2.0 * c.columns["radius"][mobile])))
    return p["z"][used], p["psi6"][used], p["vx"][used]


def figure_2d_order(analyses, out: Path):
    """fig5: 2D runs' triangular order and velocity against height in their last states."""
    import matplotlib.pyplot as plt
    runs = sorted((a.run for a in analyses if a.run.dimension == 2), key=lambda r: r.tilt)
    profiles = [(r, order_profile(r.directory)) for r in runs]
    profiles = [(r, p) for r, p in profiles if p is not None]
    if not profiles:
        return
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.6))
    for (r, (height, order, speed)), colour in zip(profiles, colours(len(profiles))):
        label = f"{r.tilt:g} deg ({r.directory.name})"
        axes[0].plot(order, height, color=colour, lw=1.2, label=label)
        axes[1].plot(speed, height, color=colour, lw=1.2, label=label)
    axes[0].set_xlabel("mean |psi_6| in 1 d slices")
    axes[0].set_xlim(0, 1.02)
    axes[1].set_xlabel("v_x / sqrt(g d)")
    axes[1].set_xscale("symlog", linthresh=1.0)
    for ax in axes:
        ax.set_ylabel("height above the base, z / d")
        ax.set_ylim(bottom=0)
    axes[1].legend(fontsize=7)
    fig.suptitle("2D: triangular order and velocity of each run's last state")
    fig.tight_layout()
    fig.savefig(out / "fig5_2d_order.png", dpi=150)
    plt.close(fig)


def figure_profiles(by_dim, out: Path):
    import matplotlib.pyplot as plt
    dims = sorted(by_dim)
    fig, axes = plt.subplots(len(dims), 2, figsize=(9, 4.2 * len(dims)), squeeze=False)
    for row, dim in enumerate(dims):
        analyses = by_dim[dim]
        for a, colour in zip(analyses, colours(len(analyses))):
            p, base = a.run.profiles, a.run.base_top
            height = p.z - base
            label = f"{a.run.tilt:g} deg"
            profile_band(axes[row, 0], height, p["phi"], p.error("phi"), colour, label)
            profile_band(axes[row, 1], height, p["v_x"], p.error("v_x"), colour, label)
        axes[row, 0].set_xlabel("packing fraction phi")
        axes[row, 1].set_xlabel("v_x / sqrt(g d)")
        for ax in axes[row]:
            ax.set_ylabel("height above the base, z / d")
            ax.set_title(f"{dim}D")
            ax.set_ylim(bottom=0)
        axes[row, 0].set_xlim(0, 1.0 if dim == 2 else 0.75)
        axes[row, 1].legend(fontsize=8)
    fig.suptitle("Fig. 1: density and velocity profiles")
    fig.tight_layout()
    fig.savefig(out / "fig1_profiles.png", dpi=150)
    plt.close(fig)


# The runs a phi(theta) fit takes: the tilt series from loose starts, and with it the flows
# lowered from a flowing state until they stop and those raised from one (a steady flow's phi
# should not depend on how it was reached above theta_r; the paper finds no hysteresis in 3D).
SERIES_LOOSE = "loose starts"
SERIES_FLOWING = "loose starts, lowered and raised flows"


@dataclass
class TiltFit:
    """One fit of bulk phi against tilt: the dimension, the runs it took, its form
    (chute_analysis.PHI_TILT_FORMS), the fit (None when it could not be made), the tilts of its
    points (lowered flows marked "L", raised ones "R"), and notes."""
    dimension: int
    series: str
    form: str
    fit: object
    note: str = ""
    points: str = ""


# Below this chi^2 probability a form is called rejected by the points (with their block errors).
REJECTED_P = 0.01


def tilt_fits(by_dim, theta_r: dict, series: str, no_theta_r: str, marks=None) -> list:
    """phi(theta) fits of each dimension's runs: the paper's form (2D: the vertex form, Eq. 9; 3D: a
    line at the theta_r given, Eq. 10; `no_theta_r` says why there is none) and, in 3D, the vertex
    form too, which the data may prefer to the paper's approximate line. Each fit notes when its
    chi^2 rejects the form and when a fitted theta_r lies outside the theta_r given. `marks`: id
    of an analysis -> the letter its tilt is listed with."""
    from scipy.stats import chi2 as chi2_distribution
    fits = []
    for dim, analyses in sorted(by_dim.items()):
        pts = sorted(((a.run.tilt, a.phi, (marks or {}).get(id(a), "")) for a in analyses
                      if math.isfinite(a.phi.value)), key=lambda p: (p[0], p[2]))
        tilts, phi, err = [t for t, _, _ in pts], [m.value for _, m, _ in pts], [m.error for _, m, _ in pts]
        listed = ", ".join(f"{t:g}{mark}" for t, _, mark in pts)
        tr = theta_r.get(dim)
        for form in ("vertex",) if dim == 2 else ("line", "vertex"):
            if form == "line" and (tr is None or not math.isfinite(tr.value)):
                fits.append(TiltFit(dim, series, form, None, no_theta_r, listed))
                continue
            try:
                fit = ca.fit_phi_tilt(tilts, phi, err, dim, tr, form)
            except (ValueError, RuntimeError) as e:
                fits.append(TiltFit(dim, series, form, None, f"fit failed: {e}", listed))
                continue
            notes = []
            if fit.dof > 0 and chi2_distribution.sf(fit.chi2, fit.dof) < REJECTED_P:
                notes.append(f"rejected: chi2 {fit.chi2:.3g} on {fit.dof} dof, probability below {REJECTED_P:g}")
            if form == "vertex" and tr is not None and math.isfinite(tr.value) \
                    and abs(fit["theta_r"].value - tr.value) > max(tr.error, fit["theta_r"].error):
                notes.append(f"its theta_r lies outside {tr.text(2)}")
            fits.append(TiltFit(dim, series, form, fit, "; ".join(notes), listed))
    return fits


def points(ax, analyses, attr, marker="o-", face="k", label=None):
    """One RunAnalysis Measured attribute against tilt, with error bars."""
    if not analyses:
        return
    ordered = sorted(analyses, key=lambda a: a.run.tilt)
    t = [a.run.tilt for a in ordered]
    m = [getattr(a, attr) for a in ordered]
    ax.errorbar(t, [x.value for x in m], yerr=[x.error for x in m], fmt=marker, color="k", mfc=face, ms=4, lw=0.8,
                capsize=2, label=label)


def figure_tilt_dependence(by_dim, lowered, raised, fits, out: Path):
    """Bulk phi, the anomaly and sigma_yy/sigma_zz against tilt: the loose starts filled, the
    lowered flows open circles, the raised flows open squares; every phi(theta) fit made."""
    import matplotlib.pyplot as plt
    dims = sorted(set(by_dim) | set(lowered) | set(raised))
    fig, axes = plt.subplots(3, len(dims), figsize=(4.8 * len(dims), 9), squeeze=False)
    styles = {(SERIES_LOOSE, "line"): ("--", "C0"), (SERIES_LOOSE, "vertex"): ("-.", "C2"),
              (SERIES_FLOWING, "line"): (":", "C1"), (SERIES_FLOWING, "vertex"): ("-", "C3")}
    for col, dim in enumerate(dims):
        loose, down, up = by_dim.get(dim, []), lowered.get(dim, []), raised.get(dim, [])
        for row, attr in enumerate(("phi", "anomaly", "yy_ratio")):
            if attr == "yy_ratio" and dim == 2:
                continue
            points(axes[row, col], loose, attr, "o", "k", SERIES_LOOSE)
            points(axes[row, col], down, attr, "o", "none", "lowered flows")
            points(axes[row, col], up, attr, "s", "none", "raised flows")
        ax = axes[0, col]
        tilts = [a.run.tilt for a in loose + down + up]
        drawn = [f for f in fits if f.dimension == dim and f.fit is not None]
        for f in drawn:
            grid = ca.np.linspace(min(tilts) - 1, max(tilts) + 1, 100)
            line, colour = styles[(f.series, f.form)]
            ax.plot(grid, f.fit(grid), line, color=colour, lw=1,
                    label=f"{f.series}, {f.form}: phi_max {f.fit['phi_max'].text(3)}, "
                          f"chi2/dof {f.fit.reduced_chi2:.3g}")
        notes = [f"{f.series}, {f.form}: {f.note}" for f in fits if f.dimension == dim and f.fit is None]
        if notes:
            ax.text(0.02, 0.04, "\n".join(notes), transform=ax.transAxes, fontsize=5)
        ax.legend(fontsize=5, loc="upper right")
        ax.set_ylabel("bulk phi")
        ax.set_title(f"{dim}D")
        axes[1, col].axhline(0, color="0.6", lw=0.5)
        axes[1, col].set_ylabel("(sigma_xx - sigma_zz) / sigma_zz")
        if dim == 3:
            axes[2, col].set_ylabel("sigma_yy / sigma_zz")
        else:
            axes[2, col].set_axis_off()
            axes[2, col].text(0.5, 0.5, "sigma_yy: 3D only", ha="center", transform=axes[2, col].transAxes)
        for ax in axes[:, col]:
            ax.set_xlabel("tilt theta (deg)")
    fig.suptitle("Fig. 2: tilt dependence in the bulk")
    fig.tight_layout()
    fig.savefig(out / "fig2_tilt_dependence.png", dpi=150)
    plt.close(fig)


def figure_gap_angle(by_dim, out: Path):
    import matplotlib.pyplot as plt
    dims = sorted(by_dim)
    fig, axes = plt.subplots(len(dims), 2, figsize=(10, 4.2 * len(dims)), squeeze=False)
    for row, dim in enumerate(dims):
        analyses = by_dim[dim]
        ax = axes[row, 0]
        for a, colour in zip(analyses, colours(len(analyses))):
            p, base, surface = a.run.profiles, a.run.base_top, a.run.surface_height
            shown = (p.z >= a.bulk_bounds[0]) & (p.z <= surface) & ca.np.isfinite(a.gap)
            ax.errorbar(p.z[shown] - base, a.gap[shown], yerr=a.gap_err[shown], fmt="o", ms=3, color=colour,
                        capsize=1, lw=0.6, label=f"{a.run.tilt:g} deg")
            if a.gap_fit is not None:
                z = ca.np.linspace(a.bulk_bounds[0], surface, 200)
                ax.plot(z - base, a.gap_fit(z), ":" if a.gap_fit.at_bounds else "-", color=colour, lw=1)
        ax.set_xlabel("height above the base, z / d")
        ax.set_ylabel("gap angle theta_MC - theta (deg)")
        ax.set_title(f"{dim}D: gap angle against height (dotted: fit at a bound)", fontsize=10)
        ax.legend(fontsize=7)
        ax = axes[row, 1]
        fitted = [a for a in analyses if a.gap_fit is not None and not a.gap_fit.at_bounds]
        for key, label, colour in (("surf", "surface", "C3"), ("bulk", "bulk", "C0")) if fitted else ():
            m = [a.gap_fit[key] for a in fitted]
            ax.errorbar([a.run.tilt for a in fitted], [x.value for x in m], yerr=[x.error for x in m], fmt="o-",
                        color=colour, ms=4, lw=0.8, capsize=2, label=f"delta_theta {label} (fit)")
        ax.axhline(0, color="0.6", lw=0.5)
        ax.set_xlabel("tilt theta (deg)")
        ax.set_ylabel("gap angle (deg)")
        ax.set_title(f"{dim}D: fitted surface and bulk gap angles")
        if fitted:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no fit with its parameters off their bounds", ha="center", transform=ax.transAxes)
    fig.suptitle("Fig. 3: Mohr-Coulomb gap angle")
    fig.tight_layout()
    fig.savefig(out / "fig3_gap_angle.png", dpi=150)
    plt.close(fig)


def figure_bagnold(by_dim, out: Path):
    import matplotlib.pyplot as plt
    dims = sorted(by_dim)
    fig, axes = plt.subplots(len(dims), 1, figsize=(6, 4.2 * len(dims)), squeeze=False)
    for row, dim in enumerate(dims):
        ax = axes[row, 0]
        analyses = by_dim[dim]
        for a, colour in zip(analyses, colours(len(analyses))):
            p = a.run.profiles
            s, g = p["sigma_xz"], p["shear_rate"]
            other = ~a.bagnold_slices & ca.np.isfinite(g) & (p.z < a.run.surface_height)
            ax.plot(s[other], g[other], "o", mfc="none", ms=3, color=colour, alpha=0.5)
            use = a.bagnold_slices
            ax.errorbar(s[use], g[use], xerr=p.error("sigma_xz")[use], yerr=p.error("shear_rate")[use], fmt="o",
                        ms=3, color=colour, capsize=1, lw=0.6, label=f"{a.run.tilt:g} deg")
            if a.bagnold is not None and use.any():
                grid = ca.np.linspace(0, ca.np.nanmax(s[use]) * 1.05, 200)
                ax.plot(grid, a.bagnold(grid), ":" if a.bagnold.at_bounds else "--", color=colour, lw=1)
        form = "a sqrt(sigma_xz - s0)" if dim == 2 else "a sqrt(sigma_xz)"
        ax.set_title(f"{dim}D: gamma_dot = {form}; filled: the bulk slices fitted\n"
                     "dashed: fits; dotted: a parameter at its bound", fontsize=9)
        ax.set_xlabel("shear stress sigma_xz (m g / d^2)")
        ax.set_ylabel("shear rate dv_x/dz (sqrt(g/d))")
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 4: shear rate against shear stress")
    fig.tight_layout()
    fig.savefig(out / "fig4_bagnold.png", dpi=150)
    plt.close(fig)


def fmt(m: ca.Measured, digits: int = 4) -> str:
    return m.text(digits)


def fit_value(fit: ca.Fit | None, name: str) -> ca.Measured:
    if fit is None or (name not in fit.names and name not in fit.fixed):
        return ca.NOT_MEASURED
    return fit[name]


RUN_COLUMNS = ("dimension", "tilt", "flow_state", "steps", "base_top", "surface_height", "bulk_lo", "bulk_hi",
               "phi", "anomaly", "yy_ratio", "psi6_global", "gap_bulk_mean", "gap_bulk_fit", "gap_surf_fit", "gap_decay",
               "gap_chi2_dof", "gap_rho", "gap_pinned", "bagnold_a", "bagnold_s0", "bagnold_B", "bagnold_chi2_dof",
               "bagnold_pinned", "layer_base", "layer_surface", "layer_decay", "layer_decay_chi2_dof", "directory")


@functools.lru_cache(maxsize=None)  # the tables and the figures' notes ask for it run by run
def final_order(directory: Path) -> float:
    """2D: |mean psi_6| of the bulk in the run's last state (its checkpoint, live or saved), else
    at its last recorded checkpoint (base_layer.csv); nan where neither holds it."""
    c = last_checkpoint(directory)
    if c is not None:
        try:
            order = ca.checkpoint_order(c)
        except ValueError:  # not a 2D state
            return math.nan
        return order.global_ if order else math.nan
    path = directory / "base_layer.csv"
    try:
        b = ca.read_base_layer(path) if path.exists() else {}
    except (OSError, ValueError):
        return math.nan
    return float(b["psi6_global"][-1]) if "psi6_global" in b and len(b["psi6_global"]) else math.nan


def run_row(a: ca.RunAnalysis) -> dict:
    """One run's derived numbers; each Measured becomes name and name_err."""
    r = a.run
    a_fit = fit_value(a.bagnold, "a")
    # sigma_xz = B gamma_dot^2, B = 1/a^2, error 2 B err(a)/a.
    b = (ca.Measured(1 / a_fit.value**2, 2 * a_fit.error / a_fit.value**3) if math.isfinite(a_fit.value) and
         a_fit.value > 0 else ca.NOT_MEASURED)
    layers = ca.boundary_layers(r.profiles, r.base_top, r.surface_height, a.phi.value)
    return {"dimension": r.dimension, "tilt": r.tilt, "flow_state": r.flow_state, "steps": r.summary.get("steps"),
            "base_top": r.base_top, "surface_height": r.surface_height, "bulk_lo": a.bulk_bounds[0],
            "bulk_hi": a.bulk_bounds[1], "phi": a.phi, "anomaly": a.anomaly, "yy_ratio": a.yy_ratio,
            "psi6_global": final_order(r.directory) if r.dimension == 2 else math.nan, "gap_bulk_mean": a.gap_bulk_mean, "gap_bulk_fit": fit_value(a.gap_fit, "bulk"),
            "gap_surf_fit": fit_value(a.gap_fit, "surf"), "gap_decay": fit_value(a.gap_fit, "decay"),
            "gap_chi2_dof": a.gap_fit.reduced_chi2 if a.gap_fit else math.nan,
            "gap_rho": a.gap_fit.correlation if a.gap_fit else math.nan,
            "gap_pinned": " ".join(a.gap_fit.at_bounds) if a.gap_fit else "", "bagnold_a": a_fit,
            "bagnold_s0": fit_value(a.bagnold, "s0") if r.dimension == 2 else ca.NOT_MEASURED, "bagnold_B": b,
            "bagnold_chi2_dof": a.bagnold.reduced_chi2 if a.bagnold else math.nan,
            "bagnold_pinned": " ".join(a.bagnold.at_bounds) if a.bagnold else "", "layer_base": layers.base,
            "layer_surface": layers.surface, "layer_decay": fit_value(layers.surface_decay, "length"),
            "layer_decay_chi2_dof": layers.surface_decay.reduced_chi2 if layers.surface_decay else math.nan,
            "directory": str(r.directory)}


def cell(text) -> str:
    """Text for a Markdown table cell: its own bars (|<psi_6>|) escaped, so they split no cell."""
    return str(text).replace("|", "\\|")


def layer_text(r: dict) -> str:
    """The base and surface layers of a run row (two cells); n/a without a bulk plateau."""
    if math.isnan(r["layer_base"]):
        return "n/a | n/a"
    return f"{r['layer_base']:.2f} | {r['layer_surface']:.2f}"


def run_table(dim: int, rows: list) -> list:
    """derived.md's table of one dimension's runs. A 2D run whose last state is one crystal gets no
    fits (a lattice has no Bagnold profile, and its gap angle is the lattice's)."""
    order = " bulk \\|<psi_6>\\| |" if dim == 2 else ""  # the triangular order of disks
    md = [f"## {dim}D runs", "",
          f"| run | tilt | state | steps | bulk phi | (sxx-szz)/szz | syy/szz |{order} gap bulk (mean) "
          "| gap bulk (fit) | gap surf (fit) | decay length | gap chi2/dof (rho) | Bagnold a | Bagnold s0 "
          "| Bagnold chi2/dof |",
          "|---" * (15 + (dim == 2)) + "|"]
    pinned = crystal_rows = False
    for r in rows:
        crystal = is_crystal(dim, r["psi6_global"])
        crystal_rows = crystal_rows or crystal
        gap = "*" if r["gap_pinned"] and not crystal else ""
        bag = "*" if r["bagnold_pinned"] and not crystal else ""
        pinned = pinned or bool(gap or bag)
        psi6 = "" if dim == 3 else " n/a |" if math.isnan(r["psi6_global"]) else f" {r['psi6_global']:.3f} |"
        if crystal:
            fits = "crystal | crystal | crystal | - | crystal | crystal | -"
        else:
            fits = (f"{fmt(r['gap_bulk_fit'], 2)}{gap} | {fmt(r['gap_surf_fit'], 2)}{gap} | "
                    f"{fmt(r['gap_decay'], 2)}{gap} | {r['gap_chi2_dof']:.2f} ({r['gap_rho']:.2f}) | "
                    f"{fmt(r['bagnold_a'], 3)}{bag} | {fmt(r['bagnold_s0'], 2)}{bag} | "
                    f"{r['bagnold_chi2_dof']:.2f}")
        md.append(f"| {Path(r['directory']).name} | {r['tilt']:g} | {r['flow_state']} | {r['steps'] or 0:,} | "
                  f"{fmt(r['phi'])} | {fmt(r['anomaly'])} | {fmt(r['yy_ratio'], 3)} |{psi6} "
                  f"{fmt(r['gap_bulk_mean'], 2)} | {fits} |")
    md.append("")
    if pinned:
        md += ["\\* a fit parameter sits at its bound (derived.csv: gap_pinned, bagnold_pinned): not a measurement.",
               ""]
    if crystal_rows:
        md += [f"crystal: the last state is one crystal (bulk \\|<psi_6>\\| at least {CRYSTAL_ORDER:g}); its "
               "profiles are a lattice's, so no fit is made (derived.csv keeps the numbers).", ""]
    return md


def layer_table(rows: list) -> list:
    """derived.md's boundary layers of the flowing runs (not crystals, not stopped states)."""
    md = ["## Boundary layers", "",
          f"Where phi is off the bulk's by more than {100 * ca.LAYER_TOLERANCE:g} % of it and {ca.LAYER_SIGMAS:g} slice "
          f"errors, counted from each wall inward until {ca.LAYER_GAP_SLICES} slices in a row are not "
          "(chute_analysis.boundary_layers): base layer from the base top to the centre of its last slice, "
          "surface layer from the centre of its last slice to the surface (0: no slice next to the base off; "
          "the 3D base top lies between slice centres). The surface layer's deficit (bulk - phi) / bulk is "
          "fitted by amplitude exp(-(surface - z) / length) over its slices: the length does not depend on "
          "where between slices the surface falls. n/a: the middle of the layer is off the bulk too.", "",
          "| run | dimension | tilt | state | steps | base layer | surface layer | surface decay length "
          "| its chi2/dof |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["flow_state"] == "stopped" or is_crystal(r["dimension"], r["psi6_global"]):
            continue
        md.append(f"| {Path(r['directory']).name} | {r['dimension']}D | {r['tilt']:g} | {r['flow_state']} | "
                  f"{r['steps'] or 0:,} | {layer_text(r)} | {fmt(r['layer_decay'], 2)} | "
                  f"{r['layer_decay_chi2_dof']:.2f} |")
    return md + [""]


def fit_note(f) -> str:
    """A phi(theta) fit's note, naming a fit through as many tilts as it has parameters (chi2/dof nan)."""
    if f.note or f.fit is None or math.isfinite(f.fit.reduced_chi2):
        return f.note
    return "no dof: as many tilts as parameters, so no chi2 test"


def write_tables(analyses, fits, brackets, notes, out: Path, definitions=(), replicas=(), laws=()):
    rows = [run_row(a) for a in analyses]
    header = []
    for c in RUN_COLUMNS:
        header += [c, c + "_err"] if any(isinstance(r[c], ca.Measured) for r in rows) else [c]
    with (out / "derived.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            cells = []
            for c in RUN_COLUMNS:
                v = r[c]
                cells += [f"{v.value:.6g}", f"{v.error:.6g}"] if isinstance(v, ca.Measured) else [
                    f"{v:.6g}" if isinstance(v, float) else v]
            w.writerow(cells)
    md = ["# Derived numbers (tools/study.py figures)", "",
          "Units d, m, g; angles in degrees. Errors: see tools/chute_analysis.py (bulk means: the mean slice "
          "error, an upper bound; bulk phi, (sxx-szz)/szz and syy/szz over the default bulk: the driver's "
          "block errors; fits: covariance, scaled by "
          "sqrt(chi2/dof) when above 1).", ""]
    for dim in sorted({a.run.dimension for a in analyses}):
        md += run_table(dim, [r for r in rows if r["dimension"] == dim])
    md += layer_table(rows)
    md += ["## Fits of bulk phi against tilt", "",
           "vertex: phi_max - c (theta - theta_r)^2, all three fitted (Eq. 9); line: phi_max - c (theta - theta_r) "
           "at the theta_r given (Eq. 10), its error carried into phi_max.", "",
           "| dimension | runs | tilts (L: lowered, R: raised) | form | phi_max | c | theta_r | chi2/dof | note |",
           "|---|---|---|---|---|---|---|---|---|"]
    for f in fits:
        given = " (given)" if f.fit is not None and "theta_r" in f.fit.fixed else ""
        md.append(f"| {f.dimension}D | {f.series} | {f.points} | {f.form} | {fmt(fit_value(f.fit, 'phi_max'))} | "
                  f"{fmt(fit_value(f.fit, 'c'), 5)} | {fmt(fit_value(f.fit, 'theta_r'), 2)}{given} | "
                  f"{f.fit.reduced_chi2 if f.fit else math.nan:.3g} | {fit_note(f)} |")
    md += ["", "## Angle of repose and largest stable tilt (from the runs' flow states)", "",
           "| dimension | tilts: state | theta_r in | theta_max in |", "|---|---|---|---|"]
    for dim, (states, repose, largest) in sorted(brackets.items()):
        listed = ", ".join(f"{t:g}: {s}" for t, s in states)
        md.append(f"| {dim}D | {listed} | {repose.text()} | {largest.text()} |")
    if definitions:
        md += ["", "## theta_r and theta_max by the paper's definitions", "",
               "| dimension | definition | runs | result |", "|---|---|---|---|"]
        md += [f"| {d} | {cell(what)} | {cell(runs)} | {cell(result)} |" for d, what, runs, result in definitions]
    if replicas:
        md += ["", "## Replicas (different seeds)", "",
               "| dimension | tilt | quantity | runs | mean (error from the scatter) | scatter / block error |",
               "|---|---|---|---|---|---|"]
        md += [f"| {d}D | {t:g} | {q} | {n} | {fmt(m)} | {r:.2f} |" for d, t, q, n, m, r in replicas]
    if laws:
        md += ["", "## 3D linear against Hertz (same tilt and cell)", "",
               "| tilt | runs (Hertz, linear) | bulk phi H, L | (sxx-szz)/szz H, L | syy/szz H, L "
               "| bulk shear rate H / L | surface v_x H / L |", "|---|---|---|---|---|---|---|"]
        md += [f"| {t:g} | {h.run.directory.name}, {lin.run.directory.name} | {fmt(h.phi)}, {fmt(lin.phi)} | "
               f"{fmt(h.anomaly)}, {fmt(lin.anomaly)} | {fmt(h.yy_ratio, 3)}, {fmt(lin.yy_ratio, 3)} | "
               f"{fmt(shear, 3)} | {fmt(speed, 3)} |" for t, h, lin, shear, speed in laws]
    if notes:
        md += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    (out / "derived.md").write_text("\n".join(md) + "\n")


PAPER_SHAPE = {3: "hertz", 2: "linear"}   # the contact law of the paper's results in each dimension


def main_series(runs) -> list:
    """The runs of each dimension's tilt series: from a loose start, seed 1, the paper's law of
    the dimension (Table I: Hertz in 3D, linear in 2D) at k_n = 2e5, and the most common size; the
    others (lowered or raised states, replicas, robustness runs, the other law) are tabulated but
    kept out of the loose-start fits and brackets (lowered flows join a fit of their own:
    lowered_flows)."""
    def size(r):
        scene = r.config.get("scene", {})
        return (r.dimension, ca.mobile_count(r.config), scene.get("length_x"), scene.get("length_y"))

    def plain(r):
        scene, contact = r.config.get("scene", {}), r.config.get("contact", {})
        return (scene.get("start", "loose") == "loose" and int(scene.get("seed", 1)) == 1
                and float(contact.get("k_n", 2e5)) == 2e5
                and contact.get("shape", PAPER_SHAPE[r.dimension]) == PAPER_SHAPE[r.dimension])

    candidates = [r for r in runs if plain(r)]
    common = {}
    for r in candidates:
        common[size(r)] = common.get(size(r), 0) + 1
    best = {}
    for key, n in common.items():
        if n > best.get(key[0], (None, 0))[1]:
            best[key[0]] = (key, n)
    return [r for r in candidates if size(r) == best[r.dimension][0]]


def lowering_chains(plan, runs) -> list:
    """Each chain of the plan (None: no plan) with its finished lowering steps in the order run:
    (chain, [Run])."""
    if plan is None:
        return []
    by_name = {r.directory.name: r for r in runs}
    return [(item, [by_name[u.name] for u in chain_units(item) if u.role == "lower" and u.name in by_name
                    and by_name[u.name].status == "finished"])
            for item in plan.order if isinstance(item, Chain)]


def paper_definitions(runs, brackets, chains) -> list:
    """Rows (dimension, definition, runs, result) of theta_r and theta_max: from a loose start (the
    runs' flow states), by lowering a flowing state (the plan's chains, from lowering_chains), and
    by lift-off (the base layer dilating while the energy grows, from each run's base_layer.csv)."""
    rows = []
    for dim, (states, repose, largest) in sorted(brackets.items()):
        rows.append((f"{dim}D", "theta_r, loose start: (highest stopped, lowest not stopping]",
                     ", ".join(f"{t:g}" for t, state in states if not state.endswith("(raised)")), repose.text()))
    by_name = {r.directory.name: r for r in runs}
    for chain, steps in chains:
        bracket, chain_notes = ca.bracket_lowering([(r.tilt, r.flow_state) for r in steps])
        listed = ", ".join(f"{r.tilt:g}: {r.flow_state}" for r in steps) or "none finished"
        rows.append((chain.scene.upper(), f"theta_r, lowering {chain.name} from {chain.source}", listed,
                     bracket.text() + ("; " + "; ".join(chain_notes) if chain_notes else "")))
        rows += restart_rows(chain, by_name)
    for r in runs:
        path = r.directory / "base_layer.csv"
        if not path.exists() or r.tilt < 24:
            continue
        b = ca.read_base_layer(path)
        lifted, why = ca.lift_off(b["step"], b["ke_per_particle"], b["phi_base_layer"], b["phi_bulk"])
        if r.flow_state == "lifted_off":  # the driver's test, on its detector window, decides
            verdict = "lift-off (the driver's test on its last window); " + (
                "base_layer.csv agrees: " if lifted else "base_layer.csv's quarters alone would not say so: ")
        else:
            verdict = "lift-off: " if lifted else "no lift-off: "
        rows.append((f"{r.dimension}D", f"theta_max, lift-off at {r.tilt:g} ({r.directory.name})",
                     f"{resumable(r)}, {r.flow_state}", verdict + why))
    return rows


def raised_flow_runs(plan, runs, main, notes) -> list:
    """The finished runs the plan (None: no plan) raises from a flow (study_state.raised_runs) that
    did start from a checkpoint; one run from a loose start instead stays a loose start, noted."""
    planned = {u.name for u in study_state.raised_runs(plan)} if plan is not None else set()
    loose = {r.directory.name for r in main}
    notes += [f"{n}: planned as raised from a flow, run from a loose start: a loose start here"
              for n in sorted(planned & loose)]
    return [r for r in runs if r.directory.name in planned - loose
            and r.config.get("scene", {}).get("start") == "checkpoint"]


def tilt_brackets(runs, main, raised, notes) -> tuple[dict, dict]:
    """Per dimension: (its tilts and flow states, theta_r bracketed by the loose starts, theta_max
    by the loose starts and the raised flows), and theta_r's estimate from that bracket."""
    brackets, theta_r = {}, {}
    for dim in sorted({r.dimension for r in runs}):
        pairs = [(r.tilt, r.flow_state) for r in main if r.dimension == dim]
        up = [(r.tilt, r.flow_state) for r in raised if r.dimension == dim]
        repose, largest, bracket_notes = ca.bracket_tilt_series(pairs, up)
        brackets[dim] = (pairs + [(t, f"{state} (raised)") for t, state in up], repose, largest)
        theta_r[dim] = repose.estimate()
        notes += [f"{dim}D: {n}" for n in bracket_notes]
    return brackets, theta_r


CRYSTAL_ORDER = 0.9  # bulk |<psi_6>| from which a 2D state counts as one crystal


def is_crystal(dimension: int, order: float) -> bool:
    """A 2D state whose bulk |<psi_6>| (final_order) makes it one crystal."""
    return dimension == 2 and order >= CRYSTAL_ORDER


def crystallised(analyses) -> set:
    """ids of the 2D analyses whose last state is a crystal (final_order)."""
    return {id(a) for a in analyses  # 3D states are not read
            if a.run.dimension == 2 and is_crystal(a.run.dimension, final_order(a.run.directory))}


def lowered_flows(chains, analyses):
    """The analysed lowering steps before each chain's stop, by dimension (in the analysed flow
    states, drifting ones too, as for the loose starts), and theta_r by lowering of each dimension
    (the first chain of it that brackets theta_r)."""
    lowered, theta_r = {}, {}
    analysed = {id(a.run): a for a in analyses}
    for _, steps in chains:
        if not steps:
            continue
        estimate = ca.bracket_lowering([(r.tilt, r.flow_state) for r in steps])[0].estimate()
        if math.isfinite(estimate.value):
            theta_r.setdefault(steps[0].dimension, estimate)
        for r in steps:
            if r.flow_state == "stopped":
                break
            if id(r) in analysed:
                lowered.setdefault(r.dimension, []).append(analysed[id(r)])
    return lowered, theta_r


def resumable(r: ca.Run) -> str:
    """A run's status as `study.py status` names it: one that a signal ended, or one saved or
    killed mid-run (its metadata still says running, no chute runs it), goes on from its
    checkpoint."""
    if r.status == "interrupted":
        return "resumable"
    if r.status == "running":
        pid = study_state.read_pid(r.directory / "chute.pid")
        if pid is None or not study_state.chute_alive(pid, r.directory):
            return "resumable"
    return r.status


FRONT_PANELS = 6


def front_rank(r: ca.Run, restarts: set) -> tuple:
    """fig6's order: the chains' restarts and holds from a stopped state first (the paper's
    dilation front), then runs that lifted off, then the rest; by name within each."""
    first = 0 if r.directory.name in restarts else 1 if r.flow_state == "lifted_off" else 2
    return first, r.dimension, r.directory.name


def figure_fronts(runs_all, restarts: set, out: Path, notes: list) -> bool:
    """fig6: the layer through time in the runs whose height_profiles.csv holds at least three
    profiles: mean |psi_6| in 2D (a crystal melting from the base, or forming), the packing
    fraction in 3D (a base layer dilating before lift-off), slice by slice against the step. False,
    with a note, when no run has three profiles yet."""
    import matplotlib.pyplot as plt
    series = []
    (out / "fig6_fronts.png").unlink(missing_ok=True)  # never an old picture beside new tables
    for r in sorted(runs_all, key=lambda r: front_rank(r, restarts)):
        path = r.directory / study_state.HEIGHT_PROFILES
        if path.exists():
            p = ca.read_height_profiles(path)
            if len(p["step"]) >= 3:
                series.append((r, p))
    if len(series) > FRONT_PANELS:
        notes.append(f"fig6 shows the first {FRONT_PANELS} of the runs with height profiles; also recorded: "
                     + ", ".join(r.directory.name for r, _ in series[FRONT_PANELS:]))
        series = series[:FRONT_PANELS]
    if not series:
        notes.append(f"fig6_fronts.png not written: no run below the roots has a {study_state.HEIGHT_PROFILES} "
                     "with three profiles or more (the record keeps one per 5e5 steps)")
        return False
    fig, axes = plt.subplots(1, len(series), figsize=(3.2 * len(series) + 1.0, 4.2), squeeze=False)
    for ax, (r, p) in zip(axes[0], series):
        name, label, limits = ("psi6", "mean |psi_6|", (0.0, 1.0)) if r.dimension == 2 else ("phi", "phi", (0.45, 0.62))
        mesh = ax.pcolormesh(p["step"] / 1e6, p["z"], p[name].T, shading="nearest", vmin=limits[0], vmax=limits[1])
        fig.colorbar(mesh, ax=ax, label=label)
        ax.set_title(f"{r.dimension}D {r.tilt:g} deg ({r.directory.name})", fontsize=8)
        ax.set_xlabel("step / 1e6")
        ax.set_ylabel("height above the base, z / d")
    fig.suptitle("The layer through time, in 2 d slices")
    fig.tight_layout()
    fig.savefig(out / "fig6_fronts.png", dpi=150)
    plt.close(fig)
    return True


def restart_rows(chain: Chain, by_name: dict) -> list:
    """The packing fraction across a stop and a restart: the bulk phi of the stopped state's last
    checkpoint against the first and last checkpoints of each step started from it (the raised
    steps and the hold), from their base_layer.csv (the 3D phi jump on restart; the 2D
    compaction)."""
    rows, steps = [], chain_units(chain)
    stopped = next((u for u in steps if u.role == "lower" and u.name in by_name
                    and by_name[u.name].status == "finished" and by_name[u.name].flow_state == "stopped"), None)
    if stopped is None or not (by_name[stopped.name].directory / "base_layer.csv").exists():
        return rows
    before = ca.read_base_layer(by_name[stopped.name].directory / "base_layer.csv")
    phi_stop = float(before["phi_bulk"][-1])

    def order(series, k: int) -> str:  # 2D: the bulk's |<psi_6>| beside its phi, where it was recorded
        psi = series["psi6_global"][k] if "psi6_global" in series else math.nan
        return f" (|<psi_6>| {psi:.2f})" if math.isfinite(psi) else ""

    for u in steps:
        if u.role not in ("raise", "hold") or u.name not in by_name:
            continue
        path = by_name[u.name].directory / "base_layer.csv"
        if not path.exists():
            continue
        after = ca.read_base_layer(path)
        rows.append((chain.scene.upper(), f"bulk phi: stopped at {stopped.tilt:g}, then {u.role} at {u.tilt:g}",
                     f"{resumable(by_name[u.name])}, {by_name[u.name].flow_state}",
                     f"{phi_stop:.4f}{order(before, -1)} at the stop; {after['phi_bulk'][0]:.4f}{order(after, 0)} at "
                     f"step {int(after['step'][0]):,}, {after['phi_bulk'][-1]:.4f}{order(after, -1)} at step "
                     f"{int(after['step'][-1]):,}"))
    return rows


def replica_key(a, by_name: dict):
    """The group of a run's replicas: a loose start's own cell, law and tilt; a start kicked by
    scene.perturb joins the loose start it was kicked from (its scene.checkpoint's run) at the same
    tilt, law and particle count (a stacked start is not its replica), else a group of the runs
    kicked from that source. None: not a replica (a chain step or a raised flow carries its
    source's state on unkicked)."""
    c, scene = a.run.config, a.run.config.get("scene", {})
    law = (c.get("contact", {}).get("preset"), c.get("contact", {}).get("k_n"))
    if scene.get("start", "loose") != "checkpoint":
        return (a.run.dimension, a.run.tilt, "loose", *law, ca.mobile_count(c), scene.get("length_x"))
    if not float(scene.get("perturb", 0.0)) > 0.0:
        return None
    name = Path(scene.get("checkpoint", "")).parent.name
    count = ca.mobile_count(c)  # times scene.stack
    source = by_name.get(name)
    if source is not None and source is not a:
        key = replica_key(source, by_name)
        if key is not None and key[:3] == (a.run.dimension, a.run.tilt, "loose") and key[3:6] == (*law, count):
            return key
    return (a.run.dimension, a.run.tilt, "kicked from " + name, *law, count)


def replica_rows(analyses) -> list:
    """Runs that differ only in their seed (loose starts, with the starts kicked from their states),
    grouped: (dimension, tilt, quantity, the runs, their mean, scatter / block error)."""
    by_name = {a.run.directory.name: a for a in analyses}
    groups = {}
    for a in analyses:
        key = replica_key(a, by_name)
        if key is not None:
            groups.setdefault(key, []).append(a)
    rows = []
    for key, members in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1], str(kv[0][2]))):
        # Distinct realisations: another seed, or the source and a start kicked from it.
        if len({(m.run.config.get("scene", {}).get("seed", 1), float(m.run.config.get("scene", {}).get("perturb", 0)) > 0)
                for m in members}) < 2:
            continue
        names = ", ".join(sorted(m.run.directory.name for m in members))
        for q in ("phi", "anomaly", "yy_ratio"):
            mean, ratio = ca.replica_scatter([getattr(m, q) for m in members])
            if math.isfinite(mean.value):
                rows.append((key[0], key[1], q, names, mean, ratio))
    return rows


def quotient(a: ca.Measured, b: ca.Measured) -> ca.Measured:
    """a / b with the errors combined as independent (chute_analysis.ratio; nan unless b > 0)."""
    value, error = ca.ratio(a.value, a.error, b.value, b.error)
    return ca.Measured(float(value), float(error))


def law_rows(analyses) -> list:
    """3D linear against Hertz (Table I's two 3D laws) at one tilt and cell: each law's run, and the
    ratios Hertz / linear of the bulk shear rate (the mean of dv_x/dz over the bulk slices) and of
    the surface velocity; the paper finds the shear rates differ by a global factor of about 1.35.
    A loose-start Hertz run is preferred where there are several."""
    def cell(a):
        # The particles the run held (metadata.json): a run started from another's state keeps
        # that state's cell, whatever the scene keys of its config say.
        try:
            particles = int(json.loads((a.run.directory / "metadata.json").read_text()).get("particles", -1))
        except (OSError, ValueError, TypeError):
            particles = -1
        return (a.run.tilt, particles, float(a.run.config.get("contact", {}).get("k_n", 2e5)))
    by_law = {"hertz": {}, "linear": {}}
    for a in analyses:
        shape = a.run.config.get("contact", {}).get("shape", PAPER_SHAPE[3])
        if a.run.dimension == 3 and shape in by_law:
            by_law[shape].setdefault(cell(a), []).append(a)

    def shear_rate(a):
        p = a.run.profiles
        return ca.bulk_mean(p["shear_rate"], p.error("shear_rate"), a.bulk) if "shear_rate" in p else ca.NOT_MEASURED

    def surface(a):
        s = a.run.summary
        return ca.Measured(float(s.get("surface_velocity", math.nan)), float(s.get("surface_velocity_error", 0.0)))
    rows = []
    for key in sorted(set(by_law["hertz"]) & set(by_law["linear"])):
        h = min(by_law["hertz"][key], key=lambda a: a.run.config.get("scene", {}).get("start", "loose") != "loose")
        for lin in by_law["linear"][key]:
            rows.append((key[0], h, lin, quotient(shear_rate(h), shear_rate(lin)), quotient(surface(h), surface(lin))))
    return rows


def figures(args) -> int:
    import matplotlib
    matplotlib.use("Agg")
    roots = [args.root] + ([args.root2d] if args.root2d else [])
    region = ca.BulkRegion(args.base_margin, args.surface_margin)
    states = set(s.strip() for s in args.states.split(","))
    unknown = states - set(ca.FLOW_STATES) - set(ca.DRIFTING)
    if unknown:
        raise UsageError(f"--states: unknown flow states {sorted(unknown)} (known: {', '.join(ca.FLOW_STATES + ca.DRIFTING)})")
    notes = []
    runs_all = load_runs(roots, notes)
    runs = [r for r in runs_all if r.status == "finished"]
    main = main_series(runs)
    plan = read_plan(Path(args.plan)) if args.plan else None
    raised_runs = raised_flow_runs(plan, runs, main, notes)
    brackets, theta_r = tilt_brackets(runs, main, raised_runs, notes)
    given = parse_measured(args.theta_r3d)
    if given is not None:
        theta_r[3] = given
    analyses = []
    for r in runs:
        if r.profiles is None or r.flow_state not in states:
            continue
        a = ca.analyse_run(r, region)
        notes += [f"{r.directory}: {n}" for n in a.notes]
        analyses.append(a)
    if not analyses:
        for n in notes:
            print(f"note: {n}")
        print(f"study: no finished run with profiles in the states {sorted(states)} below {', '.join(roots)}",
              file=sys.stderr)
        return 1
    by_dim = {}
    main_ids = {id(r) for r in main}
    for a in analyses:
        if id(a.run) in main_ids:
            by_dim.setdefault(a.run.dimension, []).append(a)
    others = [a for a in analyses if id(a.run) not in main_ids]
    chains = lowering_chains(plan, runs_all)
    lowered, theta_r_lowered = lowered_flows(chains, others)
    raised_ids = {id(r) for r in raised_runs}
    raised = {}
    for a in others:
        if id(a.run) in raised_ids:
            raised.setdefault(a.run.dimension, []).append(a)
    crystals = crystallised(analyses)
    dense = {dim: [a for a in group if id(a) not in crystals] for dim, group in by_dim.items()}
    if crystals:
        for group in (lowered, raised):
            for dim in group:
                group[dim] = [a for a in group[dim] if id(a) not in crystals]
        notes.append(f"crystallised (bulk |<psi_6>| at least {CRYSTAL_ORDER:g} in the last state: a lattice, "
                     "not a dense flow of Eq. 9), left out of Fig. 2 and the tilt fits: "
                     + ", ".join(a.run.directory.name for a in analyses if id(a) in crystals))
    marks = {id(a): "L" for flows in lowered.values() for a in flows}
    marks.update({id(a): "R" for flows in raised.values() for a in flows})
    if marks:
        notes.append(f"in the tilt figure (open) and the fits of {SERIES_FLOWING}: "
                     + ", ".join(a.run.directory.name for a in others if id(a) in marks))
    apart = [a for a in others if id(a) not in marks and id(a) not in crystals]
    if apart:
        notes.append("not in the figures, the tilt fits or the loose-start brackets (other start, seed, contact "
                     "or size; in the per-run tables): " + ", ".join(a.run.directory.name for a in apart))
    if given is not None:
        theta_r_lowered[3] = given
        notes.append(f"--theta-r3d {given.text(2)}: the 3D lines of both series take it")
    flowing = {dim: dense.get(dim, []) + lowered.get(dim, []) + raised.get(dim, []) for dim in set(lowered) | set(raised)}
    fits = (tilt_fits(dense, theta_r, SERIES_LOOSE, "no theta_r: give --theta-r3d, or bracket it with stopped "
                      "and flowing loose starts")
            + tilt_fits(flowing, theta_r_lowered, SERIES_FLOWING, "no theta_r by lowering: no chain of this "
                        "dimension has flowed and then stopped", marks))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    figure_profiles(by_dim, out)
    figure_tilt_dependence(dense, lowered, raised, fits, out)
    figure_gap_angle(by_dim, out)
    figure_bagnold(by_dim, out)
    figure_2d_order(analyses, out)
    restarts = {u.name for chain, _ in chains for u in chain_units(chain) if u.role in ("raise", "hold")}
    fronts = figure_fronts(runs_all, restarts, out, notes)
    definitions = paper_definitions(runs_all, brackets, chains)
    write_tables(analyses, fits, brackets, notes, out, definitions, replica_rows(analyses), law_rows(analyses))
    for n in notes:
        print(f"note: {n}")
    print(f"wrote {len(analyses)} runs' figures and tables to {out}: fig1_profiles.png fig2_tilt_dependence.png "
          f"fig3_gap_angle.png fig4_bagnold.png fig5_2d_order.png {'fig6_fronts.png ' if fronts else ''}derived.csv "
          "derived.md")
    return 0



def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("sweep", help="run (or resume) one chute run per tilt")
    s.add_argument("--scene", choices=sorted(EXAMPLES), required=True)
    s.add_argument("--tilts", required=True, help="comma-separated degrees, e.g. 20,22,24,26")
    s.add_argument("--root", required=True, help="directory for the runs (root/tilt-XX.X)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="passed to chute (repeatable)")
    s.add_argument("--chute", help="the chute binary (default: $CHUTE, build/tools/chute/chute, PATH)")
    s.add_argument("--hysteresis", action="store_true", help="each tilt starts from the previous run's state")
    s.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    f = sub.add_parser("figures", help="draw the paper's figures and tables from finished runs")
    f.add_argument("--root", required=True, help="runs to read (any depth; 2D or 3D)")
    f.add_argument("--root2d", help="a second root, e.g. the 2D study")
    f.add_argument("--out", required=True, help="directory for the PNGs and tables")
    f.add_argument("--base-margin", type=float, default=4.0, help="bulk starts this far above the base top (d)")
    f.add_argument("--surface-margin", type=float, default=6.0, help="bulk ends this far below the surface (d)")
    f.add_argument("--theta-r3d", help="3D angle of repose DEG[,ERR] for the phi fits' lines (default: the loose "
                                       "starts' bracket, and theta_r by lowering for the fit with lowered flows)")
    f.add_argument("--plan", help="a study plan (study/plan.toml): its chains give theta_r by lowering")
    f.add_argument("--states", default="steady,drifting_up,drifting_down,developing",
                   help="flow states whose profiles are analysed (developing: fixed-length runs)")
    for name, text in (("status", "what is done, running and left, from the live runs and the saved state"),
                       ("resume", "restore saved checkpoints and start the background scheduler"),
                       ("stop", "SIGTERM the scheduler and every live run (each checkpoints), and wait"),
                       ("save", "copy each run's state into the study folder for a commit"),
                       ("scheduler", "the background scheduler itself (started by resume)"),
                       ("progress", "plot every started run's KE/N and flux against steps")):
        c = sub.add_parser(name, help=text)
        c.add_argument("--plan", default=str(STUDY / "plan.toml"), help="the study plan (default: study/plan.toml)")
        c.add_argument("--runs", default=str(LIVE), help="live run directories (default: runs/study)")
        c.add_argument("--study", default=str(STUDY), help="the committed state (default: study/)")
        if name in ("resume", "scheduler"):
            c.add_argument("--chute", help="the chute binary (default: $CHUTE, build/tools/chute/chute, PATH)")
        if name == "save":
            c.add_argument("--all-checkpoints", action="store_true",
                           help="keep the checkpoints of finished runs that no run starts from, too")
        if name == "progress":
            c.add_argument("--out", default="docs/figures/paper-size/progress.png",
                           help="the PNG to write (default: docs/figures/paper-size/progress.png, a committed figure)")
    args = parser.parse_args(argv)
    commands = {"sweep": sweep, "figures": figures, "status": study_state.status, "resume": study_state.resume,
                "stop": study_state.stop, "save": study_state.save, "scheduler": study_state.scheduler,
                "progress": study_state.progress}
    try:
        return commands[args.command](args)
    except UsageError as e:
        print(f"study: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `study.py status | head`: the reader has what it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
