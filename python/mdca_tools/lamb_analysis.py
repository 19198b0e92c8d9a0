"""Measure the wave field of an mdca Lamb run (docs/theory.md §5) against theory.

    python3 -m mdca_tools.lamb_analysis FILE.h5 [--frame -1] [--json out.json] [--plot out.png]

Set-up assumed (scenarios/lamb*.toml): quarter space x, y >= 0 with symmetry
planes x = 0 and y = 0, free surface z = 0 (depth = +z), a full-space vertical
point force F0 at the origin pointing +z with a sine-dome time function of
duration T. At the frame time t the script measures

* P on the load axis: peak radius of R u_z along the column of automata nearest
  the z axis (R u removes the 1/R spreading, so the far field F(t - R/vp) peaks
  at vp (t - T/2)) and the leading edge (5 % of the peak, scanning inwards);
* S along a ray at 45 degrees from the axis in the plane y ~ 0: peak radius of
  R u_T, u_T the displacement transverse to the ray (see s_ray for the angle);
* the surface trace u_z(x) of the surface layer in the plane y ~ 0 against the
  exact solution (mdca_tools.lamb): Rayleigh peak position, amplitude ratio and
  RMS difference over the Rayleigh pulse;
* time traces at surface receivers r = 5, 10, 15 cm if the frames allow it.

"theory" is the continuum value (far field, or the exact solutions).
"predicted" adds what is known to move the measured numbers on the sc lattice
(cubic packing; mdca_tools.lattice_dispersion): on the axis the exact
half-space solution (mdca_tools.lamb_axis, near field included) driven by the
load as dispersed by the lattice P branch; along the S ray the dispersion shift
of the lattice SV branch; on the surface the exact trace filtered by the
Rayleigh branch and surface amplitude of the lattice half-space (which also
accounts for the depth d/2 of source and receivers).
"""

import argparse
import json
import math
import re
import sys
import tomllib
import warnings

import numpy as np
from scipy.integrate import IntegrationWarning
from scipy.interpolate import CloughTocher2DInterpolator

from . import material
from .lamb import _convolve, lamb_constants, lamb_sine_dome_surface_w
from .lamb_axis import lamb_axis_response, lamb_sine_dome_axis_w
from .lattice_dispersion import dispersed_peak_radius, dispersed_source, sc_branch, sc_surface_branch
from .rayleigh import rayleigh_speed

