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
                 [--base-margin 4] [--surface-margin 6] [--theta-r3d DEG[,ERR]] [--states steady,developing]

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
fits of Eqs. 9-10, the normal stress anomaly, sigma_yy/sigma_zz), fig3_gap_angle.png (the
Mohr-Coulomb gap angle against height with exponential fits, and its surface and bulk values against
tilt), fig4_bagnold.png (shear rate against sigma_xz with Bagnold fits below the surface layer),
and derived.csv / derived.md (every derived number with its error, the tilt fits, the brackets of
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
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import chute_analysis as ca  # noqa: E402

np = ca.np

REPO = Path(__file__).resolve().parent.parent
EXAMPLES = {"3d": REPO / "examples" / "paper-3d-hertz.toml", "2d": REPO / "examples" / "paper-2d-linear.toml"}
# Keys a resume accepts (docs/chute.md); the directory is the sweep's to choose.
RESUMABLE_PREFIXES = ("run.steps=", "run.max_steps=", "run.threads=", "output.")
SWEEP_OWNED = ("run.tilt=", "output.directory=", "scene.start=", "scene.data_file=")


class UsageError(Exception):
    pass


# ---------------------------------------------------------------------------------------------
# sweep


def find_chute(given: str | None) -> str:
    """--chute, then $CHUTE, then the in-tree build, then `chute` on PATH."""
    for candidate in (given, os.environ.get("CHUTE"), str(REPO / "build" / "tools" / "chute" / "chute")):
        if candidate and Path(candidate).is_file() and os.access(candidate, os.X_OK):
            return candidate
    if given:
        raise UsageError(f"--chute {given}: not an executable file")
    found = shutil.which("chute")
    if not found:
        raise UsageError("no chute binary: build it (cmake --build BUILD --target chute) and pass --chute PATH")
    return found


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


def with_sets(sets: list[str]) -> list[str]:
    out = []
    for s in sets:
        out += ["--set", s]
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


def tilt_fits(by_dim, theta_r3d: dict) -> dict:
    """phi(theta) fits per dimension: dim -> (Fit or None, note)."""
    fits = {}
    for dim, analyses in by_dim.items():
        pts = [(a.run.tilt, a.phi) for a in analyses if math.isfinite(a.phi.value)]
        tilts = [t for t, _ in pts]
        phi = [m.value for _, m in pts]
        err = [m.error for _, m in pts]
        try:
            if dim == 2:
                fits[dim] = (ca.fit_phi_tilt(tilts, phi, err, 2), "")
            else:
                tr = theta_r3d.get(3)
                if tr is None or not math.isfinite(tr.value):
                    fits[dim] = (None, "no theta_r: give --theta-r3d or bracket it with stopped and steady runs")
                else:
                    fits[dim] = (ca.fit_phi_tilt(tilts, phi, err, 3, tr), "")
        except (ValueError, RuntimeError) as e:
            fits[dim] = (None, f"fit failed: {e}")
    return fits


def points(ax, analyses, attr):
    """One RunAnalysis Measured attribute against tilt, with error bars."""
    t = [a.run.tilt for a in analyses]
    m = [getattr(a, attr) for a in analyses]
    ax.errorbar(t, [x.value for x in m], yerr=[x.error for x in m], fmt="o-", color="k", ms=4, lw=0.8, capsize=2)


def figure_tilt_dependence(by_dim, fits, out: Path):
    import matplotlib.pyplot as plt
    dims = sorted(by_dim)
    fig, axes = plt.subplots(3, len(dims), figsize=(4.8 * len(dims), 9), squeeze=False)
    for col, dim in enumerate(dims):
        analyses = by_dim[dim]
        ax = axes[0, col]
        t = [a.run.tilt for a in analyses]
        ax.errorbar(t, [a.phi.value for a in analyses], yerr=[a.phi.error for a in analyses], fmt="o", color="k",
                    ms=4, capsize=2)
        fit, note = fits.get(dim, (None, ""))
        if fit is not None:
            grid = ca.np.linspace(min(t) - 1, max(t) + 1, 100)
            form = "(theta - theta_r)^2" if dim == 2 else "(theta - theta_r)"
            ax.plot(grid, fit(grid), "--", color="C0",
                    label=f"phi_max - c {form}\nphi_max = {fit['phi_max'].text(3)}")
            ax.legend(fontsize=7)
        elif note:
            ax.text(0.02, 0.04, note, transform=ax.transAxes, fontsize=6)
        ax.set_ylabel("bulk phi")
        ax.set_title(f"{dim}D")
        points(axes[1, col], analyses, "anomaly")
        axes[1, col].axhline(0, color="0.6", lw=0.5)
        axes[1, col].set_ylabel("(sigma_xx - sigma_zz) / sigma_zz")
        if dim == 3:
            points(axes[2, col], analyses, "yy_ratio")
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
               "phi", "anomaly", "yy_ratio", "gap_bulk_mean", "gap_bulk_fit", "gap_surf_fit", "gap_decay",
               "gap_chi2_dof", "gap_rho", "gap_pinned", "bagnold_a", "bagnold_s0", "bagnold_B", "bagnold_chi2_dof",
               "bagnold_pinned", "directory")


def run_row(a: ca.RunAnalysis) -> dict:
    """One run's derived numbers; each Measured becomes name and name_err."""
    r = a.run
    a_fit = fit_value(a.bagnold, "a")
    # sigma_xz = B gamma_dot^2, B = 1/a^2, error 2 B err(a)/a.
    b = (ca.Measured(1 / a_fit.value**2, 2 * a_fit.error / a_fit.value**3) if math.isfinite(a_fit.value) and
         a_fit.value > 0 else ca.NOT_MEASURED)
    return {"dimension": r.dimension, "tilt": r.tilt, "flow_state": r.flow_state, "steps": r.summary.get("steps"),
            "base_top": r.base_top, "surface_height": r.surface_height, "bulk_lo": a.bulk_bounds[0],
            "bulk_hi": a.bulk_bounds[1], "phi": a.phi, "anomaly": a.anomaly, "yy_ratio": a.yy_ratio,
            "gap_bulk_mean": a.gap_bulk_mean, "gap_bulk_fit": fit_value(a.gap_fit, "bulk"),
            "gap_surf_fit": fit_value(a.gap_fit, "surf"), "gap_decay": fit_value(a.gap_fit, "decay"),
            "gap_chi2_dof": a.gap_fit.reduced_chi2 if a.gap_fit else math.nan,
            "gap_rho": a.gap_fit.correlation if a.gap_fit else math.nan,
            "gap_pinned": " ".join(a.gap_fit.at_bounds) if a.gap_fit else "", "bagnold_a": a_fit,
            "bagnold_s0": fit_value(a.bagnold, "s0") if r.dimension == 2 else ca.NOT_MEASURED, "bagnold_B": b,
            "bagnold_chi2_dof": a.bagnold.reduced_chi2 if a.bagnold else math.nan,
            "bagnold_pinned": " ".join(a.bagnold.at_bounds) if a.bagnold else "", "directory": str(r.directory)}


