#!/usr/bin/env python3
"""Unit tests of tools/chute_analysis.py, of tools/study_state.py (the committed study) and of the tables of tools/study.py.

Plain asserts, no test framework: each test_* function runs, failures are listed, and the exit
status is 1 if any failed. Runs in a few seconds. Checked:
  - the Mohr-Coulomb gap angle on analytic stress states: the circle tangent at A (sigma_xx =
    sigma_zz (1 + 2 tan^2 theta)) gives delta = 0; isotropic normal stresses give
    sin(theta_MC) = tan(theta); random states agree with a brute-force maximum of tau/sigma over
    the circle; the propagated error agrees with finite differences; tension gives nan;
  - the fits (Bagnold with and without offset, phi(theta) in 2D and 3D, the exponential gap
    profile) recover known parameters from synthetic noisy data, and their errors are right:
    the pulls (fit - truth)/error over many noise draws have unit spread;
  - the profiles.csv reader on a file in the driver's format, and its errors on a malformed one;
  - the bulk selection (the driver's margins and its thin-pile fallback) and the surface height;
  - the flow-state brackets of the angle of repose and the largest stable tilt (lifted_off and
    accelerating both above it), and the status table's brackets from finished runs;
  - a synthetic steady run directory analysed end to end, and the derived-number tables;
  - the steady label revoked when the driver's detector or the window means after the verdict
    show a drift (and kept for scatter without a trend);
  - the gap-angle and Bagnold fits with correlated (AR(1)) slice errors: unit pulls, where the
    fits that take the slices as independent have a spread near 2;
  - theta_r by lowering (the first stop ends the chain), lift-off (base layer dilating more than
    6 % below the bulk while the energy grows; the committed 3D runs replayed, not lifted off),
    replica scatter against block errors;
  - a checkpoint written byte by byte as docs/checkpoint.md describes: the reader's step, phase,
    detector windows (with today's layer means and the lifted_off state), and the packing
    fraction of a lattice (pi/6, pi/4); a flipped byte and a
    short file refused; the study's chains (lower until stopped, then raise from the stop);
  - psi_6 (tools/bond_order.py): 1 on a triangular lattice, 0 on a square one, the k-d tree's
    neighbours against every pair across the wrap; the bulk order of a crystal on a base and of a
    gas; the study's record of it (2D only; older series gain it); the committed crystal at 17
    degrees told apart from the flow at 18; the data-file reader, and its errors naming the line
    of a short atom line or of a 3D atom, and a binary file.
Units d = m = g = 1, angles in degrees.
"""

import json
import math
import os
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import chute_analysis as ca  # noqa: E402
import study  # noqa: E402
import study_state  # noqa: E402


def close(a, b, tol):
    return abs(a - b) <= tol


def refused(call, why: str, naming: str = "") -> None:
    """call() must raise ValueError, whose message contains `naming`; `why` says what was wrong."""
    try:
        call()
    except ValueError as e:
        assert naming in str(e), e
    else:
        raise AssertionError(why)


# ---------------------------------------------------------------------------------------------
# Mohr-Coulomb gap angle


def brute_force_mc_angle(sxx, szz, sxz):
    """Largest tau/sigma on the Mohr circle through (szz, sxz) and (sxx, -sxz), as an angle."""
    c, r = 0.5 * (sxx + szz), math.hypot(0.5 * (sxx - szz), sxz)
    phi = np.linspace(0, 2 * np.pi, 2_000_001)
    return math.degrees(np.max(np.arctan2(r * np.sin(phi), c + r * np.cos(phi))))


def test_mobile_count_of_a_stacked_start():
    # The study's tables and its progress plot divide by it: a start from a checkpoint stacked
    # twice holds twice the source's mobile particles; scene.stack of a loose start has no effect.
    assert ca.mobile_count({"scene": {"flowing": 10000}}) == 10000
    assert ca.mobile_count({"scene": {"flowing": 10000, "start": "checkpoint", "stack": 2}}) == 20000
    assert ca.mobile_count({"scene": {"flowing": 10000, "start": "loose", "stack": 2}}) == 10000
    assert ca.mobile_count({"scene": {"flowing": 8000, "start": "checkpoint"}}) == 8000


def test_gap_zero_when_tangent_at_A():
    for theta in (15.0, 20.0, 24.0, 30.0):
        t = math.tan(math.radians(theta))
        szz = 7.3
        angle, _ = ca.mohr_coulomb_angle(szz * (1 + 2 * t * t), szz, t * szz)
        assert close(float(angle), theta, 1e-10), (theta, angle)


def test_isotropic_normal_stresses():
    for theta in (10.0, 22.0, 26.0):
        t = math.tan(math.radians(theta))
        angle, _ = ca.mohr_coulomb_angle(5.0, 5.0, 5.0 * t)
        assert close(float(angle), math.degrees(math.asin(t)), 1e-12), (theta, angle)


def test_random_states_match_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(5):
        szz = rng.uniform(1, 10)
        sxx = szz * rng.uniform(0.8, 1.3)
        sxz = szz * rng.uniform(0.1, 0.5)
        angle, _ = ca.mohr_coulomb_angle(sxx, szz, sxz)
        assert close(float(angle), brute_force_mc_angle(sxx, szz, sxz), 1e-6), (sxx, szz, sxz)


def test_gap_error_matches_finite_differences():
    sxx, szz, sxz = 6.2, 5.9, 2.4
    errs = (0.11, 0.07, 0.05)
    _, err = ca.mohr_coulomb_angle(sxx, szz, sxz, *errs)
    h = 1e-6
    parts = []
    for k, e in enumerate(errs):
        up, down = [sxx, szz, sxz], [sxx, szz, sxz]
        up[k] += h
        down[k] -= h
        parts.append((float(ca.mohr_coulomb_angle(*up)[0]) - float(ca.mohr_coulomb_angle(*down)[0])) / (2 * h) * e)
    assert close(float(err), math.sqrt(sum(p * p for p in parts)), 1e-6), (err, parts)


def test_gap_nan_in_tension():
    angle, err = ca.mohr_coulomb_angle(np.array([1.0, -1.0, 1.0]), np.array([1.0, -1.0, 1.0]),
                                       np.array([2.0, 0.1, 0.5]))
    assert math.isnan(angle[0]) and math.isnan(angle[1]) and math.isfinite(angle[2]), angle
    assert math.isnan(err[0]) and math.isnan(err[1])


# ---------------------------------------------------------------------------------------------
# Fits: recovery and error calibration


def pulls(draw, fit, truth, names, repeats=120, seed=11):
    """(fit - truth)/error for each parameter over noise draws; also checks each is within 5 errors."""
    rng = np.random.default_rng(seed)
    out = {n: [] for n in names}
    for _ in range(repeats):
        f = fit(draw(rng))
        for n in names:
            m = f[n]
            out[n].append((m.value - truth[n]) / m.error)
    for n in names:
        p = np.array(out[n])
        assert np.all(np.abs(p) < 5), (n, p.max(), p.min())
        assert 0.75 < np.std(p) < 1.3, (n, np.std(p))
        assert abs(np.mean(p)) < 0.4, (n, np.mean(p))
    return out


def test_bagnold_3d():
    s = np.linspace(1.0, 25.0, 30)
    err = 0.004 + 0.02 * np.sqrt(s) * 0.1
    truth = {"a": 0.085}

    def draw(rng):
        return s, truth["a"] * np.sqrt(s) + rng.normal(0, err)

    pulls(draw, lambda d: ca.fit_bagnold(d[0], np.zeros_like(s), d[1], err, offset=False), truth, ["a"])


def test_bagnold_2d_with_offset_and_x_errors():
    s = np.linspace(3.0, 60.0, 40)
    s_err = 0.02 * s
    g_err = np.full_like(s, 0.004)
    truth = {"a": 0.05, "s0": 1.5}

    def draw(rng):
        s_seen = s + rng.normal(0, s_err)
        return s_seen, truth["a"] * np.sqrt(s - truth["s0"]) + rng.normal(0, g_err)

    pulls(draw, lambda d: ca.fit_bagnold(d[0], s_err, d[1], g_err, offset=True), truth, ["a", "s0"])


def ar1_noise(rng, n, rho):
    noise = np.empty(n)
    noise[0] = rng.normal()
    for k in range(1, n):
        noise[k] = rho * noise[k - 1] + math.sqrt(1 - rho * rho) * rng.normal()
    return noise


def test_bagnold_with_correlated_slices():
    # Shear-rate errors correlated from slice to slice (rho = 0.7): unit pulls with the correlated
    # fit, a spread near 2 when the slices are taken as independent.
    s = np.linspace(1.0, 25.0, 60)
    err = np.full_like(s, 0.01)
    truth = {"a": 0.085}

    def draw(rng):
        return s, truth["a"] * np.sqrt(s) + err * ar1_noise(rng, len(s), 0.7)

    pulls(draw, lambda d: ca.fit_bagnold(d[0], np.zeros_like(s), d[1], err, offset=False), truth, ["a"])
    rng = np.random.default_rng(8)
    naive = []
    for _ in range(120):
        x, y = draw(rng)
        naive.append(ca.fit_bagnold(x, np.zeros_like(s), y, err, offset=False, correlated=False)["a"])
    spread = np.std([(m.value - truth["a"]) / m.error for m in naive])
    assert spread > 1.5, spread


def test_phi_tilt_2d():
    tilts = np.arange(18.0, 29.0)
    err = np.full(len(tilts), 0.001)
    truth = {"phi_max": 0.81, "c": 6e-4, "theta_r": 17.0}

    def draw(rng):
        return ca.phi_tilt_model_2d(tilts, *truth.values()) + rng.normal(0, err)

    pulls(draw, lambda phi: ca.fit_phi_tilt(tilts, phi, err, 2), truth, list(truth))


def test_phi_tilt_3d_carries_theta_r_error():
    tilts = np.array([20.0, 22.0, 24.0, 26.0])
    err = np.full(4, 0.001)
    phi = 0.595 - 0.004 * (tilts - 19.0)
    exact = ca.fit_phi_tilt(tilts, phi, err, 3, ca.Measured(19.0, 0.0))
    assert close(exact["phi_max"].value, 0.595, 1e-9) and close(exact["c"].value, 0.004, 1e-9)
    assert exact["theta_r"] == ca.Measured(19.0, 0.0)
    shaky = ca.fit_phi_tilt(tilts, phi, err, 3, ca.Measured(19.0, 0.5))
    expected = math.hypot(exact["phi_max"].error, 0.004 * 0.5)
    assert close(shaky["phi_max"].error, expected, 1e-9), (shaky["phi_max"], expected)
    refused(lambda: ca.fit_phi_tilt(tilts, phi, err, 3), "a 3D fit without theta_r must be refused")


def test_gap_profile_fit():
    surface = 40.0
    z = np.arange(6.25, 40.0, 0.5)
    err = np.full(len(z), 0.3)
    truth = {"bulk": 1.2, "surf": 5.0, "decay": 2.0}
    model = ca.gap_profile_model(surface)

    def draw(rng):
        return model(z, *truth.values()) + rng.normal(0, err)

    pulls(draw, lambda d: ca.fit_gap_profile(z, d, err, surface), truth, list(truth))


def test_gap_profile_fit_with_correlated_slices():
    # Slice errors correlated as AR(1) with rho = 0.7 (neighbouring 0.5 d slices share particles):
    # the naive fit, slices taken as independent, understates its errors (pull spread well above
    # 1); the fit with the covariance estimated from its residuals has unit pulls.
    surface = 40.0
    z = np.arange(6.25, 40.0, 0.5)
    err = np.full(len(z), 0.3)
    truth = {"bulk": 1.2, "surf": 5.0, "decay": 2.0}
    model = ca.gap_profile_model(surface)
    rho = 0.7

    def draw(rng):
        return model(z, *truth.values()) + err * ar1_noise(rng, len(z), rho)

    pulls(draw, lambda d: ca.fit_gap_profile(z, d, err, surface), truth, list(truth), repeats=120)
    rng = np.random.default_rng(4)
    naive = [ca.fit_gap_profile(z, draw(rng), err, surface, correlated=False)["bulk"] for _ in range(150)]
    spread = np.std([(m.value - truth["bulk"]) / m.error for m in naive])
    assert spread > 1.5, spread  # what the correlated fit corrects
    fit = ca.fit_gap_profile(z, draw(rng), err, surface)
    assert 0.45 < fit.correlation < 0.9, fit.correlation


