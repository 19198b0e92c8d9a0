"""Reduced Lamb problem (docs/theory.md §5) run through mdca and compared with theory.

A quarter block of 56^3 cubic automata (d = 2.5 mm, 0.14 m) with the paper's load
(10 kN full-space vertical force, 5 us sine dome) run to t = 20 us, so that the P
front (vp t = 0.119 m) stays inside the block and nothing reflected from the
far faces reaches the regions measured. Run once with own rotation
("independent") and once without rotation ("none", the paper's failure case).

Needs the release binary: MDCA_BIN, default <repo>/target/release/mdca
(`cargo build --release`; `cargo test --release` sets MDCA_BIN itself).

Where the tolerances come from (t = 20 us, d = 2.5 mm; the numbers are what
mdca_tools.lamb_analysis computes):

* P on the axis. Far-field theory vp (t - T/2) = 104.1 mm is moved by two
  effects of the same size, so the prediction models both instead of widening
  the tolerance: the near field (exact half-space axis solution,
  mdca_tools.lamb_axis: -2.4 mm; near-field/P ratio ~ 2 vp T/(pi R) = 0.18) and
  the lattice dispersion of the sc P branch at the pulse scale (docs/theory.md §4.5:
  the 29.8 mm pulse is 12 d, c/vp = 0.975 at kd = 0.52), applied to the load
  history on its way along the axis (a further -1.6 mm; the two interact, the
  sum of the separate shifts would be -4.9 mm, 0.9 mm too far). The 1-D model
  reproduces a periodic-bar lattice run to 0.004 mm and a full-space point-load
  lattice run to 0.11 mm. What is left out is second order: the source is a
  cell of size d, not a point ((d/2)^2/(vp T) = 0.05 mm), and the oblique
  Cagniard paths disperse slightly differently from the vertical P branch
  (<= 0.11 mm in the full-space check). Both are sampled at the same radii with
  the same estimator, which cancels the sampling bias. Tolerance 0.2 d = 0.5 mm
  (the naive prediction is 3.9 mm away). Same for the 5 % leading edge, which
  the lattice moves *outwards* (Airy precursor, +3.9 mm: no lattice signal is
  faster than vp, but the front of a kinked pulse spreads as (r d^2)^(1/3)).
  Peak amplitude within 3 %: parabola fit to a 12 d pulse sampled at d, ~1 %.
* S at 45 degrees (the angle where the far-field SV pulse of a vertical surface
  force is undistorted; see lamb_analysis.measure_s_ray). Prediction: lattice
  long-wave speed x (t - T/2) plus the dispersion shift of the SV branch along
  [101] (+2.1 mm: own rotation makes shear waves faster at short wavelengths,
  c/vs = 1.021 at kd = 0.52); checked against a full-space lattice run to
  0.17 mm. Not modelled: the near field and head wave of the half-space at
  finite R, O(c T / R). The full-space Stokes near field gives -0.40 mm; a run at
  d = 1.25 mm (dispersion +0.10 mm) measured -0.80 mm for the half-space, i.e.
  twice the Stokes value (the static transverse field of Boussinesq at 45 deg
  is 2.44 times Kelvin's while the far field is 2 times). Tolerance
  0.2 d + 2 |Stokes shift| = 1.3 mm. (The full-size run at 40 us leaves -1.3 mm
  where this rule allows 0.9 mm, so part of the offset grows with distance;
  it is reported, not covered here.)
* Surface. The exact trace has a cusp at x = c_R t; its Rayleigh pulse is
  14.8 mm = 5.9 d long, and the measured pulse runs 5 mm ahead of it at 0.58 of
  its amplitude (RMS difference 0.34 of the exact peak). That is the lattice:
  the Rayleigh branch of the sc MCA half-space (lattice_dispersion.
  sc_surface_branch, surface automata with their missing bonds; c_R at long
  waves, +5 % at kd = 0.52, +13 % at kd = 1) and its surface amplitude
  |phi_z|^2/w (short waves are excited and seen less than in the continuum),
  with the 2x2-automaton form factor of the shared load. The prediction filters
  the exact trace by both. What it leaves out is not derived: coupling to bulk
  modes where the Rayleigh branch meets the shear branch (kd >~ 1), body waves
  filtered as if they were Rayleigh waves (a few per cent of the pulse). The
  tolerances are therefore bounds from a resolution study rather than
  derived: with d = 1.25 mm the same comparison leaves RMS 0.055 and a 7 %
  lower peak, with d = 2.5 mm 0.081 and 16 % (both converge with d); we ask
  RMS <= 0.1 of the predicted peak, amplitude within 20 % and the peak inside
  the band where the prediction is within 10 % of its maximum (10 % shape
  error moves the maximum anywhere in there).
* No rotation: the long-wave limit is rho u'' = 2G lap u + lambda grad div u
  (docs/theory.md §2.6), S at sqrt 2 vs, same S tolerance rule. Its free surface
  (traction 2G du_x/dz) has no Rayleigh wave: the secular equation reduces to
  X^2 - 3X + 3 - kappa = 0 (X = c^2/2vs^2, kappa = 2vs^2/vp^2 = 0.575), whose
  discriminant 4 kappa - 3 < 0. So on the support of the exact Rayleigh pulse
  only body waves remain, a few per cent of the Rayleigh pulse (docs/theory.md §5.4):
  below 10 % of the exact peak, and the trace explains < 20 % of the exact
  trace's energy (RMS difference >= 0.9 RMS of the exact trace).
"""