def write_tables(analyses, fits, brackets, notes, out: Path, definitions=(), replicas=()):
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
        md += [f"## {dim}D runs", "",
               "| tilt | state | steps | bulk phi | (sxx-szz)/szz | syy/szz | gap bulk (mean) | gap bulk (fit) "
               "| gap surf (fit) | decay length | gap chi2/dof (rho) | Bagnold a | Bagnold s0 | Bagnold chi2/dof |",
               "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in (r for r in rows if r["dimension"] == dim):
            gap = "*" if r["gap_pinned"] else ""
            bag = "*" if r["bagnold_pinned"] else ""
            md.append(f"| {r['tilt']:g} | {r['flow_state']} | {r['steps'] or 0:,} | {fmt(r['phi'])} | "
                      f"{fmt(r['anomaly'])} | "
                      f"{fmt(r['yy_ratio'], 3)} | {fmt(r['gap_bulk_mean'], 2)} | {fmt(r['gap_bulk_fit'], 2)}{gap} | "
                      f"{fmt(r['gap_surf_fit'], 2)}{gap} | {fmt(r['gap_decay'], 2)}{gap} | "
                      f"{r['gap_chi2_dof']:.2f} ({r['gap_rho']:.2f}) | "
                      f"{fmt(r['bagnold_a'], 3)}{bag} | {fmt(r['bagnold_s0'], 2)}{bag} | {r['bagnold_chi2_dof']:.2f} |")
        md += ["", "\\* a fit parameter sits at its bound (derived.csv: gap_pinned, bagnold_pinned): "
               "not a measurement.", ""]
    md += ["## Fits of bulk phi against tilt", "", "| dimension | form | phi_max | c | theta_r | chi2/dof | note |",
           "|---|---|---|---|---|---|---|"]
    for dim, (fit, note) in sorted(fits.items()):
        form = "phi_max - c (theta - theta_r)^2" if dim == 2 else "phi_max - c (theta - theta_r), theta_r given"
        md.append(f"| {dim}D | {form} | {fmt(fit_value(fit, 'phi_max'))} | {fmt(fit_value(fit, 'c'), 5)} | "
                  f"{fmt(fit_value(fit, 'theta_r'), 2)} | {fit.reduced_chi2 if fit else math.nan:.2f} | {note} |")
    md += ["", "## Angle of repose and largest stable tilt (from the runs' flow states)", "",
           "| dimension | tilts: state | theta_r in | theta_max in |", "|---|---|---|---|"]
    for dim, (states, repose, largest) in sorted(brackets.items()):
        listed = ", ".join(f"{t:g}: {s}" for t, s in states)
        md.append(f"| {dim}D | {listed} | {repose.text()} | {largest.text()} |")
    if definitions:
        md += ["", "## theta_r and theta_max by the paper's definitions", "",
               "| dimension | definition | runs | result |", "|---|---|---|---|"]
        md += [f"| {d} | {what} | {runs} | {result} |" for d, what, runs, result in definitions]
    if replicas:
        md += ["", "## Replicas (different seeds)", "",
               "| dimension | tilt | quantity | seeds | mean (error from the scatter) | scatter / block error |",
               "|---|---|---|---|---|---|"]
        md += [f"| {d}D | {t:g} | {q} | {n} | {fmt(m)} | {r:.2f} |" for d, t, q, n, m, r in replicas]
    if notes:
        md += ["", "## Notes", ""] + [f"- {n}" for n in notes]
    (out / "derived.md").write_text("\n".join(md) + "\n")


def main_series(runs) -> list:
    """The runs of each dimension's tilt series: from a loose start, seed 1, the default law of
    the preset, and the most common size; the others (lowered or raised states, replicas,
    robustness runs) are tabulated but kept out of the fits and brackets."""
    def size(r):
        scene = r.config.get("scene", {})
        return (r.dimension, scene.get("flowing"), scene.get("length_x"), scene.get("length_y"))

    def plain(r):
        scene, contact = r.config.get("scene", {}), r.config.get("contact", {})
        return (scene.get("start", "loose") == "loose" and int(scene.get("seed", 1)) == 1
                and float(contact.get("k_n", 2e5)) == 2e5)

    candidates = [r for r in runs if plain(r)]
    common = {}
    for r in candidates:
        common[size(r)] = common.get(size(r), 0) + 1
    best = {}
    for key, n in common.items():
        if n > best.get(key[0], (None, 0))[1]:
            best[key[0]] = (key, n)
    return [r for r in candidates if size(r) == best[r.dimension][0]]


def paper_definitions(runs, brackets, plan_path) -> list:
    """Rows (dimension, definition, runs, result) of theta_r and theta_max: from a loose start (the
    runs' flow states), by lowering a flowing state (the plan's chains), and by lift-off (the
    base layer dilating while the energy grows, from each run's base_layer.csv)."""
    rows = []
    for dim, (states, repose, largest) in sorted(brackets.items()):
        rows.append((f"{dim}D", "theta_r, loose start: (highest stopped, lowest steady]",
                     ", ".join(f"{t:g}" for t, _ in states), repose.text()))
    if plan_path:
        plan = read_plan(Path(plan_path))
        by_name = {r.directory.name: r for r in runs}
        for item in plan.order:
            if not isinstance(item, Chain):
                continue
            steps = [(u.tilt, by_name[u.name].flow_state) for u in chain_units(item)
                     if u.role == "lower" and u.name in by_name and by_name[u.name].status == "finished"]
            bracket, chain_notes = ca.bracket_lowering(steps)
            listed = ", ".join(f"{t:g}: {st}" for t, st in steps) or "none finished"
            rows.append((item.scene.upper(), f"theta_r, lowering {item.name} from {item.source}", listed,
                         bracket.text() + ("; " + "; ".join(chain_notes) if chain_notes else "")))
            rows += restart_rows(item, by_name)
    for r in runs:
        path = r.directory / "base_layer.csv"
        if not path.exists() or r.tilt < 24:
            continue
        b = ca.read_base_layer(path)
        lifted, why = ca.lift_off(b["step"], b["ke_per_particle"], b["phi_base_layer"], b["phi_bulk"])
        rows.append((f"{r.dimension}D", f"theta_max, lift-off at {r.tilt:g} ({r.directory.name})",
                     f"{r.status}, {r.flow_state}", ("lift-off: " if lifted else "no lift-off: ") + why))
    return rows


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
    for u in steps:
        if u.role not in ("raise", "hold") or u.name not in by_name:
            continue
        path = by_name[u.name].directory / "base_layer.csv"
        if not path.exists():
            continue
        after = ca.read_base_layer(path)
        rows.append((chain.scene.upper(), f"bulk phi: stopped at {stopped.tilt:g}, then {u.role} at {u.tilt:g}",
                     f"{by_name[u.name].status}, {by_name[u.name].flow_state}",
                     f"{phi_stop:.4f} at the stop; {after['phi_bulk'][0]:.4f} at step {int(after['step'][0]):,}, "
                     f"{after['phi_bulk'][-1]:.4f} at step {int(after['step'][-1]):,}"))
    return rows


def replica_rows(analyses) -> list:
    """Runs that differ only in their seed, grouped: their scatter against their block errors."""
    groups = {}
    for a in analyses:
        c = a.run.config
        key = (a.run.dimension, a.run.tilt, c.get("contact", {}).get("preset"), c.get("contact", {}).get("k_n"),
               c.get("scene", {}).get("flowing"), c.get("scene", {}).get("length_x"))
        groups.setdefault(key, []).append(a)
    rows = []
    for key, members in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        if len({m.run.config.get("scene", {}).get("seed") for m in members}) < 2:
            continue
        for q in ("phi", "anomaly", "yy_ratio"):
            mean, ratio = ca.replica_scatter([getattr(m, q) for m in members])
            if math.isfinite(mean.value):
                rows.append((key[0], key[1], q, len(members), mean, ratio))
    return rows


def figures(args) -> int:
    import matplotlib
    matplotlib.use("Agg")
    roots = [args.root] + ([args.root2d] if args.root2d else [])
    region = ca.BulkRegion(args.base_margin, args.surface_margin)
    states = set(s.strip() for s in args.states.split(","))
    unknown = states - set(ca.FLOW_STATES)
    if unknown:
        raise UsageError(f"--states: unknown flow states {sorted(unknown)} (known: {', '.join(ca.FLOW_STATES)})")
    notes = []
    runs_all = load_runs(roots, notes)
    runs = [r for r in runs_all if r.status == "finished"]
    brackets, theta_r = {}, {}
    main = main_series(runs)
    for dim in sorted({r.dimension for r in runs}):
        pairs = [(r.tilt, r.flow_state) for r in main if r.dimension == dim]
        repose, largest, bracket_notes = ca.bracket_angles(pairs)
        brackets[dim] = (pairs, repose, largest)
        theta_r[dim] = repose.estimate()
        notes += [f"{dim}D: {n}" for n in bracket_notes]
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
    if others:
        notes.append("not in the figures, the tilt fits or the loose-start brackets (other start, seed, contact "
                     "or size; in the per-run tables): " + ", ".join(a.run.directory.name for a in others))
    fits = tilt_fits(by_dim, theta_r)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    figure_profiles(by_dim, out)
    figure_tilt_dependence(by_dim, fits, out)
    figure_gap_angle(by_dim, out)
    figure_bagnold(by_dim, out)
    definitions = paper_definitions(runs_all, brackets, args.plan)
    write_tables(analyses, fits, brackets, notes, out, definitions, replica_rows(analyses))
    for n in notes:
        print(f"note: {n}")
    print(f"wrote {len(analyses)} runs' figures and tables to {out}: fig1_profiles.png fig2_tilt_dependence.png "
          f"fig3_gap_angle.png fig4_bagnold.png derived.csv derived.md")
    return 0



# ---------------------------------------------------------------------------------------------
# The committed study: plan, status, resume, stop, save
#
# study/plan.toml lists the runs and chains in the order they start. Live run directories are
# runs/study/<name> (not committed); `save` copies each run's checkpoint (xz), thinned time series
# (xz), metadata, config, profiles and derived tables into study/runs/<name>, so that a commit
# carries the state. `resume` restores a saved checkpoint into runs/study/<name> when the live one
# is missing or older, and starts the scheduler: a detached process (its own session, nice 19) that
# keeps `slots` chute runs going, one thread each, and forwards SIGTERM to them (each checkpoints
# and exits). All chute commands run in the repository with relative paths, so that no machine's
# paths end up in the saved configs.

STUDY = REPO / "study"
LIVE = REPO / "runs" / "study"
SAVED_SERIES_EVERY = 1000   # steps between the rows of the committed time series (1 in 10 samples)
STOP_WAIT_SECONDS = 300


@dataclass
class Unit:
    """One chute run of the study: a plan run or one step of a chain."""

    name: str
    scene: str
    tilt: float
    sets: list
    purpose: str
    source: str | None = None        # the run whose final state it starts from
    chain: str | None = None
    role: str = "run"                # run | lower | raise | hold
    index: int = 0


@dataclass
class Chain:
    name: str
    scene: str
    source: str
    lower: list
    raise_: list
    sets: list
    purpose: str
    until: str = "stopped"
    hold_tilt: float | None = None   # a fixed-length run from the stopped state at this tilt
    hold_steps: int = 0


@dataclass
class Plan:
    slots: int
    threads: int
    nice: int
    checkpoint_every: dict
    order: list                      # Unit or Chain, in the plan's order
    path: Path
    max_steps: dict | None = None    # per scene, for fresh runs (a unit's own sets override it)

    def units(self) -> list:
        out = []
        for item in self.order:
            out += chain_units(item) if isinstance(item, Chain) else [item]
        return out


def chain_units(c: Chain) -> list:
    out = [Unit(f"{c.name}-{k + 1:02d}-t{t:04.1f}", c.scene, float(t), c.sets, c.purpose, None, c.name, "lower", k)
           for k, t in enumerate(c.lower)]
    out += [Unit(f"{c.name}-up-{k + 1:02d}-t{t:04.1f}", c.scene, float(t), c.sets, c.purpose, None, c.name, "raise",
                 k) for k, t in enumerate(c.raise_)]
    if c.hold_tilt is not None:
        held = ['run.mode="fixed"', f"run.steps={c.hold_steps}", "run.average_steps=2000000"]
        out.append(Unit(f"{c.name}-hold-t{c.hold_tilt:04.1f}", c.scene, float(c.hold_tilt), c.sets + held, c.purpose,
                        None, c.name, "hold", 0))
    return out


def read_plan(path: Path) -> Plan:
    if not path.is_file():
        raise UsageError(f"{path}: no study plan")
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"{path}: {e}") from None
    head = doc.get("study", {})
    order, names = [], set()

    def named(entry, kind):
        name = entry.get("name")
        if not name or "/" in name or name in names:
            raise UsageError(f"{path}: a {kind} needs a unique name without '/', found {name!r}")
        if entry.get("scene") not in EXAMPLES:
            raise UsageError(f"{path}: {name}: scene must be one of {sorted(EXAMPLES)}")
        sets = entry.get("sets", [])
        for s in sets:
            if "=" not in s or s.startswith(SWEEP_OWNED):
                raise UsageError(f"{path}: {name}: set {s!r}: expected table.key=value, not one the study sets")
        names.add(name)
        return name, sets

    # TOML keeps [[run]] and [[chain]] in separate arrays; the plan's order is the file's order.
    text_order = [line.split("]]")[0].strip("[ ") for line in path.read_text().splitlines()
                  if line.startswith("[[")]
    runs, chains = iter(doc.get("run", [])), iter(doc.get("chain", []))
    for kind in text_order:
        if kind == "run":
            e = next(runs)
            name, sets = named(e, "run")
            order.append(Unit(name, e["scene"], float(e["tilt"]), sets, e.get("purpose", "")))
        elif kind == "chain":
            e = next(chains)
            name, sets = named(e, "chain")
            hold = e.get("hold", {})
            if hold and (int(hold.get("steps", 0)) <= 0 or int(hold["steps"]) % 2000000):
                raise UsageError(f"{path}: {name}: hold needs steps, a positive multiple of 2000000")
            c = Chain(name, e["scene"], e["from"], [float(t) for t in e.get("tilts", [])],
                      [float(t) for t in e.get("then", [])], sets, e.get("purpose", ""), e.get("until", "stopped"),
                      float(hold["tilt"]) if hold else None, int(hold.get("steps", 0)) if hold else 0)
            if c.until != "stopped":
                raise UsageError(f"{path}: {name}: until must be \"stopped\"")
            order.append(c)
            for u in chain_units(c):
                names.add(u.name)
    for item in order:
        if isinstance(item, Chain) and item.source not in names:
            raise UsageError(f"{path}: chain {item.name}: from {item.source!r} is not a run of the plan")
    every, longest = head.get("checkpoint_every", {}), head.get("max_steps", {})
    return Plan(int(head.get("slots", 2)), int(head.get("threads", 1)), int(head.get("nice", 19)),
                {"3d": int(every.get("3d", 200000)), "2d": int(every.get("2d", 200000))}, order, path,
                {k: int(v) for k, v in longest.items()})


