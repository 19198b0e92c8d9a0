"""The convergence study of the Lamb surface response (mdca_tools.lamb_convergence,
scripts/lamb-convergence) in reduced form.

* The analysis machinery on synthetic data: an exact trace against itself (correlation 1, zero
  lag, amplitude ratio 1, no arrival error), a trace shifted by a known lag and scaled gives that
  lag and scale back, two copies of one pulse give the speed of the shift, the order fit returns
  the known p, the receiver interpolation is exact for cubics.
* The exact 2D reference of the slab runs (line load, Cagniard-de Hoop) against the exact 3D
  solution integrated along the line.
* The box of scenarios/lamb_convergence.toml is the one derive_box gives for r = 10 cm.
* Two coarse runs of the point-source problem (d = 5 and 3.333 mm, the small box for r = 5 cm
  only, a few seconds): every figure is computed and the errors shrink with d; the lattice
  prediction explains the coarse runs (correlation >= 0.95 with the run).

Needs the release binary for the runs: MDCA_BIN, default <repo>/target/release/mdca.
"""

import math
import os
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from mdca_tools import lamb_convergence as lc
from mdca_tools.lamb import lamb_sine_dome_surface_w
from record import record

REPO = Path(__file__).resolve().parents[2]
MDCA = Path(os.environ.get("MDCA_BIN", REPO / "target" / "release" / "mdca"))
MAT = lc.Material(5950.0, 3190.0, 7800.0, 5e-6)
R = 0.05


