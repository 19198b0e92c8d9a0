"""The paper's claims, measured from mdca output files and compared with theory.

    python3 -m mdca_tools.validation RESULTS_DIR [--json out.json] [--md out.md] [--time 40e-6]
                                     [--record full-size.json]
    python3 -m mdca_tools.validation rust-table target/validation [--update|--check DOC]
    python3 -m mdca_tools.validation full-table validation/full-size.json (--update|--check) DOC

One row per claim: claim, scenario, measured, theory, error. Rows whose output
file is missing are kept as "pending" with the theory filled in, so the table
always lists every claim. Lamb numbers come from mdca_tools.lamb_analysis;
loading-diagram slopes from mdca_tools.loading. `rust-table` and `full-table` generate the
tables of docs/validation.md from the Rust tests' records and from the committed record of the
full-size runs; CI checks both.
"""

import argparse
import json
import math
import os
import sys
import tomllib
import warnings

import numpy as np
from scipy.integrate import IntegrationWarning

from . import loading, material
from .lamb import lamb_sine_dome_surface_w
from .lamb_analysis import LambRun, _jsonable, _text, analyse, fit_peak
from .rayleigh import rayleigh_speed

# paper steel (docs/theory.md §6)
RHO, VP, VS = 7800.0, 5950.0, 3190.0
G = RHO * VS**2
M = RHO * VP**2
LAM = M - 2 * G
NU = LAM / (2 * (LAM + G))
E = 2 * G * (1 + NU)
T40, TDOME = 40e-6, 5e-6
CR = rayleigh_speed(VP, VS)

# Loading tests: (scenario, claim, theory name, theory value)
LOADING = [
    ("simple_shear", "simple shear with rotation: slope G (paper Fig. 4 curve 1)", "G", G),
    ("simple_shear_norotation", "simple shear without rotation: slope 2G (paper Fig. 4 curve 2)", "2G", 2 * G),
    ("simple_shear_fcc", "simple shear, FCC with rotation: slope G", "G", G),
    ("uniaxial_tension", "uniaxial tension: slope E", "E", E),
    ("uniaxial_compression", "uniaxial compression: slope E", "E", E),
    ("uniaxial_strain", "uniaxial strain: slope λ+2G", "λ+2G", M),
]

# sc, cube inertia J = m d^2/6, c_t = G (docs/theory.md §4.5): J w^2 = 4 G d^3 + 2 k_t (1 - cos s)
C4_SC = math.sqrt(6.0) * VS

def _h5py():
    """h5py, imported on first use (the `analysis` extra), so that `--help` works without it."""
    import h5py

    return h5py


def c4_of_scenario(scen):
    """The micropolar speed c4 = √(c_t d²/(J/V)) along a cubic axis (docs/physics-notes.md),
    from the scenario's own keys (mdca_tools.material): the reference does not read what
    mdca derived (/parameters/derived)."""
    if scen.get("specimen", {}).get("packing") != "cubic":
        raise ValueError("c4 along an axis: a cubic packing")
    c = material.constants(scen.get("material", {}))
    rot = scen.get("rotation", {})
    if "c_t" in rot:
        c_t = material.quantity(rot["c_t"])
    else:
        # the bar analogy: Saint-Venant torsion of a square section, J_t = 0.1406 a⁴
        c_t = c["G"] if rot.get("moduli", "disc") == "disc" else 0.1406 * c["G"]
    per_volume = {"cube": 1 / 6, "sphere": 1 / 10}[rot.get("inertia", "cube")]  # J/(V ρ d²)
    return math.sqrt(c_t / (per_volume * c["rho"]))

def _row(claim, scenario, measured, theory, unit="", source="mdca run", note="", error=None):
    if error is None and measured is not None and theory not in (None, 0) and np.isfinite(measured):
        error = (measured - theory) / theory
    return {"claim": claim, "scenario": scenario, "measured": measured, "theory": theory,
            "error": error, "unit": unit, "source": source, "note": note}


def _pending(claim, scenario, theory, unit="", note=""):
    return _row(claim, scenario, None, theory, unit, "pending", note)


def _frame_near(run, t):
    return int(np.argmin(np.abs(run.times - t)))


