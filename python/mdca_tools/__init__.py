"""Analytical reference solutions for validating the mdca simulator."""

from .rayleigh import rayleigh_speed, rayleigh_xi
from .reader import open
from .lamb_axis import lamb_sine_dome_axis_w, lamb_step_axis_w
from .lamb import (
    LambConstants,
    boussinesq_axis_w,
    boussinesq_w,
    lamb_constants,
    lamb_sine_dome_surface_velocity,
    lamb_sine_dome_surface_w,
    lamb_step_surface_w,
)

__all__ = [
    "LambConstants",
    "boussinesq_axis_w",
    "boussinesq_w",
    "lamb_constants",
    "lamb_sine_dome_axis_w",
    "lamb_sine_dome_surface_velocity",
    "lamb_sine_dome_surface_w",
    "lamb_step_axis_w",
    "lamb_step_surface_w",
    "open",
    "rayleigh_speed",
    "rayleigh_xi",
]