def test_fit_flags_a_pinned_parameter():
    z = np.arange(5.0, 20.0, 0.5)
    flat = np.full(len(z), 2.0) + np.random.default_rng(1).normal(0, 0.1, len(z))
    fit = ca.fit_gap_profile(z, flat + 0.2 * (z - 5.0), np.full(len(z), 0.1), 20.0)
    assert "decay" in fit.at_bounds, fit


def test_chi2_scaling_widens_errors():
    """Errors claimed 10x too small: the chi^2 scaling gives back about the honest fit's error."""
    x = np.linspace(1, 10, 20)
    y = 0.1 * np.sqrt(x) + np.random.default_rng(2).normal(0, 0.03, len(x))
    honest = ca.fit_bagnold(x, np.zeros_like(x), y, np.full(len(x), 0.03), offset=False)
    claimed = ca.fit_bagnold(x, np.zeros_like(x), y, np.full(len(x), 0.003), offset=False)
    assert claimed.reduced_chi2 > 30, claimed.reduced_chi2
    assert 0.7 < claimed["a"].error / honest["a"].error < 1.4, (claimed["a"], honest["a"])


# ---------------------------------------------------------------------------------------------
# Reading profiles.csv and the bulk


COLUMNS = ["phi", "v_x", "v_y", "v_z", "T_x", "T_y", "T_z", "coordination", "sigma_xx", "sigma_yy", "sigma_zz",
           "sigma_xz", "sigma_zz_kinetic", "shear_rate"]


def write_profiles(path: Path, z, values: dict, errors: dict):
    """A profiles.csv in the driver's format (docs/chute.md)."""
    header = ["z"] + [c for name in COLUMNS for c in (name, name + "_err")]
    lines = ["# chute depth profiles: 3D spheres, tilt 24.000000 deg, synthetic",
             "# averaged over steps 0 to 1000, slices of 0.500000 d; units are the paper's (d, m, g)",
             "# each <name>_err is the standard error of the mean over 10 blocks (100 samples)", ",".join(header)]
    for k, zk in enumerate(z):
        cells = [f"{zk:.10g}"]
        for name in COLUMNS:
            v = values.get(name, np.zeros(len(z)))[k]
            e = errors.get(name, np.zeros(len(z)))[k]
            cells += ["nan" if math.isnan(v) else f"{v:.10g}", "nan" if math.isnan(e) else f"{e:.10g}"]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")


def test_read_profiles():
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "profiles.csv"
        z = np.array([0.25, 0.75, 1.25])
        write_profiles(path, z, {"phi": np.array([0.0, 0.3, 0.6]), "shear_rate": np.array([np.nan, 0.1, 0.2])},
                       {"phi": np.array([0.0, 0.01, 0.02]), "shear_rate": np.array([np.nan, 0.01, 0.02])})
        p = ca.read_profiles(path)
        assert np.allclose(p.z, z)
        assert set(COLUMNS) <= set(p.values), sorted(p.values)
        assert np.allclose(p["phi"], [0.0, 0.3, 0.6]) and np.allclose(p.error("phi"), [0, 0.01, 0.02])
        assert math.isnan(p["shear_rate"][0]) and close(p.error("shear_rate")[2], 0.02, 1e-15)
        assert len(p.comments) == 3 and "tilt 24" in p.comments[0]
        text = path.read_text().splitlines()
        path.write_text("\n".join(text[:-1] + [text[-1] + ",7"]) + "\n")
        refused(lambda: ca.read_profiles(path), "a row longer than the header must be refused", "profiles.csv:7")


def test_bulk_selection_and_surface():
    z = np.arange(0.25, 30.0, 0.5)
    phi = np.where(z < 22.0, 0.58, 0.0)
    phi[(z > 21.0) & (z < 22.0)] = 0.3
    p = ca.Profiles(z, {"phi": phi}, {"phi": np.zeros_like(z)})
    assert ca.surface_height(p) == 21.75  # the highest slice at least half the maximum
    region = ca.BulkRegion()
    mask = region.mask(z, 2.0, 21.75)
    assert close(z[mask].min(), 6.25, 1e-12) and close(z[mask].max(), 15.75, 1e-12), z[mask]
    assert region.bounds(2.0, 10.0) == (3.0, 9.0)  # too thin for 4 d + 6 d: the driver's 1 d + 1 d
    wide = ca.BulkRegion(base_margin=2.0, surface_margin=3.0)
    assert wide.bounds(2.0, 21.75) == (4.0, 18.75)
    values = np.where(mask, 2.0, 100.0)
    m = ca.bulk_mean(values, np.full(len(z), 0.1), mask)
    assert m.value == 2.0 and close(m.error, 0.1, 1e-15)
    assert math.isnan(ca.bulk_mean(values, values, np.zeros(len(z), bool)).value)


def test_boundary_layers_of_layering_and_a_surface_decay():
    # phi = bulk (1 + A e^(-(z-b)/lam) (-1)^k) at the base, slice k, and bulk (1 - e^((z-s)/mu) / 2)
    # below the surface s: off the bulk by more than tol up to z* = b + lam ln(A / tol) and from
    # s + mu ln(2 tol) up. The measure gives the last (first) slice centre past each crossing.
    bulk, amp, lam, mu, tol, base, surface = 0.76, 0.06, 2.0, 2.0, 0.02, 1.0, 60.25
    z = np.arange(0.25, 70.0, 0.5)
    k = np.arange(len(z))
    layering = amp * np.exp(-(z - base) / lam) * np.where(k % 2 == 0, 1.0, -1.0)
    decay = np.where(z <= surface, 0.5 * np.exp((z - surface) / mu), 1.0)
    phi = np.where(z > base, bulk * (1.0 + layering - decay), 0.0)
    p = ca.Profiles(z, {"phi": phi}, {"phi": np.zeros_like(z)})
    layers = ca.boundary_layers(p, base, surface, bulk, tol)
    base_cross = lam * math.log(amp / tol)      # 2.197 d above the base
    surface_cross = -mu * math.log(2.0 * tol)   # 6.438 d below the surface
    assert base_cross - 0.5 < layers.base <= base_cross, (layers.base, base_cross)
    assert surface_cross - 0.5 < layers.surface <= surface_cross, (layers.surface, surface_cross)
    # Half the tolerance reaches deeper by lam ln 2 and mu ln 2 (to a slice).
    half = ca.boundary_layers(p, base, surface, bulk, tol / 2)
    assert abs(half.base - layers.base - lam * math.log(2.0)) <= 0.5
    assert abs(half.surface - layers.surface - mu * math.log(2.0)) <= 0.5
    # The surface layer's deficit is bulk e^(-(s - z) / mu) / 2: its fitted decay length is mu.
    assert layers.surface_decay is not None and abs(layers.surface_decay["length"].value - mu) < 1e-6
    # A slice 2.5 % off one slice past the base layer's end: with a 0.5 % error it is noise at the
    # threshold and the layer ends where it did; with 0.1 % it is off, and the layer, broken by a
    # single slice (less than one period of layering), goes on to it. The same slice far from the
    # base (12.25 d) is no part of the layer, whatever its error.
    def bumped(at: float, error: float):
        k = int(np.argmin(np.abs(z - at)))
        values, errors = phi.copy(), np.zeros_like(z)
        values[k], errors[k] = bulk * 0.975, error * bulk
        return ca.boundary_layers(ca.Profiles(z, {"phi": values}, {"phi": errors}), base, surface, bulk, tol).base
    assert layers.base == 1.75, layers.base
    assert bumped(3.75, 0.005) == 1.75
    assert bumped(3.75, 0.001) == 2.75
    assert bumped(12.25, 0.001) == 1.75
    assert math.isnan(ca.boundary_layers(p, base, surface, math.nan, tol).base)
    # A bulk phi that the middle of the layer does not have leaves no plateau to measure from.
    assert math.isnan(ca.boundary_layers(p, base, surface, 1.05 * bulk, tol).base)


def test_saved_mid_run_state_reads_resumable():
    # A run saved (or killed) mid-run keeps "running" in its metadata; with no chute behind it the
    # figures call it resumable, as status does. A pid file naming a process that is not a chute
    # of this directory (here the test itself) changes nothing; a finished run stays finished.
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        run = ca.Run(d, "running", 2, 22.0, {}, {}, None)
        assert study.resumable(run) == "resumable"
        (d / "chute.pid").write_text(f"{os.getpid()}\n")
        assert study.resumable(run) == "resumable"
        assert study.resumable(ca.Run(d, "interrupted", 2, 22.0, {}, {}, None)) == "resumable"
        assert study.resumable(ca.Run(d, "finished", 2, 22.0, {}, {}, None)) == "finished"


def test_brackets():
    repose, largest, notes = ca.bracket_angles(
        [(18, "stopped"), (19, "stopped"), (20, "steady"), (22, "steady"), (26, "steady"), (28, "accelerating"),
         (30, "accelerating"), (24, "developing")])
    assert (repose.lower, repose.upper) == (19, 20) and (largest.lower, largest.upper) == (26, 28)
    assert repose.estimate() == ca.Measured(19.5, 0.5) and not notes
    repose, largest, notes = ca.bracket_angles([(20, "steady"), (22, "stopped"), (24, "steady")])
    assert math.isnan(repose.lower) and repose.upper == 20 and math.isnan(largest.upper)
    assert math.isnan(repose.estimate().value) and len(notes) == 1 and "22" in notes[0]
    # The driver's lift-off verdict (the paper's theta_max criterion) is above theta_max as
    # accelerating is: the lower of the two bounds the bracket.
    _, largest, notes = ca.bracket_angles([(24, "steady"), (26, "lifted_off"), (28, "accelerating")])
    assert (largest.lower, largest.upper) == (24, 26) and not notes
    _, largest, notes = ca.bracket_angles([(22, "lifted_off"), (24, "steady")])
    assert math.isnan(largest.upper) and len(notes) == 1 and "lifted off at 22" in notes[0]
    # A drifting run flowed through its averaging window, but counts only for the bound its drift
    # cannot threaten: drifting up (maybe accelerating) bounds theta_r, drifting down (maybe
    # stopping) bounds theta_max; each is named.
    repose, largest, notes = ca.bracket_angles([(20, "stopped"), (22, "drifting_down"), (24, "drifting_up"),
                                                 (28, "accelerating"), (26, "developing")])
    assert (repose.lower, repose.upper) == (20, 24) and (largest.lower, largest.upper) == (22, 28)
    assert len(notes) == 2 and "up at 24" in notes[0] and "down at 22" in notes[1], notes
    repose, largest, _ = ca.bracket_angles([(22, "drifting_up")])
    assert repose.upper == 22 and math.isnan(largest.lower)
    # A bound from one side only is kept: a lift-off above flows that all drifted up caps theta_max
    # (the 2D series: 22 drifting up, 26 lifted off), a stop below flows that all drifted down
    # floors theta_r.
    repose, largest, _ = ca.bracket_angles([(22, "drifting_up"), (26, "lifted_off")])
    assert repose.upper == 22 and math.isnan(largest.lower) and largest.upper == 26
    repose, largest, _ = ca.bracket_angles([(18, "stopped"), (20, "drifting_down")])
    assert repose.lower == 18 and math.isnan(repose.upper) and largest.lower == 20


def test_theta_r_by_lowering():
    bracket, notes = ca.bracket_lowering([(21, "steady"), (20, "steady"), (19, "developing"), (18, "stopped"),
                                          (17, "stopped")])
    assert (bracket.lower, bracket.upper) == (18, 20) and len(notes) == 1 and "19" in notes[0], (bracket, notes)
    bracket, notes = ca.bracket_lowering([(21, "steady"), (20, "steady")])
    assert math.isnan(bracket.lower) and bracket.upper == 20 and "not stopped" in notes[-1]
    bracket, _ = ca.bracket_lowering([(21, "steady"), (20, "drifting_up"), (19, "stopped")])
    assert (bracket.lower, bracket.upper) == (19, 20), bracket  # it flowed and was not stopping
    bracket, notes = ca.bracket_lowering([(21, "steady"), (20, "drifting_down"), (19, "stopped")])
    assert (bracket.lower, bracket.upper) == (19, 21) and "20 deg: drifting down" in notes[0], (bracket, notes)