# --- what each run's directory says


@dataclass
class RunState:
    unit: Unit
    where: str = ""                  # live | saved | ""
    status: str = "not started"      # not started | running | interrupted | finished | failed
    flow_state: str = ""
    steps: int = 0
    phase: str = ""
    steady_at: int = 0
    max_steps: int = 0
    average_steps: int = 0
    steps_per_second: float = math.nan
    ke_per_particle: float = math.nan
    pid: int | None = None
    note: str = ""


def live_dir(unit: Unit, live: Path) -> Path:
    return live / unit.name


def saved_dir(unit: Unit, study: Path) -> Path:
    return study / "runs" / unit.name


def process_alive(pid: int, word: str) -> bool:
    """True when pid is a live process whose command line contains `word`."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return False
    return word in cmdline


def read_pid(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def last_series_row(path: Path) -> list[str] | None:
    """The last complete line of a time series, read from its end."""
    try:
        with path.open("rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 4096))
            lines = f.read().decode(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines[:-1] if lines and not lines[-1].endswith("\n") else lines):
        cells = line.split(",")
        if len(cells) >= 8 and cells[0].isdigit():
            return cells
    return None


def run_state(unit: Unit, live: Path, study: Path) -> RunState:
    s = RunState(unit)
    here, saved = live_dir(unit, live), saved_dir(unit, study)
    if (here / "metadata.json").exists() or (here / "checkpoint.bin").exists():
        s.where, directory = "live", here
    elif (saved / "metadata.json").exists():
        s.where, directory = "saved", saved
    else:
        pid = read_pid(here / "chute.pid")
        if pid is not None and process_alive(pid, "chute"):
            s.pid, s.status, s.where = pid, "running", "live"  # still building its scene
        return s
    meta = {}
    try:
        meta = json.loads((directory / "metadata.json").read_text())
    except (OSError, json.JSONDecodeError):
        pass
    summary = meta.get("summary", {})
    config = {}
    try:
        config = tomllib.loads(meta.get("config", "")) if meta.get("config") else {}
    except tomllib.TOMLDecodeError:
        pass
    s.max_steps = int(config.get("run", {}).get("max_steps", 0))
    s.average_steps = int(config.get("run", {}).get("average_steps", 0))
    s.status = meta.get("status", "unknown")
    s.flow_state = summary.get("flow_state", "")
    s.steps = int(summary.get("steps") or 0)
    s.steady_at = int(summary.get("steady_at_step") or 0)
    info = directory / "study.json"
    if info.exists():
        try:
            extra = json.loads(info.read_text())
            s.phase = extra.get("phase", "")
            s.steps = max(s.steps, int(extra.get("step", 0)))
            s.steady_at = s.steady_at or int(extra.get("steady_at_step", 0))
            s.flow_state = s.flow_state if s.status == "finished" else extra.get("detector_state", s.flow_state)
            s.ke_per_particle = float(extra.get("last_window_ke", math.nan))
        except (OSError, ValueError, json.JSONDecodeError):
            pass
    if s.where == "live":
        row = last_series_row(here / "timeseries.csv")
        if row is not None:
            s.steps = max(s.steps, int(row[0]))
            s.steps_per_second = float(row[7])
            flowing = int(config.get("scene", {}).get("flowing", 0) or 0)
            if flowing > 0:
                s.ke_per_particle = float(row[2]) / flowing  # the latest sample, not a window mean
        pid = read_pid(here / "chute.pid")
        if pid is not None and process_alive(pid, "chute"):
            s.pid, s.status = pid, "running"
        elif s.status == "running":
            s.status = "interrupted"   # killed without a word: the last checkpoint continues it
        if (here / "study-failed").exists():
            s.status, s.note = "failed", (here / "study-failed").read_text().strip()
    elif s.status in ("running", "interrupted"):
        s.status = "resumable"     # a saved state in mid-run: `resume` continues it
    if s.status == "finished" and s.flow_state:
        s.flow_state = judged_state(directory, s.steps)
    return s


def judged_state(directory: Path, steps: int) -> str:
    """The finished run's flow state after the drift check (chute_analysis.Run.flow_state), kept in
    study.json so that the time series is read once, not at every look."""
    info_path = directory / "study.json"
    info = {}
    try:
        info = json.loads(info_path.read_text()) if info_path.exists() else {}
    except (OSError, json.JSONDecodeError):
        info = {}
    if info.get("judged_at_step") == steps and info.get("judged_state"):
        return info["judged_state"]
    try:
        state = ca.read_run(directory).flow_state
    except (OSError, ValueError, KeyError) as e:
        return f"unreadable ({type(e).__name__})"
    info.update({"judged_state": state, "judged_at_step": steps})
    try:
        write_json_atomically(info_path, info)
    except OSError:
        pass  # a read-only checkout: judged again next time
    return state


def source_ready(name: str, states: dict) -> tuple[bool, str]:
    """Whether run `name` has finished flowing (its final state can start a lowered run)."""
    s = states.get(name)
    if s is None:
        return False, f"{name}: not in the plan"
    if s.status != "finished":
        return False, f"waits for {name} ({s.status})"
    if s.flow_state in ("stopped", "accelerating"):
        return False, f"{name} ended {s.flow_state}: no flowing state to start from"
    return True, ""


def resolve(plan: Plan, states: dict) -> dict:
    """For each unit not yet started: (runnable, source run or None, why not). Chains: a lowering
    step starts from the step before (the first from the chain's source) unless that one stopped;
    once a step stops, the lowering steps after it are not needed and the raising steps start from
    the stopped state, each from the one before."""
    out = {}
    for item in plan.order:
        if not isinstance(item, Chain):
            out[item.name] = (True, None, "")
            continue
        steps = chain_units(item)
        lowering = [u for u in steps if u.role == "lower"]
        raising = [u for u in steps if u.role == "raise"]
        holding = [u for u in steps if u.role == "hold"]
        stopped_at = None
        previous = item.source
        for u in lowering:
            if stopped_at is not None:
                out[u.name] = (False, None, f"not needed: the chain stopped at {stopped_at}")
                continue
            if previous == item.source:
                ok, why = source_ready(previous, states)
            else:
                p = states[previous]
                ok = p.status == "finished"
                why = "" if ok else f"waits for {previous} ({p.status})"
                if ok and p.flow_state == "accelerating":
                    ok, why = False, f"{previous} accelerated"
            out[u.name] = (ok, previous if ok else None, why)
            s = states[u.name]
            if s.status == "finished" and s.flow_state == "stopped":
                stopped_at = u.name
            previous = u.name
        previous = stopped_at
        for u in raising:
            if previous is None:
                out[u.name] = (False, None, "waits for a lowering step that stops")
                continue
            p = states[previous]
            ok = p.status == "finished"
            out[u.name] = (ok, previous if ok else None, "" if ok else f"waits for {previous} ({p.status})")
            previous = u.name
        for u in holding:
            if stopped_at is None:
                out[u.name] = (False, None, "waits for a lowering step that stops")
            else:
                out[u.name] = (True, stopped_at, "")
    return out


def all_states(plan: Plan, live: Path, study: Path) -> dict:
    return {u.name: run_state(u, live, study) for u in plan.units()}


# --- status


def remaining_text(s: RunState) -> str:
    if s.status == "finished":
        return "0"
    if s.phase == "averaging" and s.steady_at:
        return f"{max(0, s.steady_at + s.average_steps - s.steps):,} (averaging)"
    if s.max_steps:
        return f"<= {max(0, s.max_steps - s.steps):,} (to max_steps; steady then +{s.average_steps:,} averaged)"
    return "?"


def machine_hours(series: Path) -> float:
    """Hours of running behind a time series: the sum over its rows of the steps since the row
    before over the row's steps/s (the driver's rate of the last progress interval)."""
    if not series.exists():
        return 0.0
    try:
        t = ca.read_timeseries(series)
    except (OSError, ValueError):
        return 0.0
    step, rate = t["step"], t["steps_per_second"]
    gaps = np.diff(np.concatenate([[0.0], step]))
    use = rate > 0
    return float(np.sum(gaps[use] / rate[use]) / 3600.0)


def base_layer_text(directory: Path) -> str:
    """The last checkpoint's packing fraction next to the base and in the bulk (lift-off shows as
    the first falling below the second)."""
    path = directory / "base_layer.csv"
    if not path.exists():
        return ""
    lines = path.read_text().splitlines()
    if len(lines) < 2:
        return ""
    cells = lines[-1].split(",")
    return f"phi base layer {float(cells[2]):.3f}, bulk {float(cells[3]):.3f}"


def status(args) -> int:
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs), Path(args.study)
    states = all_states(plan, live, study)
    ready = resolve(plan, states)
    scheduler = read_pid(live / "scheduler.pid")
    alive = scheduler is not None and process_alive(scheduler, "study.py")
    print(f"study plan {plan.path.name}: {len(states)} runs; scheduler "
          f"{'running (pid %d)' % scheduler if alive else 'not running'}; live runs in {live}, saved state in {study}")
    header = f"{'run':<22} {'tilt':>4} {'status':<19} {'flow':<12} {'steps':>11} {'steady at':>11} {'KE/N':>8} " \
             f"{'steps/s':>7} {'hours':>6}  remaining steps / note"
    print(header)
    print("-" * len(header))
    counts = {}
    for name, s in states.items():
        ok, source, why = ready.get(name, (True, None, ""))
        label = s.status
        if s.status == "not started":
            label = "not needed" if why.startswith("not needed") else ("ready" if ok else "waiting")
        counts[label] = counts.get(label, 0) + 1
        note = s.note or (why if s.status == "not started" else remaining_text(s))
        layer = base_layer_text(live_dir(s.unit, live) if s.where == "live" else saved_dir(s.unit, study))
        if layer and s.status != "not started":
            note += f"; {layer}"
        if s.status == "not started" and ok and source:
            note = f"starts from {source}"
        where = "" if s.where in ("", "live") else " [saved]"
        steady = f"{s.steady_at:,}" if s.steady_at else "-"
        ke = f"{s.ke_per_particle:.4g}" if math.isfinite(s.ke_per_particle) else "-"
        sps = f"{s.steps_per_second:.0f}" if math.isfinite(s.steps_per_second) and s.status == "running" else "-"
        hours = "-"
        if s.status == "running" and math.isfinite(s.steps_per_second) and s.steps_per_second > 0:
            left = (s.steady_at + s.average_steps - s.steps) if s.phase == "averaging" else (s.max_steps - s.steps)
            hours = f"{max(left, 0) / s.steps_per_second / 3600:.1f}"
        print(f"{name:<22} {s.unit.tilt:>4g} {label + where:<19} {s.flow_state or '-':<12} {s.steps:>11,} "
              f"{steady:>11} {ke:>8} {sps:>7} {hours:>6}  {note}")
    print("totals: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    hours = {}
    for name, s in states.items():
        if s.where == "live":
            hours[name] = machine_hours(live_dir(s.unit, live) / "timeseries.csv")
        elif s.where == "saved":
            try:
                hours[name] = float(json.loads((saved_dir(s.unit, study) / "study.json").read_text())
                                    .get("machine_hours", 0.0))
            except (OSError, ValueError):
                hours[name] = 0.0
    if hours:
        listed = ", ".join(f"{n} {h:.2f}" for n, h in hours.items() if h > 0)
        print(f"run-hours so far (wall clock of each run, summed; a loaded machine gives each run a fraction of a "
              f"core): {sum(hours.values()):.2f} ({listed})")
    print("KE/N: translational kinetic energy per flowing particle (m g d), the latest sample of a live run, else "
          "the last detector window; hours: at the run's current steps/s, to the end of its averaging window or, "
          "before its steady verdict, to run.max_steps (an upper bound)")
    for scene in sorted(EXAMPLES, reverse=True):
        tilts = {}
        for s in states.values():
            if s.unit.scene == scene and s.status != "not started":
                tilts.setdefault(s.unit.tilt, []).append(f"{s.unit.name}: {s.status}"
                                                         f"{', ' + s.flow_state if s.flow_state else ''}")
        done = "; ".join(f"{t:g}: " + ", ".join(v) for t, v in sorted(tilts.items())) or "nothing started"
        print(f"{scene.upper()} by tilt: {done}")
    return 0


# --- the derived record of a run (study.json, base_layer.csv)


def record(directory: Path, window_steps: int | None = None) -> dict | None:
    """Reads the run's checkpoint and writes study.json (step, phase, detector verdict and window
    means) and appends one row to base_layer.csv (the packing fraction of the 2 d next to the base,
    for lift-off) when the checkpoint's step is new. Returns the record, or None without a
    checkpoint."""
    path = directory / "checkpoint.bin"
    if not path.exists():
        return None
    try:
        c = ca.read_checkpoint(path)
    except (OSError, ValueError, KeyError) as e:
        return {"error": str(e)}
    base_top, base_phi, bulk_phi = ca.layer_packing(c)
    vel = [c.columns[f"vel_{a}"] for a in "xyz"]
    mobile = ~c.columns["frozen"].astype(bool)
    ke = float(0.5 * sum(float(np.sum(c.columns["mass"][mobile] * v[mobile] ** 2)) for v in vel) / mobile.sum())
    info = {"step": c.step, "phase": c.phase, "steady_at_step": c.steady_at_step,
            "averaging_from_step": c.averaging_from_step, "detector_state": c.detector_state,
            "windows": len(c.windows), "last_window_ke": float(c.windows[-1, 0]) if len(c.windows) else math.nan,
            "last_window_flux": float(c.windows[-1, 2]) if len(c.windows) else math.nan}
    try:
        previous = json.loads((directory / "study.json").read_text())
        info.update({k: previous[k] for k in ("judged_state", "judged_at_step") if k in previous})
    except (OSError, json.JSONDecodeError):
        pass
    write_json_atomically(directory / "study.json", info)
    series = directory / "base_layer.csv"
    last = last_series_row_simple(series)
    if last is None or c.step > last:
        new = not series.exists()
        with series.open("a") as f:
            if new:
                f.write("step,base_top,phi_base_layer,phi_bulk,ke_per_particle\n")
            f.write(f"{c.step},{base_top:.6g},{base_phi:.6g},{bulk_phi:.6g},{ke:.6g}\n")
    return info


def last_series_row_simple(path: Path) -> int | None:
    if not path.exists():
        return None
    lines = path.read_text().splitlines()
    return int(lines[-1].split(",")[0]) if len(lines) > 1 else None


def write_json_atomically(path: Path, value) -> None:
    tmp = path.with_name(path.name + f".tmp.{os.getpid()}")
    tmp.write_text(json.dumps(value, indent=1, allow_nan=True) + "\n")
    os.replace(tmp, path)


# --- the scheduler


def chute_command(plan: Plan, unit: Unit, source: str | None, live: Path, chute: str) -> list:
    here = live_dir(unit, live)
    rel = os.path.relpath(here, REPO)
    threads = ["--set", f"run.threads={plan.threads}"]
    every = ["--set", f"output.checkpoint_every={plan.checkpoint_every[unit.scene]}"]
    if (here / "checkpoint.bin").exists():
        return [chute, "resume", f"{rel}/checkpoint.bin"] + threads + every
    command = [chute, "run", os.path.relpath(EXAMPLES[unit.scene], REPO), "--set", f"run.tilt={unit.tilt:g}",
               "--set", f"output.directory={rel}"] + threads + every
    if plan.max_steps and unit.scene in plan.max_steps:
        command += ["--set", f"run.max_steps={plan.max_steps[unit.scene]}"]
    if source is not None:
        src = os.path.relpath(live_dir(Unit(source, unit.scene, 0, [], ""), live) / "checkpoint.bin", REPO)
        command += ["--set", 'scene.start="checkpoint"', "--set", f'scene.checkpoint="{src}"']
    return command + with_sets(unit.sets)


class Scheduler:
    def __init__(self, plan: Plan, live: Path, study: Path, chute: str):
        self.plan, self.live, self.study, self.chute = plan, live, study, chute
        self.children: dict[str, subprocess.Popen] = {}
        self.stopping = False

    def log(self, text: str):
        line = f"{datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')} {text}"
        with (self.live / "study.log").open("a") as f:
            f.write(line + "\n")

    def on_signal(self, signum, _frame):
        self.stopping = True
        for child in self.children.values():
            if child.poll() is None:
                child.send_signal(signal.SIGTERM)

    def start(self, unit: Unit, source: str | None, state: RunState):
        here = live_dir(unit, self.live)
        if source is not None and not (here / "checkpoint.bin").exists():
            src = live_dir(Unit(source, unit.scene, 0, [], ""), self.live) / "checkpoint.bin"
            if not src.exists():
                restore_one(Unit(source, unit.scene, 0, [], ""), self.live, self.study)
        if state.status == "interrupted" and not (here / "checkpoint.bin").exists():
            n = 1
            while here.with_name(f"{here.name}.stale-{n}").exists():
                n += 1
            here.rename(here.with_name(f"{here.name}.stale-{n}"))
            self.log(f"{unit.name}: no checkpoint (killed before its first); moved aside, started again")
        command = chute_command(self.plan, unit, source, self.live, self.chute)
        self.log(f"{unit.name}: $ {' '.join(command)}")
        here.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, OMP_NUM_THREADS=str(self.plan.threads))
        with (here / "chute.log").open("a") as out:
            child = subprocess.Popen(command, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, env=env)
        (here / "chute.pid").write_text(f"{child.pid}\n")
        self.children[unit.name] = child

    def record(self, name: str):
        """The run's derived record; a failure is logged, never allowed to stop the scheduler."""
        try:
            record(self.live / name)
        except Exception as e:  # noqa: BLE001 - the scheduler must outlive any one bad file
            self.log(f"{name}: record failed ({type(e).__name__}: {e})")

    def reap(self):
        for name, child in list(self.children.items()):
            rc = child.poll()
            if rc is None:
                continue
            del self.children[name]
            here = self.live / name
            self.record(name)
            self.log(f"{name}: chute exited with {rc}")
            if rc not in (0, 130):
                (here / "study-failed").write_text(f"chute exited with {rc} (see chute.log)\n")

    def loop(self):
        while True:
            self.reap()
            for name in self.children:
                self.record(name)
            if self.stopping:
                if not self.children:
                    return
                time.sleep(1)
                continue
            states = all_states(self.plan, self.live, self.study)
            ready = resolve(self.plan, states)
            for name, s in states.items():
                if len(self.children) >= self.plan.slots:
                    break
                ok, source, _ = ready[name]
                if name in self.children or not ok or s.status in ("finished", "failed", "running"):
                    continue
                try:
                    self.start(s.unit, source, s)
                except (OSError, subprocess.SubprocessError, ValueError) as e:
                    self.log(f"{name}: could not start ({type(e).__name__}: {e})")
                    here = live_dir(s.unit, self.live)
                    here.mkdir(parents=True, exist_ok=True)
                    (here / "study-failed").write_text(f"could not start: {e}\n")
            if not self.children:
                self.log("nothing left to run")
                return
            for _ in range(60):
                if self.stopping or any(c.poll() is not None for c in self.children.values()):
                    break
                time.sleep(1)


