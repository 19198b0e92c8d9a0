//! The energy balance (docs/physics-notes.md, "Energy balance"): velocity Verlet conserves
//! the shadow energy E − B of a linear system to round-off, the dissipated work of every
//! damping is the energy its forces take out (exact on a linear pair, the exact decay of
//! global damping, the same bits for any thread count), and every scenario in scenarios/,
//! run through the binary at a reduced size, keeps |E + D − W − E0| within its bound
//! max B + (ŝ + 1e-12)·scale, which falls as Δt² where B dominates. The negative controls
//! show that the check fails without the dissipated work or with half the Δt² term.

#![allow(clippy::needless_range_loop)]

mod cli_common;
mod common;

use common::{Claim, D, agitated, lattice, record, rotation, steel};
use glam::DVec3;
use mdca::boundary::Constraints;
use mdca::damping::{Damping, PairViscosity};
use mdca::energy::Balance;
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Packing};
use mdca::rotation::RotationMode;
use mdca::system::System;
use std::path::Path;
use std::time::Instant;

/// e = E + D − W − E0 and the shadow correction B of the current state.
fn balance_terms(sim: &Simulation, e0: f64) -> (f64, f64, f64) {
    let b = sim.books();
    let total = sim.energies().total();
    (
        total + b.dissipated_work - b.external_work - e0,
        b.shadow_correction,
        total,
    )
}

/// A 2×2×2 cube whose two x layers move apart at 10 m/s (a large amplitude keeps the
/// round-off of the positions small against it): the four x bonds stretch alike
/// and the others translate, a 1D oscillator (the normal law is linear along the bond),
/// with the given damping.
fn linear_pair(damping: &str) -> Simulation {
    let lat = lattice(Packing::Cubic, [2, 2, 2], [[FaceTopology::Open; 2]; 3]);
    let mut sys = System::from_lattice(&lat, steel(), rotation(RotationMode::None, Packing::Cubic));
    for i in 0..sys.n_real {
        let side = if sys.pos.get(i).x > 0.5 * D {
            5.0
        } else {
            -5.0
        };
        sys.vel.set(i, DVec3::new(side, 0.0, 0.0));
    }
    let dt = 0.2 * D / steel().vp();
    sys.damping = match damping {
        "none" => Damping::None,
        "pair" => Damping::Pair(PairViscosity::new(&sys, 0.1, 0.1, 0.1)),
        "local" => Damping::Local { alpha: 0.3 },
        "global" => Damping::Global { c: 2e-2 / dt },
        _ => unreachable!(),
    };
    Simulation::new(sys, Constraints::default(), Vec::new(), dt)
}

#[test]
fn verlet_conserves_the_shadow_energy_of_a_linear_pair() {
    // H~ = KE + PE − (Δt²/8) Σ|F|²/m; for the oscillator ½v² + ½ω²x²(1 − ω²Δt²/4).
    let mut sim = linear_pair("none");
    let (_, b0, e0) = balance_terms(&sim, 0.0);
    let (mut swing, mut drift): (f64, f64) = (0.0, 0.0);
    for _ in 0..2000 {
        sim.step().unwrap();
        let (e, b, _) = balance_terms(&sim, e0);
        swing = swing.max(e.abs());
        drift = drift.max((e - (b - b0)).abs());
    }
    // The full-step energy swings by ω²Δt²/4 of E (0.28² / 4 = 2 %), the shadow energy by
    // the round-off of the positions.
    assert!(
        swing > 5e-3 * e0,
        "E swings by {:.3e} of E0 only",
        swing / e0
    );
    // Measured 5.7e-12: the positions round to ulp(d) = 4e-19 m against a 1.5e-6 m amplitude.
    assert!(
        drift < 3e-11 * e0,
        "E − B drifts by {:.3e} of E0",
        drift / e0
    );
}

