"""Tests of mdca_tools.loading, figures and validation on small synthetic H5MD files
(written here with h5py in the layout of docs/output.md) and, if the release binary
exists, on a short mdca run of scenarios/uniaxial_strain.toml."""

import json
import math
import os
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

from mdca_tools import figures, loading, material, validation
from mdca_tools.lamb import lamb_sine_dome_surface_w
from mdca_tools.rayleigh import rayleigh_speed
from record import record

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("MDCA_BIN", ROOT / "target/release/mdca"))
G, LAM = validation.G, validation.LAM
E, NU = validation.E, validation.NU
D = 2.5e-3


def _base(f, n_layers=(4, 4, 12), mode="independent", dim=3, scenario=None):
    nx, ny, nz = n_layers
    g = np.stack(np.meshgrid(*(np.arange(k) for k in n_layers), indexing="ij"), -1).reshape(-1, 3)
    x0 = (g + 0.5) * D
    if dim == 2:
        x0[:, 2] = 0.0
    a = f.create_group("particles/automata")
    a.attrs["dimension_of_model"] = dim
    a["initial_position"] = x0
    a["box/offset"] = np.zeros(3)
    a["box/edges"] = np.array(n_layers, float) * D
    der = f.create_group("parameters/derived")
    for k, v in {"shear_modulus": G, "lambda": LAM, "young_modulus": E, "automaton_size": D,
                 "vp": validation.VP, "vs": validation.VS, "density": validation.RHO}.items():
        der[k] = v
    der.attrs["rotation_mode"] = mode
    # The references are derived from the scenario text (mdca_tools.material).
    f["parameters/scenario_effective"] = scenario or f'[material]\npreset = "steel"\n[rotation]\nmode = "{mode}"\n'
    return x0


def _face(f, name, cond, idx, normal, area, t, u, force=None):
    g = f.create_group(f"observables/boundary_{name}")
    g.attrs["condition"] = cond
    g.attrs["face"] = name
    g["automaton"] = idx
    g["area"] = area
    g["outward_normal"] = np.array(normal, float)
    g["displacement/value"] = u
    g["displacement/time"] = t
    if force is not None:
        g["force/value"] = force
        g["force/time"] = t


def _tension_file(path, e_mod=E, nu=NU):
    """Uniaxial tension along z: stress = e_mod eps, lateral strain -nu eps."""
    with h5py.File(path, "w") as f:
        x0 = _base(f)
        t = np.linspace(0, 1e-4, 50)
        eps = 1e-4 * (t / t[-1]) ** 2
        top = np.flatnonzero(np.isclose(x0[:, 2], x0[:, 2].max()))
        bot = np.flatnonzero(np.isclose(x0[:, 2], x0[:, 2].min()))
        xm = np.flatnonzero(np.isclose(x0[:, 0], x0[:, 0].max()))
        xl = np.flatnonzero(np.isclose(x0[:, 0], x0[:, 0].min()))
        L = 11 * D
        area = 16 * D * D
        z = np.zeros_like(t)
        _face(f, "z_max", "velocity", top, [0, 0, 1], area, t,
              np.column_stack([z, z, eps * L]), np.column_stack([z, z, e_mod * eps * area]))
        _face(f, "z_min", "fixed", bot, [0, 0, -1], area, t, np.zeros((len(t), 3)), np.zeros((len(t), 3)))
        # free x faces: -nu eps over the 3 d between the two layers, symmetric
        Lx = 3 * D
        _face(f, "x_max", "free", xm, [1, 0, 0], 48 * D * D, t, np.column_stack([-nu * eps * Lx / 2, z, z]))
        _face(f, "x_min", "free", xl, [-1, 0, 0], 48 * D * D, t, np.column_stack([nu * eps * Lx / 2, z, z]))