def scheduler(args) -> int:
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs), Path(args.study)
    live.mkdir(parents=True, exist_ok=True)
    lock = (live / ".scheduler.lock").open("w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        print("study: a scheduler is already running", file=sys.stderr)
        return 2
    os.nice(max(0, plan.nice - os.nice(0)))
    (live / "scheduler.pid").write_text(f"{os.getpid()}\n")
    runner = Scheduler(plan, live, study, find_chute(args.chute))
    signal.signal(signal.SIGTERM, runner.on_signal)
    signal.signal(signal.SIGINT, runner.on_signal)
    runner.log(f"scheduler {os.getpid()} started: {plan.slots} slots, {plan.threads} thread(s) per run, "
               f"nice {plan.nice}")
    runner.loop()
    runner.log(f"scheduler {os.getpid()} {'stopped' if runner.stopping else 'done'}")
    return 0


# --- resume, stop, save


def restore_one(unit: Unit, live: Path, study: Path) -> str:
    """Copies a saved run into its live directory when the live one has no checkpoint or an older
    one. Returns what was done."""
    saved, here = saved_dir(unit, study), live_dir(unit, live)
    packed = saved / "checkpoint.bin.xz"
    if not packed.exists():
        return ""
    saved_step = json.loads((saved / "study.json").read_text()).get("step", 0) if (saved / "study.json").exists() else 0
    if (here / "checkpoint.bin").exists():
        try:
            live_step = ca.read_checkpoint(here / "checkpoint.bin", particles=False).step
        except (OSError, ValueError):
            live_step = -1
        if live_step >= saved_step:
            return ""
        aside = here.with_name(f"{here.name}.older-{live_step}")
        here.rename(aside)
    tmp = here.with_name(here.name + ".restoring")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for f in saved.iterdir():
        if f.name == "checkpoint.bin.xz":
            data = subprocess.run(["xz", "-dc", str(f)], check=True, capture_output=True).stdout
            (tmp / "checkpoint.bin").write_bytes(data)
        elif f.name == "timeseries.csv.xz":
            data = subprocess.run(["xz", "-dc", str(f)], check=True, capture_output=True).stdout
            (tmp / "timeseries.csv").write_bytes(data)
        elif f.is_file():
            shutil.copy2(f, tmp / f.name)
    ca.read_checkpoint(tmp / "checkpoint.bin", particles=False)  # refuse a damaged copy before using it
    tmp.rename(here)
    return f"{unit.name}: restored step {saved_step} from {saved}"


def resume(args) -> int:
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs), Path(args.study)
    live.mkdir(parents=True, exist_ok=True)
    pid = read_pid(live / "scheduler.pid")
    if pid is not None and process_alive(pid, "study.py"):
        print(f"study: the scheduler is already running (pid {pid})")
        return 0
    for unit in plan.units():
        done = restore_one(unit, live, study)
        if done:
            print(done)
    find_chute(args.chute)
    command = [sys.executable, str(Path(__file__).resolve()), "scheduler", "--plan", str(Path(args.plan).resolve()),
               "--runs", str(live.resolve()), "--study", str(study.resolve())]
    if args.chute:
        command += ["--chute", str(Path(args.chute).resolve())]
    with (live / "scheduler.out").open("a") as out:
        child = subprocess.Popen(["nice", "-n", str(plan.nice)] + command, stdin=subprocess.DEVNULL, stdout=out,
                                 stderr=subprocess.STDOUT, start_new_session=True, cwd=REPO)
    print(f"scheduler started (pid {child.pid}, nice {plan.nice}, {plan.slots} runs at once, "
          f"{plan.threads} thread(s) each); `study.py status` shows the runs, `study.py stop` stops them")
    return 0