#[test]
fn the_dissipated_work_is_the_energy_the_damping_takes_out_of_a_linear_pair() {
    // Exact for any impulse: E + D − E0 = B − B0 to round-off.
    for kind in ["pair", "local", "global"] {
        let mut sim = linear_pair(kind);
        let (_, b0, e0) = balance_terms(&sim, 0.0);
        let mut worst: f64 = 0.0;
        for _ in 0..400 {
            sim.step().unwrap();
            let (e, b, _) = balance_terms(&sim, e0);
            worst = worst.max((e - (b - b0)).abs());
        }
        let d = sim.dissipated_work();
        assert!(d > 0.3 * e0, "{kind}: D = {:.3e} of E0 only", d / e0);
        // Measured ≤ 5.7e-13 over 400 steps (round-off).
        assert!(
            worst < 3e-12 * e0,
            "{kind}: E + D − E0 − (B − B0) = {:.3e} of E0",
            worst / e0
        );
    }
}

#[test]
fn global_damping_of_a_rigid_translation_dissipates_the_exact_decay() {
    // No strain, no force: each half kick multiplies v by 1 − cΔt/2, so after n steps
    // KE = KE0 (1 − cΔt/2)^4n and D = KE0 − KE.
    let lat = lattice(Packing::Cubic, [3, 3, 3], [[FaceTopology::Open; 2]; 3]);
    let mut sys = System::from_lattice(&lat, steel(), rotation(RotationMode::None, Packing::Cubic));
    let v = DVec3::new(0.3, -0.2, 0.1);
    (0..sys.n_real).for_each(|i| sys.vel.set(i, v));
    let dt = 0.2 * D / steel().vp();
    let c = 2e-3 / dt;
    sys.damping = Damping::Global { c };
    let mut sim = Simulation::new(sys, Constraints::default(), Vec::new(), dt);
    let ke0 = sim.energies().kinetic;
    for n in 1..=500 {
        sim.step().unwrap();
        let exact = ke0 * (1.0 - (1.0 - 0.5 * c * dt).powi(4 * n));
        let d = sim.dissipated_work();
        assert!(
            (d - exact).abs() < 1e-12 * ke0,
            "step {n}: D = {d:e} J, exact {exact:e} J"
        );
    }
    assert!(sim.dissipated_work() > 0.8 * ke0);
}

#[test]
fn the_balance_of_a_free_block_is_the_change_of_the_shadow_correction() {
    // Random velocities, no damping: e(t) = B(t) − B(0) up to the nonlinearity of the law,
    // and E − B is conserved far better than E.
    for (p, m) in [
        (Packing::Cubic, RotationMode::None),
        (Packing::Cubic, RotationMode::Independent),
        (Packing::Fcc, RotationMode::Independent),
    ] {
        let mut sim = agitated(p, m, 6, FaceTopology::Open, 0.5);
        let mut balance = Balance::default();
        let (_, b0, e0) = balance_terms(&sim, 0.0);
        balance.record(0, e0, &sim.books());
        let (mut swing, mut shadow): (f64, f64) = (0.0, 0.0);
        for step in 1..=2000 {
            sim.step().unwrap();
            if step % 10 == 0 {
                let (e, b, total) = balance_terms(&sim, e0);
                swing = swing.max(e.abs());
                shadow = shadow.max((e - (b - b0)).abs());
                balance.record(step, total, &sim.books());
            }
        }
        println!(
            "{p:?} {m:?}: max |E − E0| {:.3e} of E0, max |e − ΔB| {:.3e} of E0, ŝ {:.2e}",
            swing / e0,
            shadow / e0,
            balance.max_bond_strain
        );
        assert!(balance.met, "{p:?} {m:?}: {}", balance.line(false));
        // Measured: E swings by 2–2.7 % of E0, E − B by 1.5–3.6e-6 of E0.
        assert!(
            shadow < 1e-3 * swing,
            "{p:?} {m:?}: E − B varies by {shadow:.3e} J, E by {swing:.3e} J"
        );
        assert!(
            shadow <= balance.bound_nonlinear,
            "{p:?} {m:?}: e − ΔB = {shadow:.3e} J above the allowance {:.3e} J",
            balance.bound_nonlinear
        );
    }
}

