"""Analysis of chute run directories: the derived quantities and fits of the paper.

Reads what `chute run` leaves in a run directory (metadata.json, config.toml, profiles.csv; see
docs/chute.md) and derives, with errors, the numbers of Ertas, Grest, Halsey, Levine and Silbert,
"Gravity-driven Dense Granular Flows":

  - bulk packing fraction, normal stress anomaly (sigma_xx - sigma_zz)/sigma_zz and, in 3D,
    sigma_yy/sigma_zz, averaged over the bulk slices (Fig. 2);
  - the fits of phi(theta): phi_max - c (theta - theta_r)^2 in 2D, phi_max - c (theta - theta_r)
    in 3D (Eqs. 9-10);
  - the Mohr-Coulomb gap angle delta_theta(z) = theta_MC - theta, sin(theta_MC) = R / C for the
    Mohr circle through (sigma_zz, sigma_xz) and (sigma_xx, -sigma_xz), and its exponential
    approach from the surface value to the bulk value (Fig. 3);
  - Bagnold fits gamma_dot = a sqrt(sigma_xz - s0) (s0 = 0 in 3D) below the surface layer (Fig. 4);
  - the angle of repose and the largest stable tilt bracketed by the runs' flow states.

Units are the paper's: d = m = g = 1; stresses in m g / d^2, rates in sqrt(g/d), angles in degrees.
Stress signs are the driver's: normal stresses positive in compression, sigma_xz positive down
the slope (steady flow: sigma_xz = tan(theta) sigma_zz).

Errors. profiles.csv carries one standard error per slice (over time blocks) but not the blocks
themselves, so the correlation between slices and between columns is unknown. A bulk mean's error
is therefore the mean of its slices' errors, the bound for fully correlated slices (independent
slices would give a sqrt(n) smaller one). Neighbouring phi slices are anti-correlated (layers
shift), and the driver's block error of bulk phi is smaller still, so bulk phi over the driver's
slices is the driver's summary value and error; so are the normal stress anomaly and
sigma_yy/sigma_zz there, which the driver forms from the bulk's sums block by block (a ratio of
sums, where the profiles would give a mean of slice ratios). Derived slice values (ratios, the
gap angle) propagate the column errors to first order as if independent. Fits weight each point
by its error (x errors folded in as an effective variance), take parameter errors from the
covariance, and scale them by sqrt(chi^2/dof) when that exceeds 1, so that scatter beyond the
quoted errors widens the result rather than being ignored. The gap-angle and Bagnold fits run
over neighbouring slices, which share particles: they are redone with an AR(1) covariance whose
correlation is estimated from the first fit's residuals (`correlated_refit`).

Also here: a checkpoint reader (the study's status and its base-layer record), the drift check
that revokes a steady label, theta_r by lowering, lift-off (theta_max), replica scatter.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import curve_fit

FLOW_STATES = ("developing", "steady", "stopped", "accelerating", "lifted_off")  # the C++ FlowState's order
# The driver's verdicts that say the tilt is above theta_max: lifted off the base and accelerating
# (the paper's criterion), or accelerating past run.max_speed.
ABOVE_THETA_MAX = ("accelerating", "lifted_off")
# The analysis' labels of a finished run the driver judged steady whose flow then drifted while it
# was averaged (Run.flow_state), by the sign of the drift of KE/N (or of the flux).
DRIFTING_UP, DRIFTING_DOWN = "drifting_up", "drifting_down"
DRIFTING = (DRIFTING_UP, DRIFTING_DOWN)
# A drifting run flowed through its whole averaging window after a steady verdict, which is what a
# bracket needs, but its drift could be the start of what the bracket excludes: a rising one may
# be accelerating, a falling one may be stopping. So each counts only for the bound its drift
# cannot threaten: a flow that does not stop bounds theta_r from above, one that does not
# accelerate bounds theta_max from below.
NOT_STOPPING = ("steady", DRIFTING_UP)
NOT_ACCELERATING = ("steady", DRIFTING_DOWN)
# The version of the rule Run.flow_state applies: a cached verdict of another version is judged again.
FLOW_STATE_RULE = 2


@dataclass(frozen=True)
class Measured:
    """A value with its standard error."""

    value: float
    error: float

    def text(self, digits: int = 3) -> str:
        if not math.isfinite(self.value):
            return "n/a"
        return f"{self.value:.{digits}f} +- {self.error:.{digits}f}"


NOT_MEASURED = Measured(math.nan, math.nan)


# ---------------------------------------------------------------------------------------------
# Reading run directories


@dataclass
class Profiles:
    """profiles.csv: slice centres z and, per quantity, the mean and standard error per slice."""

    z: np.ndarray
    values: dict[str, np.ndarray]
    errors: dict[str, np.ndarray]
    comments: list[str] = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]

    def error(self, name: str) -> np.ndarray:
        return self.errors[name]

    def __contains__(self, name: str) -> bool:
        return name in self.values


def read_profiles(path: str | Path) -> Profiles:
    """Reads the driver's profiles.csv: '#' comment lines, a header `z,name,name_err,...`, rows."""
    path = Path(path)
    comments: list[str] = []
    header: list[str] | None = None
    rows: list[list[float]] = []
    with path.open() as f:
        for number, line in enumerate(f, start=1):
            line = line.strip()
            if not line:
                continue
            if line.startswith("#"):
                comments.append(line[1:].strip())
                continue
            cells = line.split(",")
            if header is None:
                header = cells
                if header[0] != "z":
                    raise ValueError(f"{path}:{number}: the header must start with z, found {header[0]!r}")
                continue
            if len(cells) != len(header):
                raise ValueError(f"{path}:{number}: {len(cells)} cells, the header has {len(header)}")
            try:
                rows.append([float(c) for c in cells])
            except ValueError as e:
                raise ValueError(f"{path}:{number}: {e}") from None
    if header is None:
        raise ValueError(f"{path}: no header line")
    table = np.array(rows, dtype=float).reshape(len(rows), len(header))
    index = {name: k for k, name in enumerate(header)}
    values, errors = {}, {}
    for name, k in index.items():
        if name == "z" or name.endswith("_err"):
            continue
        values[name] = table[:, k]
        errors[name] = table[:, index[name + "_err"]] if name + "_err" in index else np.full(len(rows), np.nan)
    return Profiles(table[:, index["z"]], values, errors, comments)


@dataclass
class Run:
    """One run directory: its status, tilt, dimension, the driver's summary and profiles."""

    directory: Path
    status: str
    dimension: int
    tilt: float
    config: dict
    summary: dict
    profiles: Profiles | None

    @property
    def flow_state(self) -> str:
        """The driver's final state, with the steady label replaced by DRIFTING_UP or _DOWN (the
        sign of the trend) when the flow drifted after the verdict: the window means after the
        verdict have a significant trend (`drift_after`, from the run's time series), or the
        driver's detector says developing at the end of a finished run it had judged steady and
        averaged. A drifting run's averages include the drift; for the brackets see
        NOT_STOPPING and NOT_ACCELERATING."""
        state = self.summary.get("flow_state", "developing")
        drift = self.drift
        if drift is None or not math.isfinite(drift.slope):
            return state
        revoked_here = state == "steady" and drift.drifting
        revoked_by_driver = (state == "developing" and self.status == "finished"
                             and self.summary.get("averaged_from_step") is not None
                             and int(self.summary.get("steady_at_step") or 0) > 0)
        if revoked_here or revoked_by_driver:
            return DRIFTING_UP if drift.slope > 0 else DRIFTING_DOWN
        return state

    @property
    def drift(self) -> "Drift | None":
        """The trend of KE/N (or, when that one drifts and KE/N does not, of the mass flux) over
        the detector windows after the steady verdict, the detector's two series; None when the
        run has no time series or no verdict."""
        if "_drift" not in self.__dict__:
            self.__dict__["_drift"] = self._find_drift()
        return self.__dict__["_drift"]

    def _find_drift(self) -> "Drift | None":
        steady_at = int(self.summary.get("steady_at_step") or 0)
        path = next((self.directory / n for n in ("timeseries.csv", "timeseries.csv.xz")
                     if (self.directory / n).exists()), None)
        if steady_at <= 0 or path is None:
            return None
        series = read_timeseries(path)
        window = int(self.config.get("run", {}).get("window_steps", 500000))
        mobile = float(mobile_count(self.config))
        found = []
        for values in (series["kinetic_translational"] / mobile, series["mass_flux"]):
            ends, means, errors = window_means(series["step"], values, window, steady_at)
            found.append(drift_after(ends, means, errors, steady_at))
        return next((d for d in found if d.drifting), found[0])

    def number(self, key: str) -> float:
        """A summary number; nan when missing or null (JSON has no nan)."""
        value = self.summary.get(key)
        return float(value) if isinstance(value, (int, float)) else math.nan

    def measured(self, key: str, fallback: Measured) -> Measured:
        """A summary number with its error (key + "_error"); fallback when the summary lacks it."""
        value = self.number(key)
        return Measured(value, self.number(f"{key}_error")) if math.isfinite(value) else fallback

    @property
    def base_top(self) -> float:
        return self.number("base_top")

    @property
    def surface_height(self) -> float:
        """The driver's surface when it has one, else recomputed from the profile."""
        h = self.number("surface_height")
        if (not math.isfinite(h) or h == 0.0) and self.profiles is not None:
            h = surface_height(self.profiles)
        return h


