//! Loading experiments against theory (docs/theory.md §6): the scenarios simple_shear*.toml and
//! uniaxial_{tension,compression}.toml run through the `mdca` binary (reduced sizes via
//! `--set`), their loading diagrams are read from the HDF5 output and the slopes after the
//! ramp are compared with G, 2G, E and ν of the paper's steel.
//!
//! Where the finite specimen differs from the continuum the difference is measured on two
//! sizes and shown to be a boundary effect (it scales with 1/N and extrapolates to the
//! continuum value); the tolerances below say where each number comes from.

mod cli_common;
#[path = "common/record.rs"]
mod record;

use cli_common::*;
use record::{Claim, record};
use std::path::Path;

// The paper's steel of the scenarios (docs/theory.md §6): ρ, vp, vs, and the moduli from them.
const RHO: f64 = 7800.0;
const VP: f64 = 5950.0;
const VS: f64 = 3190.0;
const G: f64 = RHO * VS * VS;
const LAMBDA: f64 = RHO * VP * VP - 2.0 * G;
const NU: f64 = LAMBDA / (2.0 * (LAMBDA + G));
const E: f64 = 2.0 * G * (1.0 + NU);
const D: f64 = 2.5e-3;

fn read(file: &hdf5::File, name: &str) -> Vec<f64> {
    file.dataset(name)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
        .read_raw::<f64>()
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Run a scenario with overrides (all values in f64) and open its output.
fn run_scenario(dir: &Path, name: &str, sets: &[String]) -> hdf5::File {
    let out = dir.join(format!("{name}_{}.h5", tag(sets)));
    let mut cmd = mdca();
    cmd.arg("run")
        .arg(scenario(&format!("{name}.toml")))
        .arg("-o")
        .arg(&out)
        .arg("--quiet")
        .args(["--set", "output.precision=\"f64\""]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let o = run(&mut cmd);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{name} {sets:?}: {}",
        describe(&o)
    );
    hdf5::File::open(&out).expect("open output")
}

/// A file-name tag from the overrides (distinct runs of one scenario in one directory).
fn tag(sets: &[String]) -> usize {
    sets.iter()
        .flat_map(|s| s.bytes())
        .fold(7usize, |h, b| h.wrapping_mul(31).wrapping_add(b as usize))
        % 1_000_000
}

/// Least-squares slope of y(x).
fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

/// A loading diagram: time, force [T][3] and displacement [T][3] of `boundary_<face>`.
struct Diagram {
    time: Vec<f64>,
    force: Vec<[f64; 3]>,
    disp: Vec<[f64; 3]>,
    area: f64,
}

fn triples(v: Vec<f64>) -> Vec<[f64; 3]> {
    v.chunks(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn diagram(f: &hdf5::File, face: &str) -> Diagram {
    let g = format!("observables/boundary_{face}");
    let force = f
        .dataset(&format!("{g}/force/value"))
        .ok()
        .map(|_| triples(read(f, &format!("{g}/force/value"))))
        .unwrap_or_default();
    Diagram {
        time: read(f, &format!("{g}/displacement/time")),
        force,
        disp: triples(read(f, &format!("{g}/displacement/value"))),
        area: f
            .dataset(&format!("{g}/area"))
            .map_or(0.0, |d| d.read_scalar::<f64>().expect("area")),
    }
}

/// Slope of the force component `fc` / area against the displacement component `dc` / length
/// over the samples at t ≥ t0 (the loaded part after the ramp).
fn diagram_slope(d: &Diagram, fc: usize, dc: usize, length: f64, t0: f64) -> f64 {
    let k: Vec<usize> = (0..d.time.len()).filter(|&k| d.time[k] >= t0).collect();
    assert!(k.len() >= 10, "only {} samples after the ramp", k.len());
    let x: Vec<f64> = k.iter().map(|&k| d.disp[k][dc] / length).collect();
    let y: Vec<f64> = k.iter().map(|&k| d.force[k][fc] / d.area).collect();
    slope(&x, &y)
}

/// Frames of a per-automaton field: [frame][automaton][3].
fn frames(f: &hdf5::File, field: &str, n: usize) -> Vec<Vec<[f64; 3]>> {
    let v = read(f, &format!("particles/automata/{field}/value"));
    v.chunks(3 * n).map(|c| triples(c.to_vec())).collect()
}

fn initial(f: &hdf5::File) -> Vec<[f64; 3]> {
    triples(read(f, "particles/automata/initial_position"))
}

/// Value of a diagram series at time t (linear interpolation).
fn at(time: &[f64], y: &[f64], t: f64) -> f64 {
    let k = time.partition_point(|&s| s < t).clamp(1, time.len() - 1);
    let w = (t - time[k - 1]) / (time[k] - time[k - 1]);
    y[k - 1] + w * (y[k] - y[k - 1])
}

/// One simple-shear run: the nominal slope (boundary force / area against top displacement /
/// distance between the grips), the interior modulus and rotation.
struct Shear {
    /// dτ/dγ of the loading diagram.
    nominal: f64,
    /// Δτ/Δγ_int between the last two frames, γ_int = ∂u_x/∂z fitted in the middle half.
    interior: f64,
    /// Mean θ_y of the middle half over γ_int/2 at the last frame.
    rotation_ratio: f64,
    /// Mean θ_y over γ/2 with the nominal γ.
    rotation_nominal: f64,
    /// max |θ_x|, |θ_z| over γ_int.
    off_axis: f64,
}

/// Simple shear with `nz` layers; ramp and end scale with the column height so that the
/// loading is equally slow in transit times (the scenario: 12 layers, 60 µs ramp).
fn shear(dir: &Path, name: &str, nz: usize, base: usize, rotation: bool) -> Shear {
    let rise = 60e-6 * nz as f64 / base as f64;
    let f = run_scenario(
        dir,
        name,
        &[
            format!("specimen.layers=[4,4,{nz}]"),
            format!("boundary.z_max.function.rise=\"{} us\"", rise * 1e6),
            format!("time.end=\"{} us\"", rise * 1e6 * 8.0 / 3.0),
        ],
    );
    let x0 = initial(&f);
    let n = x0.len();
    let mut zs: Vec<f64> = x0.iter().map(|p| p[2]).collect();
    zs.sort_by(f64::total_cmp);
    zs.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    assert_eq!(zs.len(), nz);
    let height = zs[nz - 1] - zs[0];
    let top = diagram(&f, "z_max");
    let nominal = diagram_slope(&top, 0, 0, height, 1.25 * rise);

    // Interior: the middle half of the column, away from the boundary layers of the grips.
    let (lo, hi) = (zs[nz / 4] - 1e-9, zs[3 * nz / 4] + 1e-9);
    let inner: Vec<usize> = (0..n).filter(|&i| x0[i][2] > lo && x0[i][2] < hi).collect();
    let u = frames(&f, "displacement", n);
    let tf = read(&f, "particles/automata/displacement/time");
    let nf = u.len();
    let gamma_int = |k: usize| {
        let z: Vec<f64> = inner.iter().map(|&i| x0[i][2]).collect();
        let ux: Vec<f64> = inner.iter().map(|&i| u[k][i][0]).collect();
        slope(&z, &ux)
    };
    let tau: Vec<f64> = top.force.iter().map(|v| v[0] / top.area).collect();
    let (k1, k2) = (nf - 2, nf - 1);
    assert!(
        tf[k1] >= 1.25 * rise,
        "frame {k1} at {} s is in the ramp",
        tf[k1]
    );
    let interior = (at(&top.time, &tau, tf[k2]) - at(&top.time, &tau, tf[k1]))
        / (gamma_int(k2) - gamma_int(k1));
    let (mut rotation_ratio, mut rotation_nominal, mut off_axis) = (f64::NAN, f64::NAN, 0.0);
    if rotation {
        let th = frames(&f, "rotation", n);
        let g = gamma_int(k2);
        let gnom = at(
            &top.time,
            &top.disp.iter().map(|d| d[0] / height).collect::<Vec<_>>(),
            tf[k2],
        );
        let mean = inner.iter().map(|&i| th[k2][i][1]).sum::<f64>() / inner.len() as f64;
        rotation_ratio = mean / (0.5 * g);
        rotation_nominal = mean / (0.5 * gnom);
        off_axis = inner
            .iter()
            .map(|&i| th[k2][i][0].abs().max(th[k2][i][2].abs()))
            .fold(0.0, f64::max)
            / g;
    }
    Shear {
        nominal,
        interior,
        rotation_ratio,
        rotation_nominal,
        off_axis,
    }
}

/// Simple shear with rotation (cubic or FCC): the nominal slope is G(1 + c/(n − 1)) with a
/// boundary layer at the grips, the interior slope is G, the rotation is θ_y = +γ/2.
fn check_shear_with_rotation(name: &str, base: usize) {
    let tmp = tempdir();
    let (n1, n2) = (base, 2 * base);
    let s1 = shear(tmp.path(), name, n1, base, true);
    let s2 = shear(tmp.path(), name, n2, base, true);
    let (h1, h2) = ((n1 - 1) as f64, (n2 - 1) as f64);
    // Richardson extrapolation in 1/(n − 1): the continuum slope of an unbounded column.
    let extrapolated = (h2 * s2.nominal - h1 * s1.nominal) / (h2 - h1);
    let c1 = (s1.nominal / G - 1.0) * h1;
    let c2 = (s2.nominal / G - 1.0) * h2;
    eprintln!(
        "{name}: nominal slope {:.3} GPa ({n1} layers), {:.3} GPa ({n2}); excess × (n − 1) = \
         {c1:.3}, {c2:.3}; extrapolated {:.3} GPa; interior {:.3}, {:.3} GPa; θ_y/(γ_int/2) \
         {:.5}, {:.5}; θ_y/(γ/2) {:.4}, {:.4}; off-axis {:.1e}",
        s1.nominal / 1e9,
        s2.nominal / 1e9,
        extrapolated / 1e9,
        s1.interior / 1e9,
        s2.interior / 1e9,
        s1.rotation_ratio,
        s2.rotation_ratio,
        s1.rotation_nominal,
        s2.rotation_nominal,
        s1.off_axis,
    );
    // Boundary layer. The fixed grip holds ω = 0 and the moved layer, bonded on one side only,
    // lags too (θ_y/(γ/2) by layer from the bottom of the 12-layer column: 0, 0.77, 0.98,
    // 1.04, ... and 0.67 in the top layer), while the interior rotates by γ/2: over the first
    // bonds the relative rotation is not compensated and their tangential stiffness tends to
    // the 2G of mode "none". The column is stiffer by a fixed number of layers' worth,
    // G_n = G (1 + c/h + b/h²), h = n − 1 bond layers; measured (excess × h) = 0.627 (h = 11),
    // 0.610 (23), 0.60 (47) cubic; 0.661 (15), 0.647 (31) FCC. Assert that the excess is
    // positive, below one layer's worth, and a boundary effect: (excess × h) the same for
    // both heights within 10 %.
    //
    // Quasi-static error of the nominal slope, measured on the 12-layer column: half the
    // loading rate with twice the ramp changes it by 1e-4, ξ = 0.3 instead of 0.1 by 1.5e-4.
    // It is negligible against the boundary effect.
    for (c, n) in [(c1, n1), (c2, n2)] {
        assert!(
            c > 0.2 && c < 1.0,
            "{name}, {n} layers: excess × (n − 1) = {c:.3}"
        );
    }
    assert!(
        (c1 - c2).abs() < 0.1 * c1,
        "{name}: the excess does not scale as 1/(n − 1): {c1:.3} vs {c2:.3}"
    );
    // Extrapolation: it removes the c/h term; what remains is −b/(h1 h2), and
    // c1 − c2 = b (1/h1 − 1/h2). With the 10 % bound above, |b| < 0.1 c1/(1/h1 − 1/h2) = 1.3
    // (cubic), 1.9 (FCC), so the remainder is below 0.5 % (cubic 1.3/253, FCC 1.9/465), plus
    // 3 × 1e-4 dynamic error. Measured −0.13 % (79.263 GPa, cubic; b = 0.36 from c1 − c2
    // predicts −0.14 %) and −0.09 % (79.300 GPa, FCC).
    assert!(
        (extrapolated / G - 1.0).abs() < 0.005,
        "{name}: extrapolated slope {:.3} GPa, G = 79.37 GPa",
        extrapolated / 1e9
    );
    let test = format!("tests/experiments.rs::check_shear_with_rotation (\"{name}\")");
    record(&Claim {
        key: &format!("experiments.{name}.extrapolated"),
        claim: &format!(
            "{name}: slope of the loading diagram extrapolated to an unbounded column ({n1} and {n2} layers)"
        ),
        measured: extrapolated,
        reference: G,
        reference_from: "G of the material",
        unit: "Pa",
        tolerance: 0.005,
        note: &format!(
            "nominal slopes {:.2} and {:.2} GPa: the grips' boundary layers, G(1 + c/(n − 1)) with c = {c1:.3}, {c2:.3}",
            s1.nominal / 1e9,
            s2.nominal / 1e9
        ),
        test: &test,
    });
    // Interior: homogeneous simple shear in the middle half, τ = G γ_int (the stress is the
    // same in every layer), free of the boundary layers. Taken from two frames rather than a
    // fit over the diagram, so the residual oscillation of the interior strain is not
    // averaged out: measured 79.52, 79.36, 79.54 GPa (cubic, 12, 24, 48 layers), 79.37,
    // 79.42 (FCC). 0.5 % is a bound from these measurements (twice the largest deviation),
    // not derived: the oscillation left by the ramp has no model here. A modulus off by 10 %
    // (the negative control of the issue) fails it twentyfold.
    for (s, n) in [(&s1, n1), (&s2, n2)] {
        assert!(
            (s.interior / G - 1.0).abs() < 0.005,
            "{name}, {n} layers: interior slope {:.3} GPa",
            s.interior / 1e9
        );
    }
    // Rotation: u_x = γ z has the spin θ_y = ½(∂u_x/∂z − ∂u_z/∂x) = +γ/2 (the mirror image of
    // docs/theory.md §3b, u_x = γ y → θ_z = −γ/2). In the middle half of the taller column the
    // automata rotate by half the local shear: measured 0.99992 (cubic, 24 layers), 0.99997
    // (FCC, 32); in the 12-layer (16 FCC) column the middle half begins three layers from the
    // grip and still sees the tail of the rotational boundary layer: 0.9936 (0.9968), hence
    // 0.5 % and 2 %. Against the nominal γ the ratio is 1 + O(1/h) > 1 (the interior strains
    // more than the stiff boundary layers): measured 1.026 (cubic, h = 23), 1.021 (FCC, 31).
    assert!(
        (s2.rotation_ratio - 1.0).abs() < 0.005,
        "{name}: θ_y/(γ_int/2) = {:.5} (expected +1: the sign of the spin)",
        s2.rotation_ratio
    );
    record(&Claim {
        key: &format!("experiments.{name}.rotation"),
        claim: &format!(
            "{name}: rotation of the interior automata over half the interior shear, θ_y/(γ/2) ({n2} layers)"
        ),
        measured: s2.rotation_ratio,
        reference: 1.0,
        reference_from: "the continuum spin of simple shear u_x = γz: θ_y = +γ/2",
        unit: "",
        tolerance: 0.005,
        note: "sign included",
        test: &test,
    });
    assert!(
        s1.rotation_ratio > 0.98 && s1.rotation_ratio < 1.02,
        "{name}, {n1} layers: θ_y/(γ_int/2) = {:.5}",
        s1.rotation_ratio
    );
    assert!(s2.rotation_nominal > 1.0 && s2.rotation_nominal < 1.0 + 1.0 / h2);
    // θ_x and θ_z vanish by symmetry (periodic in x and y): round-off only.
    assert!(s1.off_axis < 1e-6 && s2.off_axis < 1e-6);
}

#[test]
fn simple_shear_cubic_with_rotation_gives_g_and_half_the_shear_as_rotation() {
    check_shear_with_rotation("simple_shear", 12);
}

#[test]
fn simple_shear_fcc_with_rotation_gives_g() {
    check_shear_with_rotation("simple_shear_fcc", 16);
}

#[test]
fn simple_shear_without_rotation_gives_2g() {
    let tmp = tempdir();
    let s = shear(tmp.path(), "simple_shear_norotation", 12, 12, false);
    eprintln!(
        "simple_shear_norotation: nominal slope {:.3} GPa, interior {:.3} GPa (2G = {:.3})",
        s.nominal / 1e9,
        s.interior / 1e9,
        2.0 * G / 1e9
    );
    // Without an own rotation there is no rotational boundary layer: every bond has the
    // tangential stiffness of 2G from the first layer on, the column is uniform and the
    // nominal slope is 2G up to the dynamic error (≤ 1.5e-4 with rotation, see above;
    // measured +6e-5); 5e-4. The interior value from two frames: 0.5 % as with rotation
    // (measured −0.04 %).
    assert!(
        (s.nominal / (2.0 * G) - 1.0).abs() < 5e-4,
        "nominal slope {:.3} GPa, 2G = 158.74 GPa",
        s.nominal / 1e9
    );
    assert!((s.interior / (2.0 * G) - 1.0).abs() < 0.005);
    record(&Claim {
        key: "experiments.simple_shear_norotation.nominal",
        claim: "simple_shear_norotation: slope of the loading diagram (12 layers)",
        measured: s.nominal,
        reference: 2.0 * G,
        reference_from: "2G: without rotation the bonds carry the whole shear",
        unit: "Pa",
        tolerance: 5e-4,
        note: "no rotational boundary layer without rotation",
        test: "tests/experiments.rs::simple_shear_without_rotation_gives_2g",
    });
}

/// One uniaxial run of a quarter bar with `w` layers in half the width and `4w` in half the
/// length (the aspect ratio of the scenario, 4 × 4 × 16, with the ramp scaled by the length).
struct Bar {
    modulus: f64,
    nu: f64,
    /// Lateral strain of the grip layer over the axial strain, −ū_x/(ε x̄), at the end.
    grip_nu: f64,
}

fn bar(dir: &Path, name: &str, w: usize) -> Bar {
    bar_of(dir, name, w, "cubic")
}

/// `bar` with another packing; its layer spacing h (d, or d/√2 for FCC) replaces d.
fn bar_of(dir: &Path, name: &str, w: usize, packing: &str) -> Bar {
    let h = if packing == "fcc" {
        D / std::f64::consts::SQRT_2
    } else {
        D
    };
    let rise = 40e-6 * w as f64 / 4.0;
    let f = run_scenario(
        dir,
        name,
        &[
            format!("specimen.packing=\"{packing}\""),
            // FCC: its damped stability limit is lower (the pair viscosity on 12 bonds).
            format!("time.courant={}", if packing == "fcc" { 0.15 } else { 0.2 }),
            format!("specimen.layers=[{w},{w},{}]", 4 * w),
            format!("boundary.z_max.function.rise=\"{} us\"", rise * 1e6),
            format!("time.end=\"{} us\"", rise * 1e6 * 3.0),
        ],
    );
    // The symmetry planes lie at 0; the first layer at ½h (cubic) or on the plane (FCC,
    // mirrored through a layer); the outer cell faces ½h beyond the last layer.
    let first = if packing == "fcc" { 0.0 } else { 0.5 * h };
    let length = first + (4 * w - 1) as f64 * h;
    let width = first + (w - 1) as f64 * h;
    let top = diagram(&f, "z_max");
    let grip_area = (width + 0.5 * h).powi(2);
    assert!(
        (top.area - grip_area).abs() < 1e-12,
        "grip area {} m², expected {grip_area} m²",
        top.area
    );
    let modulus = diagram_slope(&top, 2, 2, length, 1.25 * rise);
    // The roller grip exerts no lateral force.
    for v in &top.force {
        assert!(v[0] == 0.0 && v[1] == 0.0, "lateral grip force {v:?}");
    }
    // Lateral strain: the mean x displacement of the free face x_max over its distance from
    // the plane, against the axial strain.
    let side = diagram(&f, "x_max");
    let k: Vec<usize> = (0..top.time.len())
        .filter(|&k| top.time[k] >= 1.25 * rise)
        .collect();
    let eps: Vec<f64> = k.iter().map(|&k| top.disp[k][2] / length).collect();
    let lat: Vec<f64> = k.iter().map(|&k| side.disp[k][0] / width).collect();
    // The roller grip layer contracts too: its mean x displacement over its mean distance
    // from the plane x = 0.
    let x0 = initial(&f);
    let ids = f
        .dataset("observables/boundary_z_max/automaton")
        .and_then(|d| d.read_raw::<i64>())
        .expect("grip automata");
    let xbar = ids.iter().map(|&i| x0[i as usize][0]).sum::<f64>() / ids.len() as f64;
    let last = top.disp.len() - 1;
    Bar {
        modulus,
        nu: -slope(&eps, &lat),
        grip_nu: -top.disp[last][0] / xbar / (top.disp[last][2] / length),
    }
}

#[test]
fn uniaxial_tension_and_compression_give_e_and_nu() {
    let tmp = tempdir();
    let t4 = bar(tmp.path(), "uniaxial_tension", 4);
    let t8 = bar(tmp.path(), "uniaxial_tension", 8);
    let p4 = bar(tmp.path(), "uniaxial_compression", 4);
    let e_extra = 2.0 * t8.modulus - t4.modulus;
    let nu_extra = 2.0 * t8.nu - t4.nu;
    eprintln!(
        "uniaxial: E {:.3} GPa (N = 4), {:.3} GPa (N = 8), compression {:.3} GPa (N = 4); \
         (E_N/E − 1) N = {:.4}, {:.4}; extrapolated {:.3} GPa; ν {:.4}, {:.4}, compression \
         {:.4}; (ν_N − ν) N = {:.4}, {:.4}; extrapolated {:.4}; grip layer −ū_x/(ε x̄) {:.4}, \
         {:.4}",
        t4.modulus / 1e9,
        t8.modulus / 1e9,
        p4.modulus / 1e9,
        (t4.modulus / E - 1.0) * 4.0,
        (t8.modulus / E - 1.0) * 8.0,
        e_extra / 1e9,
        t4.nu,
        t8.nu,
        p4.nu,
        (t4.nu - NU) * 4.0,
        (t8.nu - NU) * 8.0,
        nu_extra,
        t4.grip_nu,
        t8.grip_nu
    );
    // Tension and compression: the model is linear up to geometric terms of the order of the
    // strain (|ε| ≤ 1.3e-4): the same modulus and ν to 2e-4 (measured 4e-7).
    assert!((t4.modulus / p4.modulus - 1.0).abs() < 2e-4);
    assert!((t4.nu - p4.nu).abs() < 2e-4);
    // Surface layers. A finite bar with free lateral faces is stiffer than the continuum:
    // the automata of a free face miss their outer neighbours, so their many-body volumetric
    // strain and their axial stiffness differ from the bulk; they are a fraction ~2/N of the
    // cross-section of a quarter bar of N × N layers. Measured on geometrically similar bars
    // (aspect 4, N layers in half the width): E_N = 214.21, 210.26, 208.27, 207.24 GPa for
    // N = 2, 4, 8, 16, i.e. (E_N/E − 1) N = 0.079, 0.081, 0.084, 0.089: E_N = E (1 + c/N +
    // b/N²) with c ≈ 0.087, b ≈ −0.026: +2.0 % at N = 4, +1.0 % at N = 8. (The end layer at
    // the roller grip adds an O(1/length) term of the same kind: 4 × 4 × 32 gives 210.58 GPa
    // against 210.26 for 4 × 4 × 16.) The quasi-static error is again small: half the loading
    // rate changes E_4 by 8e-5, ξ = 0.3 by 4e-5. Assert the sign, the 1/N scaling (c from the
    // two sizes within 15 %) and the extrapolation: its remainder is −b/(N1 N2) with
    // |b| < 0.15 c/(1/4 − 1/8) = 0.1, i.e. < 0.3 %; 0.5 %. Measured 206.27 GPa (+0.08 %,
    // as b = −0.026 predicts); from N = 8, 16: 206.21 GPa.
    let c4 = (t4.modulus / E - 1.0) * 4.0;
    let c8 = (t8.modulus / E - 1.0) * 8.0;
    for (c, n) in [(c4, 4), (c8, 8)] {
        assert!(c > 0.04 && c < 0.12, "N = {n}: (E_N/E − 1) N = {c:.4}");
    }
    assert!((c4 - c8).abs() < 0.15 * c4, "E_N − E does not scale as 1/N");
    assert!(
        (e_extra / E - 1.0).abs() < 0.005,
        "extrapolated E {:.3} GPa, E = 206.10 GPa",
        e_extra / 1e9
    );
    // Poisson's ratio from the free face: the same surface effect and the end of the bar at
    // the roller grip (whose layer has no outer neighbours either) enter the lateral strain:
    // ν_N − ν = +0.0372 (N = 2), +0.0151 (4), +0.0064 (8), +0.0028 (16): c/N + b/N² with
    // c ≈ 0.041, b ≈ 0.076 from N = 4, 8, so the 1/N extrapolation from 4 and 8 leaves
    // −b/32 = −0.0024 (measured 0.2959). Assert ν_N > ν, the bound 0.08/N (measured
    // (ν_N − ν) N = 0.060 and 0.051) and the extrapolation within 0.004 (b < 0.13).
    for (b, n) in [(&t4, 4.0), (&t8, 8.0)] {
        assert!(
            b.nu > NU && (b.nu - NU) * n < 0.08,
            "N = {n}: ν = {:.4}, continuum 0.2983",
            b.nu
        );
    }
    assert!(t8.nu < t4.nu);
    // The roller grip lets its layer contract (a clamped grip would hold it at 0): bonded on
    // one side only, the end layer contracts less than the bulk, measured −ū_x/(ε x̄) =
    // 0.231 = 0.78 ν (N = 4), 0.255 (N = 8). Assert between ν/2 and ν.
    for (b, n) in [(&t4, 4), (&t8, 8), (&p4, 4)] {
        assert!(
            b.grip_nu > 0.5 * NU && b.grip_nu < NU,
            "N = {n}: grip layer lateral strain / axial strain = {:.4}",
            -b.grip_nu
        );
    }
    assert!(
        (nu_extra - NU).abs() < 0.004,
        "extrapolated ν = {nu_extra:.4}, continuum 0.2983"
    );
    let test = "tests/experiments.rs::uniaxial_tension_and_compression_give_e_and_nu";
    record(&Claim {
        key: "experiments.uniaxial.cubic.e",
        claim: "uniaxial tension, cubic bars: E extrapolated to an unbounded section (N = 4, 8)",
        measured: e_extra,
        reference: E,
        reference_from: "E of the material",
        unit: "Pa",
        tolerance: 0.005,
        note: &format!(
            "E_N = {:.2}, {:.2} GPa: free-face layers, E(1 + c/N); compression equal to {:.0e}",
            t4.modulus / 1e9,
            t8.modulus / 1e9,
            (t4.modulus / p4.modulus - 1.0).abs()
        ),
        test,
    });
    record(&Claim {
        key: "experiments.uniaxial.cubic.nu",
        claim: "uniaxial tension, cubic bars: ν extrapolated to an unbounded section (N = 4, 8)",
        measured: nu_extra,
        reference: NU,
        reference_from: "ν of the material",
        unit: "",
        tolerance: 0.004 / NU,
        note: &format!("ν_N = {:.4}, {:.4}", t4.nu, t8.nu),
        test,
    });
}

/// FCC bars: the bulk has the continuum E and ν (the law gives C11 = λ + 2G and C12 = λ on
/// any packing with an isotropic fabric), and the free faces add boundary terms
/// E_N = E (1 + c/N + b/N² + …), as on the cubic bars but larger and of the other sign
/// (FCC bars are softer). Asserted without measured coefficients: the bars soften less as
/// they grow, E_N − E scales as 1/N to leading order ((E_N/E − 1) N from 8 and 16 within 25 %),
/// and the three-size extrapolation (8 E_16 − 6 E_8 + E_4)/3, which removes the c and b
/// terms, gives E within 0.5 % and ν within 0.005. Its remainder is O(1/N³): with
/// c ≈ −0.55 and b ≈ 0.3 (from the three sizes), a third-order term of b's size would leave
/// 0.3/(4·8·16) ≈ 0.06 %. Measured: E_N = 175.36, 191.83, 199.22 GPa, extrapolated 206.05 GPa
/// (−0.02 %); ν extrapolated 0.2981.
#[test]
fn uniaxial_tension_fcc_gives_e_and_nu() {
    let tmp = tempdir();
    let bars: Vec<Bar> = [4, 8, 16]
        .iter()
        .map(|&w| bar_of(tmp.path(), "uniaxial_tension", w, "fcc"))
        .collect();
    let c: Vec<f64> = bars
        .iter()
        .zip([4.0, 8.0, 16.0])
        .map(|(b, n)| (b.modulus / E - 1.0) * n)
        .collect();
    let extrapolate = |v: [f64; 3]| (8.0 * v[2] - 6.0 * v[1] + v[0]) / 3.0;
    let e_extra = extrapolate([bars[0].modulus, bars[1].modulus, bars[2].modulus]);
    let nu_extra = extrapolate([bars[0].nu, bars[1].nu, bars[2].nu]);
    eprintln!(
        "uniaxial FCC: E {:.3}, {:.3}, {:.3} GPa (N = 4, 8, 16); (E_N/E − 1) N = {:.4}, {:.4}, \
         {:.4}; extrapolated {:.3} GPa; ν {:.4}, {:.4}, {:.4}; extrapolated {:.4}; grip layer \
         −ū_x/(ε x̄) {:.4}, {:.4}, {:.4}",
        bars[0].modulus / 1e9,
        bars[1].modulus / 1e9,
        bars[2].modulus / 1e9,
        c[0],
        c[1],
        c[2],
        e_extra / 1e9,
        bars[0].nu,
        bars[1].nu,
        bars[2].nu,
        nu_extra,
        bars[0].grip_nu,
        bars[1].grip_nu,
        bars[2].grip_nu
    );
    assert!(
        bars[0].modulus < bars[1].modulus && bars[1].modulus < bars[2].modulus,
        "the bars should stiffen towards E as they grow"
    );
    assert!(
        (c[1] - c[2]).abs() < 0.25 * c[2].abs(),
        "E_N − E does not scale as 1/N: (E_N/E − 1) N = {c:?}"
    );
    assert!(
        (e_extra / E - 1.0).abs() < 0.005,
        "extrapolated E {:.3} GPa, E = 206.10 GPa",
        e_extra / 1e9
    );
    assert!(
        (nu_extra - NU).abs() < 0.005,
        "extrapolated ν {nu_extra:.4}, ν = 0.2983"
    );
    let test = "tests/experiments.rs::uniaxial_tension_fcc_gives_e_and_nu";
    let sizes = format!(
        "E_N = {:.2}, {:.2}, {:.2} GPa",
        bars[0].modulus / 1e9,
        bars[1].modulus / 1e9,
        bars[2].modulus / 1e9
    );
    record(&Claim {
        key: "experiments.uniaxial.fcc.e",
        claim: "uniaxial tension, FCC bars: E extrapolated to an unbounded section (N = 4, 8, 16)",
        measured: e_extra,
        reference: E,
        reference_from: "E of the material",
        unit: "Pa",
        tolerance: 0.005,
        note: &sizes,
        test,
    });
    record(&Claim {
        key: "experiments.uniaxial.fcc.nu",
        claim: "uniaxial tension, FCC bars: ν extrapolated to an unbounded section (N = 4, 8, 16)",
        measured: nu_extra,
        reference: NU,
        reference_from: "ν of the material",
        unit: "",
        tolerance: 0.005 / NU,
        note: "",
        test,
    });
}