def _shear_file(path, mode, modulus):
    """Simple shear: the y_max layer moves along x, y_min fixed, tau = modulus * gamma."""
    with h5py.File(path, "w") as f:
        x0 = _base(f, (4, 10, 4), mode=mode)
        t = np.linspace(0, 1e-4, 40)
        gam = 2e-4 * t / t[-1]
        top = np.flatnonzero(np.isclose(x0[:, 1], x0[:, 1].max()))
        bot = np.flatnonzero(np.isclose(x0[:, 1], x0[:, 1].min()))
        area = 16 * D * D
        z = np.zeros_like(t)
        L = 9 * D
        _face(f, "y_max", "velocity", top, [0, 1, 0], area, t,
              np.column_stack([gam * L, z, z]), np.column_stack([modulus * gam * area, z, z]))
        _face(f, "y_min", "fixed", bot, [0, -1, 0], area, t, np.zeros((len(t), 3)),
              np.column_stack([-modulus * gam * area, z, z]))


def test_tension_diagram_recovers_E_and_nu(tmp_path):
    p = tmp_path / "uniaxial_tension.h5"
    _tension_file(p, e_mod=1.1 * E)
    with h5py.File(p) as f:
        dg = loading.diagram(f)
        assert dg["kind"] == "normal" and dg["face"] == "z_max"
        assert dg["gauge_length"] == pytest.approx(11 * D)
        assert loading.theory_modulus(f, dg) == ("E", pytest.approx(E))
        k = loading.fit_slope(dg["strain"], dg["stress"])
        assert k == pytest.approx(1.1 * E, rel=1e-9)
        nu = -loading.fit_slope(dg["strain"], dg["lateral"]["strain"])
        assert nu == pytest.approx(NU, rel=1e-9)
        assert loading.poisson_theory(f) == pytest.approx(0.2983, abs=1e-4)


@pytest.mark.parametrize("mode,theory", [("independent", G), ("none", 2 * G)])
def test_shear_diagram_theory_follows_rotation_mode(tmp_path, mode, theory):
    p = tmp_path / "simple_shear.h5"
    _shear_file(p, mode, theory)
    with h5py.File(p) as f:
        dg = loading.diagram(f)
        assert dg["kind"] == "shear" and dg["component"] == "x" and dg["normal_axis"] == "y"
        name, val = loading.theory_modulus(f, dg)
        assert val == pytest.approx(theory)
        assert loading.fit_slope(dg["strain"], dg["stress"]) == pytest.approx(theory, rel=1e-9)


def test_validation_table_rows(tmp_path):
    _tension_file(tmp_path / "uniaxial_tension.h5")
    _shear_file(tmp_path / "simple_shear_norotation.h5", "none", 2 * G)
    rows = validation.build_table(str(tmp_path))
    by = {(r["scenario"], r["claim"]): r for r in rows}
    tens = by[("uniaxial_tension", "uniaxial tension: slope E")]
    assert tens["source"] == "mdca run" and abs(tens["error"]) < 1e-9
    nu = [r for r in rows if r["scenario"] == "uniaxial_tension" and "ν" in r["claim"]][0]
    assert nu["measured"] == pytest.approx(NU, rel=1e-9)
    sh = [r for r in rows if r["scenario"] == "simple_shear_norotation"][0]
    assert sh["theory"] == pytest.approx(2 * G) and abs(sh["error"]) < 1e-9
    # missing scenarios stay as pending rows with the theory filled in
    pend = [r for r in rows if r["source"] == "pending"]
    assert any(r["scenario"] == "simple_shear" and r["theory"] == pytest.approx(G) for r in pend)
    assert any(r["scenario"] == "lamb_norotation" and r["theory"] == pytest.approx(math.sqrt(2) * 3190) for r in pend)
    # the Rust tests' figures are no longer typed in here (they come from their records)
    assert not any(r["source"] == "Rust test" for r in rows)
    md = validation.to_markdown(rows)
    assert md.count("\n") == len(rows) + 2 and "pending" in md
    json.dumps(rows, default=float)