def lift_off_series(dilate: bool, accelerate: bool, n=40):
    step = np.arange(1, n + 1) * 1e5
    t = np.arange(n, dtype=float)
    ke = 50 + (0.5 * t * t if accelerate else 30 * (1 - np.exp(-t / 5)))
    base = 0.58 - (0.002 * np.maximum(t - 10, 0) if dilate else 0.0) + 0.002 * np.sin(t)
    bulk = np.full(n, 0.57)
    return step, ke, base, bulk


def test_lift_off():
    # The paper's theta_max criterion: the layer at the base dilates while the energy keeps growing.
    assert ca.lift_off(*lift_off_series(True, True))[0]
    assert not ca.lift_off(*lift_off_series(False, True))[0]   # accelerating, base not dilated
    assert not ca.lift_off(*lift_off_series(True, False))[0]   # dilating, energy levelling off
    assert not ca.lift_off(*lift_off_series(True, True, n=6))[0]  # too few samples to say
    # The committed 3D runs replayed (tests/chute/data/liftoff_replay.csv, as test_steady_state
    # replays them): at 26 degrees the base layer loosens with the bulk (3 % below it), as at 22,
    # so neither has lifted off; 4 % looser still in the last quarter, 26 would. The bulk's share
    # is what decides: with the base layer only below the bulk at all, 26 would count as lifted off.
    with open(Path(__file__).parent / "data" / "liftoff_replay.csv") as f:
        rows = [line.strip().split(",") for line in f if not line.startswith(("#", "run,"))]
    for run in ("3d-22", "3d-26"):
        table = np.array([[float(v) for v in r[2:]] for r in rows if r[0] == run])
        step, ke, base, bulk = table[:, 0], table[:, 1], table[:, 3], table[:, 4]
        assert not ca.lift_off(step, ke, base, bulk)[0], run
        looser = base.copy()
        looser[-len(base) // 4:] *= 0.96
        assert ca.lift_off(step, ke, looser, bulk)[0] == (run == "3d-26"), run
        assert ca.lift_off(step, ke, base, bulk, below_bulk=0.0)[0] == (run == "3d-26"), run


def test_replica_scatter():
    # Three seeds scattering by 3 times their block errors: the mean's error comes from the scatter.
    values = [ca.Measured(0.565, 0.0001), ca.Measured(0.5656, 0.0001), ca.Measured(0.5644, 0.0001)]
    mean, ratio = ca.replica_scatter(values)
    assert close(mean.value, 0.565, 1e-12) and close(mean.error, 0.0006 / math.sqrt(3), 1e-9), mean
    assert close(ratio, 6.0, 1e-6), ratio
    assert math.isnan(ca.replica_scatter(values[:1])[0].value)


# ---------------------------------------------------------------------------------------------
# Checkpoints read without the driver, and the study's chains


def checkpoint_bytes(dimension, step, columns, driver, length_x, length_y, config="[run]\ntilt = 24.0\n"):
    """A version-1 checkpoint laid out as docs/checkpoint.md describes it."""
    import struct
    import zlib

    def section(tag, body):
        return tag.encode() + struct.pack("<Q", len(body)) + body
    part = struct.pack("<I", len(ca._COLUMNS))
    for name in ca._COLUMNS:
        v = columns[name]
        part += struct.pack("<IQ", v.dtype.itemsize, len(v)) + v.tobytes()
    gear = struct.pack("<I", 12) + b"".join(struct.pack("<IQ", 8, 0) for _ in range(12))
    payload = (section("CONF", config.encode()) + section("BOX ", struct.pack("<dd", length_x, length_y)) +
               section("PART", part) + section("RESU", struct.pack("<QQQ", step, 7, 0)) + section("GEAR", gear) +
               section("DRVR", driver.encode()) + section("RNG ", b"state"))
    head = b"DEM-CKPT" + struct.pack("<IId", 0x01020304, 1, 1.0) + struct.pack("<IQ", dimension, len(payload))
    return head + struct.pack("<I", zlib.crc32(head + payload)) + payload


def lattice_columns(dimension, side=4, layers=20):
    """Spheres (disks) of diameter 1 on a simple cubic (square) lattice of spacing 1, the lowest
    row frozen with its top at z = 0: packing fraction pi/6 (pi/4) over any whole number of
    periods."""
    k, i, j = np.meshgrid(np.arange(-1, layers), np.arange(side), np.arange(side if dimension == 3 else 1),
                          indexing="ij")
    k, i, j = k.ravel(), i.ravel(), j.ravel()
    n = k.size
    cols = {name: np.zeros(n) for name in ca._F64_COLUMNS}
    cols["pos_x"], cols["pos_z"] = i + 0.5, k + 0.5
    cols["pos_y"] = j + 0.5 if dimension == 3 else np.zeros(n)
    cols["radius"], cols["mass"] = np.full(n, 0.5), np.full(n, 1.0)
    cols["id"] = np.arange(n, dtype="<i4")
    cols["image_x"] = cols["image_y"] = np.zeros(n, dtype="<i4")
    cols["frozen"] = (k < 0).astype("<u1")
    return cols


def test_checkpoint_reader_and_layer_packing():
    windows = [(146.7, 0.05, 716.0, 0.4), (147.1, 0.06, 717.5, 0.5)]
    detector = "detector 500 10 0x1.9p+5 1 2 0 " + " ".join(float(v).hex() for w in windows for v in w)
    driver = f"phase 1 steady_at 5000 averaging_from 5000 flux 0\n{detector}\n"
    with tempfile.TemporaryDirectory() as tmp:
        for dimension, expected in ((3, math.pi / 6), (2, math.pi / 4)):
            path = Path(tmp) / f"c{dimension}.bin"
            data = checkpoint_bytes(dimension, 123400, lattice_columns(dimension), driver, 4.0, 4.0)
            path.write_bytes(data)
            c = ca.read_checkpoint(path)
            assert (c.dimension, c.step, c.phase, c.steady_at_step, c.detector_state) == (
                dimension, 123400, "averaging", 5000, "steady"), c
            assert np.array_equal(c.windows, np.array(windows)) and c.config["run"]["tilt"] == 24.0
            base_top, layer, bulk = ca.layer_packing(c)
            assert close(base_top, 0.0, 1e-12) and close(layer, expected, 1e-12) and close(bulk, expected, 1e-12), (
                dimension, base_top, layer, bulk)
            damaged = bytearray(data)
            damaged[-3] ^= 1
            path.write_bytes(bytes(damaged))
            refused(lambda: ca.read_checkpoint(path), "a flipped byte must fail the checksum", "checksum")
            path.write_bytes(data[:-10])
            refused(lambda: ca.read_checkpoint(path), "a short file must be refused", "truncated")
        # Today's detector text: the lifted_off state (4) and the layer means after the old fields
        # ("nan" where a window did not measure them, as the driver writes it).
        lifted = ("detector 500 10 0x1.9p+5 4 2 0 " + " ".join(float(v).hex() for w in windows for v in w)
                  + " layers nan nan nan nan 0x1.1p-1 0x1p-9 0x1.2p-1 0x1p-9")
        path = Path(tmp) / "lifted.bin"
        path.write_bytes(checkpoint_bytes(3, 123400, lattice_columns(3),
                                          f"phase 0 steady_at 0 averaging_from 0 flux 0\n{lifted}\nnone\n", 4.0, 4.0))
        c = ca.read_checkpoint(path)
        assert c.detector_state == "lifted_off" and np.array_equal(c.windows, np.array(windows)), c


def test_chain_lowers_until_stopped_then_raises():
    chain = study_state.Chain("low", "3d", "src", [21.0, 20.0, 19.0, 18.0], [20.0, 22.0], [], "", "stopped", 16.0, 2000000)
    source = study_state.Unit("src", "3d", 22.0, [], "")
    plan = study_state.Plan(2, 1, 19, {"3d": 1, "2d": 1}, [source, chain], Path("plan.toml"))
    units = {u.name: u for u in plan.units()}

    def states(**given):
        out = {name: study_state.RunState(u) for name, u in units.items()}
        for name, (status, flow) in given.items():
            out[name].status, out[name].flow_state = status, flow
            out[name].has_checkpoint = status == "finished"
        return out
    names = list(units)  # src, low-01-t21.0 ... low-04-t18.0, low-up-01-t20.0, low-up-02-t22.0, low-hold-t16.0
    assert names[7] == "low-hold-t16.0" and 'run.mode="fixed"' in units[names[7]].sets
    r = study_state.resolve(plan, states(src=("running", "developing")))
    assert not r[names[1]][0] and "waits for src" in r[names[1]][2]
    r = study_state.resolve(plan, states(src=("finished", "steady")))
    assert r[names[1]] == (True, "src", "") and not r[names[2]][0]
    r = study_state.resolve(plan, states(src=("finished", "accelerating")))
    assert not r[names[1]][0] and "no flowing state" in r[names[1]][2]
    r = study_state.resolve(plan, states(src=("finished", "lifted_off")))
    assert not r[names[1]][0] and "no flowing state" in r[names[1]][2]
    # 21 steady, 20 stopped: 19 and 18 are not needed; the raise starts from the stopped state at 20.
    r = study_state.resolve(plan, states(src=("finished", "steady"), **{names[1]: ("finished", "steady"),
                                                                   names[2]: ("finished", "stopped")}))
    assert r[names[3]][2].startswith("not needed") and r[names[4]][2].startswith("not needed")
    assert r[names[5]] == (True, names[2], "") and not r[names[6]][0]
    assert r[names[7]] == (True, names[2], "")  # the hold follows the stopped state's compaction
    # Nothing stopped yet: no raise.
    r = study_state.resolve(plan, states(src=("finished", "steady"), **{names[1]: ("finished", "steady")}))
    assert r[names[2]] == (True, names[1], "") and "stops" in r[names[5]][2] and not r[names[7]][0]
    assert not r[names[5]][2].startswith(study_state.BLOCKED)
    # Lowered to the last tilt without a stop: the raises and the hold can never start.
    r = study_state.resolve(plan, states(src=("finished", "steady"), **{n: ("finished", "steady") for n in names[1:5]}))
    assert all(r[n][2] == study_state.BLOCKED + "no lowering step stopped" for n in names[5:8]), r
    # A failed step blocks the rest of the chain, down to its raises and hold; a running one only
    # delays it.
    r = study_state.resolve(plan, states(src=("finished", "steady"), **{names[1]: ("failed", "")}))
    assert r[names[2]] == (False, None, study_state.BLOCKED + f"{names[1]} failed")
    assert r[names[3]] == (False, None, study_state.BLOCKED + f"{names[2]} is blocked")
    assert all(r[n][2] == study_state.BLOCKED + "no lowering step stopped" for n in names[5:8]), r
    r = study_state.resolve(plan, states(src=("failed", "")))
    assert all(r[n][2].startswith(study_state.BLOCKED) for n in names[1:8]), r
    r = study_state.resolve(plan, states(src=("finished", "steady"), **{names[1]: ("running", "developing")}))
    assert r[names[2]] == (False, None, f"waits for {names[1]} (running)")


def test_a_run_from_another_waits_for_its_flowing_final_state():
    source = study_state.Unit("src", "2d", 22.0, [], "")
    stiff = study_state.Unit("stiff", "2d", 22.0, ["contact.k_n=2e6"], "", "src")
    plan = study_state.Plan(2, 1, 19, {"3d": 1, "2d": 1}, [source, stiff], Path("plan.toml"))

    def resolved(status, flow, kept=True):
        out = {u.name: study_state.RunState(u) for u in plan.units()}
        out["src"].status, out["src"].flow_state, out["src"].has_checkpoint = status, flow, kept
        return study_state.resolve(plan, out)["stiff"]
    assert resolved("not started", None) == (False, None, "waits for src (not started)")
    assert resolved("running", "developing") == (False, None, "waits for src (running)")
    assert resolved("finished", "drifting_up") == (True, "src", "")
    assert not resolved("finished", "stopped")[0] and not resolved("finished", "accelerating")[0]
    assert resolved("finished", "steady") == (True, "src", "")
    # A source whose final state was not kept, or that stopped, can never start it: blocked, not waiting.
    assert resolved("finished", "steady", kept=False) == (
        False, None, study_state.BLOCKED + "src finished without its final state kept (no checkpoint)")
    assert resolved("finished", "stopped")[2].startswith(study_state.BLOCKED)
    # The source's checkpoint is one the save keeps, so that the next machine can start the run.
    assert study_state.checkpoint_sources(plan) == {"src"}
    command = " ".join(study_state.chute_command(plan, stiff, "src", Path("live"), "chute"))
    assert 'scene.start="checkpoint"' in command and "src/checkpoint.bin" in command and "k_n=2e6" in command


def test_tilt_series_takes_the_papers_law_from_a_loose_start():
    def run(name, dim, shape, **scene):
        config = {"scene": {"flowing": 8000, **scene}, "contact": {"shape": shape, "k_n": 2e5}}
        return ca.Run(Path(name), "finished", dim, 22.0, config, {}, None)
    runs = [run("hertz", 3, "hertz"), run("linear", 3, "linear"), run("disks", 2, "linear"),
            run("raised", 3, "hertz", start="checkpoint"), run("replica", 3, "hertz", seed=2),
            run("small", 3, "hertz", flowing=2000), run("small2", 3, "hertz", flowing=2000, seed=3)]
    assert sorted(r.directory.name for r in study.main_series(runs)) == ["disks", "hertz"]


def test_replicas_are_loose_starts_or_kicked_restarts():
    # 22 degrees, one cell and law: the loose start (seed 1), two restarts from its state kicked
    # with seeds 2 and 3, and a chain's flow raised back to 22 (seed 1, unkicked): the replicas
    # are the first three, whose phi 0.5790, 0.5794 and 0.5798 scatter by 4e-4 against block
    # errors of 1e-4 (ratio 4); the raised flow, 0.5900, stays out, and so does a run kicked from
    # another source (whose config's cell keys, which a checkpoint start ignores, differ too) and
    # a kicked start stacked twice.
    from types import SimpleNamespace

    def analysis(name, phi, **scene):
        config = {"scene": {"flowing": 8000, "length_x": 18.6, **scene}, "contact": {"preset": "3d-hertz", "k_n": 2e5}}
        return SimpleNamespace(run=ca.Run(Path(name), "finished", 3, 22.0, config, {}, None),
                               phi=ca.Measured(phi, 1e-4), anomaly=ca.NOT_MEASURED, yy_ratio=ca.NOT_MEASURED)
    kicked = {"start": "checkpoint", "perturb": 1e-3, "checkpoint": "runs/study/3d-22/checkpoint.bin"}
    analyses = [analysis("3d-22", 0.5790, seed=1), analysis("kick2", 0.5794, seed=2, **kicked),
                analysis("kick3", 0.5798, seed=3, **kicked),
                analysis("raised", 0.5900, seed=1, start="checkpoint", checkpoint="runs/study/3d-22/checkpoint.bin"),
                # kicked from another source: not 3d-22's replica, and alone in its group
                analysis("other", 0.6000, seed=2, start="checkpoint", perturb=1e-3, checkpoint="runs/study/x/checkpoint.bin",
                         flowing=1, length_x=1.0),
                # kicked from 3d-22 but stacked twice: twice the particles, not its replica
                analysis("stacked", 0.5700, seed=4, stack=2, **kicked)]
    rows = study.replica_rows(analyses)
    assert [(r[0], r[1], r[2], r[3]) for r in rows] == [(3, 22.0, "phi", "3d-22, kick2, kick3")], rows
    mean, ratio = rows[0][4], rows[0][5]
    assert close(mean.value, 0.5794, 1e-12) and close(ratio, 4.0, 1e-9), (mean, ratio)


def test_lowered_flows_join_the_tilt_fit_at_theta_r_by_lowering():
    # Bulk phi on the line 0.600 - 0.005 (theta - 19.5) at the loose starts 22 and 24 and at the
    # flows lowered to 21 and 20; the chain stops at 19 (its packing, 0.62, is off the line) and
    # so brackets theta_r by lowering in (19, 20]. The fit of loose starts and lowered flows takes
    # the four flowing states and theta_r = 19.5(5): phi_max 0.600 exactly, its error c * 0.5
    # (and, in quadrature, the line's own 1e-4 at theta_r, under 1e-4), chi^2 zero. Counting the stopped state, or missing theta_r by lowering, breaks it.
    from types import SimpleNamespace

    def run(name, tilt, state):
        return ca.Run(Path(name), "finished", 3, tilt, {}, {"flow_state": state}, None)

    def phi(tilt):
        return 0.600 - 0.005 * (tilt - 19.5)
    loose = [run("3d-22", 22.0, "steady"), run("3d-24", 24.0, "steady")]
    steps = [run("down-01-t21.0", 21.0, "steady"), run("down-02-t20.0", 20.0, "steady"),
             run("down-03-t19.0", 19.0, "stopped")]
    analyses = {r.directory.name: SimpleNamespace(run=r, phi=ca.Measured(phi(r.tilt), 1e-4)) for r in loose + steps}
    analyses["down-03-t19.0"].phi = ca.Measured(0.62, 1e-4)
    lowered, theta_r = study.lowered_flows([(None, steps)], [analyses[r.directory.name] for r in steps])
    assert [a.run.tilt for a in lowered[3]] == [21.0, 20.0], lowered
    assert theta_r == {3: ca.Measured(19.5, 0.5)}, theta_r
    flowing = {3: [analyses[r.directory.name] for r in loose] + lowered[3]}
    marks = {id(a): "L" for a in lowered[3]}
    fits = {f.form: f for f in study.tilt_fits(flowing, theta_r, study.SERIES_FLOWING, "none", marks)}
    line = fits["line"].fit
    assert close(line["phi_max"].value, 0.600, 1e-9) and close(line["phi_max"].error, 0.005 * 0.5, 1e-5), line
    assert close(line["c"].value, 0.005, 1e-9) and line.chi2 < 1e-12, line
    assert fits["line"].points == "20L, 21L, 22, 24" and fits["line"].note == "", fits["line"]
    # One point 10 block errors off the line: chi^2 about 60 on 2 dof, the line rejected.
    analyses["3d-24"].phi = ca.Measured(phi(24.0) + 1e-3, 1e-4)
    off = {f.form: f for f in study.tilt_fits(flowing, theta_r, study.SERIES_FLOWING, "none", marks)}
    assert off["line"].note.startswith("rejected"), off["line"]


def test_raised_flows_bound_theta_max_not_theta_r():
    # Loose starts stop at 18 and flow steadily at 24; flows raised from a flow are steady at 20
    # and accelerate at 26: theta_max in (24, 26], theta_r from the loose starts alone (18, 24]
    # (counting the raised flow at 20 would make it (18, 20]).
    def run(name, tilt, state):
        return ca.Run(Path(name), "finished", 3, tilt, {}, {"flow_state": state}, None)
    main = [run("3d-18", 18.0, "stopped"), run("3d-24", 24.0, "steady")]
    raised = [run("3d-26", 26.0, "accelerating"), run("3d-20r", 20.0, "steady")]
    brackets, theta_r = study.tilt_brackets(main + raised, main, raised, [])
    states, repose, largest = brackets[3]
    assert (repose.text(), largest.text()) == ("(18, 24]", "(24, 26]"), (repose, largest)
    assert (26.0, "accelerating (raised)") in states and theta_r[3] == ca.Measured(21.0, 3.0), (states, theta_r)
    without = study.tilt_brackets(main, main, [], [])[0][3][2]
    assert without.text() == "(24, ?]", without
    # Two points at one tilt (a loose start and a lowered flow at 20) sort by their marks.
    from types import SimpleNamespace
    twins = [SimpleNamespace(run=run(f"r{k}", 20.0 + (k > 1), "steady"), phi=ca.Measured(0.59 - 0.001 * k, 1e-4))
             for k in range(4)]
    fits = study.tilt_fits({3: twins}, {3: ca.Measured(18.0, 0.5)}, study.SERIES_FLOWING, "none",
                           {id(twins[1]): "L"})
    assert fits[0].points == "20, 20L, 21, 21", fits[0]


def test_the_scheduler_session_yields_the_cores():
    # In a new session (as resume starts the scheduler), lower_priority lowers the process's nice
    # and, where autogroup scheduling is, the session's: otherwise a nice 19 study in its own
    # session takes an equal share of the cores from everything else.
    import subprocess
    code = (f"import sys; sys.path.insert(0, {str(study_state.REPO / 'tools')!r}); import os, study_state; "
            "study_state.lower_priority(19); print(os.nice(0)); "
            "print(open('/proc/self/autogroup').read() if os.path.exists('/proc/self/autogroup') else 'none')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, start_new_session=True,
                         check=True).stdout.split("\n")
    assert out[0] == "19", out
    assert out[1] == "none" or out[1].endswith("nice 19"), out


def test_an_explicit_chute_must_exist():
    try:
        study_state.find_chute("/nonexistent/chute")
    except study_state.UsageError as e:
        assert "not an executable file" in str(e), e
    else:
        raise AssertionError("a missing --chute was replaced by another binary")


def test_plan_and_its_chute_commands():
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        plan_path = root / "plan.toml"
        plan_path.write_text("""[study]
flow_frame = true
max_steps = { 3d = 30000000, 2d = 100000000 }
max_speed = { 2d = 250 }
checkpoint_every = { 3d = 50000, 2d = 70000 }

[[run]]
name = "flat"
scene = "2d"
tilt = 22
sets = ["scene.seed=2"]

[[run]]
name = "deep"
scene = "2d"
tilt = 22
from = "flat"
sets = ["scene.stack=2", "run.max_speed=400"]

[[chain]]
name = "down"
scene = "2d"
from = "flat"
tilts = [20]
sets = ["run.max_steps=4000"]
then = [22]
then_sets = ["run.max_steps=9000"]
""")
        plan = study_state.read_plan(plan_path)
        units = plan.units()
        assert [u.name for u in units] == ["flat", "deep", "down-01-t20.0", "down-up-01-t22.0"]
        # A raised step takes the chain's sets, then its own: the last value is the driver's.
        assert units[2].sets == ["run.max_steps=4000"]
        assert units[3].sets == ["run.max_steps=4000", "run.max_steps=9000"]
        assert study_state.unit_max_steps(plan, units[3]) == 9000 and study_state.unit_max_steps(plan, units[2]) == 4000
        live = root / "live"
        first = study_state.chute_command(plan, units[0], None, live, "chute")
        assert first[:3] == ["chute", "run", "examples/paper-2d-linear.toml"], first
        text = " ".join(first)
        assert "run.tilt=22" in text and "output.checkpoint_every=70000" in text and "run.threads=1" in text
        assert "run.flow_frame=true" in text
        # The plan's max_steps first, the run's own sets last (the driver takes the last value).
        assert text.index("run.max_steps=100000000") < text.index("scene.seed=2"), text
        step = " ".join(study_state.chute_command(plan, units[2], "flat", live, "chute"))
        assert 'scene.start="checkpoint"' in step and "flat/checkpoint.bin" in step, step
        assert step.index("run.max_steps=100000000") < step.index("run.max_steps=4000")
        (live / "flat").mkdir(parents=True)
        (live / "flat" / "checkpoint.bin").write_bytes(b"")
        resumed = study_state.chute_command(plan, units[0], None, live, "chute")
        assert resumed[1] == "resume" and "run.flow_frame=true" in resumed, resumed
        # The speed bound reaches fresh and resumed runs alike (a resume may change it).
        assert "run.max_speed=250.0" in first and "run.max_speed=250.0" in resumed
        # A run with its own speed bound keeps it, fresh and resumed: the plan's is not added.
        deep = study_state.chute_command(plan, units[1], "flat", live, "chute")
        assert "run.max_speed=400" in deep and "run.max_speed=250.0" not in deep, deep
        (live / "deep").mkdir(parents=True)
        (live / "deep" / "checkpoint.bin").write_bytes(b"")
        deep_resumed = study_state.chute_command(plan, units[1], None, live, "chute")
        assert deep_resumed[1] == "resume" and "run.max_speed=250.0" not in deep_resumed, deep_resumed
        for bad, why in (('[[run]]\nname = "a"\nscene = "4d"\ntilt = 1\n', "scene"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[run]]\nname = "a"\nscene = "3d"\ntilt = 2\n',
                          "unique"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\nsets = ["run.tilt=3"]\n', "a key the study sets itself"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 95\n', "tilt must be in [0, 90)"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [nan]\n', "tilts must be a list"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [1]\nhold = {}\n', "hold must be"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [1]\nhold = { tilt = 1, steps = 2000000 }\n', "hold needs steps"),
                         ('[[chain]]\nname = "c"\nscene = "3d"\nfrom = "nobody"\ntilts = [1]\n', "nobody"),
                         ('[study]\nmax_speed = { 4d = 10 }\n', "max_speed"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\nfrom = "a"\n', "another [[run]]"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[run]]\nname = "b"\nscene = "3d"\ntilt = 1\n'
                          'from = "a"\n[[run]]\nname = "c"\nscene = "3d"\ntilt = 1\nfrom = "b"\n', "itself starts from"),
                         ('[[run]]\nname = "a"\nscene = "3d"\n', "tilt must be a number"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = "steep"\n', "tilt must be a number"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\nsets = "run.x=3"\n', "list of strings"),
                         ('[[chain]]\nname = "c"\nscene = "3d"\ntilts = [1]\n', "from must name"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [1]\nthen_sets = ["run.max_steps=5"]\n', "then_sets without then"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [1]\nthen = [2]\nthen_sets = "run.max_steps=5"\n', "then_sets must be a list"),
                         ('[study]\nslots = "two"\n', "whole number"),
                         ('[study]\ncheckpoint_every = 5000\n', "checkpoint_every must map"),
                         ('[[chain]]\nname = "c"\nscene = "3d"\nfrom = "x"\ntilts = ["a"]\n', "tilts must be a list"),
                         # A typo the study would otherwise ignore, anywhere in the plan.
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\nset = ["scene.flowing=10"]\n', "unknown key set"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [1]\nthen = [2]\nthen_set = ["run.max_steps=5"]\n', "unknown key then_set"),
                         ('[study]\nslot = 1\n', "unknown key slot"),
                         ('runs = 3\n', "unknown key runs"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [1]\nhold = { tilt = 1, step = 2000000 }\n', "unknown key step"),
                         # A chain that lowers nothing, and tilts that are not lists of numbers.
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = []\nthen = [2]\n', "at least one tilt"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [1]\nthen = 22\n', "then must be a list of tilts"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[chain]]\nname = "c"\nscene = "3d"\nfrom = "a"\n'
                          'tilts = [1]\nthen = ["x"]\n', "then must be a list of tilts"),
                         # Entries whose order cannot be read from their header lines.
                         ('run = [ { name = "a", scene = "3d", tilt = 1 } ]\n', "as its own [[run]] table"),
                         # An inline chain array balanced by a header line inside a string.
                         ('chain = [{ name = "c", scene = "3d", from = "a", tilts = [1] }]\n[[run]]\nname = "a"\n'
                          'scene = "3d"\ntilt = 1\npurpose = """x\n[[chain]]\n"""\n', "as its own [[chain]] table"),
                         ('[[run]]\nname = "a"\nscene = "3d"\ntilt = 1\n[[run]]\nname = "b"\nscene = "2d"\ntilt = 1\n'
                          'from = "a"\n', "a 3d run")):
            plan_path.write_text(bad)
            try:
                study_state.read_plan(plan_path)
            except study_state.UsageError as e:
                assert why in str(e), (why, e)
            else:
                raise AssertionError(f"a plan with a bad {why} was accepted")