def _exact(t, r=R, shift=0.0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return lamb_sine_dome_surface_w(np.asarray(t) - shift, r, MAT.vp, MAT.vs, MAT.rho, 1e4, MAT.T)


@pytest.fixture(scope="module")
def exact_grid():
    tg = np.arange(0.0, 45e-6, 0.02e-6)
    return tg, _exact(tg)


# ---------------------------------------------------------- the machinery ---

def test_exact_against_itself(exact_grid):
    tg, e = exact_grid
    m = lc.compare(tg, e, tg, e, R, MAT.c_R, MAT.T, smooth_u=False)
    assert m["corr"] == pytest.approx(1.0, abs=1e-12)
    assert m["corr_best_lag"] == pytest.approx(1.0, abs=1e-9)
    assert abs(m["best_lag"]) < 1e-9
    assert m["amplitude_ratio"] == pytest.approx(1.0, abs=1e-12)
    assert m["arrival_error"] == 0.0
    assert m["rms_norm"] == 0.0


def test_known_lag_and_scale(exact_grid):
    """A 'run' sampled every 0.084 us (d = 2.5 mm), 0.6 times the exact trace and 0.37 us late."""
    tg, e = exact_grid
    lag = 0.37e-6
    t = np.arange(0.0, 30e-6, 0.2 * 2.5e-3 / MAT.vp)
    u = 0.6 * _exact(t, shift=lag)
    m = lc.compare(t, u, tg, e, R, MAT.c_R, MAT.T)
    assert m["best_lag"] == pytest.approx(lag, abs=5e-9)
    assert m["corr_best_lag"] > 0.9995
    assert m["amplitude_ratio"] == pytest.approx(0.6, rel=2e-3)
    assert m["arrival_error"] == pytest.approx(lag, abs=0.02e-6)
    assert m["corr"] < 0.99                      # the zero-lag correlation sees the shift


def test_pulse_speed_of_a_shifted_copy(exact_grid):
    """Two copies of one pulse, the second 2/3 as large and (r2 - r1)/c later: speed c."""
    tg, e = exact_grid
    r1, r2, c = R, 0.10, 3010.0
    t2 = np.arange(0.0, 45e-6, 0.05e-6)
    u2 = (2 / 3) * _exact(t2, shift=(r2 - r1) / c)
    ps = lc.pulse_speed(tg, e, False, t2, u2, False, r1, r2, MAT.c_R, MAT.T)
    assert ps["speed"] == pytest.approx(c, rel=2e-4)
    assert ps["corr"] > 0.999


def test_order_fit():
    d = np.array([2.5, 1.6667, 1.25, 0.8333])
    f = lc.fit_order(d, 3.0 * d**1.7)
    assert f["p"] == pytest.approx(1.7, abs=1e-9)
    assert f["C"] == pytest.approx(3.0, rel=1e-9)
    assert f["pairwise"] == pytest.approx([1.7] * 3, abs=1e-9)
    g = lc.fit_order(d, -0.2 * d)                # signed errors: |e| is fitted
    assert g["p"] == pytest.approx(1.0, abs=1e-9) and not g["sign_change"]
    assert lc.fit_order(d, [0.1, -0.05, 0.02, 0.01])["sign_change"]


def test_receiver_interpolation_is_exact_for_cubics():
    rr = np.hypot((np.arange(40) + 0.5) * 2.5e-3, 1.25e-3)
    idx, w = lc.receiver_stencil(rr, R)
    assert rr[idx[1]] < R < rr[idx[2]]
    poly = lambda r: 1 + 3 * r - 40 * r**2 + 700 * r**3
    assert np.dot(w, poly(rr[idx])) == pytest.approx(poly(R), rel=1e-12)


# ----------------------------------------------------- the 2D reference -----

def test_2d_exact_is_the_3d_solution_integrated_along_the_line():
    """u_2D(x, t) = 2 int_0^inf u_3D(sqrt(x^2 + y^2), t) dy (a unit line load as the sum of
    unit point loads): before, in and after the Rayleigh pulse."""
    x = R
    for t in (x / MAT.c_R + 0.5e-6, x / MAT.c_R + 3.5e-6):
        u2 = lc.lamb2d_sine_dome_surface_w([t], x, MAT.vp, MAT.vs, MAT.rho, 1.0, MAT.T)[0]
        ymax = math.sqrt((MAT.vp * t) ** 2 - x * x)
        bps = sorted(math.sqrt((c * tt) ** 2 - x * x) for c in (MAT.vp, MAT.vs, MAT.c_R)
                     for tt in (t, t - MAT.T) if c * tt > x and math.sqrt((c * tt) ** 2 - x * x) < ymax)
        edges = [0.0] + bps + [ymax]

        def g(y):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return lamb_sine_dome_surface_w([t], math.hypot(x, y), MAT.vp, MAT.vs, MAT.rho, 1.0, MAT.T)[0]

        u3 = 2 * sum(quad(g, a, b, limit=100)[0] for a, b in zip(edges[:-1], edges[1:]))
        assert u2 == pytest.approx(u3, rel=1e-4), (t, u2, u3)


def test_2d_rayleigh_pole():
    x = R
    tR = x / MAT.c_R
    A = lc.lamb2d_rayleigh_residue(MAT.vp, MAT.vs, MAT.rho)
    for dt in (1e-10, -1e-10):
        assert lc.lamb2d_impulse_w(tR + dt, x, MAT.vp, MAT.vs, MAT.rho) * dt == pytest.approx(A, rel=1e-3)
    assert lc.lamb2d_impulse_w(0.99 * x / MAT.vp, x, MAT.vp, MAT.vs, MAT.rho) == 0.0


# ------------------------------------------------------------------ boxes ---

def test_scenario_box_is_the_derived_one():
    box = lc.BOXES["near"]
    scen = tomllib.loads((REPO / "scenarios" / "lamb_convergence.toml").read_text())
    ext = [float(v.split()[0]) for v in scen["specimen"]["extent"]]
    assert ext == pytest.approx([box.lx, box.ly, box.lz])
    assert float(scen["time"]["end"].split()[0]) * 1e-6 == pytest.approx(box.t_end)
    assert float(scen["probe"][0]["to"][0].split()[0]) == pytest.approx(box.line_to)
    slab = tomllib.loads((REPO / "scenarios" / "lamb_convergence_slab.toml").read_text())
    assert slab["specimen"]["layers"] == [round(box.lx / lc.D0), 4, round(box.lz / lc.D0)]
    for name, b in lc.BOXES.items():
        for r in b.radii:   # no reflection before the end of any receiver's window (+ 2 us)
            assert lc.first_reflection(b, r) >= r / MAT.c_R + 1.5 * MAT.T + 2e-6 - 1e-12, (name, r)
        assert b.t_end >= max(b.radii) / MAT.c_R + 1.5 * MAT.T


# ------------------------------------------------------- two coarse runs ---

@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    if not MDCA.is_file():
        pytest.skip(f"mdca binary not found at {MDCA}: run `cargo build --release` or set MDCA_BIN")
    out = tmp_path_factory.mktemp("conv")
    rows = [lc.run_case(MDCA, REPO / "scenarios", "point", d, str(out / f"point_{i}.h5"), lc.BOXES["test"])
            for i, d in enumerate((5e-3, 5e-3 / 1.5))]
    branch = lc.SurfaceBranch.compute(MAT, n=24)
    summary, _ = lc.analyse_all(str(out), manifest=rows, radii=[R], branch=branch)
    return summary


def test_coarse_runs_give_every_figure(coarse):
    runs = sorted(coarse["results"]["point"], key=lambda x: -x["d"])
    assert [round(x["d"] * 1e3, 3) for x in runs] == [5.0, 3.333]
    for x in runs:
        rec = x["receivers"]["5"]
        for key in ("vs_exact", "interpolated_vs_exact", "depth_vs_exact", "lattice_vs_exact",
                    "vs_interpolated", "vs_depth", "vs_lattice"):
            m = rec[key]
            assert all(math.isfinite(m[k]) for k in ("corr", "corr_best_lag", "best_lag", "amplitude_ratio",
                                                     "arrival_error", "rms_norm")), (key, m)
        v = rec["vs_exact"]
        assert 0.2 < v["amplitude_ratio"] < 1.0 and v["arrival_error"] < 0, v   # weak and early (issue 9)
        # the lattice Rayleigh branch explains the coarse runs
        assert rec["vs_lattice"]["corr"] >= 0.95, rec["vs_lattice"]
    # the errors shrink with d, and the fitted order is the pairwise one
    a, b = (x["receivers"]["5"]["vs_exact"] for x in runs)
    assert b["corr"] > a["corr"] and b["amplitude_ratio"] > a["amplitude_ratio"]
    assert abs(b["arrival_error"]) < abs(a["arrival_error"])
    o = coarse["orders"]["point"]["corr@5cm"]
    assert o["p"] > 0 and o["p"] == pytest.approx(o["pairwise"][0])


def test_the_report_tables_of_the_coarse_runs(coarse):
    # the tables of docs/validation.md (mdca_tools.convergence_record) from the same summary
    compact = lc.markdown_compact(coarse)
    assert "| point | 5 | " in compact and "| point | 3.333 | " in compact
    assert "| 5 | **run** | " in compact and "run against the lattice prediction" in compact
    assert "order p, all" in compact   # the prediction continued to small d
    assert lc.markdown(coarse).count("\n") > 10


# ------------------------------------------- the law at the surface (slab) ---

LAWS = {"paper": [],
        "completed_bar": ['boundary.surface="completed"', 'rotation.moduli="bar"']}


@pytest.fixture(scope="module")
def slab_laws(tmp_path_factory):
    if not MDCA.is_file():
        pytest.skip(f"mdca binary not found at {MDCA}: run `cargo build --release` or set MDCA_BIN")
    out = {}
    for name, sets in LAWS.items():
        folder = tmp_path_factory.mktemp(name)
        rows = [lc.run_case(MDCA, REPO / "scenarios", "slab", 2.5e-3, str(folder / "slab.h5"), lc.BOXES["near"],
                            extra=sets)]
        summary, _ = lc.analyse_all(str(folder), manifest=rows, radii=[0.05, 0.10], predict=False)
        out[name] = summary
    return out


def test_completed_surface_and_bar_moduli_cut_the_rayleigh_error(slab_laws):
    # The plane Rayleigh pulse of the slab at d = 2.5 mm against Lamb's exact 2D solution. The
    # Bloch model of the half-space (lattice_dispersion.sc_surface_branch, an independent model:
    # the exact trace filtered by the surface branch of each law) predicts by how much the
    # completed surface with bar moduli cuts 1 - corr at 5 and 10 cm and the pulse-speed excess;
    # the runs must show at least 70 % of each predicted factor. The 30 %: the model leaves out
    # the coupling to bulk modes at kd >~ 1, which it cannot bound; each 1 - corr of a run may
    # differ from its model by up to about 15 % at this d, so a ratio of two by about 30 % (a
    # bound, not derived). A law that did not change the branch would give a factor of 1.
    res = {k: v["results"]["slab"][0] for k, v in slab_laws.items()}
    assert slab_laws["completed_bar"]["law"]["surface"] == "completed"
    assert slab_laws["completed_bar"]["law"]["c_b"] == pytest.approx(
        MAT.G * (3 * MAT.lam + 2 * MAT.G) / (MAT.lam + MAT.G) / 12, rel=1e-9)

    def err(name, r, key="vs_exact"):
        return 1 - res[name]["receivers"][r][key]["corr"]

    def speed(name, trace="sim"):
        ps = next(iter(res[name]["pulse_speed"].values()))
        return ps[trace]["speed"] / ps["exact"]["speed"] - 1

    for what, run, model in (
            ("1 − corr at 5 cm", err("paper", "5") / err("completed_bar", "5"),
             err("paper", "5", "lattice_vs_exact") / err("completed_bar", "5", "lattice_vs_exact")),
            ("1 − corr at 10 cm", err("paper", "10") / err("completed_bar", "10"),
             err("paper", "10", "lattice_vs_exact") / err("completed_bar", "10", "lattice_vs_exact")),
            ("pulse-speed excess", speed("paper") / speed("completed_bar"),
             speed("paper", "lattice") / speed("completed_bar", "lattice"))):
        assert model > 2 and run > 0.7 * model, (what, run, model)
        record(f"lamb-convergence.slab-law-gain.{what.split(' at ')[-1].replace(' ', '-').replace('−', '')}",
               f"slab, d = 2.5 mm: paper law over completed surface with bar moduli, {what}",
               run, model, "Bloch model of each law's surface branch (the exact 2D trace filtered)", "", 0.3,
               "the run must show at least 70 % of the predicted factor")
    assert speed("completed_bar") > 0   # still fast: the residual dispersion of the lattice


def test_the_lamb_trace_converges_in_dt_at_second_order(tmp_path):
    # Velocity Verlet is second order in Δt: the slab's surface trace at 5 cm (d = 2.5 mm)
    # at courant 0.2 and 0.1 against courant 0.05 must differ in the ratio
    # (0.2² − 0.05²)/(0.1² − 0.05²) = 5 (allow 3.5-6.5: the reference at 0.05 is itself in error), and the Δt error at the default
    # courant 0.2 must be small against the spatial error of this d (1 - corr = 0.18 at 5 cm,
    # docs/validation.md): below 2 % of the peak.
    if not MDCA.is_file():
        pytest.skip(f"mdca binary not found at {MDCA}")
    traces = {}
    for courant in (0.2, 0.1, 0.05):
        path = tmp_path / f"slab_{courant}.h5"
        lc.run_case(MDCA, REPO / "scenarios", "slab", 2.5e-3, str(path), lc.BOXES["near"],
                    extra=[f"time.courant={courant}"])
        run = lc.read_run(str(path))
        traces[courant] = (run.t, lc.receiver_trace(run, 0.05))
    t_ref, u_ref = traces[0.05]
    grid = np.linspace(0.0, min(t[-1] for t, _ in traces.values()), 2000)
    ref = np.interp(grid, t_ref, u_ref)
    peak = np.abs(ref).max()
    err = {c: np.abs(np.interp(grid, *traces[c]) - ref).max() for c in (0.2, 0.1)}
    ratio = err[0.2] / err[0.1]
    assert 3.5 < ratio < 6.5, (err, ratio)
    assert err[0.2] / peak < 0.02, err[0.2] / peak
    record("lamb-convergence.dt-order", "slab surface trace at 5 cm: Δt error ratio, courant 0.2 over 0.1",
           ratio, 5.0, "second-order integrator: (0.2² − 0.05²)/(0.1² − 0.05²)", "", 0.3,
           f"Δt error at courant 0.2: {err[0.2] / peak * 100:.2f} % of the peak (bound 2 %)")
