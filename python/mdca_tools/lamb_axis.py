"""Lamb's problem on the load axis: vertical displacement at depth z below a
vertical point load P*H(t) on the surface of an elastic half-space.

Derived with the Cagniard-de Hoop method (Laplace transform in t, Hankel in r,
horizontal slowness p). At r = 0 the Cagniard paths are real, so the step
response is closed form. With a = 1/vp^2, b = 1/vs^2 and the Rayleigh function
R(p) = (2p^2 + b)^2 - 4 p^2 sqrt(p^2 + a) sqrt(p^2 + b) (> 0 for real p):

    w(z, t) = P / (2 pi G) * [ g_P(t) H(t - z/vp) - g_S(t) H(t - z/vs) ]
    g_P = t^2 (2p^2 + b) / (z^3 R(p)),               p = sqrt(t^2/z^2 - a)
    g_S = 2 t p^2 sqrt(p^2 + a) / (z^2 R(p)),         p = sqrt(t^2/z^2 - b)

Checks (tests/test_lamb_axis.py): the P arrival jumps to P / (2 pi rho vp^2 z)
(twice the full-space far field: normal reflection at the free surface), the S
term starts continuously, and t -> infinity gives Boussinesq's
P (3 - 2 nu) / (4 pi G z). Displacements are positive along the load (+z, into
the body), as in mdca_tools.lamb.
"""

import math

import numpy as np
from scipy.integrate import quad


def _rayleigh_fn(p2, a, b):
    # rationalised: the two terms of R cancel to O(p^2) at large p (late times)
    num = ((16.0 * (b - a) * p2 + 8.0 * b * (3.0 * b - 2.0 * a)) * p2 + 8.0 * b**3) * p2 + b**4
    return num / ((2.0 * p2 + b) ** 2 + 4.0 * p2 * math.sqrt((p2 + a) * (p2 + b)))


def _step_scalar(t, z, a, b):
    """Dimensionless bracket g_P - g_S (units 1/m) at one (t, z)."""
    if t * t <= a * z * z:
        return 0.0
    p2 = t * t / (z * z) - a
    w = t * t * (2.0 * p2 + b) / (z**3 * _rayleigh_fn(p2, a, b))
    if t * t > b * z * z:
        p2 = t * t / (z * z) - b
        w -= 2.0 * t * p2 * math.sqrt(p2 + a) / (z * z * _rayleigh_fn(p2, a, b))
    return w


def lamb_step_axis_w(t, z, vp, vs, rho, P=1.0):
    """Vertical displacement (positive along the load) on the load axis at depth z
    for a step load P*H(t) on the surface. Vectorised over t."""
    a, b, G = 1.0 / vp**2, 1.0 / vs**2, rho * vs * vs
    t = np.asarray(t, dtype=float)
    w = np.array([_step_scalar(ti, z, a, b) for ti in t.ravel()]).reshape(t.shape)
    return P * w / (2.0 * math.pi * G)


def lamb_sine_dome_axis_w(t, z, vp, vs, rho, F0, T):
    """Axis displacement for F(t) = F0 sin(pi t/T) on [0, T]:
    u(t) = int_0^min(t,T) F'(s) w_step(t - s) ds. Vectorised over t.

    w_step jumps at the P arrival and has a kink at the S arrival; both are
    passed to quad as break points."""
    a, b, G = 1.0 / vp**2, 1.0 / vs**2, rho * vs * vs
    w0 = math.pi / T
    tP, tS = z / vp, z / vs
    scale = F0 * w0 / (z * 2.0 * math.pi * G)  # keeps the integrand O(1)

    def one(ti):
        hi = min(ti, T)
        if ti <= tP or hi <= 0.0:
            return 0.0
        pts = [s for s in (ti - tP, ti - tS) if 0.0 < s < hi]
        f = lambda s: math.cos(w0 * s) * z * _step_scalar(ti - s, z, a, b)
        return quad(f, 0.0, hi, points=pts or None, limit=200, epsabs=1e-13 * T, epsrel=1e-10)[0]

    t = np.asarray(t, dtype=float)
    return scale * np.array([one(ti) for ti in t.ravel()]).reshape(t.shape)


def lamb_axis_response(t, z, vp, vs, rho, s, F):
    """Axis displacement at time t for an arbitrary load history F sampled at
    the times s (F ~ 0 at s[0]; s must extend past t - z/vp so that the P jump
    of the step response lies inside): u = int F'(s) W(t - s) ds = -int F dW(t - s),
    summed as a Stieltjes sum, which needs no derivative of F. Lets a
    lattice-dispersed load (mdca_tools.lattice_dispersion) replace the dome."""
    W = lamb_step_axis_w(t - np.asarray(s, float), z, vp, vs, rho)
    F = np.asarray(F, float)
    return float(-np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(W)))