def probe_receivers(path, probe="surface_receivers"):
    """u_z(t) of a points probe on the surface (sampled every step) against the
    exact Lamb trace convolved with the sine dome at r = |(x, y)| of each automaton.
    Returns {r: {peak, peak_exact, peak_time, peak_time_exact, rms_norm}} or None."""
    try:
        f = _h5py().File(path, "r")
    except OSError as e:  # e.g. still being written (locked)
        print(f"validation: cannot open {path}: {e}", file=sys.stderr)
        return None
    with f:
        st = f["parameters"].attrs.get("status", "completed")
        if (st.decode() if isinstance(st, bytes) else str(st)) != "completed":
            return None
        o = f.get(f"observables/{probe}")
        if o is None or "displacement" not in o:
            return None
        x0 = o["initial_position"][:]
        ts = o["displacement/time"][:]
        uz = o["displacement/value"][:, :, 2]
    with LambRun(path) as run:
        vp, vs, rho, F0, T = run.vp, run.vs, run.rho, run.F0, run.T
    cR = rayleigh_speed(vp, vs)
    out = {}
    dt = ts[1] - ts[0]
    for j in range(len(x0)):
        r = float(np.hypot(x0[j, 0], x0[j, 1]))
        if r / cR + 0.75 * T > ts[-1]:  # the Rayleigh peak (near r/c_R + T/2) must have passed
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IntegrationWarning)
            w = (ts >= r / vp) & (ts <= r / cR + 2 * T)  # may end at the last sample
            ex = lamb_sine_dome_surface_w(ts[w], r, vp, vs, rho, F0, T)
        sign = 1.0 if ex.max() > -ex.min() else -1.0
        te, ve = fit_peak(ts[w], ex, 2 * dt, sign)
        tm, vm = fit_peak(ts[w], uz[w, j], 2 * dt, sign)
        out[r] = {"peak": vm, "peak_exact": ve, "peak_time": tm, "peak_time_exact": te,
                  "rms_norm": float(np.sqrt(np.mean((uz[w, j] - ex) ** 2)) / abs(ve)),
                  "depth": float(x0[j, 2])}
    return out


def _cached_analysis(fn, t):
    """lamb_analysis.analyse at the frame nearest t, cached next to the file
    (the exact traces take a minute or two per run)."""
    cache = f"{fn}.analysis-{t * 1e6:g}us.json"
    if os.path.exists(cache) and os.path.getmtime(cache) > os.path.getmtime(fn):
        with open(cache) as fh:
            return json.load(fh)
    with LambRun(fn) as run:
        r = _jsonable(analyse(run, _frame_near(run, t), receivers=False))
    with open(cache, "w") as fh:
        json.dump(r, fh)
    return r