def test_plan_headers_may_be_indented():
    with tempfile.TemporaryDirectory() as tmp:
        plan_path = Path(tmp) / "plan.toml"
        plan_path.write_text('  [[run]]\n  name = "a"\n  scene = "3d"\n  tilt = 22\n\n'
                             '  [[chain]]\n  name = "c"\n  scene = "3d"\n  from = "a"\n  tilts = [20]\n')
        assert [u.name for u in study_state.read_plan(plan_path).units()] == ["a", "c-01-t20.0"]
        # Quoted header names, and a header line inside a string that is not a header.
        plan_path.write_text('[["run"]]\nname = "a"\nscene = "3d"\ntilt = 22\npurpose = """\n[[run]]\n"""\n\n'
                             '[["run"]]\nname = "b"\nscene = "3d"\ntilt = 24\nfrom = "a"\n')
        assert [u.name for u in study_state.read_plan(plan_path).units()] == ["a", "b"]


def test_live_series_read_by_column_name():
    # The driver's live time series (units line, header, rows, the last row still being written):
    # the status reads its rate and KE/N by column name, wherever the columns sit.
    with tempfile.TemporaryDirectory() as d:
        series = Path(d) / "timeseries.csv"
        series.write_text("# chute time series, one row per sample; units: ...\n"
                          "step,time,kinetic_translational,kinetic_rotational,kinetic_per_particle,mass_flux,"
                          "contacts,max_overlap,steps_per_second\n"
                          "100,0.01,16.0,0.5,2.0,3.0,12,0.0125,990.5\n"
                          "200,0.02,24.0,0.5,3.0,4.0,13,0.0127,1001.25\n"
                          "300,0.03,32")
        row = study_state.last_series_row(series)
        assert row is not None and row["step"] == "200", row
        assert float(row["steps_per_second"]) == 1001.25 and float(row["kinetic_per_particle"]) == 3.0, row
        series.write_text("100,0.01,16.0\n")  # no header: nothing to read by name
        assert study_state.last_series_row(series) is None