_UNITS = {"N": 1.0, "kN": 1e3, "MN": 1e6, "mN": 1e-3,
          "s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "μs": 1e-6, "ns": 1e-9}


def _h5py():
    """h5py, imported on first use (the `analysis` extra), so that `--help` works without it."""
    import h5py

    return h5py


def _si(v):
    """A scenario quantity (number or "10 kN") in SI units (force and time only)."""
    if isinstance(v, (int, float)):
        return float(v)
    m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*(\S+)\s*", str(v))
    if not m or m.group(2) not in _UNITS:
        raise ValueError(f"cannot read the quantity {v!r}; pass --F0/--T")
    return float(m.group(1)) * _UNITS[m.group(2)]


def _text(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return _text(v[()])
    return str(v)


class LambRun:
    """An mdca output file with the quantities the analysis needs."""

    def __init__(self, path, F0=None, T=None):
        self.path = path
        self.f = _h5py().File(path, "r")
        g = self.f["particles/automata"]
        self.g = g
        self.x0 = g["initial_position"][:]
        der = self.f["parameters/derived"]
        self.d = float(der["automaton_size"][()])
        # The constants of the exact solution from the scenario text (checked against what
        # mdca derived), not from mdca's derivation alone.
        c = material.from_file(self.f)
        self.vp, self.vs, self.rho, self.G, self.lam = c["vp"], c["vs"], c["rho"], c["G"], c["lam"]
        self.c_R = rayleigh_speed(self.vp, self.vs)
        self.times = g["position/time"][:]
        par = self.f["parameters"]
        key = "scenario_effective" if "scenario_effective" in par else "scenario"
        scen = tomllib.loads(_text(par[key][()]))
        self.mode = scen["rotation"]["mode"]
        self.packing = scen["specimen"]["packing"]
        load = scen.get("load", [{}])[0]
        fn = load.get("function", {})
        if (F0 is None or T is None) and fn.get("type") != "sine_dome":
            raise ValueError("the first load is not a sine dome; pass --F0 and --T")
        self.F0 = _si(load["amplitude"]) if F0 is None else F0
        self.T = _si(fn["duration"]) if T is None else T
        self.tol = 1e-3 * self.d  # lattice coordinates are exact multiples of d/2

    def close(self):
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def frame_index(self, frame):
        return range(len(self.times))[frame]

    def displacement(self, frame):
        return self.g["position/value"][frame] - self.x0

    def velocity(self, frame):
        return self.g["velocity/value"][frame] if "velocity" in self.g else None

    # --- selections -------------------------------------------------------
    def plane_y0(self):
        """Indices of the layer of automata nearest y = 0."""
        y = self.x0[:, 1]
        return np.flatnonzero(y <= y.min() + self.tol)

    def axis_column(self):
        """Indices of the column nearest the z axis, sorted by depth."""
        rho2 = self.x0[:, 0] ** 2 + self.x0[:, 1] ** 2
        idx = np.flatnonzero(rho2 <= rho2.min() + self.tol * self.d)
        return idx[np.argsort(self.x0[idx, 2])]

    def surface_row(self):
        """Indices of the surface layer (nearest z = 0) in the plane y ~ 0, sorted by x."""
        p = self.plane_y0()
        z = self.x0[p, 2]
        idx = p[z <= z.min() + self.tol]
        return idx[np.argsort(self.x0[idx, 0])]

    def source_depth(self):
        """Depth of the automaton the point load acts on (nearest the origin)."""
        return float(self.x0[np.argmin(np.linalg.norm(self.x0, axis=1)), 2])


# --- estimators -------------------------------------------------------------

def fit_peak(r, y, half_width, sign=1.0):
    """Extremum of sign*y: least-squares parabola through the samples within
    half_width of the largest sample (a quarter pulse width keeps the samples
    on the cap of the pulse, where a parabola fits a sine to a few per cent)."""
    yy = sign * np.asarray(y)
    i = int(np.argmax(yy))
    sel = np.abs(r - r[i]) <= half_width
    if sel.sum() < 3:
        sel = np.zeros(len(r), bool)
        sel[max(i - 1, 0) : i + 2] = True
    if sel.sum() < 3:
        return float(r[i]), float(y[i])
    c = np.polyfit(r[sel] - r[i], yy[sel], 2)
    if c[0] >= 0:
        return float(r[i]), float(y[i])
    x = np.clip(-c[1] / (2 * c[0]), r[sel].min() - r[i], r[sel].max() - r[i])
    return float(r[i] + x), float(sign * np.polyval(c, x))


def leading_edge(r, y, level):
    """Outermost radius where |y| reaches level, scanning from outside inwards
    (linear interpolation between the two samples around the crossing)."""
    a = np.abs(y)
    above = np.flatnonzero(a >= level)
    if len(above) == 0:
        return float("nan")
    j = above[-1]
    if j + 1 >= len(r):
        return float(r[j])
    return float(r[j] + (a[j] - level) / (a[j] - a[j + 1]) * (r[j + 1] - r[j]))


def _branch(run, direction, polarization):
    """(s, w) of the sc branch with this polarisation, or None for other packings."""
    if run.packing != "cubic":
        return None
    n = np.asarray(direction, float)
    # along [100] the zone edge is s = pi, along a face diagonal s = pi sqrt 2
    s_max = math.pi / np.max(np.abs(n / np.linalg.norm(n)))
    s = np.linspace(1e-4, s_max, 1500)
    return s, sc_branch(n, polarization, s, run.d, run.rho, run.G, run.lam, run.mode)


def _branch_shift(run, t, direction, polarization):
    """(long-wave speed, peak shift of a far-field pulse by lattice dispersion);
    (None, 0) for packings without a model."""
    b = _branch(run, direction, polarization)
    if b is None:
        return None, 0.0
    s, w = b
    c0 = w[0] / (s[0] / run.d)
    r0 = c0 * (t - run.T / 2)
    return c0, dispersed_peak_radius(t, run.T, s, w, run.d, r0) - r0


def _stokes_transverse_shift(c_s, vp, t, T, theta):
    """Shift of the R u_T peak by the near-field term of the full-space Stokes
    solution (far field -F(t - R/c)/c^2, near field R^-2 int tau F(t - tau)):
    an estimate of the near-field effect on the S peak off the axis."""
    from scipy.integrate import quad

    F = lambda s: math.sin(math.pi * s / T) if 0.0 <= s <= T else 0.0
    r = np.linspace(c_s * (t - T), c_s * t, 801)

    def ru(ri):
        lo, hi = max(ri / vp, t - T), min(ri / c_s, t)
        nf = quad(lambda tau: tau * F(t - tau), lo, hi)[0] if hi > lo else 0.0
        return nf / ri**2 - F(t - ri / c_s) / c_s**2

    y = np.array([ru(ri) for ri in r])
    return float(r[np.argmin(y)] - c_s * (t - T / 2))


# --- measurements -----------------------------------------------------------

def measure_p_axis(run, frame):
    t = float(run.times[frame])
    vp, T = run.vp, run.T
    col = run.axis_column()
    R = np.linalg.norm(run.x0[col], axis=1)
    uz = run.displacement(frame)[col, 2]
    win = (R >= vp * (t - T)) & (R <= vp * t + vp * T / 4)
    Rw, hw = R[win], vp * T / 4
    r_peak, y_peak = fit_peak(Rw, (R * uz)[win], hw)
    edge = leading_edge(R[R >= r_peak], (R * uz)[R >= r_peak], 0.05 * y_peak)

    def estimates(u):  # the same estimators on a model sampled at the same radii
        pk, val = fit_peak(Rw, Rw * u, hw)
        return pk, val, leading_edge(Rw[Rw >= pk], (Rw * u)[Rw >= pk], 0.05 * val)

    # exact half-space solution (near field included)
    ue = np.array([lamb_sine_dome_axis_w([t], ri, vp, run.vs, run.rho, run.F0, T)[0] for ri in Rw])
    ex_peak, ex_val, ex_edge = estimates(ue)
    # the same with the load history dispersed by the lattice P branch over the
    # travel distance: on the axis ahead of the S arrival the exact response is
    # built from P paths only, so this keeps near field and dispersion together
    # (adding the two shifts instead misses ~0.8 mm at 20 us, checked against a
    # full-space lattice run)
    b = _branch(run, [0, 0, 1], [0, 0, 1])
    pred_peak, pred_val, pred_edge = ex_peak, ex_val, ex_edge
    if b is not None and np.all(t + T < Rw / run.vs):
        s, w = b
        ud = []
        for ri in Rw:
            sg = np.linspace(-T, t - ri / vp + T / 50, 2001)
            F = run.F0 * dispersed_source(ri, sg, T, s, w, run.d)
            ud.append(lamb_axis_response(t, ri, vp, run.vs, run.rho, sg, F))
        pred_peak, pred_val, pred_edge = estimates(np.array(ud))
    theory = vp * (t - T / 2)
    return {
        "peak_radius": r_peak, "peak_theory": theory,
        "peak_error": (r_peak - theory) / theory,
        "peak_exact_continuum": ex_peak,
        "peak_predicted": pred_peak, "peak_error_predicted": (r_peak - pred_peak) / pred_peak,
        "dispersion_shift": pred_peak - ex_peak,
        "peak_amplitude": y_peak / r_peak, "peak_amplitude_exact": ex_val / ex_peak,
        "peak_amplitude_predicted": pred_val / pred_peak,
        "leading_edge": edge, "leading_edge_theory": vp * t,
        "leading_edge_error": (edge - vp * t) / (vp * t),
        "leading_edge_exact_continuum": ex_edge, "leading_edge_predicted": pred_edge,
        "column_offset": float(np.hypot(*run.x0[col[0], :2])),
    }


def measure_s_ray(run, frame, angle_deg=45.0):
    """S peak along the ray at angle_deg from the load axis in the plane y ~ 0.

    45 degrees is used because there the far-field SV pulse of a vertical
    surface force is an undistorted copy of F: by reciprocity its amplitude is
    the free-surface response u_z to an incident plane SV wave, and at 45
    degrees 1/vs^2 - 2p^2 = 0, so that response is real (sqrt 2 per unit
    incident amplitude, twice the full-space value). At the other angles
    between the critical angle (32.4 degrees) and 90 degrees it is complex: the
    pulse is mixed with its Hilbert transform and its peak moves. Below 32.4
    degrees the radiation is weaker and it vanishes on the axis. 45 degrees also
    lies in the strong SV lobe beyond the critical angle (Miller & Pursey 1954)."""
    t = float(run.times[frame])
    th = math.radians(angle_deg)
    er = np.array([math.sin(th), 0.0, math.cos(th)])
    et = np.array([math.cos(th), 0.0, -math.sin(th)])
    p = run.plane_y0()
    xz = run.x0[p][:, [0, 2]]
    ang = np.arctan2(xz[:, 0], xz[:, 1])
    near = np.abs(ang - th) < math.radians(12)  # a band around the ray is enough
    u = run.displacement(frame)[p][near]
    interp = CloughTocher2DInterpolator(xz[near], u[:, [0, 2]])
    y0 = float(run.x0[p[0], 1])
    lo, hi = 0.8 * run.vs * (t - run.T), run.vp * (t - run.T / 2)
    R = np.arange(lo, hi, run.d / 8)
    uxz = interp(np.column_stack([R * er[0], R * er[2]]))
    keep = np.all(np.isfinite(uxz), axis=1)
    R, uxz = R[keep], uxz[keep]
    R3 = np.hypot(R, y0)
    y = R3 * (uxz @ et[[0, 2]])
    sign = 1.0 if y.max() > -y.min() else -1.0
    c0, shift = _branch_shift(run, t, er, et)
    c_lat = run.vs if c0 is None else c0
    r_peak, y_peak = fit_peak(R3, y, c_lat * run.T / 4, sign)
    theory = run.vs * (t - run.T / 2)
    pred = c_lat * (t - run.T / 2) + shift
    return {
        "angle_deg": angle_deg, "peak_radius": r_peak, "peak_theory": theory,
        "peak_error": (r_peak - theory) / theory,
        "speed_measured": r_peak / (t - run.T / 2),
        "lattice_speed": c_lat, "dispersion_shift": shift,
        "peak_predicted": pred, "peak_error_predicted": (r_peak - pred) / pred,
        "near_field_shift_fullspace": _stokes_transverse_shift(c_lat, run.vp, t, run.T, th),
        "polarity": sign, "peak_value": y_peak / r_peak,
    }


def rayleigh_depth_factor(kz, vp, vs):
    """u_z(z)/u_z(0) of a plane Rayleigh wave (wavenumber k) at depth z."""
    c = rayleigh_speed(vp, vs)
    q, s = math.sqrt(1 - (c / vp) ** 2), math.sqrt(1 - (c / vs) ** 2)
    b = 2.0 / (1.0 + s * s)
    return (np.exp(-q * kz) - b * np.exp(-s * kz)) / (1.0 - b)


def _exact_trace_parts(run, t, x, parts=5):
    """The exact surface trace at time t split by emission time: the load rate
    F' times a piecewise-linear partition of unity over [0, T] with nodes s_j.
    Returns (s_j, traces [parts, len(x)]); the traces sum to the exact trace."""
    c = lamb_constants(run.vp, run.vs, run.rho)
    T, F0 = run.T, run.F0
    w0 = math.pi / T
    nodes = np.linspace(0.0, T, parts)
    step = nodes[1] - nodes[0]
    sg = np.linspace(0.0, T, 2001)
    out = np.zeros((parts, len(x)))
    for j, sj in enumerate(nodes):
        # scalar lambdas: quad calls g a few hundred thousand times
        g = lambda s, sj=sj: F0 * w0 * math.cos(w0 * s) * max(0.0, 1.0 - abs(s - sj) / step)
        gv = F0 * w0 * np.cos(w0 * sg) * np.maximum(0.0, 1.0 - np.abs(sg - sj) / step)
        cum = np.concatenate([[0.0], np.cumsum(np.diff(sg) * 0.5 * (gv[1:] + gv[:-1]))])
        g_int = lambda s, cum=cum: float(np.interp(s, sg, cum))
        for i, xi in enumerate(x):
            out[j, i] = _convolve(t, xi, c, g, g_int, T) / (c.G * xi)
    return nodes, out


def measure_surface(run, frame):
    t = float(run.times[frame])
    cR, T, d = run.c_R, run.T, run.d
    row = run.surface_row()
    x = run.x0[row, 0]
    uz = run.displacement(frame)[row, 2]
    win = (x >= max(cR * (t - 2 * T), 2 * d)) & (x <= cR * (t + T))
    # exact trace on a fine grid from 0 to beyond the P front (zero outside
    # [c_R (t - T), vp t]) so that the depth filter below sees the whole pulse
    h = d / 5
    xf = np.arange(h, run.vp * t + 2 * d, h)
    busy = xf >= cR * (t - T) - d
    s_emit, parts_busy = _exact_trace_parts(run, t, xf[busy])
    parts = np.zeros((len(s_emit), len(xf)))
    parts[:, busy] = parts_busy
    wf = parts.sum(axis=0)
    inwin = (xf >= x[win].min()) & (xf <= x[win].max())
    sign = 1.0 if wf[inwin].max() > -wf[inwin].min() else -1.0
    ex_x, ex_val = fit_peak(xf[inwin], wf[inwin], 3 * h, sign)
    # receivers and source at depth d/2: Rayleigh-mode factor per wavenumber
    zr, zs = float(run.x0[row[0], 2]), run.source_depth()
    n = 4 * len(xf)
    k = 2 * math.pi * np.fft.rfftfreq(n, h)
    H = rayleigh_depth_factor(k * zr, run.vp, run.vs) * rayleigh_depth_factor(k * zs, run.vp, run.vs)
    wd = np.fft.irfft(np.fft.rfft(wf, n) * H, n)[: len(xf)]
    dx_, d_val = fit_peak(xf[inwin], wd[inwin], 3 * h, sign)
    r_peak, y_peak = fit_peak(x[win], uz[win], cR * T / 4, sign)
    w_at = np.interp(x[win], xf, wf)
    wd_at = np.interp(x[win], xf, wd)
    rms = lambda a, b: float(np.sqrt(np.mean((a - b) ** 2)))
    # The lattice Rayleigh wave: branch w(k) and surface amplitude of the sc
    # MCA half-space (mdca_tools.lattice_dispersion.sc_surface_branch; surface
    # automata with their missing bonds). At fixed t each wavenumber k of the
    # Rayleigh field is (mode shape at source x at receiver) / w times the load
    # history seen through exp(-i w (t - s)). So the exact trace is filtered by
    # A(k)/A(0), A = |phi_z(top)|^2 / w (constant in the continuum up to the
    # depth factor, which this replaces), and each part of the load, emitted
    # at s, by the phase exp(-i (w(k) - c_R k)(t - s)); wavenumbers beyond the
    # zone edge do not exist on the lattice. No estimate without rotation: that
    # medium has no Rayleigh wave (see tests/test_lamb_simulation.py).
    pred = None
    if run.packing == "cubic" and run.mode == "independent":
        sb = np.linspace(0.1, math.pi, 40)
        wb, uz_top = sc_surface_branch(sb, d, run.rho, run.G, run.lam, run.mode, top_uz=True)
        A = uz_top / wb
        h0 = (rayleigh_depth_factor(sb[0] / d * zr, run.vp, run.vs)
              * rayleigh_depth_factor(sb[0] / d * zs, run.vp, run.vs))
        gain = np.interp(k * d, np.r_[0.0, sb], np.r_[1.0, A / A[0] * h0])
        # the full-space point load is shared by the four automata around the
        # axis at x, y = +-d/2: form factor cos(k_x d/2) cos(k_y d/2)
        gain = gain * np.cos(0.5 * k * d)
        om = cR * k * np.interp(k * d, np.r_[0.0, sb], np.r_[1.0, wb / (sb / d) / cR])  # c - c_R is O(kd)
        # each part of the load has travelled for its own time t - s_j
        spec = sum(np.fft.rfft(pj, n) * np.exp(-1j * (om - cR * k) * (t - sj))
                   for sj, pj in zip(s_emit, parts))
        wp = np.fft.irfft(np.where(k * d <= math.pi, spec * gain, 0.0), n)[: len(xf)]
        # sampled at the automata and through the same estimator as the measurement
        wp_at = np.interp(x[win], xf, wp)
        p_x, p_val = fit_peak(x[win], wp_at, cR * T / 4, sign)
        # where the predicted pulse is within 10 % of its peak: a 10 % shape
        # error can put the maximum anywhere in there
        top = np.flatnonzero(sign * wp >= 0.9 * sign * p_val)
        j = int(np.argmin(np.abs(xf[top] - p_x)))
        run_ = np.split(top, np.flatnonzero(np.diff(top) > 1) + 1)
        band = next(r for r in run_ if top[j] in r)
        pred = {"peak_x_predicted": p_x, "peak_value_predicted": p_val,
                "dispersion_shift": p_x - ex_x,
                "peak_band_predicted": [float(xf[band[0]]), float(xf[band[-1]])],
                "rms_norm_predicted": rms(uz[win], wp_at) / abs(p_val)}
    out = {
        "window": [float(x[win].min()), float(x[win].max())],
        "peak_x": r_peak, "peak_x_exact": ex_x, "peak_x_theory_cR": cR * (t - T / 2),
        "peak_error": (r_peak - ex_x) / ex_x,
        "peak_value": y_peak, "peak_value_exact": ex_val, "amplitude_ratio": y_peak / ex_val,
        "max_abs_in_rayleigh_support": float(np.max(np.abs(uz[(x >= cR * (t - T)) & (x <= cR * t)]))),
        "rms_norm": rms(uz[win], w_at) / abs(ex_val),
        "rms_exact_norm": float(np.sqrt(np.mean(w_at**2)) / abs(ex_val)),
        "receiver_depth": zr, "source_depth": zs,
        "peak_x_exact_depth": dx_, "peak_value_exact_depth": d_val,
        "depth_factor_peak": d_val / ex_val,
        "amplitude_ratio_depth": y_peak / d_val,
        "rms_norm_depth": rms(uz[win], wd_at) / abs(d_val),
        "peak_x_predicted": None, "peak_value_predicted": None, "dispersion_shift": None,
        "peak_band_predicted": None, "rms_norm_predicted": None, "amplitude_ratio_predicted": None,
        "polarity": sign,
        "_x": x, "_uz": uz, "_xf": xf, "_wf": wf, "_wd": wd,
    }
    if pred is not None:
        out.update(pred)
        out["amplitude_ratio_predicted"] = y_peak / pred["peak_value_predicted"]
        out["_wp"] = wp
    return out


def measure_receivers(run, radii=(0.05, 0.10, 0.15)):
    """Surface time traces u_z(t) at the given distances (linear interpolation
    between the two surface automata around r) against the exact solution."""
    dt = float(np.median(np.diff(run.times))) if len(run.times) > 1 else float("inf")
    T, cR = run.T, run.c_R
    if dt > T / 4:
        return {"skipped": f"frame interval {dt * 1e6:.3g} us > T/4: too coarse for a {T * 1e6:.3g} us pulse"}
    row = run.surface_row()
    x = run.x0[row, 0]
    out = {"frame_interval": dt, "coarse": dt > T / 10}
    for r in radii:
        key = f"r={r * 100:g}cm"
        if not (x[0] <= r <= x[-1]) or r / cR + T > run.times[-1]:
            out[key] = {"skipped": "outside the specimen or the Rayleigh pulse not complete by the end"}
            continue
        j = int(np.searchsorted(x, r)) - 1
        a = (r - x[j]) / (x[j + 1] - x[j])
        i0, i1 = row[j], row[j + 1]
        pz = run.g["position/value"][:, sorted([i0, i1]), 2]
        if i0 > i1:
            pz = pz[:, ::-1]
        u = (1 - a) * (pz[:, 0] - run.x0[i0, 2]) + a * (pz[:, 1] - run.x0[i1, 2])
        ts = run.times
        ex = lamb_sine_dome_surface_w(ts, r, run.vp, run.vs, run.rho, run.F0, T)
        tf = np.linspace(r / cR - T, r / cR + 2 * T, 601)
        exf = lamb_sine_dome_surface_w(tf, r, run.vp, run.vs, run.rho, run.F0, T)
        sign = 1.0 if exf.max() > -exf.min() else -1.0
        te, ve = fit_peak(tf, exf, (tf[1] - tf[0]) * 3, sign)
        w = (ts >= r / cR - T) & (ts <= r / cR + 2 * T)  # may end at the last frame
        tsim, vsim = fit_peak(ts[w], u[w], 0.6 * dt, sign)
        out[key] = {
            "peak_time": tsim, "peak_time_exact": te, "peak_value": vsim, "peak_value_exact": ve,
            "amplitude_ratio": vsim / ve,
            "rms_norm": float(np.sqrt(np.mean((u[w] - ex[w]) ** 2)) / abs(ve)),
        }
    return out


def analyse(run, frame=-1, receivers=True):
    frame = run.frame_index(frame)
    with warnings.catch_warnings():
        # quad in mdca_tools.lamb reports round-off near the P and S arrivals
        # of the exact trace at the 1e-11 level it asks for; harmless here
        warnings.simplefilter("ignore", IntegrationWarning)
        return _analyse(run, frame, receivers)


def _analyse(run, frame, receivers):
    res = {
        "file": run.path, "frame": frame, "time": float(run.times[frame]),
        "mode": run.mode, "packing": run.packing, "d": run.d,
        "vp": run.vp, "vs": run.vs, "c_R": run.c_R, "F0": run.F0, "T": run.T,
        "p_axis": measure_p_axis(run, frame),
        "s_ray": measure_s_ray(run, frame),
        "surface": measure_surface(run, frame),
    }
    if receivers:
        res["receivers"] = measure_receivers(run)
    return res


# --- report -----------------------------------------------------------------

def format_table(res):
    """A readable table: theory, prediction with the known corrections, measured."""
    p, s, su = res["p_axis"], res["s_ray"], res["surface"]

    def num(v, scale, fmt="10.2f"):
        return f"{v * scale:{fmt}}" if v is not None else f"{'-':>10s}"

    def err(m, ref):
        return f"{(m - ref) / ref * 100:+9.2f}%" if ref is not None else f"{'-':>10s}"

    rows = [  # (name, scale, theory, predicted, measured)
        ("P peak radius, axis [mm]", 1e3, p["peak_theory"], p["peak_predicted"], p["peak_radius"]),
        ("P leading edge 5% [mm]", 1e3, p["leading_edge_theory"], p["leading_edge_predicted"], p["leading_edge"]),
        ("P peak u_z [nm]", 1e9, p["peak_amplitude_exact"], p["peak_amplitude_predicted"], p["peak_amplitude"]),
        (f"S peak radius, {s['angle_deg']:g} deg [mm]", 1e3, s["peak_theory"], s["peak_predicted"], s["peak_radius"]),
        ("S speed from the peak [m/s]", 1.0, res["vs"], s["lattice_speed"], s["speed_measured"]),
        ("Rayleigh peak x [mm]", 1e3, su["peak_x_exact"], su["peak_x_predicted"], su["peak_x"]),
        ("Rayleigh peak u_z [nm]", 1e9, su["peak_value_exact"], su["peak_value_predicted"], su["peak_value"]),
    ]
    out = [f"Lamb analysis of {res['file']}: frame {res['frame']}, t = {res['time'] * 1e6:.3f} us, "
           f"{res['packing']} packing, rotation {res['mode']}, d = {res['d'] * 1e3:g} mm",
           f"{'quantity':30s}{'theory':>10s}{'predicted':>10s}{'measured':>10s}{'err(th)':>10s}{'err(pred)':>10s}"]
    for name, k, th, pr, me in rows:
        out.append(f"{name:30s}{num(th, k)}{num(pr, k)}{num(me, k)}{err(me, th)}{err(me, pr)}")
    pr = su["rms_norm_predicted"]
    out += [
        f"surface RMS difference / exact peak over x = {su['window'][0] * 1e3:.1f}..{su['window'][1] * 1e3:.1f} mm: "
        f"{su['rms_norm']:.3f} (vs exact at depth d/2: {su['rms_norm_depth']:.3f}"
        + (f", vs predicted: {pr:.3f}" if pr is not None else "")
        + f"; the exact trace itself: {su['rms_exact_norm']:.3f})",
        f"Rayleigh amplitude ratio {su['amplitude_ratio']:.3f} (vs exact at depth: {su['amplitude_ratio_depth']:.3f}); "
        f"max |u_z| on the exact pulse support / exact peak: {su['max_abs_in_rayleigh_support'] / abs(su['peak_value_exact']):.3f}",
        "theory: far field c (t - T/2) and c t, exact axis and surface solutions; predicted: P exact axis solution",
        "with the load dispersed by the lattice P branch; S at the lattice long-wave speed + dispersion shift "
        f"({s['dispersion_shift'] * 1e3:+.2f} mm; full-space near-field estimate {s['near_field_shift_fullspace'] * 1e3:+.2f} mm "
        "not included);",
        f"Rayleigh: exact at depth: source and receivers at {su['source_depth'] * 1e3:g}/"
        f"{su['receiver_depth'] * 1e3:g} mm (peak factor {su['depth_factor_peak']:.3f}); predicted: exact filtered "
        + (f"by the lattice Rayleigh branch (shift {su['dispersion_shift'] * 1e3:+.2f} mm, amplitude "
           f"{su['peak_value_predicted'] / su['peak_value_exact']:.3f} of exact)."
           if su["dispersion_shift"] is not None else "- (no rotation: no Rayleigh wave)."),
    ]
    rec = res.get("receivers")
    if rec is not None:
        if "skipped" in rec:
            out.append(f"surface receivers: skipped ({rec['skipped']})")
        else:
            note = " (coarse: peak times and amplitudes are sampled)" if rec["coarse"] else ""
            out.append(f"surface receivers, frame interval {rec['frame_interval'] * 1e6:.3g} us{note}:")
            for k, v in rec.items():
                if not isinstance(v, dict):
                    continue
                if "skipped" in v:
                    out.append(f"  {k}: skipped ({v['skipped']})")
                else:
                    out.append(f"  {k}: peak at {v['peak_time'] * 1e6:.2f} us (exact {v['peak_time_exact'] * 1e6:.2f}),"
                               f" amplitude ratio {v['amplitude_ratio']:.3f}, RMS/peak {v['rms_norm']:.3f}")
    return "\n".join(out)


def plot_plane(run, frame, path, res=None):
    """|v| (or |u| without velocities) in the plane y ~ 0, depth downwards, with
    the predicted P, S fronts, the Rayleigh front and the head-wave cone."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    from scipy.interpolate import griddata

    frame = run.frame_index(frame)
    t = float(run.times[frame])
    p = run.plane_y0()
    v = run.velocity(frame)
    label = "|v| [m/s]"
    if v is None:
        v, label = run.displacement(frame), "|u| [m]"
    mag = np.linalg.norm(v[p], axis=1)
    xz = run.x0[p][:, [0, 2]]
    h = run.d / 2
    gx = np.arange(0, xz[:, 0].max() + h, h)
    gz = np.arange(0, xz[:, 1].max() + h, h)
    img = griddata(xz, mag, tuple(np.meshgrid(gx, gz)), method="nearest")
    vmax = np.percentile(mag, 99.9)
    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=100)
    im = ax.imshow(np.clip(img, vmax * 1e-3, None), origin="upper", cmap="viridis",
                   extent=[0, gx[-1] + h / 2, gz[-1] + h / 2, 0],
                   norm=LogNorm(vmin=vmax * 1e-3, vmax=vmax), interpolation="nearest")
    fig.colorbar(im, ax=ax, label=label, shrink=0.85)
    a = np.linspace(0, math.pi / 2, 200)
    for c, name, style in ((run.vp, "P", "w--"), (run.vs, "S", "r--")):
        ax.plot(c * t * np.sin(a), c * t * np.cos(a), style, lw=1, label=f"{name} front {c * t * 1e3:.1f} mm")
    c_lat = res["s_ray"]["lattice_speed"] if res else None
    if c_lat and abs(c_lat / run.vs - 1) > 0.01:  # e.g. sqrt 2 vs without rotation
        ax.plot(c_lat * t * np.sin(a), c_lat * t * np.cos(a), "r:", lw=1.2,
                label=f"S front at the lattice speed {c_lat:.0f} m/s")
    ic = math.asin(run.vs / run.vp)
    rs = run.vs * t
    ax.plot([run.vp * t, rs * math.sin(ic)], [0, rs * math.cos(ic)], "m-", lw=1,
            label=f"head wave ({math.degrees(ic):.1f}° to the surface)")
    ax.plot([run.c_R * t], [0], "v", color="orange", ms=9, clip_on=False, zorder=5,
            label=f"Rayleigh front {run.c_R * t * 1e3:.1f} mm")
    ax.set_xlim(0, gx[-1] + h / 2)
    ax.set_ylim(gz[-1] + h / 2, 0)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("depth z [m]")
    ax.set_title(f"mdca Lamb: {run.packing}, rotation {run.mode}, t = {t * 1e6:.2f} µs, "
                 f"plane y = {run.x0[p[0], 1] * 1e3:g} mm", fontsize=9)
    ax.legend(loc="lower left", fontsize=7, framealpha=0.6)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items() if not k.startswith("_")}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return o


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m mdca_tools.lamb_analysis", description=__doc__.split("\n")[0])
    ap.add_argument("file")
    ap.add_argument("--frame", type=int, default=-1)
    ap.add_argument("--json", help="write the numbers to this JSON file")
    ap.add_argument("--plot", help="write a PNG of |v| in the plane y ~ 0")
    ap.add_argument("--F0", type=float, help="load amplitude in N (default: from the scenario)")
    ap.add_argument("--T", type=float, help="sine-dome duration in s (default: from the scenario)")
    ap.add_argument("--no-receivers", action="store_true", help="skip the surface time traces")
    a = ap.parse_args(argv)
    with LambRun(a.file, a.F0, a.T) as run:
        res = analyse(run, a.frame, receivers=not a.no_receivers)
        print(format_table(res))
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(_jsonable(res), fh, indent=2)
        if a.plot:
            plot_plane(run, a.frame, a.plot, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