def _lamb_like(path, dim, probe):
    """A field with a ring |v| peaked at R = 0.1 m in the plane y = 0."""
    with h5py.File(path, "w") as f:
        x0 = _base(f, (40, 40, 1) if dim == 2 else (40, 2, 40), mode="independent", dim=dim)
        depth = 1 if dim == 2 else 2
        R = np.hypot(x0[:, 0], x0[:, depth])
        v = np.zeros_like(x0)
        v[:, depth] = np.exp(-((R - 0.05) / 0.005) ** 2)
        t = np.array([0.0, 40e-6])
        g = f["particles/automata"]
        if probe:
            sel = np.flatnonzero(np.isclose(x0[:, 1], x0[:, 1].min()))
            o = f.create_group("observables/plane_y0")
            o["initial_position"] = x0[sel]
            o["velocity/value"] = np.stack([0 * v[sel], v[sel]])
            o["velocity/time"] = t
        else:
            g["velocity/value"] = np.stack([0 * v, v]).astype(np.float32)
            g["velocity/time"] = t


def test_lamb_plane_and_figures(tmp_path, capsys):
    _lamb_like(tmp_path / "lamb.h5", 3, probe=True)
    _lamb_like(tmp_path / "lamb_norotation.h5", 3, probe=False)
    _lamb_like(tmp_path / "lamb_2d_hex_norotation.h5", 2, probe=False)
    for n in ("lamb", "lamb_norotation", "lamb_2d_hex_norotation"):
        p = figures.lamb_plane(str(tmp_path / f"{n}.h5"))
        assert p["t"] == pytest.approx(40e-6)
        R = np.hypot(p["x"], p["depth"])
        j = int(np.argmax(np.abs(p["vertical"])))
        assert R[j] == pytest.approx(0.05, abs=D)  # the depth axis is z in 3D, y in 2D
        assert np.all(p["x"] >= 0) and np.all(p["depth"] >= 0)
    _tension_file(tmp_path / "uniaxial_tension.h5")
    made = figures.make_all(str(tmp_path), str(tmp_path / "fig"))
    names = sorted(os.path.basename(m) for m in made)
    assert names == ["lamb_plane_y0.png", "loading_diagrams.png"]
    for m in made:
        assert 1000 < os.path.getsize(m) < 300_000
    err = capsys.readouterr().err
    assert "lamb_fcc.h5" in err and "rotation_wave_plane.h5" in err  # missing files are reported


def test_probe_receivers_against_exact(tmp_path):
    """A surface probe that holds the exact trace gives ratio 1; scaled by 0.8, 0.8."""
    vp, vs, rho, F0, T = 5950.0, 3190.0, 7800.0, 1e4, 5e-6
    ts = np.arange(0, 40e-6, 0.084e-6)
    xs = [0.05, 0.10]
    scen = ('version = 1\n[specimen]\npacking = "cubic"\n[material]\npreset = "steel"\n'
            '[rotation]\nmode = "independent"\n'
            '[[load]]\namplitude = "10 kN"\nfunction = { type = "sine_dome", duration = "5 us" }\n')
    p = tmp_path / "lamb.h5"
    with h5py.File(p, "w") as f:
        _base(f, (2, 2, 2), scenario=scen)
        f["particles/automata/position/time"] = ts[:2]
        o = f.create_group("observables/surface_receivers")
        o["initial_position"] = np.array([[x, 0.0, 0.0] for x in xs])
        u = np.zeros((len(ts), len(xs), 3))
        for j, x in enumerate(xs):
            u[:, j, 2] = 0.8 * lamb_sine_dome_surface_w(ts, x, vp, vs, rho, F0, T)
        o["displacement/value"] = u
        o["displacement/time"] = ts
    rec = validation.probe_receivers(str(p))
    assert sorted(rec) == pytest.approx(xs)
    for r, v in rec.items():
        assert v["peak"] / v["peak_exact"] == pytest.approx(0.8, rel=1e-3)
        assert v["peak_time"] == pytest.approx(v["peak_time_exact"], abs=1e-9)
        assert abs(v["peak_time_exact"] - r / rayleigh_speed(vp, vs)) < T


