#!/usr/bin/python3
"""Independent reference values for the paper's Hertz contact (Ertas et al., Eqs. 1-6, Table I).

Shares no code with the kernel: the paper's equations are integrated here by scipy's DOP853 in
variables of their own, to a relative tolerance of 1e-12, with the contact's start and end and
every stick-slip switch located by event detection. Units are the paper's: d = m = g = 1, so a
sphere has R = 1/2 and I = m d^2 / 10.

The reading of Eq. 5 used here, word for word from the paper:
    F_n = k_n f(delta/d) (delta r^12 - tau_n v_n),   f(x) = sqrt(x) for Hertz,
so the dashpot is k_n f tau_n v_n: no mass in it (with m = 1 that is a statement about units:
tau_n is a time), and the Hertz factor is sqrt(delta / d) with d the diameter, not
sqrt(delta R_eff). `--readings` prints e_n under two other readings (a dashpot scaled by the
reduced mass, as LAMMPS's gamma_n is; the Hertz factor sqrt(delta R_eff)), to show by how much
a misreading would move the pinned numbers.

Two problems:
  head-on  two free spheres on the x axis, each with its own position and velocity (no reduced
           mass): normal restitution e_n = -(v12 after)/(v12 before) and the contact time t_c,
           at several impact speeds.
  oblique  a sphere hitting a frozen one, in the contact's own frame: polar coordinates (r, phi)
           of r12 about the frozen centre, the sphere's spin omega_y, and the scalar elastic
           displacement u along t = d r^12 / d phi. For planar motion Eq. 4 keeps u along t
           exactly, and its second term is the turning of t itself, so du/dt = v_t . t. With
           tau_s = 0 (Table I) the Coulomb cap |k_s f u| <= mu |F_n| is |u| <= U(t) with
           U = mu (k_n / k_s) |delta - tau_n dr/dt| (f cancels); sliding holds |u| = U for as long
           as the stuck rate would push |u| above U. Outputs the velocity and spin after the
           contact, e_n, and the tangential restitution of the contact point's slip.

Run `python3 tools/references/hertz_contact.py` to print every number the tests pin
(tests/unit/test_hertz_law.cpp).
"""
import argparse
import math
import sys

import numpy as np
from scipy.integrate import solve_ivp

# Table I, 3D Hertzian.
K_N = 2e5
K_S = 2.0 / 7.0 * K_N
TAU_N = 1.25e-4
MU = 0.5
DIAMETER = 1.0
MASS = 1.0
INERTIA = 0.1  # 2/5 m R^2 with R = d/2

RTOL = 1e-12
ATOL = 1e-15


def hertz_factor(delta):
    return math.sqrt(max(delta, 0.0) / DIAMETER)


def head_on(speed, mass_in_damping=1.0, factor=hertz_factor):
    """Two free unit spheres, sphere 1 at x1 < x2, approaching at `speed`; contact from delta = 0.

    State: x1, x2, v1, v2. r12 = x1 - x2 < 0, so r^12 = -1; v_n = v1 - v2 along x (Eq. 2).
    Force on 1 (Eq. 5): k_n f (delta r^12 - tau_n v_n), on 2 its negative.
    """
    def force_on_1(x1, x2, v1, v2):
        delta = DIAMETER - abs(x1 - x2)
        if delta <= 0.0:
            return 0.0
        r_hat = -1.0
        return K_N * factor(delta) * (delta * r_hat - mass_in_damping * TAU_N * (v1 - v2))

    def rhs(_, y):
        f = force_on_1(*y)
        return [y[2], y[3], f / MASS, -f / MASS]

    def separated(_, y):
        return abs(y[0] - y[1]) - DIAMETER
    separated.terminal = True
    separated.direction = 1.0

    y0 = [0.0, DIAMETER, 0.5 * speed, -0.5 * speed]
    t_max = 50.0 * (MASS / K_N) ** 0.4 * speed ** -0.2 + 1.0
    sol = solve_ivp(rhs, (0.0, t_max), y0, method="DOP853", rtol=RTOL, atol=ATOL, events=separated,
                    first_step=1e-9)
    if sol.status != 1:
        sys.exit(f"head-on at v = {speed}: the contact did not end within t = {t_max}")
    t_c = sol.t_events[0][0]
    x1, x2, v1, v2 = sol.y_events[0][0]
    return -(v1 - v2) / speed, t_c


