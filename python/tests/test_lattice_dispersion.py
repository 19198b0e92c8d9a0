"""Tests for mdca_tools.lattice_dispersion against docs/theory.md §4.5 and basic limits."""

import math

import numpy as np
import pytest

from mdca_tools import rayleigh_speed
from mdca_tools.lattice_dispersion import (
    dispersed_pulse, dispersed_source, sc_branch, sc_stiffness, sc_surface_branch, sine_dome_spectrum)
from record import record

VP, VS, RHO = 5950.0, 3190.0, 7800.0
G = RHO * VS**2
LAM = RHO * VP**2 - 2 * G
D = 2.5e-3
S = np.array([0.2, 0.52, 0.98, math.pi / 2, math.pi])


def speed(direction, pol, mode, s=S, **kw):
    return sc_branch(direction, pol, s, D, RHO, G, LAM, mode, **kw) / (np.asarray(s) / D)


def test_physics_table_4_5():
    # P, EV form (docs/theory.md §4.5 text) and the S columns of its table
    p = [0.9962, 0.9748, 0.9141, 0.7989, 0.4827]
    assert np.allclose(speed([1, 0, 0], [1, 0, 0], "independent") / VP, p, atol=6e-5)
    table = {"none": [1.4119, 1.3983, 1.3583, 1.2732, 0.9003],
             "averaged": [1.0033, 1.0209, 1.0615, 1.1027, 0.9003],
             "independent": [1.0049, 1.0301, 1.0816, 1.1222, 0.9003]}
    for mode, ref in table.items():
        # docs/theory.md §4.5 is the paper's law of the averaged mode
        kw = {"conservative": False} if mode == "averaged" else {}
        assert np.allclose(speed([1, 0, 0], [0, 1, 0], mode, **kw) / VS, ref, atol=6e-5), mode


def test_conservative_averaged_s_branch():
    # The Omega-reaction adds -G sin^2 s (1 - cos s)/4 to rho w^2 d^2 along [100]
    # (docs/physics-notes.md; the same closed form as the Rust Bloch model)
    w = sc_branch([1, 0, 0], [0, 1, 0], S, D, RHO, G, LAM, "averaged")
    c, sn = np.cos(S), np.sin(S)
    want = G * (4 * (1 - c) - sn**2 - sn**2 * (1 - c) / 4)
    assert np.allclose(RHO * w**2 * D**2, want, rtol=1e-12)


def test_optical_branch_of_own_rotation():
    from scipy.linalg import eigh

    m = RHO * D**3
    for s, ref in zip(S, [0.7823, 0.7963, 0.8317, 0.8846, 0.9549]):
        K = sc_stiffness(np.array([s, 0, 0]) / D, D, G, LAM, "independent")
        w2 = eigh(K, np.diag([m] * 3 + [m * D * D / 6] * 3), eigvals_only=True)
        assert abs(math.sqrt(w2[3]) / (2 * math.pi) * D / VS - ref) < 6e-5


@pytest.mark.parametrize("mode", ["none", "averaged", "independent"])
def test_stiffness_hermitian(mode):
    rng = np.random.default_rng(1)
    for _ in range(5):
        K = sc_stiffness(rng.uniform(-3, 3, 3) / D, D, G, LAM, mode)
        assert np.abs(K - K.conj().T).max() <= 1e-12 * np.abs(K).max()


def test_long_waves_and_no_rotation_speed():
    s = np.array([1e-3])
    assert abs(speed([1, 0, 1], [1, 0, -1], "independent", s)[0] / VS - 1) < 1e-5
    assert abs(speed([1, 1, 1], [1, 1, 1], "independent", s)[0] / VP - 1) < 1e-5
    # without rotation the S speed is sqrt 2 vs in every direction (docs/theory.md §2.6)
    for n, pol in (([1, 0, 0], [0, 0, 1]), ([1, 0, 1], [1, 0, -1]), ([1, 1, 0], [0, 0, 1])):
        assert abs(speed(n, pol, "none", s)[0] / (math.sqrt(2) * VS) - 1) < 1e-5


def test_spectrum_and_nondispersive_pulse():
    T = 5e-6
    t = np.linspace(0, T, 20001)
    for w in (0.0, 1e5, math.pi / T, 3e6):
        ref = np.trapezoid(np.sin(np.pi * t / T) * np.exp(-1j * w * t), t)
        assert abs(sine_dome_spectrum(np.array([w]), T)[0] - ref) < 1e-6 * T
    s = np.linspace(1e-4, math.pi, 1500)
    w = VP * s / D
    r = np.linspace(0.08, 0.125, 50)
    dome = np.where(np.abs(20e-6 - r / VP - T / 2) <= T / 2, np.sin(np.pi * (20e-6 - r / VP) / T), 0.0)
    # kd <= pi band-limits the pulse: a few per cent of Gibbs ringing at the kinks of the dome
    assert np.max(np.abs(dispersed_pulse(r, 20e-6, T, s, w, D) - dome)) < 0.03
    tau = np.linspace(-T, 2 * T, 40)
    src = dispersed_source(0.1, tau, T, s, w, D)
    ref = np.where((tau >= 0) & (tau <= T), np.sin(np.pi * np.clip(tau, 0, T) / T), 0.0)
    assert np.max(np.abs(src - ref)) < 0.03


