//! Minimum time per call of each kernel pass on a periodic block (robust to a noisy
//! machine): `cargo run --release --example kernel_timing -- [cubic|fcc] [layers] [mode] [reps]`.

use mdca::bench::block;
use mdca::interaction::StepKernels;
use mdca::lattice::Packing;
use mdca::rotation::RotationMode;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let packing = match args.get(1).map(String::as_str) {
        Some("fcc") => Packing::Fcc,
        _ => Packing::Cubic,
    };
    let layers: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(22);
    let mode = match args.get(3).map(String::as_str) {
        Some("none") => RotationMode::None,
        Some("averaged") => RotationMode::Averaged,
        Some("cosserat") => RotationMode::Cosserat,
        _ => RotationMode::Independent,
    };
    let reps: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(50);
    let mut sim = block(packing, mode, layers);
    for _ in 0..3 {
        sim.step().unwrap();
    }
    let n = sim.sys.n_real as f64;
    let dt = sim.dt;
    let only = std::env::var("KT_ONLY").ok();
    let mut time = |name: &str, f: &mut dyn FnMut(&mut mdca::integrator::Simulation)| {
        if only.as_deref().is_some_and(|o| !name.contains(o)) {
            return;
        }
        let mut best = f64::INFINITY;
        for _ in 0..reps {
            let t0 = Instant::now();
            f(&mut sim);
            best = best.min(t0.elapsed().as_secs_f64());
        }
        println!("{name:<22} {:8.1} ns/automaton", best * 1e9 / n);
    };
    time("pass A (strain)", &mut |s| {
        StepKernels::strain_and_average(&mut s.sys)
    });
    time("pass B (bonds)", &mut |s| {
        StepKernels::update_bonds(&mut s.sys, dt)
    });
    time("pass C (forces)", &mut |s| {
        StepKernels::gather_forces(&mut s.sys)
    });
    time("passes B+C", &mut |s| {
        StepKernels::update_bonds_and_forces(&mut s.sys, dt)
    });
    time("whole step", &mut |s| s.step().unwrap());
    time("bond energy", &mut |s| {
        std::hint::black_box(StepKernels::bond_energy(&s.sys));
    });
    time("energies", &mut |s| {
        std::hint::black_box(s.energies());
    });
    time("frame sums", &mut |s| {
        std::hint::black_box(s.frame_sums(None));
    });
    let settings = mdca::output::OutputSettings {
        file: "unused.h5".into(),
        every: 1,
        fields: vec![
            mdca::output::Field::Position,
            mdca::output::Field::Velocity,
            mdca::output::Field::AngularVelocity,
        ],
        f64_fields: false,
        f64_position: true,
        compression: false,
        mdanalysis_compat: false,
        live: false,
    };
    time("frame capture", &mut |s| {
        std::hint::black_box(mdca::output::capture(
            &s.sys,
            &settings,
            0,
            0.0,
            &Default::default(),
        ));
    });
}