def linear_head_on_check():
    """Self-check of the integration: the linear law (f = 1) has e_n and t_c in closed form."""
    m_eff = 0.5
    gamma = 0.5 * K_N * TAU_N / m_eff
    omega = math.sqrt(K_N / m_eff - gamma * gamma)
    e_exact, t_exact = math.exp(-gamma * math.pi / omega), math.pi / omega
    e, t = head_on(1.0, factor=lambda delta: 1.0)
    if abs(e - e_exact) > 1e-10 or abs(t - t_exact) > 1e-10 * t_exact:
        sys.exit(f"self-check failed: linear e_n {e} vs {e_exact}, t_c {t} vs {t_exact}")
    return e, e_exact


def oblique(v_n, v_t):
    """A spinless sphere meets a frozen one with normal speed v_n and tangential speed v_t.

    Frozen centre at the origin; r12 = r (sin phi, 0, cos phi), t = (cos phi, 0, -sin phi), so the
    sphere's velocity is r' r^ + r phi' t and (omega_y y) x r12 / 2 = omega_y r t / 2 (Eq. 3 with
    the frozen sphere's spin zero): the slip is s = r phi' - omega_y r / 2.
    Equations of motion (m = 1): r'' - r phi'^2 = F_n; r phi'' + 2 r' phi' = F_t; the torque is
    (-r12 / 2) x F_t t = -(r / 2) F_t y (r^ x t = y), so I omega_y' = -(r / 2) F_t.
    Returns the outcome and the time spent sliding.
    """
    def normal_force(r, r_dot):
        delta = DIAMETER - r
        return K_N * hertz_factor(delta) * (delta - TAU_N * r_dot)  # along r^ (Eq. 5, v_n = r' r^)

    def cap(r, r_dot):  # U: the largest |u| the Coulomb criterion allows (f cancels)
        return MU * K_N / K_S * abs((DIAMETER - r) - TAU_N * r_dot)

    def cap_rate(r, r_dot, phi_dot):
        delta = DIAMETER - r
        r_ddot = r * phi_dot ** 2 + normal_force(r, r_dot) / MASS  # independent of F_t
        g = delta - TAU_N * r_dot
        return MU * K_N / K_S * math.copysign(1.0, g) * (-r_dot - TAU_N * r_ddot)

    def derivatives(y, u, sliding):
        r, phi, r_dot, phi_dot, omega = y[:5]
        f_n = normal_force(r, r_dot)
        f_t = -K_S * hertz_factor(DIAMETER - r) * u  # Eq. 6, tau_s = 0
        slip = r * phi_dot - 0.5 * omega * r
        r_ddot = r * phi_dot ** 2 + f_n / MASS
        phi_ddot = (f_t / MASS - 2.0 * r_dot * phi_dot) / r
        omega_dot = -0.5 * r * f_t / INERTIA
        return r_dot, phi_dot, r_ddot, phi_ddot, omega_dot, slip

    # Stuck: u is a state variable (du/dt = slip). Sliding: u = sign U(t), not integrated.
    state = np.array([DIAMETER, 0.0, -v_n, v_t / DIAMETER, 0.0, 0.0])  # r, phi, r', phi', omega, u
    t = 0.0
    sliding, sign = False, 0.0
    slide_time, switches = 0.0, 0
    t_max = 1.0
    while True:
        if sliding:
            def rhs(_, y, s=sign):
                u = s * cap(y[0], y[2])
                return list(derivatives(y, u, True)[:5]) + [0.0]

            def restick(_, y, s=sign):  # the stuck rate no longer drives |u| above U
                slip = y[0] * y[3] - 0.5 * y[4] * y[0]
                return s * slip - cap_rate(y[0], y[2], y[3])
            restick.terminal = True
            restick.direction = -1.0
            events = [restick]
        else:
            def rhs(_, y):
                return list(derivatives(y, y[5], False))

            def to_cap(_, y):
                return abs(y[5]) - cap(y[0], y[2])
            to_cap.terminal = True
            to_cap.direction = 1.0
            events = [to_cap]

        def separated(_, y):
            return y[0] - DIAMETER
        separated.terminal = True
        separated.direction = 1.0
        sol = solve_ivp(rhs, (t, t_max), state, method="DOP853", rtol=RTOL, atol=ATOL,
                        events=events + [separated], first_step=1e-10)
        if sol.status != 1:
            sys.exit(f"oblique v_n = {v_n}, v_t = {v_t}: no event before t = {t_max}")
        if len(sol.t_events[-1]):  # the contact ended
            t_end = sol.t_events[-1][0]
            if sliding:
                slide_time += t_end - t
            state = sol.y_events[-1][0]
            t = t_end
            break
        t_switch = sol.t_events[0][0]
        state = sol.y_events[0][0].copy()
        if sliding:
            slide_time += t_switch - t
            state[5] = sign * cap(state[0], state[2])
            sliding = False
        else:
            sign = math.copysign(1.0, state[5])
            sliding = True
        switches += 1
        t = t_switch
    r, phi, r_dot, phi_dot, omega = state[:5]
    r_hat = np.array([math.sin(phi), math.cos(phi)])
    t_hat = np.array([math.cos(phi), -math.sin(phi)])
    v = r_dot * r_hat + r * phi_dot * t_hat  # (v_x, v_z)
    slip_after = r * phi_dot - 0.5 * omega * r
    return {
        "v_x": v[0], "v_z": v[1], "omega_y": omega,
        "e_n": r_dot / v_n, "tangential": -slip_after / v_t,  # the slip before is v_t along t
        "exit_angle": phi, "contact_time": t, "sliding_time": slide_time, "switches": switches,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readings", action="store_true", help="also print e_n under two misreadings of Eq. 5")
    args = parser.parse_args()
    e, e_exact = linear_head_on_check()
    print(f"# self-check, linear law at v = 1: e_n {e:.15f} (closed form {e_exact:.15f})")
    print("# head-on, Table I Hertz (k_n 2e5, tau_n 1.25e-4), two free unit spheres")
    print("# speed  e_n  t_c")
    for speed in (0.01, 0.1, 1.0, 3.0, 10.0):
        e, t_c = head_on(speed)
        print(f"{speed:g} {e:.12f} {t_c:.12e}")
    if args.readings:
        print("# e_n under other readings: damping times m_eff = 1/2; Hertz factor sqrt(delta R_eff), R_eff = 1/4")
        for speed in (0.01, 1.0, 10.0):
            e_mass, _ = head_on(speed, mass_in_damping=0.5)
            e_reff, _ = head_on(speed, factor=lambda delta: math.sqrt(max(delta, 0.0) * 0.25))
            print(f"{speed:g} {e_mass:.12f} {e_reff:.12f}")
    print("# oblique on a frozen sphere, Table I Hertz, tau_s = 0; normal along z at first contact")
    print("# v_n  v_t  v_x  v_z  omega_y  e_n  tangential  exit_angle  t_c  sliding_time  switches")
    for v_n, v_t in ((1.0, 0.5), (1.0, 1.5), (1.0, 5.0)):
        o = oblique(v_n, v_t)
        print(f"{v_n:g} {v_t:g} {o['v_x']:.12f} {o['v_z']:.12f} {o['omega_y']:.12f} {o['e_n']:.12f} "
              f"{o['tangential']:.12f} {o['exit_angle']:.6e} {o['contact_time']:.9e} {o['sliding_time']:.6e} "
              f"{o['switches']}")


if __name__ == "__main__":
    main()