def test_surface_branch():
    cR = rayleigh_speed(VP, VS)
    s = np.array([0.05, 0.52, 1.0])
    w, uz = sc_surface_branch(s, D, RHO, G, LAM, "independent", top_uz=True)
    c = w / (s / D) / cR
    assert abs(c[0] - 1) < 3e-3  # the lattice free surface has the continuum Rayleigh speed
    record("lattice-dispersion.surface-branch-long-waves", "Bloch model, sc surface branch at kd = 0.05: c/c_R",
           c[0], 1.0, "Rayleigh speed of the continuum (secular equation)", "", 3e-3,
           f"c/c_R = {c[1]:.4f} at kd = 0.52, {c[2]:.4f} at kd = 1")
    assert c[1] > 1.04 and c[2] > 1.1  # faster short waves, like the shear branch
    # mass-normalised mode: |phi_z|^2 m ~ kd at long waves (depth extent ~ 1/k)
    assert abs(uz[0] * RHO * D**3 / s[0] - 0.29) < 0.01
    # no rotation: no wave below the bulk shear speed sqrt 2 vs
    wn = sc_surface_branch(np.array([0.1]), D, RHO, G, LAM, "none")
    assert wn[0] / (0.1 / D) > 0.99 * math.sqrt(2) * VS


def test_completed_surface_makes_the_rayleigh_branch_second_order():
    # c/c_R - 1 = a s + b s^2 + c s^3 at small s = kd (fitted over 0.025-0.2, where the
    # cubic term is small): the paper's surface has a first-order term a = 0.017 (the cause
    # of the slow convergence of the Lamb surface response, docs/validation.md); completing
    # the surface automata's shells removes it (measured |a| = 2e-5). Fits over larger kd
    # (0.1-0.4) with two terms mix the cubic term into a and show a spurious 0.002-0.005.
    s = np.array([0.025, 0.05, 0.1, 0.2])
    cR = rayleigh_speed(VP, VS)
    fit, err = {}, {}
    for surface in ("paper", "completed"):
        c = sc_surface_branch(s, D, RHO, G, LAM, "independent", surface=surface) / (s / D)
        err[surface] = c / cR - 1
        fit[surface] = np.linalg.lstsq(np.vstack([s, s**2, s**3]).T, err[surface], rcond=None)[0]
    # The range of the paper surface's a is a consistency bound on the model (no independent
    # theory gives a; it only has to be clearly non-zero); the claim with a reference is that
    # the completed surface has a = 0, to 2 % of the paper surface's a.
    assert 0.012 < fit["paper"][0] < 0.025
    assert abs(fit["completed"][0]) < 0.02 * fit["paper"][0]
    record("lattice-dispersion.completed-surface-first-order-term",
           "Bloch model, sc surface branch, completed surface: first-order term a of c/c_R − 1",
           fit["completed"][0], 0.0, "a second-order branch has a = 0", "", 0.02 * fit["paper"][0],
           f"paper surface: a = {fit['paper'][0]:.4f}; fit a s + b s² + c s³ over kd = 0.025–0.2")
    # the relative error of the completed branch falls like s^2: (c/c_R - 1)/s halves with s
    e = err["completed"] / s
    assert e[1] / e[0] == pytest.approx(2.0, rel=0.05) and e[2] / e[1] == pytest.approx(2.0, rel=0.05)


def test_bar_moduli_remove_most_of_the_second_order_rayleigh_term():
    # c/c_R - 1 = a s + b s^2: the relative-rotation moment's bending modulus c_b adds a
    # curvature stiffness ~ c_b d^2 that makes short Rayleigh waves fast (b = 0.16 with the
    # default c_b = G); the bar analogy c_b = E/12 nearly cancels it, and leaves the first-order
    # term of the paper's surface (docs/physics-notes.md, "Free surfaces")
    s = np.array([0.1, 0.2, 0.4])
    cR = rayleigh_speed(VP, VS)
    E = G * (3 * LAM + 2 * G) / (LAM + G)
    fit = {}
    for name, cb in (("disc", G), ("bar", E / 12)):
        c = sc_surface_branch(s, D, RHO, G, LAM, "independent", c_t=cb, c_b=cb) / (s / D)
        fit[name] = np.linalg.lstsq(np.vstack([s, s**2]).T, c / cR - 1, rcond=None)[0]
    assert 0.1 < fit["disc"][1] < 0.25
    assert abs(fit["bar"][1]) < 0.1 * fit["disc"][1]
    assert fit["bar"][0] > 0.5 * fit["disc"][0]
    record("lattice-dispersion.bar-moduli-second-order-term",
           "Bloch model, sc surface branch, bar moduli: second-order term b of c/c_R − 1",
           fit["bar"][1], 0.0, "a branch without the curvature stiffness has b = 0", "", 0.1 * fit["disc"][1],
           f"disc moduli (c_b = G): b = {fit['disc'][1]:.3f}; a = {fit['disc'][0]:.4f} (disc), "
           f"{fit['bar'][0]:.4f} (bar); fit a s + b s² over kd = 0.1–0.4")