def lamb_rows(results, t=T40):
    rows = []
    res = {}
    for n in ("lamb", "lamb_fcc", "lamb_norotation", "lamb_fcc_norotation"):
        fn = os.path.join(results, n + ".h5")
        if os.path.exists(fn):
            res[n] = _cached_analysis(fn, t)
        else:
            print(f"validation: {n}.h5 not in {results}: Lamb rows pending", file=sys.stderr)

    tt = lambda n: res[n]["time"] if n in res else t
    for n, lab in (("lamb", "cubic"), ("lamb_fcc", "FCC")):
        r = res.get(n)
        tn = tt(n)
        if r is None:
            rows += [_pending(f"P front at 40 µs, {lab}, own rotation (leading edge 5 %)", n, VP * tn, "m"),
                     _pending(f"S pulse at 45°, {lab}, own rotation: speed vs", n, VS, "m/s"),
                     _pending(f"Rayleigh pulse peak on the surface, {lab}", n, None, "m")]
            continue
        p, s, su = r["p_axis"], r["s_ray"], r["surface"]
        # Only the sc lattice has a dispersion model (mdca_tools.lattice_dispersion); for the
        # other packings the "prediction" would be the continuum value, so it is not quoted.
        model = r.get("packing", "cubic") == "cubic"
        none = "no lattice dispersion model for this packing"
        rows += [
            _row(f"P front at {tn * 1e6:.0f} µs, {lab}, own rotation (leading edge 5 %, axis)", n,
                 p["leading_edge"], p["leading_edge_theory"], "m",
                 note=f"lattice prediction {p['leading_edge_predicted']:.4f} m (Airy precursor)" if model else none),
            _row(f"P peak on the axis, {lab}: vp(t − T/2)", n, p["peak_radius"], p["peak_theory"], "m",
                 note=f"exact half-space {p['peak_exact_continuum']:.4f}, "
                      + (f"with lattice dispersion {p['peak_predicted']:.4f}" if model else none)),
            _row(f"S peak at 45°, {lab}, own rotation: speed vs", n, s["speed_measured"], r["vs"], "m/s",
                 note=f"peak {s['peak_radius']:.4f} m vs vs(t − T/2) = {s['peak_theory']:.4f} m"
                      + (f"; lattice prediction {s['peak_predicted']:.4f} m" if model else "")),
            _row(f"Rayleigh pulse: peak x on the surface, {lab}", n, su["peak_x"], su["peak_x_exact"], "m",
                 note=f"c_R(t − T/2) = {su['peak_x_theory_cR']:.4f} m"),
            _row(f"Rayleigh pulse: peak u_z on the surface, {lab}", n, su["peak_value"], su["peak_value_exact"], "m",
                 note=f"ratio {su['amplitude_ratio']:.3f}; vs exact at depth d/2: {su['amplitude_ratio_depth']:.3f}"
                      + (f"; vs the sc lattice model (surface branch, no fitted parameter) {su['amplitude_ratio_predicted']:.3f}"
                         if su.get("amplitude_ratio_predicted") else "")),
        ]
    # surface receivers (probe every step; exact solution convolved with the sine dome)
    # lamb_receivers.h5 (lamb.toml run on to 56 us) also covers r = 15 cm
    rec = None
    for n in ("lamb_receivers", "lamb"):
        if os.path.exists(os.path.join(results, n + ".h5")):
            rec = probe_receivers(os.path.join(results, n + ".h5"))
            if rec:
                break
    for r0 in (0.05, 0.10, 0.15):
        hit = None if not rec else min(rec, key=lambda r: abs(r - r0))
        if hit is None or abs(hit - r0) > 0.01:
            rows.append(_pending(f"surface u_z peak at r = {r0 * 100:.0f} cm (exact Lamb ∗ sine dome)", "lamb_receivers",
                                 None, "m", note="needs the run to r/c_R + T (lamb_receivers: 56 us)"))
            continue
        v = rec[hit]
        rows.append(_row(f"surface u_z Rayleigh peak at r = {hit * 100:.2f} cm (exact Lamb ∗ sine dome), cubic", n,
                         v["peak"], v["peak_exact"], "m",
                         note=f"peak at {v['peak_time'] * 1e6:.2f} µs (exact {v['peak_time_exact'] * 1e6:.2f}); "
                              f"RMS/peak {v['rms_norm']:.3f}; receiver at depth {v['depth'] * 1e3:.2f} mm"))
    # packing independence with rotation
    if "lamb" in res and "lamb_fcc" in res:
        a, b = res["lamb"], res["lamb_fcc"]
        for key, sub, lab in (("p_axis", "peak_radius", "P peak radius"), ("s_ray", "peak_radius", "S peak radius"),
                              ("surface", "peak_x", "Rayleigh peak x"), ("surface", "peak_value", "Rayleigh peak u_z")):
            m1, m2 = a[key][sub], b[key][sub]
            rows.append(_row(f"packing independence with rotation: {lab}, FCC vs cubic", "lamb_fcc / lamb",
                             m2, m1, "m", note="theory: the same (isotropic long-wave limit); error = relative difference"))
    else:
        rows.append(_pending("packing independence with rotation: FCC vs cubic", "lamb_fcc / lamb", None))
    # no rotation: S at sqrt2 vs, no Rayleigh pulse
    for n, lab in (("lamb_norotation", "cubic"), ("lamb_fcc_norotation", "FCC")):
        r = res.get(n)
        if r is None:
            rows += [_pending(f"S without rotation at √2·vs, {lab}", n, math.sqrt(2) * VS, "m/s"),
                     _pending(f"no Rayleigh pulse without rotation, {lab}", n, 0.0)]
            continue
        s, su = r["s_ray"], r["surface"]
        rows.append(_row(f"S at 45° without rotation at √2·vs, {lab}", n, s["speed_measured"], math.sqrt(2) * r["vs"],
                         "m/s",
                         note=f"peak {s['peak_radius']:.4f} m"))
        ratio = su["max_abs_in_rayleigh_support"] / abs(su["peak_value_exact"])
        ref = None
        w = res.get("lamb" if lab == "cubic" else "lamb_fcc")
        if w:
            ref = w["surface"]["max_abs_in_rayleigh_support"] / abs(w["surface"]["peak_value_exact"])
        rows.append(_row(f"no Rayleigh pulse without rotation, {lab}: max|u_z| on the exact pulse support / exact peak",
                         n, ratio, 0.0, "", error=ratio,
                         note=(f"with rotation the same ratio is {ref:.3f}" if ref is not None else "")))
    return rows, res