import math

import pytest

from lamb_runs import MDCA, reduced_lamb
from record import record

D = 2.5e-3


@pytest.fixture(scope="module", autouse=True)
def _binary():
    if not MDCA.is_file():
        pytest.skip(f"mdca binary not found at {MDCA}: run `cargo build --release` or set MDCA_BIN")


def _result(mode):
    return reduced_lamb(mode)


def _report(res, *keys):
    return ", ".join(f"{k} = {res[k]!r}" for k in keys)


# ---------------------------------------------------------------- rotation ---

def test_p_peak_on_axis():
    p = _result("independent")["p_axis"]
    assert abs(p["peak_radius"] - p["peak_predicted"]) <= 0.2 * D, _report(
        p, "peak_radius", "peak_predicted", "peak_exact_continuum", "peak_theory")
    assert abs(p["peak_amplitude"] / p["peak_amplitude_predicted"] - 1) <= 0.03, _report(
        p, "peak_amplitude", "peak_amplitude_predicted")
    record("lamb-reduced.p-peak-radius", "reduced Lamb (cubic, d = 2.5 mm, 20 µs): P peak radius on the axis",
           p["peak_radius"], p["peak_predicted"], "exact half-space axis solution with the sc P-branch dispersion",
           "m", 0.2 * D / p["peak_predicted"],
           f"continuum far field vp(t − T/2) = {p['peak_theory'] * 1e3:.2f} mm; tolerance 0.2 d")
    record("lamb-reduced.p-peak-amplitude", "reduced Lamb: P peak amplitude on the axis",
           p["peak_amplitude"], p["peak_amplitude_predicted"],
           "exact half-space axis solution with the sc P-branch dispersion", "m", 0.03,
           "parabola through a 12 d pulse sampled at d: about 1 %")


def test_p_leading_edge():
    p = _result("independent")["p_axis"]
    assert abs(p["leading_edge"] - p["leading_edge_predicted"]) <= 0.2 * D, _report(
        p, "leading_edge", "leading_edge_predicted", "leading_edge_theory")
    record("lamb-reduced.p-leading-edge", "reduced Lamb: P front (5 % leading edge) on the axis",
           p["leading_edge"], p["leading_edge_predicted"],
           "exact half-space axis solution with the sc P-branch dispersion (Airy precursor)", "m",
           0.2 * D / p["leading_edge_predicted"], f"continuum vp·t = {p['leading_edge_theory'] * 1e3:.2f} mm")