def mobile_count(config: dict) -> int:
    """The mobile particles of a chute run by its config: scene.flowing, times scene.stack for a
    start from a checkpoint whose layer is stacked (docs/chute.md; the study's checkpoint starts
    come from loose runs of the same scene, so their scene.flowing is the source's)."""
    scene = config.get("scene", {})
    stack = int(scene.get("stack", 1) or 1) if scene.get("start", "loose") == "checkpoint" else 1
    return int(scene.get("flowing", 1) or 1) * stack


def read_run(directory: str | Path) -> Run:
    """Reads metadata.json and config.toml (required) and profiles.csv (when the run wrote one)."""
    directory = Path(directory)
    meta = json.loads((directory / "metadata.json").read_text())
    config_path = directory / "config.toml"
    config = tomllib.loads(config_path.read_text() if config_path.exists() else meta.get("config", ""))
    profiles_path = directory / "profiles.csv"
    profiles = read_profiles(profiles_path) if profiles_path.exists() else None
    dimension = meta["dimension"] if "dimension" in meta else config["scene"]["dimension"]
    return Run(directory, meta.get("status", "unknown"), int(dimension),
               float(config["run"]["tilt"]), config, meta.get("summary", {}), profiles)


def find_runs(root: str | Path, skipped: list[str] | None = None) -> list[Run]:
    """Every run directory below root (any depth), sorted by tilt then path. A directory that
    cannot be read is left out and, when `skipped` is given, named there with the reason."""
    runs = []
    for meta in sorted(Path(root).rglob("metadata.json")):
        try:
            runs.append(read_run(meta.parent))
        except (OSError, ValueError, KeyError, TypeError) as e:  # JSON and TOML errors are ValueErrors
            if skipped is not None:
                skipped.append(f"{meta.parent}: unreadable run ({type(e).__name__}: {e})")
    return sorted(runs, key=lambda r: (r.tilt, str(r.directory)))


# ---------------------------------------------------------------------------------------------
# The bulk


def surface_height(profiles: Profiles) -> float:
    """The driver's surface: the highest slice with phi at least half its maximum."""
    phi = profiles["phi"]
    finite = np.isfinite(phi)
    if not finite.any():
        return math.nan
    peak = np.max(phi[finite])
    return float(profiles.z[finite & (phi >= 0.5 * peak)].max())


@dataclass(frozen=True)
class BulkRegion:
    """Slices more than base_margin above the base top and surface_margin below the surface.

    The defaults are the driver's summary (clear of the base's layering and of the 5-8 d surface
    layer of the paper). If the assembly is too thin for them, the driver falls back to 1 d and
    1 d; so does this.
    """

    base_margin: float = 4.0
    surface_margin: float = 6.0

    def bounds(self, base_top: float, surface: float) -> tuple[float, float]:
        lo, hi = base_top + self.base_margin, surface - self.surface_margin
        if hi <= lo:
            lo, hi = base_top + 1.0, surface - 1.0
        return lo, hi

    def mask(self, z: np.ndarray, base_top: float, surface: float) -> np.ndarray:
        lo, hi = self.bounds(base_top, surface)
        return (z >= lo) & (z <= hi)


def bulk_mean(values: np.ndarray, errors: np.ndarray, mask: np.ndarray) -> Measured:
    """Mean over the finite masked slices; error: the mean slice error (fully correlated bound)."""
    use = mask & np.isfinite(values) & np.isfinite(errors)
    if not use.any():
        return NOT_MEASURED
    return Measured(float(np.mean(values[use])), float(np.mean(errors[use])))


# A boundary layer: slices off the bulk phi by more than this fraction of it and this many of their
# standard errors, counted from the wall inward; it ends at the first run of LAYER_GAP_SLICES
# slices within them (one period of the base's layering, whose troughs and crests cross the
# tolerance at different heights).
LAYER_TOLERANCE = 0.02
LAYER_SIGMAS = 2.0
LAYER_GAP_SLICES = 2


@dataclass(frozen=True)
class BoundaryLayers:
    """The layers at the base and below the surface where phi is off the bulk's (d), and the decay
    length of the surface layer's deficit (a fit; None where too few slices are off). The base's
    layering has no such fit: its envelope stays near its first amplitude for several d, then
    falls, which an exponential from the wall does not describe."""

    base: float                         # base top to the centre of the layer's last slice
    surface: float                      # the centre of the layer's last slice to the surface
    surface_decay: "Fit | None" = None  # |phi - bulk| / bulk = amplitude exp(-(surface - z) / length)


def wall_layer(off: np.ndarray) -> int:
    """How many slices, from the wall inward (index 0), belong to the layer: up to the last off
    slice before the first LAYER_GAP_SLICES in a row that are not."""
    last, gap = -1, 0
    for k, is_off in enumerate(off):
        if is_off:
            last, gap = k, 0
        else:
            gap += 1
            if gap >= LAYER_GAP_SLICES:
                break
    return last + 1


def layer_decay(distance: np.ndarray, deviation: np.ndarray, error: np.ndarray) -> "Fit | None":
    """deviation = A exp(-distance / length) over a layer's slices (distances from its wall)."""
    if len(distance) < 3:
        return None
    model = lambda x, amplitude, length: amplitude * np.exp(-x / length)  # noqa: E731
    depth = float(np.max(distance)) + 1.0
    try:
        return weighted_fit(model, distance, deviation, np.maximum(error, 1e-12),
                            [float(np.max(deviation)), 0.5 * depth], ("amplitude", "length"),
                            bounds=([0.0, 0.05], [1.0, 10.0 * depth]))
    except (ValueError, RuntimeError):
        return None


def boundary_layers(p: Profiles, base_top: float, surface: float, bulk_phi: float,
                    tolerance: float = LAYER_TOLERANCE) -> BoundaryLayers:
    """The paper's boundary layers (its 2D runs at N = 5000 and 20 000: "the thicknesses of the
    boundary layers at the bottom and top are independent of the height"), read slice by slice
    from each wall inward: a slice is off when its phi differs from bulk_phi by more than
    `tolerance` of it plus LAYER_SIGMAS of its standard errors (noise at the threshold does not
    count), and a layer ends at LAYER_GAP_SLICES slices in a row that are not off. Unsmoothed, so
    the base's layering (phi alternating slice by slice) counts until its amplitude falls below the
    tolerance. Distances are between slice centres and base_top or the surface (0: no slice next
    to the wall is off). The surface layer's relative deficit is fitted by an exponential decay
    from the surface over the layer's slices: its length does not depend on where between slices
    the surface falls, where the extent and the amplitude do. nan when bulk_phi is not finite or
    the middle of the layer is itself off the bulk (no plateau to measure from)."""
    nan = BoundaryLayers(math.nan, math.nan)
    if not (math.isfinite(bulk_phi) and bulk_phi > 0.0):
        return nan
    z, phi = p.z, p["phi"]
    err = np.nan_to_num(p.error("phi"), nan=0.0)
    middle = 0.5 * (base_top + surface)
    inside = np.isfinite(phi) & (z > base_top) & (z <= surface)
    deviation = np.abs(phi - bulk_phi) / bulk_phi
    off = inside & (deviation > tolerance + LAYER_SIGMAS * err / bulk_phi)
    plateau = inside & (np.abs(z - middle) <= 1.0)
    if not plateau.any() or off[plateau].any():
        return nan
    lower = np.flatnonzero(inside & (z < middle))          # from the base up
    upper = np.flatnonzero(inside & (z > middle))[::-1]    # from the surface down
    n_low, n_up = wall_layer(off[lower]), wall_layer(off[upper])
    base = float(z[lower[n_low - 1]] - base_top) if n_low else 0.0
    top = float(surface - z[upper[n_up - 1]]) if n_up else 0.0
    up = upper[:n_up]
    return BoundaryLayers(base, top, layer_decay(surface - z[up], deviation[up], err[up] / bulk_phi))