def test_a_pid_is_a_run_only_when_it_names_the_run():
    # A stand-in "chute" (Python under that name) resuming runs/x/3d-24-seed2: alive for that
    # directory, not for 3d-24 (a prefix of its name) nor for a pid without such a process.
    import os
    import subprocess
    import time
    with tempfile.TemporaryDirectory() as tmp:
        fake = Path(tmp) / "chute"
        fake.symlink_to(sys.executable)
        live = study_state.REPO / "runs" / "pid-test"
        rel = os.path.relpath(live / "3d-24-seed2", study_state.REPO)
        def started(cwd):
            child = subprocess.Popen([str(fake), "-c", "import time; time.sleep(30)", "resume", f"{rel}/checkpoint.bin"],
                                     cwd=cwd)
            for _ in range(100):  # until the exec has replaced the command line
                if Path(f"/proc/{child.pid}/cmdline").read_bytes().count(b"checkpoint.bin"):
                    break
                time.sleep(0.02)
            return child
        child, elsewhere = started(study_state.REPO), started(tmp)
        try:
            assert study_state.chute_alive(child.pid, live / "3d-24-seed2")
            assert not study_state.chute_alive(child.pid, live / "3d-24")
            assert not study_state.chute_alive(os.getpid(), live / "3d-24-seed2")  # not a chute
            # The same command line run from another checkout (its cwd) is that checkout's run.
            assert not study_state.chute_alive(elsewhere.pid, live / "3d-24-seed2")
            assert study_state.process_alive(child.pid, "resume")
            assert not study_state.process_alive(elsewhere.pid, "resume")
        finally:
            for c in (child, elsewhere):
                c.kill()
                c.wait()
        assert not study_state.chute_alive(child.pid, live / "3d-24-seed2")  # gone


def test_a_run_refused_before_writing_anything_is_failed_not_ready():
    with tempfile.TemporaryDirectory() as tmp:
        live, study = Path(tmp) / "live", Path(tmp) / "study"
        unit = study_state.Unit("bad", "3d", 22.0, ["run.window_steps=1234"], "")
        (live / "bad").mkdir(parents=True)
        assert study_state.run_state(unit, live, study).status == "not started"
        (live / "bad" / study_state.FAILED_MARK).write_text("chute exited with 1 (see chute.log)\n")
        s = study_state.run_state(unit, live, study)
        assert s.status == "failed" and "to retry" in s.note and study_state.FAILED_MARK in s.note, s


def test_save_and_restore_carry_a_run():
    # A live run saved into the study folder and restored on a "new machine" (an empty live root)
    # comes back with the same checkpoint, bit for bit, and its time series thinned to 1 row per
    # 1000 steps up to the end; a saved state older than the live one never replaces it.
    import argparse
    # Two detector windows (KE/N, error, flux, error), unlike anything the time series below gives.
    detected = [(1.5, 0.25, 30.0, 2.0), (7.0, 0.5, 60.0, 4.0)]
    driver = ("phase 0 steady_at 0 averaging_from 0 flux 0\ndetector 500 10 0x1.9p+5 0 2 0 "
              + " ".join(float(v).hex() for w in detected for v in w) + "\n")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        plan_path = root / "plan.toml"
        plan_path.write_text('[study]\nslots = 1\n\n[[run]]\nname = "r"\nscene = "3d"\ntilt = 24\n')
        live, saved = root / "live", root / "study"
        here = live / "r"
        here.mkdir(parents=True)
        data = checkpoint_bytes(3, 123400, lattice_columns(3), driver, 4.0, 4.0)
        (here / "checkpoint.bin").write_bytes(data)
        (here / "config.toml").write_text("[scene]\nflowing = 320\n[run]\ntilt = 24.0\nwindow_steps = 2000\n")
        meta = {"status": "running", "dimension": 3, "summary": {"flow_state": "developing", "steps": 0},
                "config": (here / "config.toml").read_text()}
        (here / "metadata.json").write_text(json.dumps(meta))
        # As the driver writes it: a units line first, then the header.
        rows = ["# chute time series, one row per sample; units: step, time in t_0",
                "step,time,kinetic_translational,kinetic_rotational,mass_flux,contacts,max_overlap,steps_per_second"]
        rows += [f"{k},{k * 1e-4:g},{k / 100:g},0,1,0,0,1000" for k in range(100, 124001, 100)]
        (here / "timeseries.csv").write_text("\n".join(rows) + "\n")
        args = argparse.Namespace(plan=str(plan_path), runs=str(live), study=str(saved), all_checkpoints=False)
        import contextlib
        import io
        with contextlib.redirect_stdout(io.StringIO()):
            assert study_state.save(args) == 0
        kept = saved / "runs" / "r"
        assert {"checkpoint.bin.xz", "timeseries.csv.xz", "windows.csv", "study.json", "metadata.json",
                "config.toml", "base_layer.csv"} <= {f.name for f in kept.iterdir()}
        assert json.loads((kept / "study.json").read_text())["step"] == 123400
        fresh = root / "new-machine"
        assert "restored step 123400" in study_state.restore_one(study_state.Unit("r", "3d", 24.0, [], ""), fresh, saved)
        assert (fresh / "r" / "checkpoint.bin").read_bytes() == data
        series = ca.read_timeseries(fresh / "r" / "timeseries.csv")
        assert np.array_equal(series["step"], np.arange(1000, 124001, 1000)), series["step"][:3]
        # windows.csv: the detector's windows, as its verdicts saw them (not means of the series).
        windows = (kept / "windows.csv").read_text().splitlines()
        assert windows[1:] == ["2000,1.5,0.25,30,2", "4000,7,0.5,60,4"], windows
        # The live copy is now as new as the saved one: a second restore leaves it alone.
        assert study_state.restore_one(study_state.Unit("r", "3d", 24.0, [], ""), fresh, saved) == ""
        # Saved again from the restored copy (its series thinned), not having run on: the saved
        # windows stay the same, and a windows.csv of an older form is written anew.
        (kept / "windows.csv").write_text("window_end_step,ke_per_particle\n2000,9\n")
        restored_args = argparse.Namespace(plan=str(plan_path), runs=str(fresh), study=str(saved), all_checkpoints=False)
        with contextlib.redirect_stdout(io.StringIO()) as out:
            assert study_state.save(restored_args) == 0
        assert "is as new; kept" in out.getvalue(), out.getvalue()
        assert (kept / "windows.csv").read_text().splitlines() == windows
        # An older live state is moved aside, not lost, when the saved one is newer.
        older = checkpoint_bytes(3, 100000, lattice_columns(3), driver, 4.0, 4.0)
        (fresh / "r" / "checkpoint.bin").write_bytes(older)
        assert "restored" in study_state.restore_one(study_state.Unit("r", "3d", 24.0, [], ""), fresh, saved)
        assert (fresh / "r.older-100000" / "checkpoint.bin").read_bytes() == older
        # Finished, and no run starts from it: its tables are kept, its checkpoint is not.
        meta["status"] = "finished"
        (here / "metadata.json").write_text(json.dumps(meta))
        with contextlib.redirect_stdout(io.StringIO()):
            assert study_state.save(args) == 0
        assert not (kept / "checkpoint.bin.xz").exists() and (kept / "windows.csv").exists()
        assert "not kept" in json.loads((kept / "study.json").read_text())["checkpoint"]
        # The finished run's judged verdict is saved with it, so that status on a fresh clone
        # finds it cached and writes nothing into study/.
        judged = json.loads((kept / "study.json").read_text())
        assert all(k in judged for k in study_state.JUDGED_KEYS), judged
        before = (kept / "study.json").read_text()
        s = study_state.run_state(study_state.Unit("r", "3d", 24.0, [], ""), root / "empty", saved)
        assert s.status == "finished" and (kept / "study.json").read_text() == before
        # A state saved before the verdict was cached gains it at the next save, though unchanged.
        (kept / "study.json").write_text(json.dumps({k: v for k, v in judged.items() if k not in study_state.JUDGED_KEYS}))
        with contextlib.redirect_stdout(io.StringIO()) as out:
            assert study_state.save(args) == 0
        assert "as new; kept" in out.getvalue() and json.loads((kept / "study.json").read_text()) == judged


