//! Domain decomposition: a model split into ranks (threads of this process exchanging
//! halos) advances every owned automaton and bond bit for bit as the one-process run, for
//! any number of ranks, in every rotation mode and packing, across symmetry planes,
//! periodic faces, fixed layers, prescribed motions, loads and the completed surface.

mod common;

use common::*;
use mdca::domain::{self, Subdomain, ThreadHalo, ThreadHub};
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Packing};
use mdca::rotation::RotationMode;
use mdca::scenario::ScenarioText;

/// Run `steps` steps of `global` on `ranks` thread ranks, then the same steps in one
/// process, and compare every owned value bit for bit.
fn same_as_one_process(mut global: Simulation, ranks: usize, steps: usize, what: &str) {
    let parts = domain::slabs(global.sys.n_real, ranks);
    let subs = domain::split(&global.sys, &parts);
    let hub = ThreadHub::new(ranks);
    let locals: Vec<Simulation> = std::thread::scope(|s| {
        let handles: Vec<_> = subs
            .iter()
            .map(|sub| {
                let (global, hub) = (&global, &hub);
                s.spawn(move || {
                    let mut sim =
                        domain::local_simulation(global, sub, ThreadHalo::halo(hub, sub)).unwrap();
                    for _ in 0..steps {
                        sim.step().unwrap();
                    }
                    sim
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for _ in 0..steps {
        global.step().unwrap();
    }
    assert!(
        global.sys.vel.iter().any(|v| v.length() > 0.0),
        "{what}: nothing moves"
    );
    let halo: usize = subs.iter().map(Subdomain::halo_len).sum();
    assert!(halo > 0, "{what}: no rank has a halo");
    for (sub, local) in subs.iter().zip(&locals) {
        compare(
            &global,
            local,
            sub,
            &format!("{what}, rank {} of {ranks}", sub.rank),
        );
    }
}

fn compare(global: &Simulation, local: &Simulation, sub: &Subdomain, what: &str) {
    let d = domain::differences(&global.sys, &local.sys, sub, 5);
    assert!(d.is_empty(), "{what}: {}", d.join("; "));
    let owned_bonds = (0..local.sys.n_bonds())
        .filter(|&b| sub.owns_bond(&local.sys, b))
        .count();
    assert!(owned_bonds > 0, "{what}: owns no bond");
}

const MODES: [RotationMode; 4] = [
    RotationMode::None,
    RotationMode::Independent,
    RotationMode::Averaged,
    RotationMode::Cosserat,
];

#[test]
fn a_free_agitated_block_is_bit_identical_on_2_3_and_4_ranks() {
    for packing in [Packing::Cubic, Packing::Fcc] {
        for mode in MODES {
            let n = if packing == Packing::Fcc { 7 } else { 11 };
            for ranks in [2, 3, 4] {
                let sim = agitated(packing, mode, n, FaceTopology::Open, 2.0);
                same_as_one_process(sim, ranks, 30, &format!("{packing:?} {mode:?}"));
            }
        }
    }
}

#[test]
fn a_periodic_block_is_bit_identical_across_the_wrapping_rank_boundary() {
    for mode in [RotationMode::Independent, RotationMode::Cosserat] {
        let sim = agitated(Packing::Cubic, mode, 10, FaceTopology::Periodic, 2.0);
        same_as_one_process(sim, 3, 30, &format!("periodic {mode:?}"));
    }
}

/// A scenario built as the CLI builds it, then agitated so that every rank moves at once.
fn scenario(text: &str, sets: &[&str]) -> Simulation {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let mut sim = ScenarioText::new(text.to_string(), &sets)
        .unwrap()
        .setup()
        .unwrap()
        .build()
        .unwrap()
        .sim;
    for i in 0..sim.sys.n_real {
        sim.sys.vel.set(i, random_vec(i, 7) * 0.5);
    }
    // Set up anew, so that the initial forces are those of the agitated state.
    let mut agitated = Simulation::new(
        sim.sys.clone(),
        sim.constraints.clone(),
        sim.loads.clone(),
        sim.dt,
    );
    agitated.speed_limit = sim.speed_limit;
    agitated
}

const POINT_LOAD_QUARTER: &str = r#"
version = 1
title = "a point load on a quarter block"
[specimen]
packing = "cubic"
size = "2.5 mm"
layers = [9, 9, 12]
[material]
preset = "steel"
[rotation]
mode = "independent"
[boundary]
x_min = "symmetry"
y_min = "symmetry"
[[load]]
type = "force"
at = [0, 0, 0]
amplitude = "10 kN"
direction = [0, 0, 1]
function = { type = "sine_dome", duration = "1 us" }
[time]
end = "8 us"
[output]
file = "unused.h5"
"#;

#[test]
fn symmetry_planes_and_a_point_load_are_bit_identical_on_3_ranks() {
    for packing in ["cubic", "fcc"] {
        for mode in ["independent", "averaged", "cosserat"] {
            for surface in ["paper", "completed"] {
                let sets = [
                    format!("specimen.packing={packing:?}"),
                    format!("rotation.mode={mode:?}"),
                    if mode == "cosserat" {
                        "rotation.alpha_c=\"20 GPa\""
                    } else {
                        "title=\"x\""
                    }
                    .to_string(),
                    format!("boundary.surface={surface:?}"),
                    "boundary.z_min=\"symmetry\"".to_string(),
                ];
                let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
                let sim = scenario(POINT_LOAD_QUARTER, &sets);
                same_as_one_process(sim, 3, 25, &format!("quarter {packing} {mode} {surface}"));
            }
        }
    }
}

#[test]
fn fixed_layers_prescribed_motion_and_periodic_faces_are_bit_identical_on_4_ranks() {
    let text = include_str!("../scenarios/simple_shear.toml");
    let undamped = text.replace("[damping]\ntype = \"pair\"\nratio = 0.1\n", "");
    assert_ne!(undamped, text);
    for (damping, text) in [("none", undamped.as_str()), ("pair", text)] {
        let sim = scenario(text, &["specimen.layers=[5, 5, 16]"]);
        same_as_one_process(sim, 4, 40, &format!("simple shear, damping {damping}"));
    }
}