#[test]
fn the_dissipated_work_does_not_depend_on_the_thread_count() {
    // 21³ automata: more than one chunk of the per-automaton sums.
    let run = |threads: usize, kind: &str| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let sim = agitated(
                Packing::Cubic,
                RotationMode::Independent,
                21,
                FaceTopology::Open,
                1.0,
            );
            let mut sys = sim.sys;
            sys.damping = match kind {
                "pair" => Damping::Pair(PairViscosity::new(&sys, 0.05, 0.05, 0.05)),
                "local" => Damping::Local { alpha: 0.5 },
                _ => Damping::Global { c: 1e-3 / sim.dt },
            };
            let mut sim = Simulation::new(sys, sim.constraints, sim.loads, sim.dt);
            for _ in 0..15 {
                sim.step().unwrap();
            }
            (
                sim.dissipated_work().to_bits(),
                sim.books().shadow_correction.to_bits(),
            )
        })
    };
    for kind in ["pair", "local", "global"] {
        let one = run(1, kind);
        assert!(f64::from_bits(one.0) > 0.0, "{kind}: nothing dissipated");
        assert_eq!(one, run(3, kind), "{kind}: 1 and 3 threads differ");
    }
}

// ---- Every scenario through the binary ----

/// What a scenario run left in its file.
struct Run {
    name: String,
    damped: bool,
    /// Per frame: E, W, D, B, ŝ.
    total: Vec<f64>,
    work: Vec<f64>,
    dissipated: Vec<f64>,
    shadow: Vec<f64>,
    strain: Vec<f64>,
    attr_bound: f64,
    attr_met: u8,
    seconds: f64,
}

impl Run {
    fn error(&self, with_dissipated: bool) -> Vec<f64> {
        (0..self.total.len())
            .map(|k| {
                let d = if with_dissipated {
                    self.dissipated[k]
                } else {
                    0.0
                };
                self.total[k] + d - self.work[k] - self.total[0]
            })
            .collect()
    }
    /// The running bound max B + (ŝ + 1e-12)·scale, with `verlet` times the Δt² term.
    fn bound(&self, verlet: f64) -> Vec<f64> {
        let (mut b, mut s, mut scale) = (0.0f64, 0.0f64, 0.0f64);
        (0..self.total.len())
            .map(|k| {
                b = b.max(self.shadow[k]);
                s = s.max(self.strain[k]);
                scale = scale
                    .max(self.work[k].abs())
                    .max(self.total[k])
                    .max(self.total[0])
                    .max(self.dissipated[k]);
                verlet * b + (s + 1e-12) * scale
            })
            .collect()
    }
    /// max_t |e(t)| / bound(t).
    fn worst(&self, with_dissipated: bool, verlet: f64) -> f64 {
        self.error(with_dissipated)
            .iter()
            .zip(self.bound(verlet))
            .map(|(e, b)| e.abs() / b.max(1e-300))
            .fold(0.0, f64::max)
    }
}

fn read(f: &hdf5::File, name: &str) -> Vec<f64> {
    f.dataset(&format!("observables/{name}/value"))
        .and_then(|d| d.read_raw::<f64>())
        .unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The reductions of the scenarios that are too large for a test: the 3D Lamb runs at
/// d = 5 mm on a 0.1 m cube for 16 µs, the spherical rotation wave on 24³ FCC layers.
fn reduction(name: &str) -> Vec<&'static str> {
    match name {
        "lamb" | "lamb_norotation" | "lamb_fcc" | "lamb_fcc_norotation" => vec![
            r#"specimen.size="5 mm""#,
            r#"specimen.extent=["0.1 m", "0.1 m", "0.1 m"]"#,
            r#"time.end="16 us""#,
            "probe=[]",
        ],
        "rotation_wave_spherical" => vec![
            "specimen.layers=[24, 24, 24]",
            r#"load[0].at=["21.2132 mm", "21.2132 mm", "21.2132 mm"]"#,
            r#"time.end="3 us""#,
            "probe=[]",
        ],
        _ => Vec::new(),
    }
}

