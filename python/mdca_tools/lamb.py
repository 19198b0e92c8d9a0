"""Lamb's problem: vertical surface displacement of an elastic half-space under a
vertical point load on its surface (Pekeris 1955, Mooney 1974, Kausel 2013).

Sign convention: every displacement returned here is positive in the direction
of the load. Units are SI-consistent (the functions never assume metres, only
consistency between r, t, vp, vs, rho, P/F0).

Step load P*H(t) at distance r, dimensionless time tau = vs t / r,
a^2 = (vs/vp)^2, x1, x2, x3 = roots of 16(1-a^2)x^3 - 8(3-2a^2)x^2 + 8x - 1 = 0,
x3 = (vs/c_R)^2 = tau_R^2, and f = (1-nu) P / (2 pi G r) (Boussinesq):

    tau < a:          w = 0
    a < tau < 1:      w = f/2 [1 - A1/sqrt(tau^2-x1) - A2/sqrt(tau^2-x2) - A3/sqrt(x3-tau^2)]
    1 < tau < tau_R:  w = f   [1 - A3/sqrt(x3-tau^2)]
    tau >= tau_R:     w = f

with A_k = (x_k - 1/2)^2 sqrt(a^2 - x_k) / prod_{m != k}(x_k - x_m) (k = 1, 2) and
A3 = (x3 - 1/2)^2 sqrt(x3 - a^2) / Re[(x3 - x1)(x3 - x2)]. For nu > 0.2631 the pair
x1, x2 is complex conjugate; principal square roots are then continuous on
a < tau < 1 (Re(tau^2 - x_k) > 0 there) and the two terms are conjugate, so the
sum is simply 2 Re(A1/sqrt(tau^2 - x1)). Near the degenerate nu ~ 0.2631
(x1 = x2) A1 and A2 blow up with opposite signs; a few digits are lost by
cancellation there (harmless unless |x1 - x2| < ~1e-5).
"""

import cmath
import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import quad

from .rayleigh import rayleigh_xi


@dataclass(frozen=True)
class LambConstants:
    """Material-dependent constants of the exact surface solution."""

    vp: float
    vs: float
    rho: float
    nu: float       # Poisson ratio
    G: float        # shear modulus rho vs^2
    a2: float       # (vs/vp)^2
    x1: complex
    x2: complex
    x3: float       # tau_R^2
    tau_R: float    # vs / c_R
    c_R: float
    A1: complex
    A2: complex
    A3: float
    f_unit: float   # f G r / P = (1 - nu) / (2 pi)


def lamb_constants(vp: float, vs: float, rho: float) -> LambConstants:
    a2 = (vs / vp) ** 2
    nu = (1.0 - 2.0 * a2) / (2.0 * (1.0 - a2))
    if not 0.0 <= nu < 0.5:
        raise ValueError(f"formula implemented for 0 <= nu < 1/2 (got nu = {nu})")
    xi = rayleigh_xi(vp, vs)
    x3 = 1.0 / xi  # the cubic in x is the Rayleigh cubic in xi = 1/x
    # deflate: x1 + x2 + x3 = (3-2a^2)/(2(1-a^2)),  x1 x2 x3 = 1/(16(1-a^2))
    s = (3.0 - 2.0 * a2) / (2.0 * (1.0 - a2)) - x3
    p = 1.0 / (16.0 * (1.0 - a2) * x3)
    d = cmath.sqrt(0.25 * s * s - p)
    x1, x2 = 0.5 * s - d, 0.5 * s + d  # real: x1 < x2
    if d.imag != 0.0:
        x1, x2 = 0.5 * s + d, 0.5 * s - d  # complex: Im x1 > 0
    A1 = (x1 - 0.5) ** 2 * cmath.sqrt(a2 - x1) / ((x1 - x2) * (x1 - x3))
    A2 = (x2 - 0.5) ** 2 * cmath.sqrt(a2 - x2) / ((x2 - x1) * (x2 - x3))
    A3 = (x3 - 0.5) ** 2 * math.sqrt(x3 - a2) / ((x3 - x1) * (x3 - x2)).real
    return LambConstants(vp, vs, rho, nu, rho * vs * vs, a2, x1, x2, x3,
                         math.sqrt(x3), vs * math.sqrt(xi), A1, A2, A3,
                         (1.0 - nu) / (2.0 * math.pi))


def _W_scalar(tau: float, c: LambConstants) -> float:
    """Dimensionless step response w G r / P at one tau (fast, for quadrature)."""
    t2 = tau * tau
    if tau <= 0.0 or t2 <= c.a2:
        return 0.0
    if tau < 1.0:
        pair = c.A1 / cmath.sqrt(t2 - c.x1) + c.A2 / cmath.sqrt(t2 - c.x2)
        return 0.5 * c.f_unit * (1.0 - pair.real - c.A3 / math.sqrt(c.x3 - t2))
    if tau < c.tau_R:
        return c.f_unit * (1.0 - c.A3 / math.sqrt((c.tau_R - tau) * (c.tau_R + tau)))
    return c.f_unit