def line_source_peak_delay(T, n=4001):
    """Delay t* of the peak of the 2D far-field pulse of a line source with a sine
    dome of duration T: the pulse is the half-order integral of F,
    int_0^t F(s) / sqrt(t - s) ds, so its peak comes at t - R/c = t* (> T/2)."""
    ts = np.linspace(0.0, 2.5 * T, n)
    s = np.linspace(0.0, T, n)
    F = np.sin(np.pi * s / T)
    best, tbest = -1.0, 0.0
    for t in ts[1:]:
        m = s < t
        if m.sum() < 2:
            continue
        # substitution s = t - q^2 removes the endpoint singularity: ds/sqrt(t-s) = 2 dq
        q = np.sqrt(t - s[m])
        v = float(np.trapezoid(F[m][::-1] * 2, q[::-1]))
        if v > best:
            best, tbest = v, t
    return tbest


def lamb2d_s_peak(path, t=T40, angle_deg=45.0):
    """Peak radius of sqrt(R) u_T (transverse to the ray at angle_deg from the
    load axis) in a 2D Lamb run (depth = +y), and the shear speed it implies
    through the line-source pulse delay. Returns dict or None."""
    from scipy.interpolate import CloughTocher2DInterpolator

    with _h5py().File(path, "r") as f:
        g = f["particles/automata"]
        if int(g.attrs.get("dimension_of_model", 3)) != 2 or "position" not in g:
            return None
        times = g["position/time"][:]
        k = int(np.argmin(np.abs(times - t)))
        x0 = g["initial_position"][:, :2]
        u = g["position/value"][k][:, :2] - x0
        der = f["parameters/derived"]
        c = material.from_file(f)
        vp, vs = c["vp"], c["vs"]
        mode = material.scenario_of(f)["rotation"]["mode"]
        d = float(der["automaton_size"][()])
        tk = float(times[k])
    th = math.radians(angle_deg)
    er, et = np.array([math.sin(th), math.cos(th)]), np.array([math.cos(th), -math.sin(th)])
    ang = np.arctan2(x0[:, 0], x0[:, 1])
    near = np.abs(ang - th) < math.radians(12)
    interp = CloughTocher2DInterpolator(x0[near], u[near])
    c_th = math.sqrt(2) * vs if mode == "none" else vs
    tstar = line_source_peak_delay(TDOME)
    R = np.arange(0.6 * c_th * (tk - 2 * TDOME), min(c_th * tk + 4 * d, 0.98 * vp * tk), d / 8)
    uu = interp(np.outer(R, er))
    keep = np.all(np.isfinite(uu), axis=1)
    R, uu = R[keep], uu[keep]
    y = np.sqrt(R) * (uu @ et)
    sign = 1.0 if y.max() > -y.min() else -1.0
    r_peak, _ = fit_peak(R, y, c_th * TDOME / 4, sign)
    return {"peak_radius": r_peak, "peak_theory": c_th * (tk - tstar), "speed": r_peak / (tk - tstar),
            "speed_theory": c_th, "mode": mode, "time": tk, "tstar": tstar}


def lamb2d_rows(results, t=T40):
    rows = []
    for n, lab in (("lamb_2d_hex_norotation", "no rotation: √2·vs"), ("lamb_2d_hex", "own rotation: vs")):
        fn = os.path.join(results, n + ".h5")
        vs = VS
        if os.path.exists(fn):
            with _h5py().File(fn, "r") as f:
                vs = material.from_file(f)["vs"]
        th = math.sqrt(2) * vs if "norotation" in n else vs
        r = lamb2d_s_peak(fn, t) if os.path.exists(fn) else None
        claim = f"2D close packing, {lab} (S peak at 45°, line-source pulse delay)"
        if r is None:
            rows.append(_pending(claim, n, th, "m/s"))
            continue
        rows.append(_row(claim, n, r["speed"], th, "m/s",
                         note=f"peak {r['peak_radius']:.4f} m at {r['time'] * 1e6:.1f} µs; "
                              f"expected c (t − t*) = {r['peak_theory']:.4f} m, t* = {r['tstar'] * 1e6:.2f} µs"))
    return rows