fn run_scenario(dir: &Path, name: &str, extra: &[&str]) -> Run {
    let out = dir.join(format!("{name}_{}.h5", extra.len()));
    let mut cmd = cli_common::mdca();
    cmd.arg("run")
        .arg(cli_common::scenario(&format!("{name}.toml")))
        .arg("-o")
        .arg(&out)
        .arg("--force");
    for s in reduction(name).iter().chain(extra) {
        cmd.args(["--set", s]);
    }
    let t0 = Instant::now();
    let o = cli_common::run(&mut cmd);
    let seconds = t0.elapsed().as_secs_f64();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{name}: {}",
        cli_common::describe(&o)
    );
    let stdout = cli_common::text(&o.stdout);
    assert!(
        stdout.contains("energy balance at step"),
        "{name}: no balance line\n{stdout}"
    );
    let f = hdf5::File::open(&out).expect("open output");
    let attrs = f.group("observables").unwrap();
    let attr = |n: &str| attrs.attr(n).unwrap();
    let text = std::fs::read_to_string(cli_common::scenario(&format!("{name}.toml"))).unwrap();
    Run {
        name: name.to_string(),
        damped: text.contains("[damping]") || extra.iter().any(|s| s.starts_with("damping=")),
        total: read(&f, "total_energy"),
        work: read(&f, "external_work"),
        dissipated: read(&f, "dissipated_work"),
        shadow: read(&f, "shadow_correction"),
        strain: read(&f, "max_bond_strain"),
        attr_bound: attr("energy_balance_bound").read_scalar().unwrap(),
        attr_met: attr("energy_balance_met").read_scalar().unwrap(),
        seconds,
    }
}