@pytest.mark.skipif(not BIN.exists(), reason="no release binary (cargo build --release)")
def test_uniaxial_strain_run_slope(tmp_path):
    out = tmp_path / "uniaxial_strain.h5"
    subprocess.run([str(BIN), "run", str(ROOT / "scenarios/uniaxial_strain.toml"), "-o", str(out),
                    "--force", "--quiet", "-j", "1"], check=True)
    with h5py.File(out) as f:
        dg = loading.diagram(f)
        name, val = loading.theory_modulus(f, dg)
        k = loading.fit_slope(dg["strain"], dg["stress"])
        mat = material.from_file(f)
    assert name == "λ+2G" and val == pytest.approx(mat["lam"] + 2 * mat["G"], rel=1e-12)
    G, LAM = mat["G"], mat["lam"]
    # The exact static slope of the 12-layer lattice column, from the law (loading.column_slope):
    # a tridiagonal system over the 11 axial bonds, solved here once more by hand for the first
    # and last bonds' share: an end layer has one bond, so the column is softer than λ + 2G.
    exact = loading.column_slope(G, LAM, 12)
    assert exact < (LAM + 2 * G) * (1 - 0.01)
    two = loading.column_slope(G, LAM, 2)   # one bond, εv = e/2 at both ends: σ = (2G + λ/2) e
    assert two == pytest.approx(2 * G + LAM / 2, rel=1e-12)
    # The quasi-static error of the run is not derived (measured 6e-6); 1e-4 still fails for
    # a law whose end layers were 0.5 % off, as the end layers soften the column by 2 %.
    assert k == pytest.approx(exact, rel=1e-4)
    record("loading.uniaxial-strain-column", "uniaxial strain run (12 layers): slope of the loading diagram",
           k, exact, "exact static slope of the 12-layer lattice column (loading.column_slope)", "Pa", 1e-4,
           f"continuum λ + 2G = {(LAM + 2 * G) / 1e9:.2f} GPa: the end layers have one bond each")


def test_line_source_peak_delay():
    """The 2D pulse peaks later than the dome (T/2): its half-order integral has a
    tail. Check against a direct quadrature of int_0^min(t,T) sin(pi s/T)/sqrt(t-s) ds."""
    from scipy.integrate import quad

    T = 5e-6
    ts = validation.line_source_peak_delay(T)

    def half(t):
        return quad(lambda s: math.sin(math.pi * s / T), 0, min(t, T), weight="alg", wvar=(0, -0.5))[0] \
            if t <= T else quad(lambda s: math.sin(math.pi * s / T) / math.sqrt(t - s), 0, T)[0]

    tt = np.linspace(0.3 * T, 1.2 * T, 901)
    ref = tt[np.argmax([half(t) for t in tt])]
    assert ts == pytest.approx(ref, abs=0.01 * T)
    assert T / 2 < ts < T
    assert validation.line_source_peak_delay(2 * T) == pytest.approx(2 * ts, rel=0.01)


def test_rust_table_from_records(tmp_path):
    """The Rust tests' records become the block of docs/validation.md; --check fails on a
    stale block and passes on a fresh one."""
    rec = tmp_path / "rec"
    rec.mkdir()
    for key, m, ref, tol in [("b.speed", 5893.57, 5893.65, 3e-3), ("a.identity", 2.1e-10, 0.0, 1e-8)]:
        (rec / f"{key}.json").write_text(json.dumps({
            "key": key, "claim": f"claim {key}", "measured": m, "reference": ref, "unit": "m/s" if ref else "",
            "reference_from": "theory", "tolerance": tol, "note": "", "test": "tests/x.rs::t"}))
    (rec / ".b.speed.json.tmp").write_text("{")  # a write in progress is ignored
    table = validation.rust_table(validation.read_records(str(rec)))
    lines = table.splitlines()
    assert lines[2].startswith("| claim a.identity | < 1e-09 | 0 |  | ≤ 1e-08 |")  # sorted by key
    assert lines[3].startswith("| claim b.speed | 5893.57 m/s | 5893.65 m/s | -1.4e-05 | 0.3 % |")
    doc = tmp_path / "doc.md"
    doc.write_text("intro\n<!-- BEGIN rust-tests -->\nold rows\n<!-- END rust-tests -->\nrest\n")
    assert validation.main(["rust-table", str(rec), "--check", str(doc)]) == 1
    assert validation.main(["rust-table", str(rec), "--update", str(doc)]) == 0
    text = doc.read_text()
    assert text.startswith("intro\n<!-- BEGIN rust-tests: generated") and text.endswith("<!-- END rust-tests -->\nrest\n")
    assert "old rows" not in text and "claim b.speed" in text
    assert validation.main(["rust-table", str(rec), "--check", str(doc)]) == 0
    with pytest.raises(SystemExit):
        validation.read_records(str(tmp_path / "missing"))


