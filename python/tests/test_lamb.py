"""Tests for mdca_tools.lamb / mdca_tools.rayleigh (run: python -m pytest python/tests)."""

import math

import numpy as np
from scipy.integrate import quad

from mdca_tools import (
    boussinesq_axis_w,
    boussinesq_w,
    lamb_constants,
    lamb_sine_dome_surface_velocity,
    lamb_sine_dome_surface_w,
    lamb_step_surface_w,
    rayleigh_speed,
    rayleigh_xi,
)
from mdca_tools.lamb import _W_array, _W_scalar

VP, VS, RHO = 5950.0, 3190.0, 7800.0  # steel
G = RHO * VS**2


def speeds_for_nu(nu, vs=VS):
    """vp for a given Poisson ratio at fixed vs."""
    return vs * math.sqrt(2.0 * (1.0 - nu) / (1.0 - 2.0 * nu)), vs


# ---------------------------------------------------------------- Rayleigh ---

def test_rayleigh_steel():
    xi = rayleigh_xi(VP, VS)
    assert abs((VS / VP) ** 2 - 0.287440) < 5e-7
    assert abs(xi - 0.859603) < 1e-6
    k = (VS / VP) ** 2
    assert abs((2 - xi) ** 2 - 4 * math.sqrt(1 - k * xi) * math.sqrt(1 - xi)) < 1e-13
    c_r = rayleigh_speed(VP, VS)
    assert abs(c_r - 2957.6) < 0.05
    assert abs(c_r / VS - 0.92715) < 5e-6


def test_rayleigh_poisson_solid():
    vp, vs = speeds_for_nu(0.25)  # exact: xi = 2 - 2/sqrt(3)
    assert abs(rayleigh_xi(vp, vs) - (2 - 2 / math.sqrt(3))) < 1e-14


# ------------------------------------------------------- step-load solution ---

def test_steel_roots_and_coefficients():
    c = lamb_constants(VP, VS, RHO)
    assert abs(c.nu - 0.2983) < 5e-5
    assert abs(math.sqrt(c.a2) - 0.53613) < 5e-6
    # Values below were recomputed in 30-digit arithmetic (mpmath). The spec's
    # x1 = 0.269185 + 0.054195i, x3 = 1.163330, A1 = 0.118236 + 0.072033i,
    # A3 = 0.513185, tau_R = 1.078578, f = 0.111679 are off in the last 1-2
    # printed digits (x3 = 1/xi = 1/0.859603 = 1.1633279 by the spec's own xi).
    assert abs(c.x1 - (0.2691838 + 0.0541988j)) < 1e-7
    assert c.x2 == c.x1.conjugate()
    assert abs(c.x3 - 1.1633279) < 1e-7
    assert abs(c.tau_R - 1.0785768) < 1e-7
    assert abs(c.A1 - (0.1182368 + 0.0720239j)) < 1e-7
    assert abs(c.A3 - 0.5131838) < 1e-7
    assert abs(c.f_unit - 0.1116783) < 1e-7
    # all three are roots of the Lamb cubic
    for x in (c.x1, c.x2, c.x3):
        p = 16 * (1 - c.a2) * x**3 - 8 * (3 - 2 * c.a2) * x**2 + 8 * x - 1
        assert abs(p) < 1e-13


def test_step_table_steel():
    r = 0.7  # arbitrary; table is w G r / P versus tau = vs t / r
    tau = np.array([0.54, 0.56, 0.60, 0.70, 0.80, 0.90, 0.99, 1.01, 1.04, 1.07, 1.078, 1.08])
    # spec table; the two entries nearest the Rayleigh pole are corrected:
    # spec -0.31049 / -1.512 follow from its rounded x3 = 1.163330; with the
    # exact x3 = 1.1633279 they are -0.310508 / -1.51334.
    ref = np.array([-0.00172, -0.00733, -0.00870, -0.00455, -0.00433, -0.00971,
                    -0.02637, -0.03976, -0.08879, -0.310508, -1.51334, 0.11168])
    tol = np.array([1e-5] * 9 + [1e-6, 1e-5, 1e-5])  # one unit of the last printed digit
    w = lamb_step_surface_w(tau * r / VS, r, VP, VS, RHO, P=2.5) * G * r / 2.5
    assert np.all(np.abs(w - ref) <= tol), w - ref
    # and the spec's numbers are recovered with its rounded x3, A3:
    f = 0.1116783
    for t_, ref_spec in ((1.07, -0.31049), (1.078, -1.512)):
        assert abs(f * (1 - 0.513185 / math.sqrt(1.163330 - t_**2)) - ref_spec) < 1e-3 * abs(ref_spec)