def stop(args) -> int:
    plan = read_plan(Path(args.plan))
    live = Path(args.runs)
    targets = []
    pid = read_pid(live / "scheduler.pid")
    if pid is not None and process_alive(pid, "study.py"):
        os.kill(pid, signal.SIGTERM)
        targets.append(("scheduler", pid, "study.py"))
    for unit in plan.units():
        cp = read_pid(live_dir(unit, live) / "chute.pid")
        if cp is not None and process_alive(cp, "chute"):
            os.kill(cp, signal.SIGTERM)
            targets.append((unit.name, cp, "chute"))
    if not targets:
        print("study: nothing running")
        return 0
    deadline = time.time() + STOP_WAIT_SECONDS
    for name, p, word in targets:
        while process_alive(p, word) and time.time() < deadline:
            time.sleep(0.5)
        print(f"{name} (pid {p}): {'still running' if process_alive(p, word) else 'stopped'}")
    return 1 if any(process_alive(p, w) for _, p, w in targets) else 0


def xz_file(source: Path, target: Path, level: str = "-6") -> None:
    tmp = target.with_name(target.name + ".tmp")
    with tmp.open("wb") as out:
        subprocess.run(["xz", "-c", "-T1", level, str(source)], check=True, stdout=out)
    os.replace(tmp, target)