def test_status_brackets_from_verdicts():
    # The status table's brackets: a finished run the driver judged lifted_off is above theta_max,
    # as an accelerating one is; a robustness run (extra sets) decides nothing; a flow raised from
    # "a" to 25 that accelerates brings theta_max down to (24, 25], one lowered to 23 that stops
    # decides nothing (it is no loose start), nor does a flow raised from "f" (stopped at 18) to 20
    # for theta_r: (18, 24], not (18, 20]; a chain lowered from "a" that flows at 22 and stops at
    # 21 puts theta_r by lowering in (21, 22].
    import argparse
    import contextlib
    import io
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        plan_path = root / "plan.toml"
        plan_path.write_text('[study]\nslots = 1\n\n'
                             '[[run]]\nname = "a"\nscene = "3d"\ntilt = 24\n\n'
                             '[[run]]\nname = "b"\nscene = "3d"\ntilt = 26\n\n'
                             '[[run]]\nname = "c"\nscene = "3d"\ntilt = 25\nsets = ["scene.seed=2"]\n\n'
                             '[[run]]\nname = "d"\nscene = "3d"\ntilt = 25\nfrom = "a"\n\n'
                             '[[run]]\nname = "e"\nscene = "3d"\ntilt = 23\nfrom = "a"\n\n'
                             '[[run]]\nname = "f"\nscene = "3d"\ntilt = 18\n\n'
                             '[[run]]\nname = "g"\nscene = "3d"\ntilt = 20\nfrom = "f"\n\n'
                             '[[chain]]\nname = "down"\nscene = "3d"\nfrom = "a"\ntilts = [22, 21, 20]\n'
                             'until = "stopped"\n')
        live = root / "live"
        for name, tilt, state in (("a", 24, "steady"), ("b", 26, "lifted_off"), ("c", 25, "lifted_off"),
                                  ("d", 25, "accelerating"), ("e", 23, "stopped"), ("f", 18, "stopped"),
                                  ("g", 20, "steady"),
                                  ("down-01-t22.0", 22, "steady"), ("down-02-t21.0", 21, "stopped")):
            (live / name).mkdir(parents=True)
            meta = {"status": "finished", "dimension": 3, "summary": {"flow_state": state, "steps": 1000},
                    "config": f"[scene]\ndimension = 3\n[run]\ntilt = {tilt}\n"}
            (live / name / "metadata.json").write_text(json.dumps(meta))
        args = argparse.Namespace(plan=str(plan_path), runs=str(live), study=str(root / "study"))
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert study_state.status(args) == 0
        assert ("3D from the finished loose starts' verdicts: theta_r in (18, 24]; with the raised flows', "
                "theta_max in (24, 25]") in out.getvalue(), out.getvalue()
        assert "3D theta_r by lowering a (down, the paper's definition): (21, 22]" in out.getvalue(), out.getvalue()


# ---------------------------------------------------------------------------------------------
# A synthetic steady run, end to end


def synthetic_run(directory: Path, theta=24.0, base_top=2.0, surface=30.0, a=0.07, contact="", particles=8321):
    """Steady-flow profiles: phi flat, sigma_zz the weight above, sigma_xz = tan(theta) sigma_zz,
    sigma_xx on the circle tangent at A (gap 0), sigma_yy = 0.9 sigma_zz, Bagnold shear rate."""
    directory.mkdir(parents=True)
    z = np.arange(-0.25, surface + 3.0, 0.5)
    inside = (z > base_top) & (z < surface)
    t = math.tan(math.radians(theta))
    phi = np.where(inside, 0.58, 0.0)
    szz = np.where(inside, 0.58 * 6 / math.pi * math.cos(math.radians(theta)) * (surface - z), 0.0)
    values = {"phi": phi, "sigma_zz": szz, "sigma_xz": t * szz, "sigma_xx": szz * (1 + 2 * t * t),
              "sigma_yy": 0.9 * szz, "shear_rate": np.where(inside, a * np.sqrt(t * szz), np.nan),
              "v_x": np.where(inside, z, np.nan)}
    errors = {k: np.where(inside, 0.01 * np.maximum(np.abs(v), 1.0), 0.0) for k, v in values.items()}
    write_profiles(directory / "profiles.csv", z, values, errors)
    (directory / "config.toml").write_text(f"[scene]\ndimension = 3\n\n[run]\ntilt = {theta}\n\n[contact]\n{contact}\n")
    summary = {"flow_state": "steady", "verdict": "steady flow", "steps": 1000, "steady_at_step": 500,
               "base_top": base_top, "surface_height": surface - 0.25, "bulk_packing_fraction": 0.58,
               "bulk_packing_fraction_error": 0.001,
               # The driver's ratios of bulk sums, a little off the profiles' mean of slice ratios.
               "bulk_normal_stress_anomaly": 2 * t * t + 0.001, "bulk_normal_stress_anomaly_error": 0.002,
               "bulk_sigma_yy_over_sigma_zz": 0.901, "bulk_sigma_yy_over_sigma_zz_error": 0.003,
               "surface_velocity": 100 * a, "surface_velocity_error": 0.0}
    (directory / "metadata.json").write_text(json.dumps({"status": "finished", "dimension": 3, "particles": particles,
                                                         "summary": summary}))


def test_relaxation_recovers_a_known_approach():
    # Window means of mean(t) = 100 - 60 exp(-t / 3e6), windows of 5e5 steps, block errors 0.2 and
    # noise of that size: the fit over the last 8 windows finds the asymptote and the time constant,
    # and the fitted window-to-window change reaches 3 sqrt(2) 0.2 when the analytic one does.
    rng = np.random.default_rng(7)
    width, tau, amplitude, err = 5e5, 3e6, 60.0, 0.2
    ends = width * np.arange(1, 13)
    means = 100.0 - amplitude * np.exp(-ends / tau) + rng.normal(0.0, err, ends.size)
    r = ca.relaxation(ends, means, np.full(ends.size, err))
    assert r is not None and r.windows == 8
    assert abs(r.asymptote.value - 100.0) < 3 * r.asymptote.error and r.asymptote.error < 2.0, r
    assert abs(r.tau.value - tau) < 3 * r.tau.error and r.tau.error < 0.3 * tau, r
    tolerance = 3 * math.sqrt(2) * err
    settles = tau * math.log(amplitude * (1 - math.exp(-width / tau)) / tolerance)  # from t = 0
    analytic = settles - ends[-1] + 2 * width
    assert abs(r.steps_to_settle - analytic) < 0.25 * analytic, (r.steps_to_settle, analytic)
    # A falling approach (a lowered tilt slowing down) is found as well.
    falling = ca.relaxation(ends, 2 * 100.0 - means, np.full(ends.size, err))
    assert falling is not None and abs(falling.asymptote.value - 100.0) < 3 * falling.asymptote.error, falling
    # A straight rise has no measured approach, with noise or without: no estimate rather than a guess.
    assert ca.relaxation(ends, 10.0 + 2.0 * ends / width, np.full(ends.size, err)) is None
    line = 10.0 + 2.0 * ends / width + rng.normal(0.0, err, ends.size)
    assert ca.relaxation(ends, line, np.full(ends.size, err)) is None
    assert ca.relaxation(ends, means, np.zeros(ends.size)) is None  # no block errors to judge by
    assert ca.relaxation(ends[:4], means[:4], np.full(4, err)) is None  # too few windows
    # The status line gives it for a developing run, from the detector's windows in study.json.
    s = study_state.RunState(study_state.Unit("r", "3d", 24.0, [], ""), steps=int(ends[-1]) + 100000,
                             phase="developing", max_steps=30000000, average_steps=2000000, window_steps=int(width))
    s.windows = [[m, err, 5 * m, 5 * err] for m in means]
    text = study_state.remaining_text(s)
    assert text.startswith("about ") and "relaxation fit (KE/N -> " in text and "<= " in text, text
    # A fixed-length run (the stopped state's hold) ends at its run.steps, averaged inside them:
    # no relaxation guess and no averaging window past its end.
    s.fixed, s.max_steps = True, s.steps + 1000000
    assert study_state.remaining_text(s) == f"1,000,000 (a fixed run of {s.max_steps:,} steps)", s


def test_flow_state_of_a_run_that_drifted_after_steady():
    # The driver's own detector saw the flow drift again by the end of the run it judged steady
    # (flow_state developing, steady_at_step set): without a time series the drift's sign is not
    # known, so it stays developing (test_steady_label_revoked... has the series).
    def run(summary, status="finished"):
        return ca.Run(Path("/nonexistent"), status, 3, 24.0, {}, summary, None)
    assert run({"flow_state": "developing", "steady_at_step": 500, "averaged_from_step": 500}).flow_state == "developing"
    assert run({"flow_state": "developing", "steady_at_step": 0}).flow_state == "developing"
    assert run({"flow_state": "stopped", "steady_at_step": 500}).flow_state == "stopped"
    assert run({"flow_state": "steady", "steady_at_step": 500}).flow_state == "steady"  # no series: as judged
    assert run({}).flow_state == "developing"


