"""Tests for mdca_tools.lamb_axis (exact axis solution of Lamb's problem)."""

import math

import numpy as np

from mdca_tools import boussinesq_axis_w, lamb_constants
from mdca_tools.lamb_axis import lamb_axis_response, lamb_sine_dome_axis_w, lamb_step_axis_w

VP, VS, RHO = 5950.0, 3190.0, 7800.0
G = RHO * VS**2
Z = 0.1


def step(t, P=1.0):
    return lamb_step_axis_w(np.atleast_1d(t), Z, VP, VS, RHO, P)


def test_causal_and_p_jump():
    assert np.all(step([-1e-6, 0.0, 0.999999 * Z / VP]) == 0.0)
    # twice the full-space far field F / (4 pi rho vp^2 z): normal reflection at the surface
    jump = 1.0 / (2 * math.pi * RHO * VP**2 * Z)
    assert abs(step(Z / VP * (1 + 1e-9))[0] / jump - 1) < 1e-6


def test_continuous_at_s_arrival():
    tS = Z / VS
    a, b = step([tS * (1 - 1e-9), tS * (1 + 1e-9)])
    assert abs(a - b) < 1e-6 * abs(a)


def test_static_limit_is_boussinesq():
    nu = lamb_constants(VP, VS, RHO).nu
    ref = boussinesq_axis_w(Z, nu, G, 3.0)
    for k, tol in ((100, 2e-5), (1000, 1e-6)):  # the approach is O((z/vs t)^2)
        assert abs(step(k * Z / VS, 3.0)[0] / ref - 1) < tol


def test_dome_static_limit_and_linearity():
    nu = lamb_constants(VP, VS, RHO).nu
    T = 300 * Z / VS
    u = lamb_sine_dome_axis_w([T / 2], Z, VP, VS, RHO, 2.0, T)[0]
    assert abs(u / boussinesq_axis_w(Z, nu, G, 2.0) - 1) < 1e-3
    t = np.linspace(0, 40e-6, 9)
    u1 = lamb_sine_dome_axis_w(t, Z, VP, VS, RHO, 1.0, 5e-6)
    u3 = lamb_sine_dome_axis_w(t, Z, VP, VS, RHO, 3.0, 5e-6)
    assert np.allclose(u3, 3 * u1, rtol=1e-9, atol=0)


def test_response_to_sampled_load_matches_dome():
    T, t = 5e-6, 20e-6
    for z in (0.05, 0.09, 0.10, 0.11):
        s = np.linspace(-T, t - z / VP + T / 50, 4001)
        F = np.where((s >= 0) & (s <= T), np.sin(np.pi * np.clip(s, 0, T) / T), 0.0)
        ref = lamb_sine_dome_axis_w([t], z, VP, VS, RHO, 1.0, T)[0]
        assert abs(lamb_axis_response(t, z, VP, VS, RHO, s, F) - ref) < 2e-3 * abs(ref)