def loading_rows(results):
    rows = []
    for n, claim, tn, tv in LOADING:
        fn = os.path.join(results, n + ".h5")
        if not os.path.exists(fn):
            rows.append(_pending(claim, n, tv, "Pa"))
            if n == "uniaxial_tension":
                rows.append(_pending("uniaxial tension: ν from the lateral face", n, NU))
            continue
        with _h5py().File(fn, "r") as f:
            dg = loading.diagram(f)
            if dg is None:
                rows.append(_pending(claim, n, tv, "Pa", note="no driven face in the file"))
                continue
            name, val = loading.theory_modulus(f, dg)
            k = loading.fit_slope(dg["strain"], dg["stress"])
            note = f"{name} of the file's material; gauge {dg['gauge_length'] * 1e3:.2f} mm between layer centres"
            if n == "uniaxial_strain":
                c = material.from_file(f)
                layers = round(dg["gauge_length"] / float(f["particles/automata"].attrs["size"])) + 1
                note += (f"; the {layers}-layer lattice column's exact static slope is "
                         f"{loading.column_slope(c['G'], c['lam'], layers) / 1e9:.2f} GPa (end layers, docs/output.md)")
            if dg["kind"] == "shear" and name != "2G":
                note += "; the grips' boundary layers stiffen the diagram by G·c/(layers − 1) (tests/experiments.rs)"
            rows.append(_row(claim, n, k, val, "Pa", note=note))
            inner = loading.interior_shear(f, dg)
            if inner is not None:
                rows.append(_row(f"{n}: interior slope (layers ≥ 2 from the grips)", n, inner[0], val, "Pa"))
                if inner[1] is not None:
                    rows.append(_row(f"{n}: interior automaton rotation / (γ/2), sign included", n, inner[1], 1.0,
                                     note="θ_y = +γ/2 for u_x = γ z"))
            if dg["lateral"] is not None:
                nu = -loading.fit_slope(dg["strain"], dg["lateral"]["strain"])
                rows.append(_row(f"{n}: ν from the lateral face {dg['lateral']['face']}", n, nu,
                                 loading.poisson_theory(f)))
    return rows


def rotation_rows(results):
    """Rotation waves (paper Fig. 2): the plane wave's peak speed against c4 and its
    opposite-sign lobe; the point source's opposite-sign zone and its sign changes."""
    rows = []
    fn = os.path.join(results, "rotation_wave_plane.h5")
    claim = "plane longitudinal rotation wave (cosserat, α_c = 1e-5 G): peak speed = c4"
    if not os.path.exists(fn):
        rows.append(_pending(claim, "rotation_wave_plane", C4_SC, "m/s"))
    else:
        with _h5py().File(fn, "r") as f:
            o = f["observables/axis"]
            w = o["angular_velocity/value"][:, :, 0]
            t = o["angular_velocity/time"][:]
            x = o["initial_position"][:, 0]
            d = float(f["particles/automata"].attrs["size"])
            par = f["parameters"]
            key = "scenario_effective" if "scenario_effective" in par else "scenario"
            c4 = c4_of_scenario(tomllib.loads(_text(par[key][()])))

            def peak(v):
                i = min(max(int(np.argmax(v)), 1), len(v) - 2)
                a, b, c = v[i - 1], v[i], v[i + 1]
                return x[i] + 0.5 * d * (a - c) / (a - 2 * b + c)
            k0, k1 = len(t) // 4, len(t) - 1
            speed = (peak(w[k1]) - peak(w[k0])) / (t[k1] - t[k0])
            rows.append(_row(claim, "rotation_wave_plane", speed, c4, "m/s",
                             note="the pulse runs at the lattice group velocity, below c4 (tests/rotation_waves.rs)"))
            rows.append(_row("plane rotation wave keeps its sign: opposite lobe / peak at the last sample",
                             "rotation_wave_plane", float(-w[k1].min() / w[k1].max()), 0.0,
                             note="lattice dispersion: the exact lattice chain has the same lobe (tests/rotation_waves.rs)"))
    fn = os.path.join(results, "rotation_wave_spherical.h5")
    claim = "spherical rotation wave: zones of alternating sign (opposite zone / peak)"
    if not os.path.exists(fn):
        rows.append(_pending(claim, "rotation_wave_spherical", None))
    else:
        with _h5py().File(fn, "r") as f:
            o = f["observables/plane_z0"]
            w = o["angular_velocity/value"][-1, :, 0]
            x = o["initial_position"][:]
            c = x[np.argmax(np.abs(o["angular_velocity/value"][2, :, 0]))]
            on_axis = np.abs(x[:, 1] - c[1]) < 1e-6
            v = w[on_axis][np.argsort(x[on_axis, 0])]
            big = v[np.abs(v) > 0.1 * np.abs(v).max()]
            changes = int(np.sum(np.sign(big[1:]) != np.sign(big[:-1])))
            rows.append(_row(claim, "rotation_wave_spherical", float(-w.min() / w.max()), None,
                             note=f"FCC, c_b = G/100; {changes} sign changes along the rotation axis (|ω| > 10 % of the peak); "
                                  "NOT REPRODUCED as the paper's effect: the dispersion-only case (cubic, c_t = c_b) "
                                  "also has such zones, and the 2 µs pulse, a few automata long, cannot separate them"))
    return rows


