//! Bit-exact regression of the undamped dynamics. The hashes were recorded with the code
//! before damping, probes and loading diagrams existed (commit d5c113c): with `[damping]`
//! absent the step must produce the same bits. If a deliberate change of the undamped
//! physics changes them, rerun with `cargo test --release --test golden_undamped -- --nocapture`
//! and replace the constants (say why in the commit).

mod common;

use common::*;
use glam::DVec3;
use mdca::boundary::{Constraints, PrescribedMotion};
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Packing};
use mdca::loading::{ForceLoad, TimeFunction};
use mdca::rotation::RotationMode;

/// FNV-1a over the bits of the state.
fn hash(sim: &Simulation) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: f64| {
        for b in x.to_bits().to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    let s = &sim.sys;
    for v in [
        &s.pos, &s.vel, &s.omega, &s.tau, &s.phi, &s.force, &s.moment,
    ] {
        for x in v.iter() {
            x.to_array().into_iter().for_each(&mut eat);
        }
    }
    s.eps_v.iter().for_each(|&x| eat(x));
    eat(sim.external_work);
    h
}

/// An agitated block with a fixed bottom layer, a driven top layer and a point force.
fn constrained(packing: Packing, mode: RotationMode, faces: FaceTopology) -> Simulation {
    let lat = lattice(
        packing,
        [6, 6, 6],
        [[faces; 2], [faces; 2], [FaceTopology::Open; 2]],
    );
    let mut sys = mdca::system::System::from_lattice(&lat, steel(), rotation(mode, packing));
    for i in 0..sys.n_real {
        sys.vel.set(i, random_vec(i, 1) * 0.5);
        if mode.has_own_dof() {
            sys.omega.set(i, random_vec(i, 2) * (0.5 / D));
        }
    }
    let constraints = Constraints {
        fixed: lat.face_layer(2, 0),
        prescribed: vec![PrescribedMotion {
            automata: lat.face_layer(2, 1),
            value: DVec3::new(0.1, 0.0, 0.3),
            function: TimeFunction::SmoothRamp { rise: 2e-6 },
            start: 0.0,
            angular: false,
            components: [true; 3],
        }],
        on_plane: lat.on_plane.clone(),
    };
    let loads = vec![ForceLoad {
        automata: vec![lat.nearest(DVec3::splat(3.0 * D))],
        force: DVec3::new(0.0, 50.0, -100.0),
        function: TimeFunction::SineDome { duration: 1e-6 },
        start: 0.0,
    }];
    Simulation::new(sys, constraints, loads, dt_default())
}

/// The same simulation with the paper's force law of the averaged modes (the recorded
/// bits of the averaged cases predate the conservative law).
fn papers_law(sim: Simulation) -> Simulation {
    let mut sys = sim.sys;
    sys.set_conservative(false);
    Simulation::new(sys, sim.constraints, sim.loads, sim.dt)
}

fn cases() -> Vec<(String, Simulation)> {
    let mut v = Vec::new();
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in [
            RotationMode::None,
            RotationMode::Independent,
            RotationMode::Averaged,
        ] {
            v.push((
                format!("{p:?} {m:?} free agitated"),
                papers_law(agitated(p, m, 5, FaceTopology::Open, 2.0)),
            ));
            v.push((
                format!("{p:?} {m:?} constrained, symmetry x/y"),
                papers_law(constrained(p, m, FaceTopology::Symmetry)),
            ));
        }
    }
    // The conservative law of the averaged modes (recorded when it was introduced).
    for p in [Packing::Cubic, Packing::Fcc] {
        let m = RotationMode::Averaged;
        v.push((
            format!("{p:?} {m:?} conservative, free agitated"),
            agitated(p, m, 5, FaceTopology::Open, 2.0),
        ));
        v.push((
            format!("{p:?} {m:?} conservative, constrained, symmetry x/y"),
            constrained(p, m, FaceTopology::Symmetry),
        ));
    }
    v
}

/// Recorded at commit d5c113c (before damping/probes), 150 steps each; the four
/// `Independent` cases re-recorded when the force pass started to compute each bond force
/// once. All twelve re-recorded when the bond passes became a conflict-free scatter (issue
/// 7): the bonds are stored in blocks by direction, and each automaton sums its bond
/// forces in the order of the schedule instead of its adjacency order (the same values,
/// rounded in another order). The averaged cases run the paper's force law (its bits are
/// unchanged by the conservative law); the last four, the conservative law, were recorded
/// when it was introduced. The eight averaged cases were re-recorded when pass A started
/// to gather Ω per automaton (issue 7): each automaton sums r × Δv and A over its own
/// bonds in slot order instead of the schedule's order (the same values, rounded in
/// another order; positions agree to 1e-14 after 300 steps).
const GOLDEN: [u64; 16] = [
    0x6b8b6c0720d314af,
    0x24191d4ffb604f64,
    0x77e9a1daa0a1b00a,
    0x15844ab6f68e64da,
    0x71752c25f985c1ff,
    0xaf8039202d4f5e8e,
    0xae0767e82b4365c5,
    0xef37a6703b522821,
    0xc6328c8322c55ece,
    0xf81b7769fa50b2ce,
    0x7111544991f588ed,
    0xf680751d350a8060,
    0xf085ebc4c4f75aff,
    0xa0c9ea08ed023c58,
    0x9dfffba1eb88a010,
    0x36fbd13990de08be,
];

#[test]
fn undamped_steps_are_bit_identical_to_the_recorded_ones() {
    let mut got = Vec::new();
    for (name, mut sim) in cases() {
        for _ in 0..150 {
            sim.step().unwrap();
        }
        let h = hash(&sim);
        println!("{name}: {h:#018x}");
        got.push(h);
    }
    println!("const GOLDEN: [u64; 16] = {got:#018x?};");
    let bad: Vec<usize> = (0..got.len()).filter(|&k| got[k] != GOLDEN[k]).collect();
    assert!(
        bad.is_empty(),
        "cases {bad:?} differ from the recorded bits: {got:#018x?}"
    );
}