fn scenario_names() -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(cli_common::root().join("scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn every_scenario_keeps_its_energy_balance_within_the_bound() {
    let dir = cli_common::tempdir();
    let names = scenario_names();
    assert!(names.len() >= 18, "{names:?}");
    for name in &names {
        let r = run_scenario(dir.path(), name, &[]);
        let e = r.error(true);
        let bound = r.bound(1.0);
        let last = e.len() - 1;
        println!(
            "{:<26} {:5.2} s  |e| {:.3e}  bound {:.3e} (Δt² {:.3e})  |e|/bound {:.3}  without D {:.3}",
            r.name,
            r.seconds,
            e[last].abs(),
            bound[last],
            r.shadow.iter().fold(0.0f64, |a, &b| a.max(b)),
            r.worst(true, 1.0),
            r.worst(false, 1.0),
        );
        assert_eq!(r.attr_met, 1, "{name}: energy_balance_met is 0");
        assert!(
            (r.attr_bound - bound[last]).abs() <= 1e-9 * bound[last],
            "{name}: stored bound {:e} J, from the series {:e} J",
            r.attr_bound,
            bound[last]
        );
        assert!(r.worst(true, 1.0) <= 1.0, "{name}: |e| above the bound");
        if r.damped {
            // Negative control: without the dissipated work the check fails.
            let w = r.worst(false, 1.0);
            assert!(w > 2.0, "{name}: |E − W − E0| is only {w:.3} of the bound");
        }
    }
}

#[test]
fn the_verlet_term_is_needed_and_falls_as_dt_squared() {
    let dir = cli_common::tempdir();
    // Where the Δt² term dominates the bound, half of it is not enough (negative control).
    for name in [
        "lamb",
        "lamb_fcc_norotation",
        "quick",
        "rotation_wave_plane",
    ] {
        let r = run_scenario(dir.path(), name, &[]);
        let w = r.worst(true, 0.5);
        assert!(
            w > 1.2,
            "{name}: |e| is only {w:.3} of the bound with half the Δt² term"
        );
    }
    // The balance error follows Δt²: 0.2 d/vp against 0.1 d/vp.
    let coarse = run_scenario(dir.path(), "quick", &[]);
    let fine = run_scenario(dir.path(), "quick", &["time.courant=0.1"]);
    let last = |r: &Run| r.error(true).last().unwrap().abs();
    let ratio = last(&coarse) / last(&fine);
    assert!(
        (3.5..4.5).contains(&ratio),
        "quick: e(0.2 d/vp) / e(0.1 d/vp) = {ratio:.3}, expected 4"
    );
}

/// Cosserat at 0 < α_c < G with the translation coupled: the Lamb load drives the
/// displacement and α_c couples it to the micro-rotation. The balance holds within its bound,
/// and its error falls as Δt² (0.2 → 0.1 d/vp: ratio 4), so the energy of the couple part
/// (docs/physics-notes.md, its excess compliance) leaves no error of order one, which would
/// not fall with Δt. Measured 4.008 at α_c = G/4 and 4.016 at G/100.
#[test]
fn the_cosserat_balance_below_alpha_c_g_falls_as_dt_squared() {
    let dir = cli_common::tempdir();
    for (alpha, label) in [("19.84 GPa", "G/4"), ("0.7937 GPa", "G/100")] {
        let mode = r#"rotation.mode="cosserat""#;
        let alpha_c = format!(r#"rotation.alpha_c="{alpha}""#);
        let coarse = run_scenario(dir.path(), "lamb", &[mode, alpha_c.as_str()]);
        let fine = run_scenario(
            dir.path(),
            "lamb",
            &[mode, alpha_c.as_str(), "time.courant=0.1"],
        );
        for r in [&coarse, &fine] {
            assert_eq!(
                r.attr_met, 1,
                "cosserat α_c = {label}: energy_balance_met is 0"
            );
            assert!(
                r.worst(true, 1.0) <= 1.0,
                "cosserat α_c = {label}: |e| above the bound"
            );
        }
        let last = |r: &Run| r.error(true).last().unwrap().abs();
        let ratio = last(&coarse) / last(&fine);
        assert!(
            (3.5..4.5).contains(&ratio),
            "cosserat α_c = {label}: e(0.2 d/vp) / e(0.1 d/vp) = {ratio:.3}, expected 4"
        );
        record(&Claim {
            key: &format!(
                "energy-balance.cosserat-lamb.alpha-c-{}",
                label.replace('/', "-").to_lowercase()
            ),
            claim: &format!(
                "reduced Lamb run, cosserat α_c = {label}: energy-balance error at 0.2 d/vp over that at 0.1 d/vp"
            ),
            measured: ratio,
            reference: 4.0,
            reference_from: "second order of velocity Verlet: Δt²",
            unit: "",
            tolerance: 0.125,
            note: "both runs within their bound",
            test: "tests/energy_balance.rs::the_cosserat_balance_below_alpha_c_g_falls_as_dt_squared",
        });
    }
}

#[test]
fn damping_in_the_kicks_balances_with_grips_and_symmetry_planes() {
    // The scenarios use pair viscosity; local and global damping act in the kicks, where
    // constrained components and the symmetry weights (FCC automata on the planes count ½)
    // are corrected for.
    let dir = cli_common::tempdir();
    for (name, damping) in [
        ("uniaxial_tension", r#"damping={type="local", alpha=0.5}"#),
        (
            "uniaxial_tension",
            r#"damping={type="global", c="2e4 1/s"}"#,
        ),
        ("lamb_fcc", r#"damping={type="global", c="2e4 1/s"}"#),
    ] {
        let r = run_scenario(dir.path(), name, &[damping]);
        let (with, without) = (r.worst(true, 1.0), r.worst(false, 1.0));
        println!("{name} {damping}: |e|/bound {with:.3}, without D {without:.3}");
        assert_eq!(r.attr_met, 1, "{name} {damping}: energy_balance_met is 0");
        assert!(with <= 1.0, "{name} {damping}: |e| above the bound");
        assert!(
            without > 2.0,
            "{name} {damping}: without D only {without:.3}"
        );
    }
}