def test_pekeris_quarter():
    vp, vs = speeds_for_nu(0.25)
    c = lamb_constants(vp, vs, RHO)
    s3 = math.sqrt(3.0)
    assert abs(c.x1 - 0.25) < 1e-14 and abs(c.x2 - (3 - s3) / 4) < 1e-14
    assert abs(c.x3 - (3 + s3) / 4) < 1e-14
    gR2 = (3 + s3) / 4
    gR = math.sqrt(gR2)
    tau = np.concatenate([np.linspace(1 / s3 + 1e-9, 1 - 1e-9, 400),
                          np.linspace(1 + 1e-9, gR - 1e-9, 400),
                          [math.sqrt(gR2) + 1e-9, 1.5, 3.0]])
    pek = np.empty_like(tau)
    for i, t in enumerate(tau):  # Pekeris (1955) closed form, units P/(G r)
        if t < 1:
            pek[i] = (6 - math.sqrt(3 * s3 + 5) / math.sqrt((gR - t) * (gR + t))
                      + math.sqrt(3 * s3 - 5) / math.sqrt(t * t - (3 - s3) / 4)
                      - s3 / math.sqrt(t * t - 0.25)) / (32 * math.pi)
        elif t * t < gR2:
            pek[i] = (6 - math.sqrt(3 * s3 + 5) / math.sqrt((gR - t) * (gR + t))) / (16 * math.pi)
        else:
            pek[i] = 3 / (8 * math.pi)
    W = _W_array(tau, c)
    # round-off tolerance, amplified near the Rayleigh pole by 1/(gR^2 - tau^2)
    tol = 1e-14 * (1 + np.abs(pek)) * (1 + 1 / np.abs(gR2 - tau**2))
    assert np.all(np.abs(W - pek) <= tol), np.max(np.abs(W - pek) / tol)


def test_continuity_at_p_and_s_arrivals():
    # checks the branch choices: w -> 0 at tau = a+ and w continuous at tau = 1,
    # for real (nu < 0.2631) and complex-conjugate root pairs
    for nu in (0.05, 0.15, 0.25, 0.26, 0.27, 0.2983, 0.35, 0.45):
        c = lamb_constants(*speeds_for_nu(nu), RHO)
        a = math.sqrt(c.a2)
        assert abs(_W_scalar(a * (1 + 1e-12), c)) < 1e-8
        assert abs(_W_scalar(1 - 1e-12, c) - _W_scalar(1 + 1e-12, c)) < 1e-8
        tau = np.linspace(-0.5, 2.0, 1001)
        assert np.allclose(_W_array(tau, c), [_W_scalar(t, c) for t in tau], rtol=1e-13, atol=0)


def test_step_late_time_and_boussinesq():
    c = lamb_constants(VP, VS, RHO)
    r = 2.0
    w = lamb_step_surface_w(np.array([-1.0, 0.5 * r / VP, 1.2 * r / c.c_R]), r, VP, VS, RHO, P=3.0)
    assert w[0] == 0 and w[1] == 0
    assert abs(w[2] - boussinesq_w(r, 0.0, c.nu, G, 3.0)) < 1e-15 * abs(w[2]) * 10
    assert abs(boussinesq_axis_w(0.3, 0.25, G, 2.0) - 2.0 * 2.5 / (4 * math.pi * G * 0.3)) < 1e-25
    assert abs(boussinesq_w(0.0, 0.3, 0.25, G, 2.0) - boussinesq_axis_w(0.3, 0.25, G, 2.0)) < 1e-25


# ------------------------------------------------------ sine-dome response ---

R0 = 1.0
TP, TS = R0 / VP, R0 / VS
TR = R0 / rayleigh_speed(VP, VS)


def dome(t, T, F0=1.0, r=R0):
    return lamb_sine_dome_surface_w(t, r, VP, VS, RHO, F0, T)


def test_dome_causal_and_returns_to_zero():
    T = 0.5 * TS
    t = np.array([-1e-4, 0.0, 0.5 * TP, 0.999999 * TP])
    assert np.all(dome(t, T) == 0.0)
    peak = np.max(np.abs(dome(np.linspace(TP, TR + T, 400), T)))
    late = dome(np.array([TR + T + 1e-9, 1.01 * (TR + T), 3 * (TR + T)]), T)
    assert np.all(np.abs(late) < 1e-12 * peak)
    assert np.all(np.abs(dome(np.linspace(TP, 1.01 * TP, 5), T)) < 1e-3 * peak)