def build_table(results, t=T40):
    rows, _ = lamb_rows(results, t)
    return rows + lamb2d_rows(results, t) + loading_rows(results) + rotation_rows(results)


# The table of the Rust tests' records (tests/common/record.rs) in docs/validation.md.
RUST_BEGIN = "<!-- BEGIN rust-tests"
RUST_END = "<!-- END rust-tests -->"
RUST_HEADER = ("<!-- BEGIN rust-tests: generated from the records of `cargo test --release` by "
               "`python3 -m mdca_tools.validation rust-table target/validation --update docs/validation.md`; "
               "CI fails when it differs -->")


def read_records(directory):
    """The records the Rust tests wrote (one JSON file per claim), sorted by key."""
    if not os.path.isdir(directory):
        raise SystemExit(f"validation: no records in {directory}: run `cargo test --release` first")
    recs = []
    for name in sorted(os.listdir(directory)):
        if name.endswith(".json") and not name.startswith("."):
            with open(os.path.join(directory, name)) as fh:
                recs.append(json.load(fh))
    if not recs:
        raise SystemExit(f"validation: no records in {directory}: run `cargo test --release` first")
    return sorted(recs, key=lambda r: r["key"])


def _order(x):
    """< 10^k for a round-off-sized |x| (its exact digits vary with the CPU and libm)."""
    return "0" if x == 0 else f"< 1e{math.floor(math.log10(abs(x))) + 1:+03d}"


def _fmt_rel(x):
    if abs(x) < 1e-12:
        return "< 1e-12"  # round-off: its digits depend on the libm of the reference
    return f"{x:+.1e}" if abs(x) < 1e-3 else f"{x * 100:+.2f} %"


def _fmt6(v, unit):
    if unit == "Pa":
        return f"{v / 1e9:.6g} GPa"
    return f"{v:.6g} {unit}".rstrip()


def _fmt_tol(x):
    return f"{x:.0e}" if x < 1e-3 else f"{x * 100:.2g} %"


def rust_table(recs):
    """Markdown rows of the records: every figure with its reference, error and tolerance."""
    out = ["| claim | measured | reference | error | tolerance | reference from | test | note |",
           "|---|---|---|---|---|---|---|---|"]
    for r in recs:
        m, ref, unit = r["measured"], r["reference"], r["unit"]
        if ref == 0:
            # Round-off-sized differences by their order only (their digits vary with the CPU).
            shown = _order(m) if abs(m) < 1e-6 else f"{m:.3g}"
            t = r["tolerance"]
            measured, reference, err, tol = shown, "0", "", f"≤ {t:.0e}" if t < 1e-2 else f"≤ {t:.2g}"
        else:
            measured, reference = _fmt6(m, unit), _fmt6(ref, unit)
            err, tol = _fmt_rel((m - ref) / ref), _fmt_tol(r["tolerance"])
        out.append(f"| {r['claim']} | {measured} | {reference} | {err} | {tol} | {r['reference_from']} | "
                   f"`{r['test']}` | {r['note']} |")
    return "\n".join(out) + "\n"