def series_run(directory: Path, trend_per_window: float, scatter: float, seed: int = 5,
               flux_trend: float = 0.0) -> ca.Run:
    """A run the driver judged steady at step 20 000 (windows of 1000 steps, 10 samples each),
    whose KE/N after the verdict changes by `trend_per_window` (relative) per window, with
    window-to-window scatter `scatter` (relative) on top of sample noise of 1 %."""
    rng = np.random.default_rng(seed)
    directory.mkdir(parents=True)
    steady_at, window = 20000, 1000
    steps = np.arange(100, 26001, 100)
    level = np.where(steps > steady_at, 1.0 + trend_per_window * (steps - steady_at) / window, 1.0)
    window_offset = rng.normal(0, scatter, size=int(steps.max() // window) + 2)
    ke = 150.0 * (level + window_offset[(steps - 1) // window]) * (1 + rng.normal(0, 0.01, steps.size))
    rows = ["step,time,kinetic_translational,kinetic_rotational,mass_flux,contacts,max_overlap,steps_per_second"]
    flux = 700.0 * np.where(steps > steady_at, 1.0 + flux_trend * (steps - steady_at) / window, 1.0)
    flux *= 1 + rng.normal(0, 0.01, steps.size)
    rows += [f"{s},{s * 1e-4:g},{k:.8g},1,{f:.8g},30000,0.01,2000" for s, k, f in zip(steps, ke, flux)]
    (directory / "timeseries.csv").write_text("\n".join(rows) + "\n")
    config = {"scene": {"flowing": 1}, "run": {"window_steps": window}}
    return ca.Run(directory, "finished", 3, 24.0, config, {"flow_state": "steady", "steady_at_step": steady_at},
                  None)


def test_steady_label_revoked_when_a_later_window_drifts():
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        drifting = series_run(root / "drift", trend_per_window=0.01, scatter=0.0)
        assert drifting.drift.windows == 6 and drifting.drift.drifting, drifting.drift
        assert close(drifting.drift.slope, 0.01 / 1.03, 0.002), drifting.drift  # relative to the mean level
        assert drifting.flow_state == "drifting_up"
        assert series_run(root / "down", trend_per_window=-0.01, scatter=0.0).flow_state == "drifting_down"
        assert series_run(root / "flat", 0.0, 0.0).flow_state == "steady"
        assert series_run(root / "flux", 0.0, 0.0, flux_trend=0.01).flow_state == "drifting_up"  # the flux drifts
        # The driver's detector revoked the verdict itself by the end of its averaging window: the
        # series gives the sign; a run that ended before it averaged anything decides nothing.
        revoked = series_run(root / "revoked", trend_per_window=-0.002, scatter=0.0)
        revoked.summary.update({"flow_state": "developing", "averaged_from_step": 20000})
        assert revoked.flow_state == "drifting_down"
        del revoked.summary["averaged_from_step"]
        assert revoked.flow_state == "developing"
        running = series_run(root / "running", trend_per_window=-0.002, scatter=0.0)
        running.summary.update({"flow_state": "developing", "averaged_from_step": 20000})
        running.status = "running"
        assert running.flow_state == "developing"
        # Window means scattering far beyond their block errors, without a trend: no drift.
        scattered = series_run(root / "scatter", 0.0, 0.02)
        assert scattered.flow_state == "steady", scattered.drift
        # A trend well inside the scatter is not called a drift either ...
        assert series_run(root / "hidden", 0.002, 0.03).flow_state == "steady"
        # ... nor a slow one (0.1 % per window) inside the sample noise.
        assert series_run(root / "slow", 0.001, 0.0).flow_state == "steady"


def test_synthetic_run_end_to_end():
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        synthetic_run(root / "tilt-24.0")
        synthetic_run(root / "tilt-22.0", theta=22.0)
        runs = ca.find_runs(root)
        assert [r.tilt for r in runs] == [22.0, 24.0] and all(r.dimension == 3 for r in runs)
        a = ca.analyse_run(runs[1])
        t = math.tan(math.radians(24.0))
        assert a.bulk_bounds == (6.0, 23.75), a.bulk_bounds
        assert a.phi == ca.Measured(0.58, 0.001)  # the driver's value, for the driver's bulk
        assert a.anomaly == ca.Measured(2 * t * t + 0.001, 0.002), a.anomaly  # and its block errors
        assert a.yy_ratio == ca.Measured(0.901, 0.003), a.yy_ratio
        assert close(a.gap_bulk_mean.value, 0.0, 1e-7), a.gap_bulk_mean
        assert a.bagnold is not None and close(a.bagnold["a"].value, 0.07, 1e-6), a.bagnold
        other = ca.analyse_run(runs[1], ca.BulkRegion(2.0, 2.0))
        assert other.phi.value == 0.58 and other.phi.error == 0.01  # own bulk: the mean slice error
        assert close(other.anomaly.value, 2 * t * t, 1e-9), other.anomaly  # from the profiles
        assert close(other.yy_ratio.value, 0.9, 1e-9), other.yy_ratio
        out = root / "tables"
        out.mkdir()
        study.write_tables([a], [study.TiltFit(3, study.SERIES_LOOSE, "line", None, "no theta_r")], {3: ([(24.0, "steady")], ca.Bracket(math.nan, 24.0),
                                                               ca.Bracket(24.0, math.nan))}, [], out)
        header, row = (out / "derived.csv").read_text().splitlines()[:2]
        cells = dict(zip(header.split(","), row.split(",")))
        assert close(float(cells["anomaly"]), 2 * t * t + 0.001, 1e-5) and cells["flow_state"] == "steady", cells
        assert "| 3D | 24: steady | (?, 24] | (24, ?] |" in (out / "derived.md").read_text()


def test_linear_against_hertz_pairs_the_laws_at_one_tilt():
    # The same stresses, Bagnold coefficients 0.07 (Hertz) and 0.05 (linear): the shear rates of the
    # two laws differ by 0.07 / 0.05 = 1.4 in every slice, and so do the surface speeds. A Hertz run
    # at another tilt has no partner.
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        synthetic_run(root / "hertz-24")
        synthetic_run(root / "linear-24", a=0.05, contact='shape = "linear"')
        synthetic_run(root / "hertz-22", theta=22.0)
        # Another cell (a linear run started from a smaller layer's state): no partner either.
        synthetic_run(root / "linear-24-small", a=0.05, contact='shape = "linear"', particles=2321)
        analyses = [ca.analyse_run(r) for r in ca.find_runs(root)]
        rows = study.law_rows(analyses)
        assert [(t, h.run.directory.name, lin.run.directory.name) for t, h, lin, _, _ in rows] == [
            (24.0, "hertz-24", "linear-24")], rows
        _, h, lin, shear, speed = rows[0]
        assert close(shear.value, 1.4, 1e-9) and close(speed.value, 1.4, 1e-9), rows
        # Each slice's error is 0.01 (shear rates below 1): each bulk mean's too; independent.
        means = [float(np.mean(a.run.profiles["shear_rate"][a.bulk])) for a in (h, lin)]
        assert close(shear.error, 1.4 * math.hypot(0.01 / means[0], 0.01 / means[1]), 1e-9), shear
        out = root / "tables"
        out.mkdir()
        study.write_tables(analyses, [], {}, [], out, laws=rows)
        assert "| 24 | hertz-24, linear-24 |" in (out / "derived.md").read_text()


# ---------------------------------------------------------------------------------------------
# Triangular order (psi_6) and the data-file reader behind tools/bond_order.py

def test_hexatic_order_triangular_and_square():
    # Triangular lattice, spacing 1, 20 x 10 rows, periodic in x: every disk has 6 neighbours
    # (the top and bottom rows fewer) and |psi_6| = 1 exactly up to rounding.
    xs, zs = [], []
    for row in range(10):
        for k in range(20):
            xs.append(k + 0.5 * (row % 2))
            zs.append(row * math.sqrt(3.0) / 2.0)
    psi, count = ca.hexatic_order(np.array(xs), np.array(zs), 20.0, 1.1)
    inner = (np.array(zs) > 0.1) & (np.array(zs) < 9 * math.sqrt(3.0) / 2.0 - 0.1)
    assert np.all(count[inner] == 6), count[inner]
    assert np.allclose(np.abs(psi), 1.0, atol=1e-12)
    # Square lattice: four bonds at right angles cancel.
    x, z = np.meshgrid(np.arange(20.0), np.arange(10.0))
    psi, count = ca.hexatic_order(x.ravel(), z.ravel(), 20.0, 1.1)
    inner = (z.ravel() > 0) & (z.ravel() < 9)
    assert np.all(count[inner] == 4)
    assert np.allclose(psi[inner], 0.0, atol=1e-12), np.abs(psi[inner]).max()


def test_hexatic_order_equals_brute_force_across_the_wrap():
    # Random disks in a periodic strip: the k-d tree's neighbours and psi_6 against every pair
    # tested directly, minimum image in x.
    rng = np.random.default_rng(7)
    n, length = 600, 17.0
    x, z = rng.uniform(-2.0, length + 2.0, n), rng.uniform(0.0, 12.0, n)  # some outside [0, L)
    x[0] = -1e-17  # wraps to exactly L in floating point
    cutoff = 1.15
    psi, count = ca.hexatic_order(x, z, length, cutoff)
    ref, ref_count = np.zeros(n, complex), np.zeros(n, int)
    across = 0  # neighbours whose separation goes through the wrap
    for i in range(n):
        for j in range(n):
            dx = x[j] - x[i]
            wrapped = dx - length * round(dx / length)
            dz = z[j] - z[i]
            if i != j and wrapped * wrapped + dz * dz < cutoff * cutoff:
                ref[i] += np.exp(6j * math.atan2(dz, wrapped))
                ref_count[i] += 1
                across += abs(dx) > length / 2
    ref /= np.maximum(ref_count, 1)
    assert np.array_equal(count, ref_count)
    assert ref_count.sum() > n and across > 10, across
    assert np.allclose(psi, ref, atol=1e-12)


def test_bulk_order_of_a_crystal_on_a_base():
    # A triangular crystal of unit disks 30 rows deep on a row of frozen 2 d disks: the bulk band
    # (4 d above the base, 6 d below the surface) is all crystal: order 1, area fraction
    # pi / (2 sqrt 3) = 0.9069 to within the band's edges.
    xs, zs = [], []
    for row in range(30):
        for k in range(24):
            xs.append(k + 0.5 * (row % 2))
            zs.append(2.0 + row * math.sqrt(3.0) / 2.0)
    base = np.arange(0.0, 24.0, 2.0)
    x = np.concatenate([base, xs])
    z = np.concatenate([np.zeros(len(base)), zs])
    diameter = np.concatenate([np.full(len(base), 2.0), np.ones(len(xs))])
    frozen = np.arange(len(x)) < len(base)
    order = ca.bulk_order(x, z, diameter, frozen, 24.0)
    assert order is not None and order.disks > 200
    assert abs(order.global_ - 1.0) < 1e-12 and abs(order.local - 1.0) < 1e-12 and order.six == 1.0
    assert abs(order.area_fraction - math.pi / (2.0 * math.sqrt(3.0))) < 0.03, order.area_fraction
    # Shuffled into a gas: no order.
    rng = np.random.default_rng(3)
    gas = ca.bulk_order(np.concatenate([base, rng.uniform(0, 24, len(xs))]),
                        np.concatenate([np.zeros(len(base)), rng.uniform(2, 28, len(xs))]), diameter, frozen, 24.0)
    assert gas is not None and gas.global_ < 0.2 and gas.six < 0.3, gas


def crystal_under_gas_columns(rows=24, width=24, gas=200, seed=5):
    """Unit disks: a triangular crystal `rows` deep (spacing 1, touching) on a row of frozen 2 d
    disks whose tops are at z = 1, and above it `gas` disks at random heights in a band 20 d
    thick; v_x = z. Returns the columns and the crystal's top."""
    rng = np.random.default_rng(seed)
    h = math.sqrt(3.0) / 2.0
    xs = [k + 0.5 * (row % 2) for row in range(rows) for k in range(width)]
    zs = [1.5 + row * h for row in range(rows) for k in range(width)]
    top = 1.5 + (rows - 1) * h + 0.5
    xs += list(rng.uniform(0.0, width, gas))
    zs += list(rng.uniform(top + 1.0, top + 21.0, gas))
    base = np.arange(0.0, width, 2.0)
    x, z = np.concatenate([base, xs]), np.concatenate([np.zeros(len(base)), zs])
    n = len(x)
    cols = {name: np.zeros(n) for name in ca._F64_COLUMNS}
    cols["pos_x"], cols["pos_z"], cols["vel_x"] = x, z, z.copy()
    cols["radius"] = np.concatenate([np.full(len(base), 1.0), np.full(n - len(base), 0.5)])
    cols["mass"] = np.ones(n)
    cols["id"] = np.arange(n, dtype="<i4")
    cols["image_x"] = cols["image_y"] = np.zeros(n, dtype="<i4")
    cols["frozen"] = (np.arange(n) < len(base)).astype("<u1")
    return cols, top


def test_height_profile_finds_the_front_between_crystal_and_gas():
    # The slices of the crystal hold the triangular lattice's area fraction pi / (2 sqrt 3) and
    # |psi_6| = 1; those of the gas above it much less of both; each slice's mean v_x is the mean
    # height of its disks (v_x = z), which the slice centre gives to within the rows' spacing.
    cols, top = crystal_under_gas_columns()
    driver = "phase 0 steady_at 0 averaging_from 0 flux 0\nnone\nnone\n"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.bin"
        path.write_bytes(checkpoint_bytes(2, 500000, cols, driver, 24.0, 1.0))
        p = ca.height_profile(ca.read_checkpoint(path))
    base_top = 1.0
    z = p["z"]  # slice centres above the base top
    assert close(z[0], 1.0, 1e-12) and np.allclose(np.diff(z), 2.0), z  # 2 d slices from the base top
    low, high = base_top + z - 1.0, base_top + z + 1.0  # each slice's edges, absolute
    crystal = (low > base_top + 1.5) & (high < top - 1.0)  # whole slices inside the lattice, off its edges
    gas = (low > top + 1.0) & (high < top + 20.0)
    assert crystal.sum() >= 6 and gas.sum() >= 6, (crystal.sum(), gas.sum())
    lattice = math.pi / (2.0 * math.sqrt(3.0))
    assert np.all(np.abs(p["phi"][crystal] - lattice) < 0.04), p["phi"][crystal]
    assert np.all(p["psi6"][crystal] > 0.99) and np.all(p["psi6"][gas] < 0.7), (p["psi6"][crystal], p["psi6"][gas])
    assert np.all(p["phi"][gas] < 0.5), p["phi"][gas]  # 200 disks over 480 d^2: 0.33 on average
    centre = base_top + z[crystal]
    assert np.all(np.abs(p["vx"][crystal] - centre) < 0.5), p["vx"][crystal] - centre
    # The slices' areas add up to every mobile disk's area (all lie above the base top).
    mobile = cols["frozen"] == 0
    total = float(np.sum(np.pi * cols["radius"][mobile] ** 2))
    assert close(float(np.nansum(p["phi"]) * 2.0 * 24.0), total, 1e-3), (np.nansum(p["phi"]) * 48.0, total)


def test_record_keeps_a_height_profile_every_half_million_steps():
    cols, _ = crystal_under_gas_columns(rows=10, gas=50)
    driver = "phase 0 steady_at 0 averaging_from 0 flux 0\nnone\nnone\n"
    with tempfile.TemporaryDirectory() as d:
        run = Path(d)
        for step in (0, 50000, 450000, 500000, 550000, 1100000):
            (run / "checkpoint.bin").write_bytes(checkpoint_bytes(2, step, cols, driver, 24.0, 1.0))
            study_state.record(run)
        t = ca.read_timeseries(run / study_state.HEIGHT_PROFILES)
        assert sorted(set(t["step"].astype(int))) == [0, 500000, 1100000], sorted(set(t["step"]))
        assert study_state.last_step_of(run / study_state.HEIGHT_PROFILES) == 1100000
        g = ca.read_height_profiles(run / study_state.HEIGHT_PROFILES)
        assert list(g["step"]) == [0, 500000, 1100000] and g["psi6"].shape == (3, len(g["z"])), g
        assert np.all(g["psi6"][:, 1:4] > 0.99) and np.array_equal(g["phi"][0], g["phi"][2]), g  # the same state


def test_series_rows_survive_a_cut_line_and_an_empty_file():
    # The record's csv files (base_layer.csv, height_profiles.csv) outlive crashes: a last line cut
    # short is neither taken for the last step nor glued to the next row; an empty file gets its
    # header; a long file is read from its end.
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.csv"
        assert study_state.last_step_of(path) is None
        path.write_text("")
        study_state.append_rows(path, "step,a", "10,1\n")
        assert path.read_text() == "step,a\n10,1\n" and study_state.last_step_of(path) == 10
        path.write_text("step,a\n")
        assert study_state.last_step_of(path) is None  # the header alone
        path.write_text("step,a\n10,1\n20,2\n9")  # a row cut short by a crash
        assert study_state.last_step_of(path) == 20
        study_state.append_rows(path, "step,a", "30,3\n")
        assert path.read_text().splitlines() == ["step,a", "10,1", "20,2", "9", "30,3"]
        assert list(ca.read_timeseries(path)["step"]) == [10, 20, 30]  # the cut row, one field, dropped
        path.write_text("step,a\n" + "".join(f"{k},{k}\n" for k in range(2000)) + "\n")  # > 4096 B, a blank line
        assert path.stat().st_size > 4096 and study_state.last_step_of(path) == 1999


def test_record_adds_the_bulk_order_to_a_2d_series():
    # The committed 2D state lowered to 18 degrees: a dense flow, not a crystal.
    import lzma
    saved = Path(__file__).resolve().parents[2] / "study" / "runs" / "2d-lower-03-t18.0"
    with tempfile.TemporaryDirectory() as d:
        run = Path(d) / "new"
        run.mkdir()
        (run / "checkpoint.bin").write_bytes(lzma.decompress((saved / "checkpoint.bin.xz").read_bytes()))
        study_state.record(run)
        b = ca.read_base_layer(run / "base_layer.csv")
        c = ca.read_checkpoint(run / "checkpoint.bin")
        order = ca.bulk_order(c.columns["pos_x"], c.columns["pos_z"], 2.0 * c.columns["radius"],
                              c.columns["frozen"].astype(bool), c.length_x)
        assert list(b) == study_state.BASE_LAYER_HEADER.split(",") + ["psi6_global", "psi6_local"], list(b)
        assert abs(b["psi6_global"][0] - order.global_) < 1e-3 and abs(b["psi6_local"][0] - order.local) < 1e-3
        assert order.global_ < 0.6 < order.local, order  # ordered locally, not one crystal
        assert "bulk |<psi_6>|" in study_state.base_layer_text(run)
        # A series begun before the order columns existed gets them, nan where they were not measured.
        old = Path(d) / "old"
        old.mkdir()
        (old / "checkpoint.bin").write_bytes((run / "checkpoint.bin").read_bytes())
        (old / "base_layer.csv").write_text(study_state.BASE_LAYER_HEADER + "\n1,1,0.7,0.8,200\n")
        study_state.record(old)
        b = ca.read_base_layer(old / "base_layer.csv")
        assert list(b["step"]) == [1, c.step] and list(b["phi_bulk"])[0] == 0.8, b
        assert math.isnan(b["psi6_global"][0]) and abs(b["psi6_global"][1] - order.global_) < 1e-3
        assert not list(old.glob("*.tmp.*"))
        # derived.md's psi_6 of a run's last state: from its saved (xz) checkpoint.
        assert abs(study.final_order(saved) - order.global_) < 1e-12
        # A row that an earlier record appended under the longer header reads with nan.
        with (old / "base_layer.csv").open("a") as f:
            f.write(f"{c.step + 1},1,0.7,0.8,200\n")
        b = ca.read_base_layer(old / "base_layer.csv")
        assert len(b["step"]) == 3 and math.isnan(b["psi6_local"][2]) and b["phi_bulk"][2] == 0.8
        # A finished run's series, recorded before the order columns, gains them, its last row
        # (the checkpoint's step) measured.
        done = Path(d) / "done"
        done.mkdir()
        (done / "checkpoint.bin").write_bytes((run / "checkpoint.bin").read_bytes())
        (done / "base_layer.csv").write_text(study_state.BASE_LAYER_HEADER + f"\n1,1,0.7,0.8,200\n{c.step},1,0.7,0.8,200\n")
        study_state.record(done)
        b = ca.read_base_layer(done / "base_layer.csv")
        assert list(b["step"]) == [1, c.step] and math.isnan(b["psi6_global"][0]), b
        assert abs(b["psi6_global"][1] - order.global_) < 1e-3
        # 3D: the five columns alone.
        three = Path(d) / "three"
        three.mkdir()
        source = saved.parent / "3d-22" / "checkpoint.bin.xz"
        (three / "checkpoint.bin").write_bytes(lzma.decompress(source.read_bytes()))
        study_state.record(three)
        assert (three / "base_layer.csv").read_text().splitlines()[0] == study_state.BASE_LAYER_HEADER


def test_crystallised_states_and_their_order_profile():
    # The committed 2D states: lowered to 17 the layer is one crystal over a disordered basal
    # layer; at 18 it flows dense but unordered across the bulk.
    import types
    runs = Path(__file__).resolve().parents[2] / "study" / "runs"
    crystal, flow = runs / "2d-lower-04-t17.0", runs / "2d-lower-03-t18.0"
    fake = [types.SimpleNamespace(run=types.SimpleNamespace(dimension=2, directory=d)) for d in (crystal, flow)]
    assert study.crystallised(fake) == {id(fake[0])}
    height, order, speed = study.order_profile(crystal)
    bulk = (height > 10) & (height < 80)  # below the free surface's loose top layers
    assert np.all(order[bulk] > 0.95) and np.all(order[height < 3] < 0.8), (height, order)
    # A plug: the crystal moves as one above its basal layer, which carries the shear.
    assert np.ptp(speed[bulk]) < 0.1 * speed[bulk].mean() and speed[0] < 0.2 * speed[bulk].mean()
    height, order, _ = study.order_profile(flow)
    assert np.all(order[(height > 10) & (height < 80)] < 0.9)
    assert study.order_profile(runs / "3d-22") is None  # spheres: no psi_6


def test_bond_order_reads_checkpoints_and_goes_on_past_a_bad_state():
    import contextlib
    import io
    import bond_order
    runs = Path(__file__).resolve().parents[2] / "study" / "runs"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = bond_order.main([str(runs / "3d-22" / "checkpoint.bin.xz"), "/nonexistent.scene",
                              str(runs / "2d-lower-04-t17.0" / "checkpoint.bin.xz")])
    assert rc == 1
    assert "3D" in err.getvalue() and "nonexistent" in err.getvalue(), err.getvalue()
    row = [line for line in out.getvalue().splitlines() if line.startswith("| 2d-lower-04-t17.0")]
    assert len(row) == 1 and float(row[0].split("|")[5]) > 0.95, out.getvalue()


def test_lammps_disks_reader():
    with tempfile.TemporaryDirectory() as d:
        good = Path(d) / "data.scene"
        good.write_text("title\n\n2 atoms\n2 atom types\n\n0 40 xlo xhi\n-3 20 ylo yhi\n-0.5 0.5 zlo zhi\n\n"
                        "Atoms # sphere\n\n1 2 2 0.2 1 0 0 0 0 0\n2 1 1 1.9 3.5 2.5 0 0 0 0\n\nVelocities\n\n1 0 0 0\n")
        disks = ca.read_lammps_disks(good)
        assert disks.length_x == 40.0 and list(disks.kind) == [2, 1]
        assert disks.x[1] == 3.5 and disks.height[1] == 2.5 and disks.diameter[0] == 2.0
        bad = Path(d) / "bad.scene"
        bad.write_text("0 40 xlo xhi\nAtoms # sphere\n\n1 2 2 0.2 1\n")
        refused(lambda: ca.read_lammps_disks(bad), "a short atom line was accepted", "bad.scene:4")
        spheres = Path(d) / "spheres.scene"
        spheres.write_text("0 40 xlo xhi\nAtoms # sphere\n\n1 1 1 1.9 3.5 2.5 0.7 0 0 0\n")
        refused(lambda: ca.read_lammps_disks(spheres), "a 3D state was read as disks", "spheres.scene:4")
        binary = Path(d) / "checkpoint.bin"
        binary.write_bytes(b"DEM-CKPT\xfd\xff\x00")
        refused(lambda: ca.read_lammps_disks(binary), "a binary file was read as a data file", "checkpoint.bin")


def main() -> int:
    tests = [(name, f) for name, f in globals().items() if name.startswith("test_") and callable(f)]
    failed = []
    for name, f in tests:
        try:
            f()
        except Exception:
            failed.append(name)
            print(f"FAIL {name}")
            traceback.print_exc()
    print(f"{len(tests) - len(failed)}/{len(tests)} passed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