def _check_s(res, c_expected, case):
    s = res["s_ray"]
    assert abs(s["lattice_speed"] / c_expected - 1) < 1e-3, _report(s, "lattice_speed")
    tol = 0.2 * D + 2 * abs(s["near_field_shift_fullspace"])
    assert abs(s["peak_radius"] - s["peak_predicted"]) <= tol, _report(
        s, "peak_radius", "peak_predicted", "peak_theory", "near_field_shift_fullspace")
    record(f"lamb-reduced.s-peak-radius-{case.replace(' ', '-')}", f"reduced Lamb, {case}: S peak radius at 45°",
           s["peak_radius"], s["peak_predicted"], "lattice long-wave speed with the sc SV-branch dispersion",
           "m", tol / s["peak_predicted"],
           f"continuum c(t − T/2) = {s['peak_theory'] * 1e3:.2f} mm; tolerance 0.2 d + twice the Stokes near field")
    return s


def test_s_peak_at_45_degrees():
    res = _result("independent")
    _check_s(res, res["vs"], "own rotation")


def test_rayleigh_peak_position():
    su = _result("independent")["surface"]
    lo, hi = su["peak_band_predicted"]
    assert lo <= su["peak_x"] <= hi, _report(
        su, "peak_x", "peak_x_predicted", "peak_band_predicted", "peak_x_exact")
    record("lamb-reduced.rayleigh-peak-x", "reduced Lamb: Rayleigh peak position on the surface",
           su["peak_x"], su["peak_x_predicted"], "exact Lamb trace filtered by the sc surface branch (Bloch model)",
           "m", max(hi - su["peak_x_predicted"], su["peak_x_predicted"] - lo) / su["peak_x_predicted"],
           f"exact continuum {su['peak_x_exact'] * 1e3:.2f} mm; band: the prediction within 10 % of its maximum")


def test_rayleigh_amplitude():
    su = _result("independent")["surface"]
    assert abs(su["amplitude_ratio_predicted"] - 1) <= 0.2, _report(
        su, "peak_value", "peak_value_predicted", "peak_value_exact")
    record("lamb-reduced.rayleigh-amplitude", "reduced Lamb: Rayleigh peak u_z on the surface",
           su["peak_value"], su["peak_value_predicted"],
           "exact Lamb trace filtered by the sc surface branch (Bloch model)", "m", 0.2,
           f"a bound, not derived (bulk-mode coupling is not modelled); exact continuum "
           f"{su['peak_value_exact'] * 1e9:.1f} nm")


def test_surface_trace_shape():
    su = _result("independent")["surface"]
    assert su["rms_norm_predicted"] <= 0.1, _report(su, "rms_norm_predicted", "rms_norm", "rms_exact_norm")
    record("lamb-reduced.rayleigh-rms", "reduced Lamb: RMS of run − prediction on the surface / predicted peak",
           su["rms_norm_predicted"], 0.0, "exact Lamb trace filtered by the sc surface branch (Bloch model)", "",
           0.1, f"a bound, not derived; against the exact continuum trace {su['rms_norm']:.3f}")


# ------------------------------------------------------------- no rotation ---

def test_no_rotation_s_at_sqrt2_vs():
    res = _result("none")
    s = _check_s(res, math.sqrt(2) * res["vs"], "no rotation")
    # and clearly not at vs: the paper's finding
    assert s["speed_measured"] / res["vs"] > 1.35, _report(s, "speed_measured")


def test_no_rotation_no_rayleigh_pulse():
    su = _result("none")["surface"]
    peak = abs(su["peak_value_exact"])
    assert su["max_abs_in_rayleigh_support"] <= 0.1 * peak, _report(
        su, "max_abs_in_rayleigh_support", "peak_value_exact")
    assert su["rms_norm"] >= 0.9 * su["rms_exact_norm"], _report(su, "rms_norm", "rms_exact_norm")
    record("lamb-reduced.no-rotation-no-rayleigh", "reduced Lamb, no rotation: max |u_z| on the Rayleigh support / exact peak",
           su["max_abs_in_rayleigh_support"] / peak, 0.0,
           "secular equation of the no-rotation continuum: no real root (no Rayleigh wave)", "", 0.1,
           "body waves only")