def replace_block(doc, name, header, table):
    """doc with the block between the markers `<!-- BEGIN name` and `<!-- END name -->`
    replaced by header and table."""
    begin, end = f"<!-- BEGIN {name}", f"<!-- END {name} -->"
    a = doc.find(begin + ":")
    a = doc.find(begin + " ") if a < 0 else a
    b = doc.find(end)
    if a < 0 or b < a:
        raise SystemExit(f"validation: the document has no {name} block (its BEGIN and END markers)")
    return doc[:a] + header + "\n" + table + doc[b:]


def replace_rust_block(doc, table):
    """doc with the block between the rust-tests markers replaced by table."""
    return replace_block(doc, "rust-tests", RUST_HEADER, table)


def _update_or_check(path, transform, update, source, fix):
    """Rewrite the document at path with transform(text) (update), or compare with it and
    return 1 with a diff when they differ (check)."""
    with open(path) as fh:
        doc = fh.read()
    new = transform(doc)
    if update:
        with open(path, "w") as fh:
            fh.write(new)
        return 0
    if new != doc:
        import difflib
        sys.stderr.writelines(difflib.unified_diff(doc.splitlines(True), new.splitlines(True),
                                                   path, "generated from " + source))
        print(f"validation: {path} differs from {source}: run `{fix}`", file=sys.stderr)
        return 1
    return 0


# The full-size runs of scripts/reproduce-paper: their rows, committed with the commit and
# date of the run (validation/full-size.json), and the blocks of docs/validation.md made
# from them.
FULL_HEADER = ("<!-- BEGIN full-size: generated from validation/full-size.json (scripts/reproduce-paper "
               "--update-docs) by `python3 -m mdca_tools.validation full-table validation/full-size.json "
               "--update docs/validation.md`; CI fails when it differs -->")
RUNS_HEADER = "<!-- BEGIN full-size-runs: generated from validation/full-size.json, as the table of claims -->"


def _git(*args):
    import subprocess
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                              cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def record_runs(results, rows, path):
    """The envelope of a reproduce-paper run: commit, date, the timings and the rows."""
    import datetime
    timings = []
    tsv = os.path.join(results, "timings.tsv")
    if os.path.exists(tsv):
        with open(tsv) as fh:
            lines = [ln.rstrip("\n").split("\t") for ln in fh if ln.strip()]
        latest = {}
        for name, size, wall, status in lines[1:]:
            latest[name] = (size, float(wall), status)  # a re-run replaces the earlier line
        for name, (size, wall, status) in latest.items():
            automata = None
            h5 = os.path.join(results, f"{name}.h5")
            if os.path.exists(h5):
                try:
                    with _h5py().File(h5, "r") as f:
                        automata = int(f["particles/automata/position/value"].shape[1])
                except (OSError, KeyError):
                    pass
            timings.append({"scenario": name, "size": size, "wall_s": wall, "status": status,
                            "automata": automata})
    commit = _git("rev-parse", "HEAD")
    if _git("status", "--porcelain", "--untracked-files=no"):
        commit += " (with uncommitted changes)"
    env = {"commit": commit,
           "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
           "timings": timings, "rows": rows}
    with open(path, "w") as fh:
        json.dump(env, fh, indent=1, default=float, ensure_ascii=False)
        fh.write("\n")
    return env


def runs_table(env):
    out = [f"Run at commit `{env['commit']}` on {env['date']}.", "",
           "| scenario | size | automata | wall time |", "|---|---|---|---|"]
    total = 0.0
    for t in env["timings"]:
        n = "—" if t["automata"] is None else f"{t['automata']:,}"
        out.append(f"| {t['scenario']} | {t['size']} | {n} | {t['wall_s']:.1f} s ({t['status']}) |")
        total += t["wall_s"]
    out.append(f"| **total of the runs** | | | **{total:.0f} s = {total / 60:.1f} min** |")
    return "\n".join(out) + "\n"


STEEL_HEADER = ("<!-- BEGIN paper-steel: generated from the material of scenarios/lamb.toml "
                "(mdca_tools.material, mdca_tools.rayleigh) by the full-table command -->")


