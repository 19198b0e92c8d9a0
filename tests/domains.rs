//! Domain decomposition: a model split into ranks (threads of this process exchanging
//! halos) advances every owned automaton and bond bit for bit as the one-process run, for
//! any number of ranks, in every rotation mode and packing, across symmetry planes,
//! periodic faces, fixed layers, prescribed motions, loads and the completed surface.

mod common;

use common::*;
use mdca::domain::{self, LocalPart, Partition, Subdomain, ThreadHalo, ThreadHub};
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Packing};
use mdca::observables::FrameSums;
use mdca::rotation::RotationMode;
use mdca::scenario::ScenarioText;

/// Run `steps` steps of `global` on `ranks` thread ranks, then the same steps in one
/// process, and compare every owned value bit for bit.
fn same_as_one_process(global: Simulation, ranks: usize, steps: usize, what: &str) {
    let parts = domain::Partition::slabs(global.sys.n_real, ranks);
    same_on_partition(global, &parts, steps, what);
}

/// `same_as_one_process` on the ranks of a partition.
fn same_on_partition(mut global: Simulation, parts: &Partition, steps: usize, what: &str) {
    let ranks = parts.ranks();
    let subs = domain::split(&global.sys, parts);
    // As rank 0 sends every rank its part (`domain::mpi`): as bytes.
    let wires = wires(&subs, |sub| LocalPart::of(&global, sub));
    let hub = ThreadHub::new(ranks);
    let locals: Vec<Simulation> = std::thread::scope(|s| {
        let handles: Vec<_> = subs
            .iter()
            .zip(&wires)
            .map(|(sub, wire)| {
                let hub = &hub;
                s.spawn(move || {
                    let mut sim = LocalPart::from_bytes(wire)
                        .unwrap()
                        .simulation(ThreadHalo::halo(hub, sub))
                        .unwrap();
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
    // A damped run books its dissipated work per automaton (compared with the rest).
    let damped = global.sys.damping != mdca::damping::Damping::None;
    assert_eq!(
        global.sys.dissipated.len(),
        global.sys.n_real * usize::from(damped)
    );
    if damped {
        let d = global.dissipated_work();
        assert!(d > 0.0, "{what}: the damping took out {d} J");
    }
    for (sub, local) in subs.iter().zip(&locals) {
        compare(
            &global,
            local,
            sub,
            &format!("{what}, rank {} of {ranks}", sub.rank),
        );
    }
    same_frame_sums(&global, &locals, &subs, what);
}

/// The sums of a frame over each rank's own automata and bonds, merged, are those of one
/// process bit for bit: a frame's energies and books need no gather of the state.
fn same_frame_sums(global: &Simulation, locals: &[Simulation], subs: &[Subdomain], what: &str) {
    let mut merged = FrameSums::default();
    for (sub, local) in subs.iter().zip(locals) {
        merged.merge(&local.frame_sums(Some(&sub.owned_mask)));
    }
    let whole = global.frame_sums(None);
    let values = |s: &FrameSums| {
        [
            s.kinetic.value(),
            s.rotational.value(),
            s.elastic.value(),
            s.dissipated.value(),
            s.shadow.value(),
            s.peak_strain,
        ]
    };
    let (merged, whole) = (values(&merged), values(&whole));
    assert!(
        whole[0] > 0.0 && whole[2] > 0.0 && whole[4] > 0.0 && whole[5] > 0.0,
        "{what}: {whole:?}"
    );
    assert_eq!(
        merged.map(f64::to_bits),
        whole.map(f64::to_bits),
        "{what}: frame sums {merged:?} against {whole:?}"
    );
}

/// The parts of every rank as bytes, and each byte string read back as rank 0 wrote it.
fn wires(
    subs: &[Subdomain],
    mut part: impl FnMut(&Subdomain) -> Result<LocalPart, String>,
) -> Vec<Vec<u8>> {
    subs.iter()
        .map(|sub| {
            let p = part(sub).unwrap();
            let bytes = p.to_bytes().unwrap();
            let back = LocalPart::from_bytes(&bytes).unwrap();
            assert_eq!(back.sys.n_real, p.sys.n_real);
            assert_eq!(back.sys.ends(), p.sys.ends());
            assert_eq!(
                back.to_bytes().unwrap(),
                bytes,
                "rank {}: read back",
                sub.rank
            );
            bytes
        })
        .collect()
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

#[test]
fn blocks_of_process_grids_are_bit_identical_in_every_mode_and_packing() {
    for packing in [Packing::Cubic, Packing::Fcc] {
        for mode in MODES {
            let n = if packing == Packing::Fcc { 7 } else { 9 };
            for grid in [[2, 2, 1], [1, 2, 2], [2, 1, 3], [2, 2, 2]] {
                let sim = agitated(packing, mode, n, FaceTopology::Open, 2.0);
                let parts = Partition::grid(&sim.sys, grid).unwrap();
                let what = format!("{packing:?} {mode:?} on {}", domain::partition::show(grid));
                // Every block owns automata, and the counts are balanced to a layer.
                let counts = parts.counts();
                let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
                assert!(*lo > 0, "{what}: an empty block: {counts:?}");
                assert!(
                    hi - lo <= sim.sys.n_real / 4,
                    "{what}: unbalanced blocks: {counts:?}"
                );
                same_on_partition(sim, &parts, 20, &what);
            }
        }
    }
}

#[test]
fn a_2d_model_is_bit_identical_on_a_grid_and_refuses_cuts_along_z() {
    for packing in [Packing::Square, Packing::Hexagonal] {
        for mode in [RotationMode::Independent, RotationMode::Cosserat] {
            let mut sys = system(packing, mode, [10, 9, 1], [[FaceTopology::Open; 2]; 3]);
            for i in 0..sys.n_real {
                let v = random_vec(i, 1) * 2.0;
                sys.vel.set(i, glam::DVec3::new(v.x, v.y, 0.0));
                if mode.has_own_dof() {
                    sys.omega.set(i, glam::DVec3::new(0.0, 0.0, v.z / D));
                }
            }
            let sim = Simulation::new(sys, Default::default(), Vec::new(), dt_default());
            // The automatic partition: a grid with pz = 1, or a bisection (which never cuts
            // a 2D model across z). On the hexagonal packing the bisection exchanges less
            // halo than the 2x2x1 grid.
            let auto = Partition::auto(&sim.sys, 4);
            let grid = Partition::grid(&sim.sys, [2, 2, 1]).unwrap();
            let want = match packing {
                Packing::Hexagonal => domain::partition::BISECTION,
                _ => [2, 2, 1],
            };
            assert_eq!(
                auto.grid_shape(),
                want,
                "{packing:?}: the automatic partition"
            );
            assert!(exchanged_halo(&sim, &auto) <= exchanged_halo(&sim, &grid));
            let e = Partition::grid(&sim.sys, [2, 1, 2]).unwrap_err();
            assert!(e.contains("pz = 1"), "{e}");
            let parts = Partition::grid(&sim.sys, [2, 2, 1]).unwrap();
            same_on_partition(
                sim,
                &parts,
                25,
                &format!("2D {packing:?} {mode:?} on 2x2x1"),
            );
        }
    }
}

#[test]
fn a_periodic_block_is_bit_identical_on_a_grid_cut_along_every_axis() {
    let sim = agitated(
        Packing::Cubic,
        RotationMode::Cosserat,
        8,
        FaceTopology::Periodic,
        2.0,
    );
    let parts = Partition::grid(&sim.sys, [2, 2, 2]).unwrap();
    same_on_partition(sim, &parts, 25, "periodic cosserat on 2x2x2");
}

/// An open agitated cube of 12³ automata with nearest-neighbour bonds.
fn cube_of_12() -> Simulation {
    agitated(
        Packing::Cubic,
        RotationMode::Independent,
        12,
        FaceTopology::Open,
        2.0,
    )
}

/// The halo automata that all ranks of a partition receive in an exchange.
fn exchanged_halo(sim: &Simulation, parts: &Partition) -> usize {
    domain::split(&sim.sys, parts)
        .iter()
        .map(Subdomain::received)
        .sum()
}

#[test]
fn the_automatic_grid_of_a_cube_has_less_halo_than_slabs() {
    let sim = cube_of_12();
    let halo = |p: &Partition| exchanged_halo(&sim, p);
    // Nearest-neighbour bonds: a plane cut exchanges the layer on each side of it, 2 × 12²
    // automata, along every axis (the far ends of the kept groups of 4 bonds are held, not
    // exchanged).
    for axis in 0..3 {
        let mut g = [1; 3];
        g[axis] = 2;
        let p = Partition::grid(&sim.sys, g).unwrap();
        assert_eq!(halo(&p), 2 * 12 * 12, "a cut along axis {axis}");
    }
    for (ranks, want) in [(2, [1, 1, 2]), (4, [1, 2, 2]), (8, [2, 2, 2])] {
        let auto = Partition::auto(&sim.sys, ranks);
        assert_eq!(auto.grid_shape(), want, "{ranks} ranks");
        assert_eq!(auto.counts(), vec![12 * 12 * 12 / ranks; ranks]);
        // The least halo of every grid of this many ranks, each one split and counted.
        let mut grids = Vec::new();
        for pz in 1..=ranks {
            for py in 1..=ranks {
                if ranks.is_multiple_of(pz * py) {
                    grids.push([ranks / (pz * py), py, pz]);
                }
            }
        }
        for g in grids {
            let other = Partition::grid(&sim.sys, g).unwrap();
            assert!(
                halo(&auto) <= halo(&other),
                "{ranks} ranks: halo {} of the automatic grid against {} of {g:?}",
                halo(&auto),
                halo(&other)
            );
        }
        let slabs = Partition::slabs(sim.sys.n_real, ranks);
        if ranks == 2 {
            assert_eq!(halo(&auto), halo(&slabs), "2 ranks: the same cut");
        } else {
            assert!(
                halo(&auto) < halo(&slabs),
                "{ranks} ranks: no better than slabs"
            );
        }
    }
    // A plate thin along z is not cut along z.
    let plate = mdca::integrator::Simulation::new(
        system(
            Packing::Cubic,
            RotationMode::Independent,
            [16, 16, 2],
            [[FaceTopology::Open; 2]; 3],
        ),
        Default::default(),
        Vec::new(),
        dt_default(),
    );
    let shape = Partition::auto(&plate.sys, 4).grid_shape();
    assert_eq!(shape[2], 1, "the plate is cut along z: {shape:?}");
    let e = Partition::grid(&plate.sys, [1, 0, 4]).unwrap_err();
    assert!(e.contains("1x0x4"), "{e}");
}

#[test]
fn a_bisection_cuts_any_rank_count_into_blocks_with_less_halo_than_slabs() {
    let sim = cube_of_12();
    let halo = |p: &Partition| exchanged_halo(&sim, p);
    let n = sim.sys.n_real;
    let layer = 12 * 12;
    for ranks in [3, 5, 6, 7, 11] {
        let bisected = Partition::bisection(&sim.sys, ranks).unwrap();
        assert_eq!(bisected.grid_shape(), domain::partition::BISECTION);
        // Every rank owns automata, each within a layer of its share: a cut moves to a gap
        // between layers at most half a share away, and a part's own cuts add theirs.
        let counts = bisected.counts();
        assert_eq!(counts.len(), ranks);
        assert_eq!(counts.iter().sum::<usize>(), n);
        for &c in &counts {
            assert!(
                c > 0 && c.abs_diff(n / ranks) <= layer,
                "{ranks} ranks: unbalanced {counts:?}"
            );
        }
        let slabs = Partition::slabs(n, ranks);
        assert!(
            halo(&bisected) < halo(&slabs),
            "{ranks} ranks: bisection halo {} against {} of slabs",
            halo(&bisected),
            halo(&slabs)
        );
        // The automatic partition is the bisection where it beats every grid.
        let auto = Partition::auto(&sim.sys, ranks);
        assert!(halo(&auto) <= halo(&bisected), "{ranks} ranks");
    }
    // A prime count has only slabs for grids: the automatic partition is the bisection.
    // 3 ranks: a cut of the whole cross-section at 2/3 (2 × 144 automata), then the larger
    // side across y or x (2 × 96), against two whole cross-sections (4 × 144) of slabs.
    let three = Partition::auto(&sim.sys, 3);
    assert_eq!(three.grid_shape(), domain::partition::BISECTION);
    assert_eq!(halo(&three), 2 * 144 + 2 * 96);
    // A power of two: the bisection is a grid, and the grid is kept.
    assert_eq!(Partition::auto(&sim.sys, 8).grid_shape(), [2, 2, 2]);
}

#[test]
fn bisections_are_bit_identical_in_every_mode_and_packing() {
    for packing in [Packing::Cubic, Packing::Fcc] {
        for mode in MODES {
            let n = if packing == Packing::Fcc { 7 } else { 9 };
            for ranks in [3, 5] {
                let sim = agitated(packing, mode, n, FaceTopology::Open, 2.0);
                let parts = Partition::bisection(&sim.sys, ranks).unwrap();
                let what = format!("{packing:?} {mode:?} bisected into {ranks}");
                same_on_partition(sim, &parts, 20, &what);
            }
        }
    }
    // Periodic faces, and a 2D model (never cut along z).
    let sim = agitated(
        Packing::Cubic,
        RotationMode::Cosserat,
        8,
        FaceTopology::Periodic,
        2.0,
    );
    let parts = Partition::bisection(&sim.sys, 7).unwrap();
    same_on_partition(sim, &parts, 20, "periodic cosserat bisected into 7");
    let mut sys = system(
        Packing::Hexagonal,
        RotationMode::Independent,
        [10, 9, 1],
        [[FaceTopology::Open; 2]; 3],
    );
    for i in 0..sys.n_real {
        let v = random_vec(i, 1) * 2.0;
        sys.vel.set(i, glam::DVec3::new(v.x, v.y, 0.0));
        sys.omega.set(i, glam::DVec3::new(0.0, 0.0, v.z / D));
    }
    let sim = Simulation::new(sys, Default::default(), Vec::new(), dt_default());
    let parts = Partition::bisection(&sim.sys, 5).unwrap();
    same_on_partition(sim, &parts, 25, "2D hexagonal bisected into 5");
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
                let what = format!("quarter {packing} {mode} {surface}");
                let sim = scenario(POINT_LOAD_QUARTER, &sets);
                // A block of a grid has rank faces across x and y, and the symmetry plane.
                let parts = Partition::grid(&sim.sys, [2, 2, 1]).unwrap();
                let again = scenario(POINT_LOAD_QUARTER, &sets);
                same_on_partition(again, &parts, 25, &format!("{what} on 2x2x1"));
                same_as_one_process(sim, 3, 25, &what);
            }
        }
    }
}

#[test]
fn fixed_layers_prescribed_motion_and_periodic_faces_are_bit_identical_on_4_ranks() {
    let text = include_str!("../scenarios/simple_shear.toml");
    let pair = "[damping]\ntype = \"pair\"\nratio = 0.1\n";
    assert!(text.contains(pair));
    let damped = |with: &str| text.replace(pair, with);
    let cases = [
        ("none", damped("")),
        ("pair", text.to_string()),
        (
            "local",
            damped("[damping]\ntype = \"local\"\nalpha = 0.3\n"),
        ),
        (
            "global",
            damped("[damping]\ntype = \"global\"\nc = \"2e4 1/s\"\n"),
        ),
    ];
    for (damping, text) in &cases {
        let sim = scenario(text, &["specimen.layers=[5, 5, 16]"]);
        let parts = Partition::grid(&sim.sys, [2, 2, 1]).unwrap();
        let what = format!("simple shear, damping {damping}");
        let again = scenario(text, &["specimen.layers=[5, 5, 16]"]);
        same_on_partition(again, &parts, 40, &format!("{what} on 2x2x1"));
        same_as_one_process(sim, 4, 40, &what);
    }
}

/// How a resumed run is split: index slabs over N ranks, or the blocks of a process grid.
#[derive(Clone, Copy)]
enum Split {
    Slabs(usize),
    Grid([usize; 3]),
}

/// A run stopped after `before` steps and continued from its state on `ranks` thread ranks,
/// as `--resume` continues a checkpoint on another number of MPI ranks: rank 0 builds the
/// model at its start (`make`), sets it from the stopped run's state (what a checkpoint
/// holds, `Simulation::state_slots`), splits it and sends every rank its part with the
/// part's state (`LocalPart::resumed`, as bytes). Compared after `after` more steps with the
/// uninterrupted one-process run.
fn resumed_same_as_one_process(
    make: &(dyn Fn() -> Simulation + Sync),
    ranks: Split,
    before: usize,
    after: usize,
    what: &str,
) {
    let mut reference = make();
    for _ in 0..before {
        reference.step().unwrap();
    }
    let saved: Vec<Vec<f64>> = reference
        .state_slots()
        .iter()
        .map(|(_, s)| s.flat())
        .collect();
    let step = reference.step;
    let restored = || {
        let mut g = make();
        for ((_, mut slot), values) in g.state_slots().into_iter().zip(&saved) {
            slot.set(values).unwrap();
        }
        g.step = step;
        g
    };
    let mut start = restored();
    let parts = match ranks {
        Split::Slabs(n) => Partition::slabs(start.sys.n_real, n),
        Split::Grid(g) => Partition::grid(&start.sys, g).unwrap(),
    };
    let ranks = parts.ranks();
    let subs = domain::split(&start.sys, &parts);
    // Rank 0 alone holds the model; it sends every rank its part with the part's state.
    let wires = wires(&subs, |sub| LocalPart::resumed(&mut start, sub));
    let hub = ThreadHub::new(ranks);
    // The external-work terms of every step (loads, then prescribed motions, in list order):
    // a rank's are those of its automata, from the histories the state carries.
    type Terms = Vec<Vec<f64>>;
    let locals: Vec<(Simulation, Terms)> = std::thread::scope(|s| {
        let handles: Vec<_> = subs
            .iter()
            .zip(&wires)
            .map(|(sub, wire)| {
                let hub = &hub;
                s.spawn(move || {
                    let mut sim = LocalPart::from_bytes(wire)
                        .unwrap()
                        .simulation(ThreadHalo::halo(hub, sub))
                        .unwrap();
                    sim.record_work_terms = true;
                    let mut terms = Vec::new();
                    for _ in 0..after {
                        sim.step().unwrap();
                        terms.push(sim.work_terms.clone());
                    }
                    (sim, terms)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    reference.record_work_terms = true;
    let mut reference_terms = Vec::new();
    for _ in 0..after {
        reference.step().unwrap();
        reference_terms.push(reference.work_terms.clone());
    }
    let term_automata: Vec<u32> = (reference.loads.iter().map(|l| &l.automata))
        .chain(reference.constraints.prescribed.iter().map(|p| &p.automata))
        .flatten()
        .copied()
        .collect();
    for (sub, (local, terms)) in subs.iter().zip(&locals) {
        let mine: Vec<usize> = (0..term_automata.len())
            .filter(|&k| sub.owns(term_automata[k]))
            .collect();
        for (step, (all, local_terms)) in reference_terms.iter().zip(terms).enumerate() {
            let want: Vec<u64> = mine.iter().map(|&k| all[k].to_bits()).collect();
            let got: Vec<u64> = local_terms.iter().map(|x| x.to_bits()).collect();
            assert_eq!(
                got, want,
                "{what}: the work terms of rank {} at step {step}",
                sub.rank
            );
        }
        assert_eq!(local.step, reference.step, "{what}: the step");
        assert_eq!(
            local.time.to_bits(),
            reference.time.to_bits(),
            "{what}: the time"
        );
        compare(
            &reference,
            local,
            sub,
            &format!("{what}, resumed on rank {} of {ranks}", sub.rank),
        );
    }
}

#[test]
fn a_stopped_run_continues_bit_for_bit_on_another_number_of_ranks() {
    for mode in MODES {
        let make = || agitated(Packing::Cubic, mode, 9, FaceTopology::Open, 2.0);
        resumed_same_as_one_process(
            &make,
            Split::Slabs(3),
            12,
            15,
            &format!("free block {mode:?}"),
        );
        let what = format!("free block {mode:?} on 2x1x2");
        resumed_same_as_one_process(&make, Split::Grid([2, 1, 2]), 12, 15, &what);
    }
    let make = || {
        scenario(
            POINT_LOAD_QUARTER,
            &[
                "specimen.packing=\"fcc\"",
                "rotation.mode=\"cosserat\"",
                "rotation.alpha_c=\"20 GPa\"",
            ],
        )
    };
    resumed_same_as_one_process(&make, Split::Slabs(2), 10, 12, "quarter fcc cosserat");
    resumed_same_as_one_process(&make, Split::Grid([1, 2, 2]), 10, 12, "quarter on 1x2x2");
    // Prescribed motions carry their own history (prescribed_prev, prescribed_vhalf).
    let text = include_str!("../scenarios/simple_shear.toml");
    let undamped = text.replace("[damping]\ntype = \"pair\"\nratio = 0.1\n", "");
    let make = || scenario(&undamped, &["specimen.layers=[5, 5, 16]"]);
    resumed_same_as_one_process(&make, Split::Slabs(4), 20, 20, "simple shear");
    resumed_same_as_one_process(
        &make,
        Split::Grid([2, 2, 1]),
        20,
        20,
        "simple shear on 2x2x1",
    );
}

/// The subdomain of `rank` as the first split computed it, with a map of the whole model per
/// rank: the reference of `domain::split`'s one pass over the bond groups.
fn reference_subdomain(sys: &mdca::system::System, parts: &Partition, rank: usize) -> Subdomain {
    use mdca::simd::LANES;
    let n = sys.n_real;
    let ends = sys.ends();
    let is_owned = |a: u32| (a as usize) < n && parts.owner(a as usize) == rank;
    let owned: Vec<u32> = (0..n as u32).filter(|&a| is_owned(a)).collect();
    let mut keep = vec![false; ends.len()];
    for phase in sys.topology.phases() {
        for task in &phase.tasks {
            for b in task.clone().step_by(LANES) {
                let group = b..(b + LANES).min(task.end);
                if ends[group.clone()]
                    .iter()
                    .any(|&[i, j]| is_owned(i) || is_owned(j))
                {
                    keep[group].fill(true);
                }
            }
        }
    }
    let bond_global: Vec<u32> = (0..ends.len() as u32)
        .filter(|&b| keep[b as usize])
        .collect();
    let mut need = vec![false; sys.pos.len()];
    let mut near = vec![false; sys.pos.len()];
    for &a in &owned {
        need[a as usize] = true;
    }
    for &b in &bond_global {
        let [i, j] = ends[b as usize];
        need[i as usize] = true;
        need[j as usize] = true;
        if is_owned(i) || is_owned(j) {
            near[i as usize] = true;
            near[j as usize] = true;
        }
    }
    for (k, g) in sys.ghosts.iter().enumerate() {
        need[g.source as usize] |= need[n + k];
        near[g.source as usize] |= near[n + k];
    }
    let real_global: Vec<u32> = (0..n as u32).filter(|&a| need[a as usize]).collect();
    let ghost_global: Vec<u32> = (0..sys.ghosts.len() as u32)
        .filter(|&k| need[n + k as usize])
        .collect();
    let owned_mask: Vec<bool> = real_global.iter().map(|&g| is_owned(g)).collect();
    let far: Vec<u32> = (0..real_global.len() as u32)
        .filter(|&l| !owned_mask[l as usize] && !near[real_global[l as usize] as usize])
        .collect();
    let phases = sys
        .topology
        .phases()
        .iter()
        .filter_map(|p| {
            let tasks: Vec<std::ops::Range<usize>> = p
                .tasks
                .iter()
                .map(|t| {
                    let lo = bond_global.partition_point(|&b| (b as usize) < t.start);
                    let hi = bond_global.partition_point(|&b| (b as usize) < t.end);
                    lo..hi
                })
                .filter(|t| !t.is_empty())
                .collect();
            (!tasks.is_empty()).then_some(mdca::system::Phase {
                parallel: p.parallel,
                tasks,
            })
        })
        .collect();
    let mut recv: Vec<(usize, Vec<u32>)> = Vec::new();
    for (l, &g) in real_global.iter().enumerate() {
        if !owned_mask[l] && near[g as usize] {
            let src = parts.owner(g as usize);
            match recv.iter_mut().find(|x| x.0 == src) {
                Some(x) => x.1.push(l as u32),
                None => recv.push((src, vec![l as u32])),
            }
        }
    }
    recv.sort_by_key(|x| x.0);
    Subdomain {
        rank,
        ranks: parts.ranks(),
        owned,
        owned_local: (0..real_global.len() as u32)
            .filter(|&l| owned_mask[l as usize])
            .collect(),
        owned_mask,
        real_global,
        ghost_global,
        bond_global,
        phases,
        recv,
        far,
        send: Vec::new(),
    }
}

#[test]
fn the_split_in_one_pass_equals_the_reference_split_rank_by_rank() {
    let cases = [
        (Packing::Cubic, FaceTopology::Symmetry, Split::Slabs(3)),
        (Packing::Fcc, FaceTopology::Periodic, Split::Grid([2, 2, 1])),
        (
            Packing::Cubic,
            FaceTopology::Periodic,
            Split::Grid([2, 1, 2]),
        ),
        (Packing::Fcc, FaceTopology::Symmetry, Split::Grid([1, 2, 3])),
    ];
    for (packing, faces, split) in cases {
        let sim = agitated(packing, RotationMode::Averaged, 8, faces, 1.0);
        let parts = match split {
            Split::Slabs(n) => Partition::slabs(sim.sys.n_real, n),
            Split::Grid(g) => Partition::grid(&sim.sys, g).unwrap(),
        };
        let subs = domain::split(&sim.sys, &parts);
        assert_eq!(subs.len(), parts.ranks());
        for (r, sub) in subs.iter().enumerate() {
            let want = reference_subdomain(&sim.sys, &parts, r);
            let what = format!(
                "{packing:?}, {faces:?} faces, rank {r} of {}",
                parts.ranks()
            );
            assert_eq!(sub.owned, want.owned, "{what}: owned");
            assert_eq!(sub.owned_local, want.owned_local, "{what}: owned_local");
            assert_eq!(sub.owned_mask, want.owned_mask, "{what}: owned_mask");
            assert_eq!(sub.real_global, want.real_global, "{what}: real_global");
            assert_eq!(sub.ghost_global, want.ghost_global, "{what}: ghost_global");
            assert_eq!(sub.bond_global, want.bond_global, "{what}: bond_global");
            assert_eq!(sub.recv, want.recv, "{what}: recv");
            assert_eq!(sub.far, want.far, "{what}: far");
            let tasks = |s: &Subdomain| -> Vec<(bool, Vec<std::ops::Range<usize>>)> {
                s.phases
                    .iter()
                    .map(|p| (p.parallel, p.tasks.clone()))
                    .collect()
            };
            assert_eq!(tasks(sub), tasks(&want), "{what}: phases");
            assert!(
                !sub.recv.is_empty() && !sub.send.is_empty(),
                "{what}: no halo"
            );
        }
    }
}