def thinned_series(source: Path, target: Path, every: int) -> None:
    """The time series with one row per `every` steps (the header kept), written atomically."""
    tmp = target.with_name(target.name + ".tmp")
    with source.open() as f, tmp.open("w") as out:
        out.write(f.readline())
        for line in f:
            head = line.split(",", 1)[0]
            if head.isdigit() and int(head) % every == 0 and line.endswith("\n"):
                out.write(line)
    os.replace(tmp, target)


def window_table(directory: Path, config: dict) -> str:
    """windows.csv: the detector's window means of KE/N and flux over the whole run, with block
    errors, from the time series."""
    series = ca.read_timeseries(directory / "timeseries.csv")
    window = int(config.get("run", {}).get("window_steps", 500000))
    mobile = int(config.get("scene", {}).get("flowing", 1)) or 1
    ends, ke, ke_err = ca.window_means(series["step"], series["kinetic_translational"] / mobile, window)
    _, flux, flux_err = ca.window_means(series["step"], series["mass_flux"], window)
    lines = ["window_end_step,ke_per_particle,ke_err,mass_flux,mass_flux_err"]
    lines += [f"{int(e)},{a:.6g},{b:.3g},{c:.6g},{d:.3g}" for e, a, b, c, d in zip(ends, ke, ke_err, flux, flux_err)]
    return "\n".join(lines) + "\n"