def paper_steel(scenario=None):
    """The paper's material and its derived constants, from the scenario text."""
    scenario = scenario or os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                                        "scenarios", "lamb.toml")
    with open(scenario, "rb") as fh:
        c = material.constants(tomllib.load(fh)["material"])
    cr = rayleigh_speed(c["vp"], c["vs"])
    return (f"ρ = {c['rho']:g} kg/m³, vp = {c['vp']:g} m/s, vs = {c['vs']:g} m/s, so G = {c['G'] / 1e9:.2f} GPa, "
            f"λ + 2G = {(c['lam'] + 2 * c['G']) / 1e9:.2f} GPa, E = {c['E'] / 1e9:.2f} GPa, ν = {c['nu']:.4f}, "
            f"c_R = {cr:.1f} m/s.\n")


def full_table_main(argv):
    ap = argparse.ArgumentParser(prog="python3 -m mdca_tools.validation full-table",
                                 description="The tables of the full-size runs in docs/validation.md.")
    ap.add_argument("envelope", help="validation/full-size.json")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--update", metavar="DOC")
    g.add_argument("--check", metavar="DOC")
    a = ap.parse_args(argv)
    with open(a.envelope) as fh:
        env = json.load(fh)
    path = a.update or a.check

    def transform(doc):
        doc = replace_block(doc, "full-size", FULL_HEADER, to_markdown(env["rows"]))
        doc = replace_block(doc, "paper-steel", STEEL_HEADER, paper_steel())
        return replace_block(doc, "full-size-runs", RUNS_HEADER, runs_table(env))
    return _update_or_check(path, transform, bool(a.update), a.envelope,
                            f"python3 -m mdca_tools.validation full-table {a.envelope} --update {path}")


def rust_table_main(argv):
    ap = argparse.ArgumentParser(prog="python3 -m mdca_tools.validation rust-table",
                                 description="The table of the Rust tests' records in docs/validation.md.")
    ap.add_argument("records", help="the directory the tests wrote (target/validation)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--update", metavar="DOC", help="rewrite the block of DOC")
    g.add_argument("--check", metavar="DOC", help="exit 1 when the block of DOC differs")
    a = ap.parse_args(argv)
    table = rust_table(read_records(a.records))
    if not (a.update or a.check):
        print(table, end="")
        return 0
    path = a.update or a.check
    return _update_or_check(path, lambda doc: replace_rust_block(doc, table), bool(a.update),
                            "the records of the tests in " + a.records,
                            f"python3 -m mdca_tools.validation rust-table {a.records} --update {path}")


def _fmt(v, unit):
    if v is None:
        return "—"
    if unit == "Pa":
        return f"{v / 1e9:.4g} GPa"
    if unit == "m":
        return f"{v * 1e3:.4g} mm" if abs(v) > 1e-6 else f"{v * 1e9:.4g} nm"
    if unit == "m/s":
        return f"{v:.6g} m/s"
    return f"{v:.4g}"


def to_markdown(rows):
    out = ["| claim | scenario | measured | theory | error | source | note |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        m = "pending" if r["source"] == "pending" else _fmt(r["measured"], r["unit"])
        err = "" if r["error"] is None else f"{r['error'] * 100:+.2f} %"
        out.append(f"| {r['claim']} | {r['scenario']} | {m} | {_fmt(r['theory'], r['unit'])} | {err} | "
                   f"{r['source']} | {r['note']} |")
    return "\n".join(out) + "\n"


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["rust-table"]:
        return rust_table_main(argv[1:])
    if argv[:1] == ["full-table"]:
        return full_table_main(argv[1:])
    ap = argparse.ArgumentParser(prog="python3 -m mdca_tools.validation", description=__doc__.split("\n")[0])
    ap.add_argument("results")
    ap.add_argument("--json")
    ap.add_argument("--md")
    ap.add_argument("--time", type=float, default=T40)
    ap.add_argument("--record", metavar="FILE",
                    help="also write the rows with the commit, date and timings of the run (validation/full-size.json)")
    a = ap.parse_args(argv)
    rows = build_table(a.results, a.time)
    if a.record:
        record_runs(a.results, json.loads(json.dumps(rows, default=float)), a.record)
    md = to_markdown(rows)
    print(md)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=float)
    if a.md:
        with open(a.md, "w") as fh:
            fh.write(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