def test_dome_static_limit():
    c = lamb_constants(VP, VS, RHO)
    T = 300 * TS  # quasi-static: u(T/2) -> F0 f; the error is O((pi t_R / T)^2)
    u = dome(np.array([0.5 * T]), T, F0=4.0)[0]
    u_static = 4.0 * c.f_unit / (G * R0)
    assert abs(u / u_static - 1) < 2e-4


def test_dome_scaling_and_linearity():
    T = 0.7 * TS
    t = np.linspace(0, 2 * TS + T, 37)
    u1 = dome(t, T, F0=1.0, r=R0)
    u2 = dome(3 * t, 3 * T, F0=2.0, r=3 * R0)  # u ~ F0 / r at fixed t/r, T/r
    assert np.allclose(u2, u1 * 2.0 / 3.0, rtol=1e-8, atol=1e-10 * np.max(np.abs(u1)))


def _brute_force_dome(T, n_per_T=1000, F0=1.0):
    """Independent check: integrate by parts against the ramp response
    W1(th) = int_0^th w_step, computed cell-wise with plain adaptive quadrature
    (no substitution), then trapezoid rule on a uniform grid:
    u(t) = F'(0) W1(t) - F'(m) W1(t-m) + int_0^m F''(s) W1(t-s) ds, m = min(t,T)."""
    h = T / n_per_T
    n = int(math.ceil((TR + 1.2 * T) / h))
    th = h * np.arange(n + 1)
    w = lambda x: G * R0 * float(lamb_step_surface_w(np.array([x]), R0, VP, VS, RHO)[0])  # O(1)
    W1 = np.zeros(n + 1)
    for j in range(n):
        a, b = th[j], th[j + 1]
        if b <= TP:
            continue
        edges = [a] + [p for p in (TP, TS, TR) if a < p < b] + [b]  # split at arrivals
        W1[j + 1] = W1[j] + sum(quad(w, e0, e1, limit=200, epsabs=1e-13 * h, epsrel=1e-10)[0]
                                for e0, e1 in zip(edges[:-1], edges[1:]))
    w0 = math.pi / T
    s = h * np.arange(n_per_T + 1)
    d2F = -F0 * w0**2 * np.sin(w0 * s)
    dF = F0 * w0 * np.cos(w0 * s)
    u = np.zeros(n + 1)
    for i in range(n + 1):
        m = min(i, n_per_T)
        Wm = W1[i - np.arange(m + 1)]
        integ = np.trapezoid(d2F[: m + 1] * Wm, dx=h) if m > 0 else 0.0
        u[i] = dF[0] * W1[i] - dF[m] * W1[i - m] + integ
    return th, u / (G * R0)


def test_dome_vs_brute_force_convolution():
    # the brute-force error is O(h^2) (~2e-5 of the peak at h = T/1000 for the
    # short pulse, 5e-6 at T/2000), so this bounds the library's error too
    for T in (0.3 * TS, 1.5 * TS):
        th, ub = _brute_force_dome(T)
        idx = np.arange(0, len(th), 7)
        u = dome(th[idx], T)
        peak = np.max(np.abs(u))
        assert np.max(np.abs(u - ub[idx])) < 1e-4 * peak, np.max(np.abs(u - ub[idx])) / peak


def test_velocity_vs_finite_difference():
    T = 0.6 * TS
    # points away from the singular times t_R and t_R + T (and the kinks at P, S)
    t = np.array([1.1 * TP, 0.5 * (TP + TS), 0.97 * TS, 1.03 * TS, 0.9 * TR, 0.999 * TR,
                  1.01 * TR, TR + 0.5 * T, TR + 0.95 * T, TR + 1.05 * T])
    v = lamb_sine_dome_surface_velocity(t, R0, VP, VS, RHO, 1.0, T)
    dt = 1e-5 * (TR - 0.999 * TR)
    fd = (dome(t + dt, T) - dome(t - dt, T)) / (2 * dt)
    vpk = np.max(np.abs(v))
    assert np.all(np.abs(v - fd) < 1e-6 * vpk), (v - fd) / vpk
    # velocity integrates back to the displacement (scaled by G r to O(1) numbers)
    vel = lambda x: G * R0 * lamb_sine_dome_surface_velocity(np.array([x]), R0, VP, VS, RHO, 1.0, T)[0]
    t1 = 0.9 * TR
    disp = quad(vel, 0.0, t1, points=[TP, TS], limit=200, epsabs=0, epsrel=1e-10)[0]
    assert abs(disp - G * R0 * dome(np.array([t1]), T)[0]) < 1e-8 * abs(disp)