def _W_array(tau, c: LambConstants) -> np.ndarray:
    """Vectorised dimensionless step response w G r / P."""
    tau = np.asarray(tau, dtype=float)
    t2 = tau * tau
    out = np.full(tau.shape, c.f_unit)  # tau >= tau_R
    out[(tau <= 0.0) | (t2 <= c.a2)] = 0.0
    m = (tau > 0.0) & (t2 > c.a2) & (tau < 1.0)
    if np.any(m):
        tm = t2[m].astype(complex)
        pair = (c.A1 / np.sqrt(tm - c.x1) + c.A2 / np.sqrt(tm - c.x2)).real
        out[m] = 0.5 * c.f_unit * (1.0 - pair - c.A3 / np.sqrt(c.x3 - t2[m]))
    m = (tau >= 1.0) & (tau < c.tau_R)
    if np.any(m):
        q = (c.tau_R - tau[m]) * (c.tau_R + tau[m])
        out[m] = c.f_unit * (1.0 - c.A3 / np.sqrt(q))
    return out


def lamb_step_surface_w(t, r, vp, vs, rho, P=1.0):
    """Surface vertical displacement (positive along the load) at distance r for
    a step load P*H(t). Vectorised over t. At the Rayleigh arrival t = r/c_R the
    exact value is -infinity (from below); the static value f is returned for
    t >= r/c_R."""
    c = lamb_constants(vp, vs, rho)
    W = _W_array(vs * np.asarray(t, dtype=float) / r, c)
    return P * W / (c.G * r)


def _convolve(t, r, c, g, g_int, T):
    """Dimensionless I(t) = int g(t - th) W(vs th / r) d th over the support
    th in [max(0, t-T), t] of g (g lives on [0, T], g_int is its antiderivative).

    Split at the P, S and R arrivals; on (t_S, t_R) substitute th = t_R - v^2,
    which turns the 1/sqrt(t_R - th) Rayleigh singularity into a smooth
    integrand; for th > t_R, W is the constant f and the integral is analytic."""
    scale = r / c.vs  # th = scale * tau
    tP, tS, tR = scale * math.sqrt(c.a2), scale, scale * c.tau_R
    lo, hi = max(0.0, t - T), t
    if hi <= tP:
        return 0.0
    g_max = max(abs(g(0.0)), abs(g(0.5 * T)), abs(g(T)))
    opts = dict(epsabs=1e-12 * c.f_unit * g_max * T, epsrel=1e-11, limit=200)
    total = 0.0
    a, b = max(lo, tP), min(hi, tS)  # P..S: smooth (w analytic on a < tau < 1)
    if a < b:
        total += quad(lambda th: g(t - th) * _W_scalar(th / scale, c), a, b, **opts)[0]
    a, b = max(lo, tS), min(hi, tR)  # S..R: th = tR - v^2, d th = 2 v dv
    if a < b:
        k = c.A3 * math.sqrt(scale)

        def h(v):
            th = tR - v * v
            return 2.0 * g(t - th) * c.f_unit * (v - k / math.sqrt(c.tau_R + th / scale))

        total += quad(h, math.sqrt(tR - b), math.sqrt(tR - a), **opts)[0]
    a = max(lo, tR)  # after R: W = f
    if a < hi:
        total += c.f_unit * (g_int(t - a) - g_int(t - hi))
    return total


def lamb_sine_dome_surface_w(t, r, vp, vs, rho, F0, T):
    """Surface vertical displacement (positive along the load) at distance r for
    the load F(t) = F0 sin(pi t / T) on 0 <= t <= T, zero otherwise:
    u(t) = int_0^min(t,T) F'(s) w_step(t - s) ds. Vectorised over t."""
    c = lamb_constants(vp, vs, rho)
    w0 = math.pi / T
    g = lambda s: F0 * w0 * math.cos(w0 * s)       # F'
    g_int = lambda s: F0 * math.sin(w0 * s)        # F
    t = np.asarray(t, dtype=float)
    u = [_convolve(ti, r, c, g, g_int, T) for ti in t.ravel()]
    return np.reshape(u, t.shape) / (c.G * r)


def lamb_sine_dome_surface_velocity(t, r, vp, vs, rho, F0, T):
    """Time derivative of lamb_sine_dome_surface_w (analytic, not finite-differenced).

    F' jumps by +F0 pi/T at both t = 0 and t = T, so
    du/dt = int F''(s) w_step(t - s) ds + F0 pi/T [w_step(t) + w_step(t - T)].
    It has integrable -1/sqrt singularities at t = r/c_R and t = r/c_R + T."""
    c = lamb_constants(vp, vs, rho)
    w0 = math.pi / T
    g = lambda s: -F0 * w0 * w0 * math.sin(w0 * s)  # F''
    g_int = lambda s: F0 * w0 * math.cos(w0 * s)    # F'
    t = np.asarray(t, dtype=float)
    v = np.array([_convolve(ti, r, c, g, g_int, T) for ti in t.ravel()]).reshape(t.shape)
    jumps = F0 * w0 * (_W_array(vs * t / r, c) + _W_array(vs * (t - T) / r, c))
    return (v + jumps) / (c.G * r)


def boussinesq_w(r, z, nu, G, P=1.0):
    """Static Boussinesq displacement along the load at (radius r, depth z):
    w = P / (4 pi G R) [2 (1 - nu) + z^2 / R^2], R = sqrt(r^2 + z^2)."""
    R = np.hypot(r, z)
    return P / (4.0 * np.pi * G * R) * (2.0 * (1.0 - nu) + (np.asarray(z) / R) ** 2)


def boussinesq_axis_w(z, nu, G, P=1.0):
    """Static displacement on the load axis at depth z: P (3 - 2 nu) / (4 pi G z)."""
    return P * (3.0 - 2.0 * nu) / (4.0 * np.pi * G * np.asarray(z, dtype=float))