def checkpoint_sources(plan: Plan) -> set:
    """The runs whose final state another run starts from: each chain's source and its steps."""
    names = set()
    for item in plan.order:
        if isinstance(item, Chain):
            names.add(item.source)
            names.update(u.name for u in chain_units(item))
    return names


def save(args) -> int:
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs), Path(args.study)
    total, report = 0, []
    sources = checkpoint_sources(plan)
    for unit in plan.units():
        here, saved = live_dir(unit, live), saved_dir(unit, study)
        if not (here / "checkpoint.bin").exists():
            continue
        info = record(here) or {}
        if "error" in info:
            report.append(f"{unit.name}: checkpoint unreadable ({info['error']}); not saved")
            continue
        old = saved / "study.json"
        if old.exists() and json.loads(old.read_text()).get("step", -1) > info.get("step", 0):
            report.append(f"{unit.name}: the saved state (step {json.loads(old.read_text())['step']}) is newer; kept")
            continue
        tmp = saved.with_name(saved.name + ".saving")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        # The checkpoint is replaced by rename, so a copy is always one whole checkpoint.
        shutil.copyfile(here / "checkpoint.bin", tmp / "checkpoint.bin")
        info = record(tmp) or info
        (tmp / "base_layer.csv").unlink(missing_ok=True)
        try:
            finished = json.loads((here / "metadata.json").read_text()).get("status") == "finished"
        except (OSError, json.JSONDecodeError):
            finished = False
        if args.all_checkpoints or not finished or unit.name in sources:
            xz_file(tmp / "checkpoint.bin", tmp / "checkpoint.bin.xz")
        else:
            info["checkpoint"] = "not kept: the run is finished and no run starts from it"
        (tmp / "checkpoint.bin").unlink()
        for name in ("metadata.json", "config.toml", "profiles.csv", "base_layer.csv", "study.json"):
            if (here / name).exists() and not (name == "study.json"):
                shutil.copy2(here / name, tmp / name)
        info["machine_hours"] = machine_hours(here / "timeseries.csv")
        write_json_atomically(tmp / "study.json", info)
        if (here / "timeseries.csv").exists():
            thinned_series(here / "timeseries.csv", tmp / "timeseries.csv", SAVED_SERIES_EVERY)
            config = {}
            try:
                config = tomllib.loads(json.loads((here / "metadata.json").read_text()).get("config", ""))
            except (OSError, ValueError):
                pass
            (tmp / "windows.csv").write_text(window_table(here, config))
            xz_file(tmp / "timeseries.csv", tmp / "timeseries.csv.xz", "-9")
            (tmp / "timeseries.csv").unlink()
        if saved.exists():
            shutil.rmtree(saved)
        tmp.rename(saved)
        size = sum(f.stat().st_size for f in saved.iterdir())
        total += size
        report.append(f"{unit.name}: step {info.get('step', 0):,} saved, {size / 1e6:.2f} MB")
    for line in report:
        print(line)
    everything = sum(f.stat().st_size for f in study.rglob("*") if f.is_file())
    print(f"saved {total / 1e6:.2f} MB this time; {study} holds {everything / 1e6:.2f} MB")
    return 0


