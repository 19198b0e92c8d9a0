"""Tests for the estimators and helpers of mdca_tools.lamb_analysis (no simulation)."""

import math

import numpy as np
import pytest

from mdca_tools.lamb_analysis import _si, fit_peak, leading_edge, rayleigh_depth_factor

VP, VS = 5950.0, 3190.0


def test_quantities():
    assert _si("10 kN") == 1e4 and _si(2) == 2.0
    assert _si("5 us") == pytest.approx(5e-6) and _si("5 µs") == pytest.approx(5e-6)
    with pytest.raises(ValueError):
        _si("5 furlongs")


@pytest.mark.parametrize("phase", [0.0, 0.3, 0.5, 0.77])
def test_fit_peak_on_sampled_pulse(phase):
    # a 12-sample-wide half sine sampled at unit spacing with an arbitrary offset
    r = np.arange(0, 40) + phase
    y = np.where(np.abs(r - 20.2) < 6, np.cos(np.pi * (r - 20.2) / 12), 0.0)
    x, v = fit_peak(r, -3 * y, 3.0, sign=-1)
    assert abs(x - 20.2) < 0.05 and abs(v / -3 - 1) < 0.01


def test_leading_edge_from_outside():
    r = np.arange(10.0)
    y = np.array([0, 1, 5, 9, 10, 6, 2, 0.5, 0.0, 0.0])
    assert leading_edge(r, y, 1.0) == pytest.approx(6 + 1 / 1.5)
    assert math.isnan(leading_edge(r, y, 11.0))


def test_rayleigh_depth_factor():
    assert rayleigh_depth_factor(0.0, VP, VS) == pytest.approx(1.0)
    h = 1e-6
    slope = (rayleigh_depth_factor(h, VP, VS) - 1) / h
    assert slope == pytest.approx(0.279, abs=2e-3)  # u_z grows below the surface, then decays
    assert rayleigh_depth_factor(30.0, VP, VS) < 1e-4