def test_full_table_from_the_record_of_the_runs(tmp_path):
    """The committed record of the full-size runs generates the tables of the claims and of
    the runs; --check fails on a document that no longer matches it."""
    res = tmp_path / "res"
    res.mkdir()
    (res / "timings.tsv").write_text("scenario\tsize\twall_s\tstatus\nlamb\tfull\t40.0\tok\nlamb\tfull\t39.0\tok\n")
    rows = [validation._row("P peak on the axis", "lamb", 0.2179, 0.2231, "m"),
            validation._pending("S at 45°", "lamb_norotation", 4511.3, "m/s")]
    env = validation.record_runs(str(res), rows, str(tmp_path / "full-size.json"))
    assert env["timings"] == [{"scenario": "lamb", "size": "full", "wall_s": 39.0, "status": "ok", "automata": None}]
    assert env["commit"] and env["date"].endswith("UTC")
    doc = tmp_path / "doc.md"
    doc.write_text("a\n<!-- BEGIN full-size-runs -->\nold\n<!-- END full-size-runs -->\nb\n"
                   "<!-- BEGIN full-size -->\nold\n<!-- END full-size -->\nc\n"
                   "<!-- BEGIN paper-steel -->\nold\n<!-- END paper-steel -->\n")
    args = ["full-table", str(tmp_path / "full-size.json")]
    assert validation.main(args + ["--check", str(doc)]) == 1
    assert validation.main(args + ["--update", str(doc)]) == 0
    text = doc.read_text()
    assert "old" not in text and "| lamb | full | — | 39.0 s (ok) |" in text
    assert "| P peak on the axis | lamb | 217.9 mm | 223.1 mm | -2.33 % |" in text and "pending" in text
    assert "vs = 3190 m/s, so G = 79.37 GPa" in text and "c_R = 2957.6 m/s" in text   # scenarios/lamb.toml
    assert validation.main(args + ["--check", str(doc)]) == 0
    doc.write_text(text.replace("217.9 mm", "218.0 mm"))  # a hand edit of a generated number
    assert validation.main(args + ["--check", str(doc)]) == 1


def test_c4_reference_from_the_scenario_keys():
    """c4 of the rotation-wave row comes from the scenario text and theory, not from the file's
    /parameters/derived: √(6 c_t/ρ) for cube inertia, √(10 c_t/ρ) for sphere inertia."""
    base = {"specimen": {"packing": "cubic"}, "material": {"preset": "steel"}, "rotation": {"mode": "cosserat"}}
    G = 7800.0 * 3190.0**2
    assert validation.c4_of_scenario(base) == pytest.approx(math.sqrt(6 * G / 7800.0), rel=1e-14)
    bar = {**base, "rotation": {"mode": "cosserat", "moduli": "bar"}}
    assert validation.c4_of_scenario(bar) == pytest.approx(math.sqrt(6 * 0.1406 * G / 7800.0), rel=1e-14)
    own = {**base, "rotation": {"mode": "cosserat", "c_t": "10 GPa", "inertia": "sphere"}}
    assert validation.c4_of_scenario(own) == pytest.approx(math.sqrt(10 * 10e9 / 7800.0), rel=1e-14)
    # another material: its own G and density (the preset's moduli under a density override)
    light = {**base, "material": {"preset": "steel", "density": "7000 kg/m^3"}}
    assert validation.c4_of_scenario(light) == pytest.approx(math.sqrt(6 * G / 7000.0), rel=1e-14)
    with pytest.raises(ValueError):
        validation.c4_of_scenario({**base, "specimen": {"packing": "fcc"}})