def progress(args) -> int:
    """A figure of every started run's KE/N and mass flux against steps (live runs, else the saved
    state), one row per dimension: how far each run is on its way to steady state."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plan = read_plan(Path(args.plan))
    live, study = Path(args.runs), Path(args.study)
    series = {}
    for u in plan.units():
        for d, name in ((live_dir(u, live), "timeseries.csv"), (saved_dir(u, study), "timeseries.csv.xz")):
            if (d / name).exists():
                try:
                    config = tomllib.loads((d / "config.toml").read_text())
                    t = ca.read_timeseries(d / name)
                except (OSError, ValueError, KeyError):
                    continue
                flowing = float(config.get("scene", {}).get("flowing", 1) or 1)
                series[u.name] = (u, t["step"], t["kinetic_translational"] / flowing, t["mass_flux"])
                break
    if not series:
        print("study: no started run to plot", file=sys.stderr)
        return 1
    scenes = sorted({u.scene for u, *_ in series.values()}, reverse=True)
    fig, axes = plt.subplots(len(scenes), 2, figsize=(10, 3.8 * len(scenes)), squeeze=False)
    for row, scene in enumerate(scenes):
        for name, (u, step, ke, flux) in series.items():
            if u.scene != scene:
                continue
            axes[row, 0].plot(step / 1e6, ke, lw=0.8, label=f"{name} ({u.tilt:g} deg)")
            axes[row, 1].plot(step / 1e6, flux, lw=0.8, label=f"{name} ({u.tilt:g} deg)")
        axes[row, 0].set_ylabel("KE / N (m g d)")
        axes[row, 1].set_ylabel("mass flux per unit width")
        for ax in axes[row]:
            ax.set_xlabel("steps (millions)")
            ax.set_title(f"{scene.upper()} at the paper's size")
            ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    print(f"wrote {out}: {len(series)} runs")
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
    f.add_argument("--theta-r3d", help="3D angle of repose DEG[,ERR] for the phi fit (default: bracketed)")
    f.add_argument("--plan", help="a study plan (study/plan.toml): its chains give theta_r by lowering")
    f.add_argument("--states", default="steady,developing",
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
            c.add_argument("--out", default="docs/figures/paper-size/progress.png", help="the PNG to write")
    args = parser.parse_args(argv)
    commands = {"sweep": sweep, "figures": figures, "status": status, "resume": resume, "stop": stop, "save": save,
                "scheduler": scheduler, "progress": progress}
    try:
        return commands[args.command](args)
    except UsageError as e:
        print(f"study: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