# ---------------------------------------------------------------------------------------------
# Stress-derived slice quantities


def ratio(num: np.ndarray, num_err: np.ndarray, den: np.ndarray, den_err: np.ndarray,
          offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """num/den - offset per slice, first-order error for independent num and den (nan where den <= 0)."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(den > 0, num / den, np.nan)
        err = np.sqrt(np.asarray(num_err, float) ** 2 + (r * np.asarray(den_err, float)) ** 2) / den
    return r - offset, np.where(den > 0, err, np.nan)


def normal_stress_anomaly(p: Profiles) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_xx - sigma_zz)/sigma_zz = sigma_xx/sigma_zz - 1 per slice."""
    return ratio(p["sigma_xx"], p.error("sigma_xx"), p["sigma_zz"], p.error("sigma_zz"), offset=1.0)


def mohr_coulomb_angle(sxx, szz, sxz, sxx_err=0.0, szz_err=0.0, sxz_err=0.0):
    """theta_MC in degrees and its error: sin(theta_MC) = R / C for the Mohr circle through
    A = (sigma_zz, sigma_xz) and B = (sigma_xx, -sigma_xz), C = (sigma_xx + sigma_zz)/2,
    R = sqrt(((sigma_xx - sigma_zz)/2)^2 + sigma_xz^2). nan where C <= 0 or R >= C (no tangent
    through the origin: the circle reaches tension).
    """
    sxx, szz, sxz = (np.asarray(a, float) for a in (sxx, szz, sxz))
    half = 0.5 * (sxx - szz)
    centre = 0.5 * (sxx + szz)
    radius = np.hypot(half, sxz)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = radius / centre
        valid = (centre > 0) & (s < 1)
        s = np.where(valid, s, np.nan)
        angle = np.degrees(np.arcsin(s))
        # d(R/C)/dx = R_x / C - R C_x / C^2: R_xx = half / (2 R) = -R_zz, R_xz = sigma_xz / R,
        # C_xx = C_zz = 1/2, C_xz = 0.
        ds_xx = 0.5 * half / (radius * centre) - 0.5 * radius / centre**2
        ds_zz = -0.5 * half / (radius * centre) - 0.5 * radius / centre**2
        ds_xz = sxz / (radius * centre)
        ds = np.sqrt((ds_xx * sxx_err) ** 2 + (ds_zz * szz_err) ** 2 + (ds_xz * sxz_err) ** 2)
        err = np.degrees(ds / np.sqrt(1.0 - s**2))
    return angle, np.where(valid, err, np.nan)


def gap_angle(p: Profiles, tilt_degrees: float) -> tuple[np.ndarray, np.ndarray]:
    """delta_theta(z) = theta_MC(z) - theta, degrees, with its error (the tilt is exact)."""
    angle, err = mohr_coulomb_angle(p["sigma_xx"], p["sigma_zz"], p["sigma_xz"], p.error("sigma_xx"),
                                    p.error("sigma_zz"), p.error("sigma_xz"))
    return angle - tilt_degrees, err


# ---------------------------------------------------------------------------------------------
# Fits


@dataclass
class Fit:
    """A weighted least-squares fit: parameter values and errors, chi^2 and degrees of freedom."""

    names: tuple[str, ...]
    values: np.ndarray
    errors: np.ndarray
    covariance: np.ndarray
    chi2: float
    dof: int
    model: Callable = field(repr=False)
    fixed: dict = field(default_factory=dict)
    at_bounds: tuple[str, ...] = ()  # parameters the fit pinned to a bound: their errors mean little
    correlation: float = 0.0         # neighbouring points' error correlation the fit assumed (AR(1))

    def __getitem__(self, name: str) -> Measured:
        if name in self.fixed:
            return self.fixed[name]
        k = self.names.index(name)
        return Measured(float(self.values[k]), float(self.errors[k]))

    def __call__(self, x):
        return self.model(np.asarray(x, float), *self.values)

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else math.nan


def weighted_fit(model: Callable, x, y, y_err, p0: Sequence[float], names: Sequence[str], x_err=None,
                 bounds=(-np.inf, np.inf)) -> Fit:
    """Fits y = model(x, *p) with curve_fit (absolute errors).

    x errors enter as an effective variance y_err^2 + (model'(x) x_err)^2, the derivative taken at
    the previous fit (two passes). Parameter errors are scaled by sqrt(chi^2/dof) when it exceeds 1.
    """
    x, y, y_err = (np.asarray(a, float) for a in (x, y, y_err))
    x_err = np.zeros_like(x) if x_err is None else np.asarray(x_err, float)
    use = np.isfinite(x) & np.isfinite(y) & np.isfinite(y_err) & (y_err > 0) & np.isfinite(x_err)
    x, y, y_err, x_err = x[use], y[use], y_err[use], x_err[use]
    if len(x) < len(p0):
        raise ValueError(f"{len(x)} usable point{'' if len(x) == 1 else 's'} for {len(p0)} parameters")
    sigma = y_err
    p = np.asarray(p0, float)
    for _ in range(2 if np.any(x_err > 0) else 1):
        p, cov = curve_fit(model, x, y, p0=p, sigma=sigma, absolute_sigma=True, bounds=bounds, maxfev=20000)
        h = 1e-6 * np.maximum(np.abs(x), 1.0)
        slope = (model(x + h, *p) - model(x - h, *p)) / (2 * h)
        sigma = np.sqrt(y_err**2 + (slope * x_err) ** 2)
    chi2 = float(np.sum(((y - model(x, *p)) / sigma) ** 2))
    dof = len(x) - len(p)
    scale = max(1.0, math.sqrt(chi2 / dof)) if dof > 0 else 1.0
    errors = np.sqrt(np.diag(cov)) * scale
    lo, hi = (np.broadcast_to(np.asarray(b, float), p.shape) for b in bounds)
    pinned = tuple(n for n, v, a, b in zip(names, p, lo, hi)
                   if any(math.isfinite(e) and abs(v - e) <= 1e-6 * max(1.0, abs(e)) for e in (a, b)))
    return Fit(tuple(names), p, errors, cov * scale**2, chi2, dof, model, at_bounds=pinned)


def phi_tilt_model_2d(theta, phi_max, c, theta_r):
    return phi_max - c * (theta - theta_r) ** 2


PHI_TILT_FORMS = ("vertex", "line")


def fit_phi_tilt(tilts, phi, phi_err, dimension: int, theta_r: Measured | None = None, form: str | None = None) -> Fit:
    """Bulk phi against tilt (degrees) in the paper's form of the dimension, Eq. 9 (2D: "vertex")
    or Eq. 10 (3D: "line"), or in the form named.

    The vertex form phi_max - c (theta - theta_r)^2 fixes all three of phi_max, c, theta_r. A line
    cannot tell phi_max from theta_r, so theta_r is given (the bracketed angle of repose) and its
    error is carried into phi_max as c * error(theta_r).
    """
    form = form or ("vertex" if dimension == 2 else "line")
    if form not in PHI_TILT_FORMS:
        raise ValueError(f"unknown phi(theta) form {form!r} (known: {', '.join(PHI_TILT_FORMS)})")
    tilts, phi = np.asarray(tilts, float), np.asarray(phi, float)
    if form == "vertex":
        # Start from the parabola through the points (a linear fit): the vertex form alone is
        # easily lost when theta_r lies outside the tilts, as it does (flow needs theta > theta_r).
        p0 = [float(np.nanmax(phi)), 1e-4, float(np.nanmin(tilts)) - 1.0]
        ok = np.isfinite(phi)
        if ok.sum() >= 3:
            a2, a1, a0 = np.polyfit(tilts[ok], phi[ok], 2)
            if a2 < 0:
                p0 = [a0 - a1 * a1 / (4 * a2), -a2, -a1 / (2 * a2)]
        return weighted_fit(phi_tilt_model_2d, tilts, phi, phi_err, p0, ("phi_max", "c", "theta_r"))
    if theta_r is None or not math.isfinite(theta_r.value):
        raise ValueError("the line needs theta_r (it cannot separate phi_max from theta_r)")
    tr = theta_r.value

    def line(theta, phi_max, c):
        return phi_max - c * (theta - tr)

    fit = weighted_fit(line, tilts, phi, phi_err, [float(np.nanmax(phi)), 1e-3], ("phi_max", "c"))
    tr_err = theta_r.error if math.isfinite(theta_r.error) else 0.0
    # phi_max is the line's value at theta_r: moving theta_r by e moves it by -c e, c unchanged.
    fit.covariance[0, 0] += (fit.values[1] * tr_err) ** 2
    fit.errors = np.sqrt(np.diag(fit.covariance))
    fit.fixed = {"theta_r": theta_r}
    return fit


def gap_profile_model(surface: float):
    """delta(z) = bulk + (surf - bulk) exp(-(h - z)/lambda), h the surface height."""

    def model(z, bulk, surf, decay):
        return bulk + (surf - bulk) * np.exp(-(surface - z) / decay)

    return model


def fit_gap_profile(z, delta, delta_err, surface: float, correlated: bool = True) -> Fit:
    """Exponential approach of the gap angle from its surface value (at z = h) to its bulk value.

    The decay length is bounded by the depth of the fitted range: a longer one means the data show
    no surface layer, and the fit reports it pinned (Fit.at_bounds). Neighbouring slices share
    particles and contacts, so their errors are correlated; with `correlated` (the default) the
    fit is redone with an AR(1) covariance estimated from its residuals (`correlated_refit`).
    """
    z, delta = np.asarray(z, float), np.asarray(delta, float)
    depth = max(float(surface - np.min(z)), 0.2) if len(z) else 1.0
    ok = np.isfinite(delta)
    deep = ok & (z < surface - 6.0)
    bulk0 = float(np.median(delta[deep])) if deep.any() else float(np.nanmedian(delta))
    top = ok & (z > surface - 1.5)
    surf0 = float(np.median(delta[top])) if top.any() else bulk0
    model, names = gap_profile_model(surface), ("bulk", "surf", "decay")
    bounds = ([-90, -90, 0.05], [90, 90, depth])
    naive = weighted_fit(model, z, delta, delta_err, [bulk0, surf0, min(2.0, 0.5 * depth)], names, bounds=bounds)
    if not correlated:
        return naive
    return correlated_refit(naive, model, z, delta, delta_err, names, bounds)


def residual_correlation(fit: Fit, x, y, y_err) -> tuple[float, np.ndarray]:
    """Lag-one autocorrelation of the normalised residuals of a fit on evenly spaced points, the
    AR(1) estimate of the correlation between neighbouring slices; negative values (anti-
    correlated layers) are taken as 0, which overstates rather than understates the errors."""
    x, y, y_err = (np.asarray(a, float) for a in (x, y, y_err))
    use = np.isfinite(x) & np.isfinite(y) & np.isfinite(y_err) & (y_err > 0)
    x, y, y_err = x[use], y[use], y_err[use]
    order = np.argsort(x)
    r = ((y - fit(x)) / y_err)[order]
    r = r - r.mean()
    if len(r) < 4 or not np.any(r):
        return 0.0, use
    rho = float(np.sum(r[1:] * r[:-1]) / np.sum(r * r))
    return min(max(rho, 0.0), 0.95), use


def correlated_refit(naive: Fit, model, x, y, y_err, names, bounds) -> Fit:
    """Refits with the covariance C_ij = e_i e_j rho^|i - j| of slices correlated as AR(1), rho from
    the naive fit's residuals (`residual_correlation`): generalised least squares, whose parameter
    errors hold for correlated slices where the naive fit's understate them. chi^2 is
    r^T C^-1 r. The fit keeps rho (Fit.correlation)."""
    rho, use = residual_correlation(naive, x, y, y_err)
    if rho == 0.0:
        naive.correlation = 0.0
        return naive
    x, y, e = (np.asarray(a, float)[use] for a in (x, y, y_err))
    rank = np.argsort(np.argsort(x))  # neighbours in x are neighbouring slices (z or sigma_xz order)
    lags = np.abs(np.subtract.outer(rank, rank))
    cov = np.outer(e, e) * rho**lags
    p, pcov = curve_fit(model, x, y, p0=naive.values, sigma=cov, absolute_sigma=True, bounds=bounds, maxfev=20000)
    r = y - model(x, *p)
    chi2 = float(r @ np.linalg.solve(cov, r))
    dof = len(x) - len(p)
    scale = max(1.0, math.sqrt(chi2 / dof)) if dof > 0 else 1.0
    lo, hi = (np.broadcast_to(np.asarray(b, float), p.shape) for b in bounds)
    pinned = tuple(n for n, v, a, b in zip(names, p, lo, hi)
                   if any(math.isfinite(q) and abs(v - q) <= 1e-6 * max(1.0, abs(q)) for q in (a, b)))
    return Fit(tuple(names), p, np.sqrt(np.diag(pcov)) * scale, pcov * scale**2, chi2, dof, model,
               at_bounds=pinned, correlation=rho)


def bagnold_model(offset: bool):
    """gamma_dot = a sqrt(sigma_xz - s0) (sigma_xz proportional to gamma_dot^2); s0 = 0 without offset."""
    if offset:
        return lambda s, a, s0: a * np.sqrt(np.clip(s - s0, 0.0, None))
    return lambda s, a: a * np.sqrt(np.clip(s, 0.0, None))


def fit_bagnold(sigma_xz, sigma_xz_err, shear_rate, shear_rate_err, offset: bool, correlated: bool = True) -> Fit:
    """Bagnold fit of the shear rate against the shear stress, x errors folded in. With
    `correlated` (the default) it is redone with the slices' AR(1) covariance from its residuals
    (`correlated_refit`, on the effective errors): neighbouring slices share particles, and the
    shear rate is a central difference of two slices' velocities."""
    naive = _fit_bagnold(sigma_xz, sigma_xz_err, shear_rate, shear_rate_err, offset)
    if not correlated:
        return naive
    s, g = np.asarray(sigma_xz, float), np.asarray(shear_rate, float)
    h = 1e-6 * np.maximum(np.abs(s), 1.0)
    slope = (naive(s + h) - naive(s - h)) / (2 * h)
    effective = np.sqrt(np.asarray(shear_rate_err, float) ** 2 + (slope * np.asarray(sigma_xz_err, float)) ** 2)
    return correlated_refit(naive, naive.model, s, g, effective, naive.names, bagnold_bounds(s, g, offset))


def bagnold_bounds(s, g, offset: bool):
    """a >= 0; with an offset, s0 below the smallest stress fitted (the root must be real) and above
    minus the largest: without a lower bound a flat profile runs off to a -> 0, s0 -> -infinity."""
    ok = np.isfinite(s) & np.isfinite(g) & (s > 0)
    if not offset:
        return [0.0], [np.inf]
    smin = float(np.min(s[ok])) if ok.any() else 1.0
    smax = float(np.max(s[ok])) if ok.any() else 1.0
    return [0.0, -smax], [np.inf, smin]


def _fit_bagnold(sigma_xz, sigma_xz_err, shear_rate, shear_rate_err, offset: bool) -> Fit:
    """The fit with independent slices."""
    s, g = np.asarray(sigma_xz, float), np.asarray(shear_rate, float)
    ok = np.isfinite(s) & np.isfinite(g) & (s > 0)
    a0 = float(np.median(g[ok] / np.sqrt(s[ok]))) if ok.any() else 1.0
    a0 = a0 if a0 > 0 else 1.0  # the fit is bounded to a >= 0; a noisy profile may start outside
    p0, names = ([a0, 0.0], ("a", "s0")) if offset else ([a0], ("a",))
    return weighted_fit(bagnold_model(offset), s, g, shear_rate_err, p0, names, x_err=sigma_xz_err,
                        bounds=bagnold_bounds(s, g, offset))


# ---------------------------------------------------------------------------------------------
# Flow states against tilt


@dataclass(frozen=True)
class Bracket:
    """lower < angle <= upper; a bound is nan when no run pins it."""

    lower: float
    upper: float

    def estimate(self) -> Measured:
        """The midpoint with the half-width as its error (nan unless both bounds are known)."""
        if math.isfinite(self.lower) and math.isfinite(self.upper):
            return Measured(0.5 * (self.lower + self.upper), 0.5 * (self.upper - self.lower))
        return NOT_MEASURED

    def text(self) -> str:
        lo = f"{self.lower:g}" if math.isfinite(self.lower) else "?"
        hi = f"{self.upper:g}" if math.isfinite(self.upper) else "?"
        return f"({lo}, {hi}]"


def bracket_angles(states: Sequence[tuple[float, str]]) -> tuple[Bracket, Bracket, list[str]]:
    """The angle of repose theta_r (highest stopped tilt, lowest tilt that flowed without
    stopping] and the largest stable tilt theta_max (highest tilt that flowed without
    accelerating, lowest tilt above it: lifted off or accelerating): steady runs count for both,
    drifting ones for the bound their drift cannot threaten (NOT_STOPPING, NOT_ACCELERATING);
    'developing' runs decide nothing. Returns both brackets and notes on tilts that contradict the
    ordering and on the drifting tilts used.
    """
    stopped = sorted(t for t, s in states if s == "stopped")
    flows = sorted(t for t, s in states if s in NOT_STOPPING)
    holds = sorted(t for t, s in states if s in NOT_ACCELERATING)
    accel = sorted(t for t, s in states if s in ABOVE_THETA_MAX)
    named = {t: s for t, s in states if s in ABOVE_THETA_MAX}
    notes = [f"drifting up at {t:g} deg: bounds theta_r only (a rising energy may be an acceleration)"
             for t, s in sorted(states) if s == DRIFTING_UP]
    notes += [f"drifting down at {t:g} deg: bounds theta_max only (a falling energy may be a flow that stops)"
              for t, s in sorted(states) if s == DRIFTING_DOWN]
    nan = math.nan
    if not flows and not holds:
        if stopped or accel:
            notes.append("no steady run: the bracket spans the whole steady range")
        return Bracket(stopped[-1] if stopped else nan, accel[0] if accel else nan), Bracket(nan, nan), notes
    # Without a bound from one side a bracket keeps the other: a lift-off above flows that all
    # drifted up still caps theta_max, a stop below flows that all drifted down still floors theta_r.
    repose = Bracket(stopped[-1] if stopped else nan, nan)
    largest = Bracket(nan, accel[0] if accel else nan)
    if flows:
        below = [t for t in stopped if t < flows[0]]
        repose = Bracket(below[-1] if below else nan, flows[0])
        notes += [f"stopped at {t:g} deg above the flow at {flows[0]:g} deg (hysteresis?)" for t in stopped if t > flows[0]]
    if holds:
        above = [t for t in accel if t > holds[-1]]
        largest = Bracket(holds[-1], above[0] if above else nan)
        notes += [f"{named[t].replace('_', ' ')} at {t:g} deg below the steady flow at {holds[-1]:g} deg"
                  for t in accel if t < holds[-1]]
    return repose, largest, notes


# ---------------------------------------------------------------------------------------------
# Everything derived from one run


@dataclass
class RunAnalysis:
    run: Run
    region: BulkRegion
    bulk_bounds: tuple[float, float]
    bulk: np.ndarray                 # slice mask of the bulk
    phi: Measured
    anomaly: Measured
    yy_ratio: Measured               # sigma_yy / sigma_zz, 3D only
    gap: np.ndarray                  # delta_theta per slice (degrees)
    gap_err: np.ndarray
    gap_bulk_mean: Measured
    gap_fit: Fit | None
    bagnold: Fit | None
    bagnold_slices: np.ndarray       # slice mask used by the Bagnold fit
    notes: list[str] = field(default_factory=list)


def analyse_run(run: Run, region: BulkRegion = BulkRegion()) -> RunAnalysis:
    """The paper's per-run numbers from one run's profiles (which it must have)."""
    p = run.profiles
    if p is None:
        raise ValueError(f"{run.directory}: no profiles.csv")
    base, surface = run.base_top, run.surface_height
    lo, hi = region.bounds(base, surface)
    bulk = region.mask(p.z, base, surface)
    notes = []
    phi = bulk_mean(p["phi"], p.error("phi"), bulk)
    anomaly = bulk_mean(*normal_stress_anomaly(p), bulk)
    yy = NOT_MEASURED
    if run.dimension == 3:
        yy = bulk_mean(*ratio(p["sigma_yy"], p.error("sigma_yy"), p["sigma_zz"], p.error("sigma_zz")), bulk)
    if region == BulkRegion():
        # The same slices as the driver's summary, whose errors come from the blocks themselves:
        # neighbouring phi slices are anti-correlated (layers shift), and the driver forms the
        # stress ratios from the bulk's sums block by block, so the bound overstates all three.
        phi = run.measured("bulk_packing_fraction", phi)
        anomaly = run.measured("bulk_normal_stress_anomaly", anomaly)
        if run.dimension == 3:
            yy = run.measured("bulk_sigma_yy_over_sigma_zz", yy)
    gap, gap_err = gap_angle(p, run.tilt)
    gap_bulk = bulk_mean(gap, gap_err, bulk)
    in_range = (p.z >= lo) & (p.z <= surface)
    gap_fit = None
    try:
        gap_fit = fit_gap_profile(p.z[in_range], gap[in_range], gap_err[in_range], surface)
    except (ValueError, RuntimeError) as e:
        notes.append(f"gap-angle fit failed: {e}")
    if gap_fit is not None and gap_fit.at_bounds:
        notes.append(f"gap-angle fit: {', '.join(gap_fit.at_bounds)} at a bound")
    slices = bulk & np.isfinite(p["shear_rate"]) & (p["sigma_xz"] > 0)
    bagnold = None
    try:
        bagnold = fit_bagnold(p["sigma_xz"][slices], p.error("sigma_xz")[slices], p["shear_rate"][slices],
                              p.error("shear_rate")[slices], offset=run.dimension == 2)
    except (ValueError, RuntimeError) as e:
        notes.append(f"Bagnold fit failed: {e}")
    if bagnold is not None and bagnold.at_bounds:
        notes.append(f"Bagnold fit: {', '.join(bagnold.at_bounds)} at a bound")
    return RunAnalysis(run, region, (lo, hi), bulk, phi, anomaly, yy, gap, gap_err, gap_bulk, gap_fit, bagnold,
                       slices, notes)


# ---------------------------------------------------------------------------------------------
# Triangular order of a 2D packing (the paper: below theta_r a 2D pile compacts to a
# polycrystalline triangular lattice, phi near 0.9)

@dataclass
class Disks:
    """Disk centres of a LAMMPS data file written by `chute export` (2D: x along the slope, the
    file's y the height), with their types and diameters."""
    x: np.ndarray
    height: np.ndarray
    kind: np.ndarray
    diameter: np.ndarray
    length_x: float


def read_lammps_disks(path: str | Path) -> Disks:
    """The Atoms section (atom_style sphere: id type diameter density x y z ...) of a 2D data file
    (`chute export`: disks in the x-y plane, y the height, z = 0)."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a text data file") from e
    length_x = None
    start = None
    for k, line in enumerate(lines):
        if line.strip().endswith("xlo xhi"):
            lo, hi = line.split()[:2]
            length_x = float(hi) - float(lo)
        if line.startswith("Atoms"):
            start = k + 1
            break
    if length_x is None or start is None:
        raise ValueError(f"{path}: no 'xlo xhi' line or no Atoms section")
    rows = []
    for k in range(start, len(lines)):
        fields = lines[k].split()
        if not fields:
            if rows:
                break
            continue
        if len(fields) < 7:
            raise ValueError(f"{path}:{k + 1}: an atom line needs 7 fields (id type diameter density x y z)")
        if float(fields[6]) != 0.0:
            raise ValueError(f"{path}:{k + 1}: an atom off the z = 0 plane: a 3D state, and psi_6 is for 2D disks")
        rows.append([float(v) for v in fields[1:6]])
    if not rows:
        raise ValueError(f"{path}: the Atoms section is empty")
    a = np.array(rows)
    return Disks(a[:, 3], a[:, 4], a[:, 0].astype(int), a[:, 1], length_x)


def hexatic_order(x: np.ndarray, z: np.ndarray, length_x: float, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """psi_6 per disk, the mean of exp(6 i theta) over its neighbours closer than `cutoff`
    (periodic in x), and the neighbour counts. |psi_6| = 1 on a triangular lattice, 0 on a square
    one. Neighbours from a k-d tree (about 50 ms for the paper's 10 000 disks)."""
    from scipy.spatial import cKDTree
    n = len(x)
    psi = np.zeros(n, complex)
    count = np.zeros(n, int)
    if n < 2:
        return psi, count
    # Periodic in x only: z gets a period far beyond the pile's height. A position a rounding
    # below 0 wraps to exactly length_x, which the tree refuses: it is 0.
    wrapped = np.mod(x, length_x)
    wrapped[wrapped >= length_x] = 0.0
    zz = z - z.min()
    tree = cKDTree(np.column_stack([wrapped, zz]), boxsize=[length_x, 4.0 * (zz.max() + cutoff) + 1.0])
    pairs = tree.query_pairs(cutoff, output_type="ndarray")
    if len(pairs) == 0:
        return psi, count
    a, b = pairs[:, 0], pairs[:, 1]
    dx = x[b] - x[a]
    dx -= length_x * np.round(dx / length_x)
    bond = np.exp(6j * np.arctan2(z[b] - z[a], dx))  # the bond seen from b is -r: the same exp(6 i theta)
    np.add.at(psi, a, bond)
    np.add.at(psi, b, bond)
    np.add.at(count, a, 1)
    np.add.at(count, b, 1)
    psi /= np.maximum(count, 1)
    return psi, count


@dataclass
class BulkOrder:
    """Triangular order of the bulk disks of one 2D state (bond_order.py, the study's record)."""
    disks: int             # mobile disks in the bulk band
    area_fraction: float   # their area over the band's
    local: float           # mean |psi_6|: order around each disk
    global_: float         # |mean psi_6|: one orientation across the bulk (a single crystal)
    six: float             # fraction with six neighbours
    high: float            # fraction with |psi_6| > 0.8


def bulk_order(x: np.ndarray, z: np.ndarray, diameter: np.ndarray, frozen: np.ndarray, length_x: float,
               cutoff: float = 1.15) -> BulkOrder | None:
    """psi_6 over the mobile disks whose centres lie in the summary's bulk band (BulkRegion, from
    the frozen base's top to the surface: the mean height of the top row's worth of disk centres;
    layer_packing's bulk ends 6 d below the highest disk top instead, a little higher);
    neighbours closer than `cutoff` typical (median) mobile diameters. None: no bulk."""
    mobile = ~frozen
    xm, zm, dm = x[mobile], z[mobile], diameter[mobile]
    if len(zm) == 0:
        return None
    typical = float(np.median(dm))
    psi, count = hexatic_order(xm, zm, length_x, cutoff * typical)
    base_top = float(np.max(z[frozen] + 0.5 * diameter[frozen])) if frozen.any() else float(zm.min())
    surface = float(np.sort(zm)[-max(1, int(length_x / typical)):].mean())
    region = BulkRegion()
    lo, hi = region.bounds(base_top, surface)
    bulk = region.mask(zm, base_top, surface)
    if hi <= lo or not bulk.any():
        return None
    a = np.abs(psi[bulk])
    return BulkOrder(int(bulk.sum()), float(np.sum(np.pi / 4.0 * dm[bulk] ** 2)) / (length_x * (hi - lo)),
                     float(a.mean()), float(abs(psi[bulk].mean())), float((count[bulk] == 6).mean()),
                     float((a > 0.8).mean()))


def checkpoint_order(c: "Checkpoint", cutoff: float = 1.15) -> BulkOrder | None:
    """bulk_order of a 2D checkpoint's disks."""
    if c.dimension != 2:
        raise ValueError("a 3D checkpoint: psi_6 is for 2D disks")
    col = c.columns
    return bulk_order(col["pos_x"], col["pos_z"], 2.0 * col["radius"], col["frozen"].astype(bool), c.length_x,
                      cutoff)


# ---------------------------------------------------------------------------------------------
# Checkpoints (docs/checkpoint.md): the step, the driver's phase and detector windows, and the
# particles, read without the driver (the study's status and the base-layer series)

PHASES = ("developing", "averaging", "done")
_F64_COLUMNS = ("pos_x", "pos_y", "pos_z", "vel_x", "vel_y", "vel_z", "omega_x", "omega_y", "omega_z", "force_x",
                "force_y", "force_z", "torque_x", "torque_y", "torque_z", "radius", "mass", "inv_mass", "inv_inertia")
_COLUMNS = _F64_COLUMNS + ("id", "image_x", "image_y", "frozen")
_DTYPES = {8: "<f8", 4: "<i4", 1: "<u1"}


@dataclass
class Checkpoint:
    """What a checkpoint says: step, configuration, driver phase, the detector's window means
    (KE/N and flux with their block errors) and the particle columns."""

    dimension: int
    step: int
    config: dict
    phase: str
    steady_at_step: int
    averaging_from_step: int
    detector_state: str
    windows: np.ndarray          # rows: energy, energy_error, flux, flux_error
    columns: dict[str, np.ndarray]
    length_x: float
    length_y: float


def read_checkpoint(path: str | Path, particles: bool = True) -> Checkpoint:
    """Reads a version-1 checkpoint (xz-compressed where the name ends in .xz, as the study saves
    them); a ValueError names the file when it is not one or is damaged."""
    import lzma
    import struct
    import zlib
    path = Path(path)
    try:
        data = lzma.decompress(path.read_bytes()) if path.suffix == ".xz" else path.read_bytes()
    except lzma.LZMAError as e:
        raise ValueError(f"{path}: not an xz file ({e})") from e
    if len(data) < 40 or data[:8] != b"DEM-CKPT":
        raise ValueError(f"{path}: not a checkpoint")
    mark, version = struct.unpack_from("<II", data, 8)
    if mark != 0x01020304 or version != 1:
        raise ValueError(f"{path}: byte order {mark:#x} or version {version} not supported")
    dimension, = struct.unpack_from("<I", data, 24)
    length, = struct.unpack_from("<Q", data, 28)
    crc, = struct.unpack_from("<I", data, 36)
    if len(data) != 40 + length:
        raise ValueError(f"{path}: truncated: expected {40 + length} bytes, found {len(data)}")
    if zlib.crc32(data[:36] + data[40:]) != crc:
        raise ValueError(f"{path}: corrupt: checksum mismatch")
    sections, at = {}, 40
    while at < len(data):
        tag = data[at:at + 4].decode("ascii")
        size, = struct.unpack_from("<Q", data, at + 4)
        sections[tag] = (at + 12, size)
        at += 12 + size
    conf_at, conf_size = sections["CONF"]
    config = tomllib.loads(data[conf_at:conf_at + conf_size].decode())
    box_at, _ = sections["BOX "]
    length_x, length_y = struct.unpack_from("<dd", data, box_at)
    resu_at, _ = sections["RESU"]
    step, = struct.unpack_from("<Q", data, resu_at)
    drvr_at, drvr_size = sections["DRVR"]
    driver = data[drvr_at:drvr_at + drvr_size].decode(errors="replace").splitlines()
    words = driver[0].split()  # phase P steady_at S averaging_from A flux n ...
    phase = PHASES[int(words[1])]
    steady_at, averaging_from = int(words[3]), int(words[5])
    detector = driver[1].split() if len(driver) > 1 else []
    state, windows = "developing", np.zeros((0, 4))
    if detector and detector[0] == "detector":
        state = FLOW_STATES[int(detector[4])]  # the C++ FlowState, in FLOW_STATES' order
        count = int(detector[5])
        values = [float.fromhex(w) for w in detector[7:7 + 4 * count]]
        windows = np.array(values, float).reshape(count, 4)
    columns = {}
    if particles:
        part_at, _ = sections["PART"]
        count, = struct.unpack_from("<I", data, part_at)
        at = part_at + 4
        for name in _COLUMNS[:count]:
            size, n = struct.unpack_from("<IQ", data, at)
            at += 12
            columns[name] = np.frombuffer(data, dtype=_DTYPES[size], count=n, offset=at)
            at += size * n
    return Checkpoint(int(dimension), int(step), config, phase, steady_at, averaging_from, state, windows, columns,
                      length_x, length_y)


def packing_between(c: Checkpoint, lo: float, hi: float) -> float:
    """Packing fraction of a checkpoint's mobile particles between the planes z = lo and z = hi,
    each counted with its volume (area in 2D) between them; nan for an empty band."""
    if hi <= lo:
        return math.nan
    col = c.columns
    mobile = ~col["frozen"].astype(bool)
    z, rr = col["pos_z"][mobile], col["radius"][mobile]
    a, b = np.clip(lo - z, -rr, rr), np.clip(hi - z, -rr, rr)
    if c.dimension == 3:  # volume of a sphere slice: pi (r^2 h - h^3/3) between the two planes
        part = np.pi * ((rr**2 * b - b**3 / 3) - (rr**2 * a - a**3 / 3))
        return float(np.sum(part) / (c.length_x * c.length_y * (hi - lo)))
    # area of a disk between two lines: the integral of 2 sqrt(r^2 - h^2)
    def integral(h):
        return h * np.sqrt(np.maximum(rr**2 - h**2, 0)) + rr**2 * np.arcsin(np.clip(h / rr, -1, 1))
    return float(np.sum(integral(b) - integral(a)) / (c.length_x * (hi - lo)))


def base_and_top(c: Checkpoint) -> tuple[float, float]:
    """The frozen base's top (the lowest mobile particle's bottom without a base) and the pile's
    top (the highest mobile particle's top)."""
    col = c.columns
    z, r, frozen = col["pos_z"], col["radius"], col["frozen"].astype(bool)
    base_top = float(np.max(z[frozen] + r[frozen])) if frozen.any() else float(np.min(z - r))
    return base_top, float(np.max(z[~frozen] + r[~frozen]))


def layer_packing(c: Checkpoint, width: float = 2.0) -> tuple[float, float, float]:
    """(base top, packing fraction of the layer `width` thick above the base top, bulk packing
    fraction) of a checkpoint's particles, each counted with its volume (area in 2D) inside the
    layer. The bulk is the driver's: 4 d above the base top to 6 d below the top of the pile."""
    base_top, top = base_and_top(c)
    return base_top, packing_between(c, base_top, base_top + width), packing_between(c, base_top + 4.0, top - 6.0)


HEIGHT_PROFILE_COLUMNS = ("step", "z", "phi", "vx", "psi6")


def height_profile(c: Checkpoint, width: float = 2.0) -> dict[str, np.ndarray]:
    """A checkpoint's layer in slices `width` thick from the base top up past the pile's top: slice
    centres z above the base top, packing fraction, mean v_x of the particles whose centres lie in
    the slice and, in 2D, their mean |psi_6| (hexatic_order, the base's disks as neighbours too;
    nan in 3D), and how many there are (`count`). Follows a front through a layer: the 2D restart dilates from the base up (the
    paper), a lowered 2D flow crystallises."""
    base_top, top = base_and_top(c)
    edges = base_top + width * np.arange(int(math.ceil(max(0.0, top - base_top) / width)) + 1)
    col = c.columns
    mobile = ~col["frozen"].astype(bool)
    slot = np.floor((col["pos_z"][mobile] - base_top) / width).astype(int)
    n = max(len(edges) - 1, 0)
    inside = (slot >= 0) & (slot < n)
    counts = np.bincount(slot[inside], minlength=n)[:n].astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        vx = np.bincount(slot[inside], col["vel_x"][mobile][inside], minlength=n)[:n] / counts
        psi6 = np.full(n, np.nan)
        if c.dimension == 2 and mobile.any():
            d = 2.0 * col["radius"]
            psi, _ = hexatic_order(col["pos_x"], col["pos_z"], c.length_x, 1.15 * float(np.median(d[mobile])))
            psi6 = np.bincount(slot[inside], np.abs(psi[mobile][inside]), minlength=n)[:n] / counts
    phi = np.array([packing_between(c, lo, lo + width) for lo in edges[:-1]])
    return {"z": edges[:-1] - base_top + 0.5 * width, "phi": phi, "vx": vx, "psi6": psi6, "count": counts}


# ---------------------------------------------------------------------------------------------
# Drift after the steady verdict, and lift-off


def read_timeseries(path: str | Path, padded_fields: int | None = None) -> dict[str, np.ndarray]:
    """The driver's timeseries.csv as columns (step, time, ke_translational, ...). A row whose
    field count is not the header's is dropped (a line cut short), except that rows of exactly
    `padded_fields` fields read with nan in the columns after them."""
    import lzma
    path = Path(path)
    opener = lzma.open if path.suffix == ".xz" else open
    with opener(path, "rt") as f:
        lines = [line for line in f if line.strip() and not line.startswith("#")]  # "#": the units line
    header = lines[0].strip().split(",") if lines else []
    rows = [line.strip().split(",") for line in lines[1:]]
    rows = [row + ["nan"] * (len(header) - len(row)) if len(row) == padded_fields else row for row in rows]
    table = np.array([[float(v) for v in row] for row in rows if len(row) == len(header)], float)
    table = table.reshape(len(table), len(header))
    return {name: table[:, k] for k, name in enumerate(header)}


def window_means(step: np.ndarray, value: np.ndarray, window_steps: int, first_step: int = 0,
                 blocks: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Means of `value` over consecutive complete windows of `window_steps` from `first_step`, with
    block standard errors (`blocks` blocks per window): (window end steps, means, errors)."""
    ends, means, errors = [], [], []
    start = first_step
    while True:
        use = (step > start) & (step <= start + window_steps)
        if step.size == 0 or step.max() < start + window_steps or use.sum() < blocks:
            break
        v = value[use]
        parts = np.array([p.mean() for p in np.array_split(v, blocks)])
        ends.append(start + window_steps)
        means.append(v.mean())
        errors.append(parts.std(ddof=1) / math.sqrt(blocks))
        start += window_steps
    return np.array(ends, float), np.array(means, float), np.array(errors, float)


@dataclass(frozen=True)
class Drift:
    """The trend of the window means after the steady verdict: relative change per window, its
    error (from the residuals, or the block errors when larger), and whether it is significant."""

    windows: int
    slope: float          # relative change of the mean per window
    slope_error: float
    drifting: bool


def drift_after(ends: np.ndarray, means: np.ndarray, errors: np.ndarray, from_step: float,
                tolerance: float = 0.002, sigmas: float = 3.0) -> Drift:
    """Trend of the window means whose windows end after `from_step`: a least-squares line through
    them; drifting when the slope exceeds `sigmas` errors and `tolerance` (relative, per window).
    The slope's error is the larger of the residuals' and the block errors' estimate, so neither
    a noiseless series nor scatter far above the block errors makes a drift out of nothing."""
    use = ends > from_step
    y, e = means[use], errors[use]
    n = int(use.sum())
    if n < 3:
        return Drift(n, math.nan, math.nan, False)
    x = np.arange(n, dtype=float)
    scale = abs(float(np.mean(y))) or 1.0
    slope, intercept = np.polyfit(x, y, 1)
    residual = y - (slope * x + intercept)
    sxx = float(np.sum((x - x.mean()) ** 2))
    from_residuals = math.sqrt(float(np.sum(residual**2)) / (n - 2) / sxx) if n > 2 else math.inf
    from_blocks = math.sqrt(float(np.mean(e**2)) / sxx)
    err = max(from_residuals, from_blocks) / scale
    rel = float(slope) / scale
    return Drift(n, rel, err, abs(rel) > sigmas * err and abs(rel) > tolerance)


@dataclass(frozen=True)
class Relaxation:
    """A developing run's approach to steady state, from an exponential fit of its last window
    means: mean(t) = asymptote - amplitude exp(-(t - t_last) / tau)."""

    windows: int
    asymptote: Measured
    tau: Measured            # steps
    steps_to_settle: float   # from the last window's end until successive windows agree (estimate)


def relaxation(ends: np.ndarray, means: np.ndarray, errors: np.ndarray, windows: int = 8,
               sigmas: float = 3.0) -> Relaxation | None:
    """Fits the last `windows` window means (at least 5) to an exponential approach, rising or
    falling, and estimates the steps until the fitted change from one window to the next falls
    below the detector's first steady rule's allowance (`sigmas` times the combined block error of
    two windows, or 0.1 % of the mean), plus the two windows that rule needs to see three agreeing
    means. None where no approach is measured: too few windows, a fit that fails, block errors
    that are not positive, or a time constant beyond four times the fitted span or known to worse
    than half its value (a trend with no measured curvature, for which any asymptote is a guess)."""
    ends, means, errors = (np.asarray(a, float)[-windows:] for a in (ends, means, errors))
    n = len(ends)
    if n < 5 or not float(errors[-1]) > 0:
        return None
    width = float(np.median(np.diff(ends)))
    span = float(ends[-1] - ends[0])
    t = ends - ends[-1]
    rise = float(means[-1] - means[0])
    model = lambda x, asymptote, amplitude, tau: asymptote - amplitude * np.exp(-x / tau)  # noqa: E731
    try:
        fit = weighted_fit(model, t, means, np.maximum(errors, 1e-12 * np.abs(means).max()),
                           [means[-1] + 0.5 * rise, 0.5 * rise + math.copysign(1e-9, rise), span],
                           ("asymptote", "amplitude", "tau"), bounds=([-np.inf, -np.inf, 0.05 * width],
                                                                      [np.inf, np.inf, 4 * span]))
    except (RuntimeError, ValueError):
        return None
    asymptote, amplitude, tau = (float(v) for v in fit.values)
    if ("tau" in fit.at_bounds or not all(math.isfinite(v) for v in (asymptote, amplitude, tau))
            or not fit["tau"].error <= 0.5 * tau):
        return None
    tolerance = max(sigmas * math.sqrt(2.0) * float(errors[-1]), 1e-3 * abs(asymptote))
    step_now = abs(amplitude) * (1.0 - math.exp(-width / tau))  # the fitted change over the next window
    settle = 0.0 if step_now <= tolerance else tau * math.log(step_now / tolerance)
    return Relaxation(n, fit["asymptote"], fit["tau"], settle + 2 * width)


def lift_off(step: np.ndarray, ke: np.ndarray, base_phi: np.ndarray, bulk_phi: np.ndarray,
             dilation: float = 0.05, below_bulk: float = 0.06) -> tuple[bool, str]:
    """The paper's theta_max criterion, read from the samples of a run: the layer next to the base
    comes apart from the flow (its packing fraction in the last quarter is more than `dilation`,
    relative, below its densest sample of the first half, the landed pile, and more than
    `below_bulk` below the bulk's: the driver's lift-off thresholds, docs/chute.md) while the
    kinetic energy keeps growing (the means of the last three quarters rise, each rise at least 0.9
    of the one before: not the levelling-off of a flow spinning up to steady). A flow spinning up
    dilates next to the base with its bulk, within 3.5 % of it in the paper's 3D cell. Returns
    (lifted off, why)."""
    ok = np.isfinite(base_phi) & np.isfinite(ke)
    step, ke, base_phi, bulk_phi = step[ok], ke[ok], base_phi[ok], bulk_phi[ok]
    if len(step) < 8:
        return False, f"{len(step)} samples: too few to say"
    quarter = len(step) // 4
    early = float(np.max(base_phi[:2 * quarter]))
    late = float(np.mean(base_phi[-quarter:]))
    tail = bulk_phi[-quarter:][np.isfinite(bulk_phi[-quarter:])]
    late_bulk = float(np.mean(tail)) if tail.size else math.nan  # nan: a pile too thin for a bulk
    k2, k3, k4 = (float(np.mean(ke[i * quarter:(i + 1) * quarter])) for i in (1, 2, 3))
    growing = k4 > k3 > k2 and (k4 - k3) >= 0.9 * (k3 - k2)
    dilated = late < (1 - dilation) * early and late < (1 - below_bulk) * late_bulk
    why = (f"base-layer phi {early:.3f} -> {late:.3f} (bulk {late_bulk:.3f}); KE/N {k2:.3g}, {k3:.3g}, {k4:.3g} "
           f"over the last three quarters")
    return bool(growing and dilated), why


BASE_LAYER_COLUMNS = ("step", "base_top", "phi_base_layer", "phi_bulk", "ke_per_particle")
BASE_LAYER_ORDER_COLUMNS = ("psi6_global", "psi6_local")  # 2D: the bulk's |mean psi_6|, mean |psi_6|


def read_height_profiles(path: str | Path) -> dict[str, np.ndarray]:
    """height_profiles.csv of the study (tools/study_state.py record) as grids: `step` (one per
    recorded checkpoint), `z` (the slice centres of the deepest profile) and `phi`, `vx`, `psi6`
    of shape (steps, slices), nan where a profile has no such slice."""
    t = read_timeseries(path)
    steps, z = np.unique(t["step"]), np.unique(t["z"])
    grids = {name: np.full((len(steps), len(z)), np.nan) for name in ("phi", "vx", "psi6")}
    row, col = np.searchsorted(steps, t["step"]), np.searchsorted(z, t["z"])
    for name, grid in grids.items():
        grid[row, col] = t[name]
    return {"step": steps, "z": z, **grids}


def read_base_layer(path: str | Path) -> dict[str, np.ndarray]:
    """base_layer.csv of the study (tools/study_state.py record), one row per checkpoint: step,
    base_top, phi_base_layer, phi_bulk, ke_per_particle and, in 2D, psi6_global and psi6_local.
    A row of the first five alone under the longer header (appended by a record of before the
    order columns) reads with nan for them."""
    return read_timeseries(path, padded_fields=len(BASE_LAYER_COLUMNS))


def bracket_tilt_series(loose: Sequence[tuple[float, str]],
                        raised: Sequence[tuple[float, str]]) -> tuple[Bracket, Bracket, list[str]]:
    """theta_r and theta_max (bracket_angles) from the loose starts' (tilt, flow state) and the
    flows raised from a flow: those bound theta_max but not theta_r (a flow kept going from above
    says nothing of where one from rest stops). The notes of both, each once."""
    repose, _, notes = bracket_angles(loose)
    _, largest, with_raised = bracket_angles(list(loose) + list(raised))
    return repose, largest, notes + [n for n in with_raised if n not in notes]


def bracket_lowering(steps: Sequence[tuple[float, str]]) -> tuple[Bracket, list[str]]:
    """theta_r by the paper's definition: the tilt of a flowing state lowered step by step until it
    stops. `steps` are (tilt, flow state) in the order run. theta_r is in (the tilt where the flow
    stopped, the lowest tilt above it at which it flowed without stopping (NOT_STOPPING)]; steps
    still developing (creeping at run.max_steps) or drifting down (a flow that may be stopping)
    decide nothing and are named in the notes."""
    notes, stopped, flowing = [], math.nan, math.nan
    for tilt, state in steps:
        if state == "stopped":
            stopped = tilt
            break
        if state in NOT_STOPPING:
            flowing = tilt if not math.isfinite(flowing) else min(flowing, tilt)
        elif state == "developing":
            notes.append(f"{tilt:g} deg: still developing when it ended (neither steady nor stopped)")
        elif state == DRIFTING_DOWN:
            notes.append(f"{tilt:g} deg: drifting down when it ended (it may be stopping)")
        elif state in ABOVE_THETA_MAX:
            notes.append(f"{tilt:g} deg: {state.replace('_', ' ')} on lowering")
    if not math.isfinite(stopped):
        notes.append("the lowered flow has not stopped yet")
    return Bracket(stopped, flowing), notes


def replica_scatter(values: Sequence[Measured]) -> tuple[Measured, float]:
    """Independent replicas (different seeds) of one measurement: their mean with the standard
    error from their scatter, and the ratio of that scatter (standard deviation) to the mean of
    their own block errors (above 1: the block errors understate the run-to-run spread)."""
    v = np.array([m.value for m in values], float)
    e = np.array([m.error for m in values], float)
    ok = np.isfinite(v)
    v, e = v[ok], e[ok]
    if len(v) < 2:
        return NOT_MEASURED, math.nan
    sd = float(np.std(v, ddof=1))
    ratio = sd / float(np.mean(e)) if np.all(np.isfinite(e)) and np.mean(e) > 0 else math.nan
    return Measured(float(np.mean(v)), sd / math.sqrt(len(v))), ratio
