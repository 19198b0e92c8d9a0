"""Rayleigh wave speed of an isotropic elastic half-space."""

import math

import numpy as np


def _rayleigh_residual(xi: float, k: float) -> float:
    """Unrationalised Rayleigh function (2 - xi)^2 - 4 sqrt(1 - k xi) sqrt(1 - xi)."""
    return (2.0 - xi) ** 2 - 4.0 * math.sqrt(1.0 - k * xi) * math.sqrt(1.0 - xi)


def rayleigh_xi(vp: float, vs: float) -> float:
    """xi = (c_R/vs)^2, the root in (0, 1) of the rationalised Rayleigh cubic

        xi^3 - 8 xi^2 + (24 - 16 k) xi - 16 (1 - k) = 0,   k = vs^2/vp^2.

    Rationalising can introduce spurious roots, so the candidate in (0, 1) is
    checked against the original (unrationalised) equation.
    """
    if not (vp > 0.0 and vs > 0.0):
        raise ValueError("wave speeds must be positive")
    k = (vs / vp) ** 2
    if k >= 0.75:  # vp^2 > 4/3 vs^2 <=> positive bulk modulus
        raise ValueError("unphysical speeds: need vp > 2 vs / sqrt(3)")
    roots = np.roots([1.0, -8.0, 24.0 - 16.0 * k, -16.0 * (1.0 - k)])
    for z in roots:
        xi = float(z.real)
        if abs(z.imag) < 1e-12 and 0.0 < xi < 1.0 and abs(_rayleigh_residual(xi, k)) < 1e-9:
            # one Newton polish step on the cubic (roots() is already ~1e-15)
            p = ((xi - 8.0) * xi + 24.0 - 16.0 * k) * xi - 16.0 * (1.0 - k)
            dp = (3.0 * xi - 16.0) * xi + 24.0 - 16.0 * k
            return xi - p / dp
    raise RuntimeError("no Rayleigh root found in (0, 1)")  # pragma: no cover


def rayleigh_speed(vp: float, vs: float) -> float:
    """Rayleigh wave speed c_R (same units as vp, vs); 0 < c_R < vs."""
    return vs * math.sqrt(rayleigh_xi(vp, vs))
