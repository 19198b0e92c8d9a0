//! Probes and loading diagrams at the library level: which automata a probe samples, that
//! capture does not allocate in the step loop, and that the reaction forces of constrained
//! layers balance the momentum of the body exactly (sign and half-kick bookkeeping).
//! The file layout is checked end to end in tests/cli.rs with h5py.

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use glam::DVec3;
use mdca::boundary::{Constraints, PrescribedMotion};
use mdca::integrator::Simulation;
use mdca::lattice::{FaceTopology, Lattice, Packing};
use mdca::loading::{ForceLoad, TimeFunction};
use mdca::output::Field;
use mdca::probes::{
    Layer, LayerRequest, ProbeRequest, ProbeShape, Reaction, Sampler, Sampling, What, layer_sample,
    resolve_layers, resolve_probe,
};
use mdca::rotation::RotationMode;
use mdca::system::System;
use std::alloc::{GlobalAlloc, Layout, System as SystemAlloc};
use std::cell::Cell;

/// Counts the allocations of each thread (tests run in parallel threads).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

fn count() {
    // `try_with`: the thread-local may be gone while a thread shuts down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { SystemAlloc.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { SystemAlloc.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { SystemAlloc.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn request(name: &str, shape: ProbeShape, fields: &[Field], every: u64) -> ProbeRequest {
    ProbeRequest {
        key: "probe[0]".into(),
        name: name.into(),
        shape,
        fields: fields.to_vec(),
        every,
        f32: false,
    }
}

fn probe_automata(s: &Sampler) -> &[u32] {
    match &s.what {
        What::Probe(p) => &p.automata,
        What::Layer(l) => &l.automata,
    }
}

#[test]
fn a_plane_probe_holds_exactly_the_automata_of_the_nearest_layer() {
    for p in [Packing::Cubic, Packing::Fcc] {
        let sym = FaceTopology::Symmetry;
        let open = FaceTopology::Open;
        let lat = lattice(p, [8, 9, 10], [[sym, open], [sym, open], [open, open]]);
        let h = p.layer_spacing(D);
        for (axis, at) in [(1, 0.0), (0, 3.2 * h), (2, 5.3 * h)] {
            let s = resolve_probe(
                &request(
                    "plane",
                    ProbeShape::Plane { axis, at },
                    &[Field::Velocity],
                    5,
                ),
                &lat,
                1e-7,
            )
            .unwrap();
            let got = probe_automata(&s);
            // The layer coordinate nearest to `at`, then every automaton at that coordinate.
            let n = lat.n_real;
            let c = lat.positions[..n]
                .iter()
                .map(|x| x[axis])
                .min_by(|a, b| (a - at).abs().total_cmp(&(b - at).abs()))
                .unwrap();
            let want: Vec<u32> = (0..n as u32)
                .filter(|&i| (lat.positions[i as usize][axis] - c).abs() < 1e-9 * h)
                .collect();
            assert_eq!(got, want.as_slice(), "{p:?} axis {axis} at {at}");
            assert!(!want.is_empty());
        }
        // Exactly between two layers: the lower one.
        let mid = 0.5 * (lat.positions[0].z + lat.positions[lat.n_real - 1].z);
        let s = resolve_probe(
            &request(
                "mid",
                ProbeShape::Plane { axis: 2, at: mid },
                &[Field::Velocity],
                5,
            ),
            &lat,
            1e-7,
        )
        .unwrap();
        let z = lat.positions[probe_automata(&s)[0] as usize].z;
        assert!(
            z < mid && mid - z < 0.51 * h,
            "{p:?}: layer at {z}, plane at {mid}"
        );
    }
}

#[test]
fn point_and_line_probes_pick_the_nearest_automata() {
    let lat = lattice(
        Packing::Cubic,
        [10, 6, 6],
        [[FaceTopology::Symmetry, FaceTopology::Open]; 3],
    );
    let pts = vec![
        DVec3::new(6.5 * D, 0.5 * D, 0.5 * D),
        DVec3::new(2.4 * D, 1.6 * D, 0.5 * D),
    ];
    let s = resolve_probe(
        &request("p", ProbeShape::Points(pts.clone()), &[Field::Stress], 1),
        &lat,
        1e-7,
    )
    .unwrap();
    for (k, &i) in probe_automata(&s).iter().enumerate() {
        let best = lat.positions[..lat.n_real]
            .iter()
            .map(|x| (*x - pts[k]).length())
            .fold(f64::INFINITY, f64::min);
        assert_eq!((lat.positions[i as usize] - pts[k]).length(), best);
    }
    // The surface row next to the planes y = 0, z = 0: a line along x at y = z = 0 lies half a
    // layer from it in y and in z.
    let s = resolve_probe(
        &request(
            "l",
            ProbeShape::Line {
                from: DVec3::ZERO,
                to: DVec3::new(10.0 * D, 0.0, 0.0),
                n: None,
            },
            &[Field::Velocity],
            3,
        ),
        &lat,
        1e-7,
    )
    .unwrap();
    let got = probe_automata(&s);
    assert_eq!(got.len(), 10);
    for (k, &i) in got.iter().enumerate() {
        let x = lat.positions[i as usize];
        let want = DVec3::new((k as f64 + 0.5) * D, 0.5 * D, 0.5 * D);
        assert!((x - want).length() < 1e-12 * D, "{x} vs {want}");
    }
    // A line exactly between rows takes all of them (here 4).
    let s = resolve_probe(
        &request(
            "l",
            ProbeShape::Line {
                from: DVec3::new(0.0, 1.0 * D, 1.0 * D),
                to: DVec3::new(10.0 * D, 1.0 * D, 1.0 * D),
                n: None,
            },
            &[Field::Velocity],
            3,
        ),
        &lat,
        1e-7,
    )
    .unwrap();
    assert_eq!(probe_automata(&s).len(), 40);
    // A line beside the lattice finds nothing and says so.
    let e = resolve_probe(
        &request(
            "l",
            ProbeShape::Line {
                from: DVec3::new(0.0, -0.9 * D, 0.5 * D),
                to: DVec3::new(10.0 * D, -0.9 * D, 0.5 * D),
                n: None,
            },
            &[Field::Velocity],
            3,
        ),
        &lat,
        1e-7,
    )
    .unwrap_err();
    assert!(e.message.contains("half a layer"), "{e}");
}

/// A block with a fixed bottom, a top driven by a ramp to constant velocity, a point load,
/// random initial velocities, no symmetry (weights 1).
fn driven(packing: Packing, mode: RotationMode) -> (Simulation, Lattice) {
    let lat = lattice(packing, [5, 5, 8], [[FaceTopology::Open; 2]; 3]);
    let mut sys = System::from_lattice(&lat, steel(), rotation(mode, packing));
    for i in 0..sys.n_real {
        sys.vel.set(i, random_vec(i, 1) * 0.3);
        if mode.has_own_dof() {
            sys.omega.set(i, random_vec(i, 2) * (0.3 / D));
        }
    }
    let constraints = Constraints {
        fixed: lat.face_layer(2, 0),
        prescribed: vec![PrescribedMotion {
            automata: lat.face_layer(2, 1),
            value: DVec3::new(0.2, -0.1, 0.5),
            function: TimeFunction::SmoothRamp { rise: 3e-6 },
            start: 0.0,
            angular: false,
            components: [true; 3],
        }],
        on_plane: Vec::new(),
    };
    let loads = vec![ForceLoad {
        automata: vec![lat.nearest(DVec3::new(2.5 * D, 2.5 * D, 4.0 * D))],
        force: DVec3::new(10.0, 20.0, -30.0),
        function: TimeFunction::Bell { duration: 2e-6 },
        start: 0.0,
    }];
    (Simulation::new(sys, constraints, loads, dt_default()), lat)
}

fn layers_of(sim: &Simulation, lat: &Lattice) -> Vec<Sampler> {
    let requests = vec![
        LayerRequest {
            name: "boundary_z_min".into(),
            condition: "fixed",
            automata: lat.face_layer(2, 0),
            reaction: Reaction::Fixed,
            face: Some((2, 0)),
        },
        LayerRequest {
            name: "boundary_z_max".into(),
            condition: "velocity",
            automata: lat.face_layer(2, 1),
            reaction: Reaction::Prescribed(0),
            face: Some((2, 1)),
        },
        LayerRequest {
            name: "boundary_x_max".into(),
            condition: "free",
            automata: lat.face_layer(0, 1),
            reaction: Reaction::None,
            face: Some((0, 1)),
        },
    ];
    resolve_layers(&requests, lat, &sim.sys, 1, sim.dt)
}

#[test]
fn reaction_forces_balance_the_momentum_exactly() {
    // Σ_n Δt (R_n + L_n) (trapezoid: half weights at the ends) equals the change of the total
    // momentum: the constraint impulses of the half kicks are exactly the dual-cell reaction
    // m (v(t+Δt/2) − v(t−Δt/2)) − Δt F(t). The top moves at constant speed near the end, so the
    // last half cell is exact too.
    for p in [Packing::Cubic, Packing::Fcc] {
        for m in [RotationMode::None, RotationMode::Independent] {
            let (mut sim, lat) = driven(p, m);
            let samplers = layers_of(&sim, &lat);
            let layers: Vec<&Layer> = samplers
                .iter()
                .filter_map(|s| match &s.what {
                    What::Layer(l) if l.reaction != Reaction::None => Some(l),
                    _ => None,
                })
                .collect();
            assert_eq!(layers.len(), 2);
            let momentum = |s: &System| {
                (0..s.n_real)
                    .map(|i| s.vel.get(i) / s.inv_mass[i])
                    .sum::<DVec3>()
            };
            let external = |sim: &Simulation| {
                let mut f = DVec3::ZERO;
                for l in &layers {
                    f += layer_sample(sim, l).0;
                }
                for l in &sim.loads {
                    f += l.force_at(sim.time) * l.automata.len() as f64;
                }
                f
            };
            let p0 = momentum(&sim.sys);
            let steps = 400; // 33.6 us: the ramp (3 us) is long over
            let mut impulse = external(&sim) * (0.5 * sim.dt);
            let mut scale = impulse.length();
            for n in 1..=steps {
                sim.step().unwrap();
                let w = if n == steps { 0.5 } else { 1.0 };
                let e = external(&sim) * (w * sim.dt);
                impulse += e;
                scale += e.length();
            }
            let dp = momentum(&sim.sys) - p0;
            let err = (dp - impulse).length();
            println!(
                "{p:?} {m:?}: Δp = {dp:?}, Σ impulses = {impulse:?}, error {err:.3e} of {scale:.3e}"
            );
            assert!(dp.length() > 1e-3 * scale, "nothing happened: Δp = {dp}");
            assert!(
                err < 1e-10 * scale,
                "{p:?} {m:?}: momentum change {dp} vs impulses {impulse} (error {err:e})"
            );
        }
    }
}

#[test]
fn reaction_signs_in_tension() {
    // Pull the top up slowly: the boundary pulls the top layer up (+z) and the bottom down.
    let lat = lattice(Packing::Cubic, [4, 4, 6], [[FaceTopology::Open; 2]; 3]);
    let sys = System::from_lattice(
        &lat,
        steel(),
        rotation(RotationMode::Independent, Packing::Cubic),
    );
    let constraints = Constraints {
        fixed: lat.face_layer(2, 0),
        prescribed: vec![PrescribedMotion {
            automata: lat.face_layer(2, 1),
            value: DVec3::new(0.0, 0.0, 0.01),
            function: TimeFunction::SmoothRamp { rise: 10e-6 },
            start: 0.0,
            angular: false,
            components: [true; 3],
        }],
        on_plane: Vec::new(),
    };
    let mut sim = Simulation::new(sys, constraints, Vec::new(), dt_default());
    let samplers = layers_of(&sim, &lat);
    for _ in 0..300 {
        sim.step().unwrap();
    }
    let get = |name: &str| {
        let s = samplers.iter().find(|s| s.name == name).unwrap();
        match &s.what {
            What::Layer(l) => layer_sample(&sim, l),
            _ => unreachable!(),
        }
    };
    let (f_top, u_top) = get("boundary_z_max");
    let (f_bot, u_bot) = get("boundary_z_min");
    let (_, u_side) = get("boundary_x_max");
    assert!(
        f_top.z > 0.0 && f_bot.z < 0.0,
        "top {f_top}, bottom {f_bot}"
    );
    assert!(
        u_top.z > 0.0 && u_bot == DVec3::ZERO,
        "top {u_top}, bottom {u_bot}"
    );
    // The free side contracts (Poisson) and moves up on average.
    assert!(u_side.x < 0.0 && u_side.z > 0.0, "side {u_side}");
}

#[test]
fn capture_does_not_allocate_in_the_step_loop() {
    let (sim, lat) = driven(Packing::Cubic, RotationMode::Independent);
    let all = [
        Field::Displacement,
        Field::Velocity,
        Field::AngularVelocity,
        Field::Stress,
        Field::Rotation,
    ];
    let mut samplers = vec![
        resolve_probe(
            &request(
                "points",
                ProbeShape::Points(vec![DVec3::splat(D), DVec3::splat(3.0 * D)]),
                &all,
                1,
            ),
            &lat,
            sim.dt,
        )
        .unwrap(),
        resolve_probe(
            &request("plane", ProbeShape::Plane { axis: 1, at: 0.0 }, &all, 3),
            &lat,
            sim.dt,
        )
        .unwrap(),
        resolve_probe(
            &request(
                "line",
                ProbeShape::Line {
                    from: DVec3::ZERO,
                    to: DVec3::new(0.0, 0.0, 8.0 * D),
                    n: Some(5),
                },
                &all,
                2,
            ),
            &lat,
            sim.dt,
        )
        .unwrap(),
    ];
    samplers.extend(layers_of(&sim, &lat));
    let steps = 300;
    let frame_every = 25;
    let mut sampling = Sampling::new(samplers, steps, frame_every);
    let mut sim = sim;
    let mut sent: Vec<mdca::probes::Block> = Vec::with_capacity(64);
    let mut counted = 0;
    let mut samples = 0;
    sampling.sample(&sim);
    for step in 1..=steps {
        sim.step().unwrap();
        // What the run loop does, with the writer thread replaced by an immediate return.
        let before = allocations();
        let full = sampling.sample(&sim);

        let frame = step % frame_every == 0 || step == steps;
        if full || frame {
            sampling
                .drain(!frame, |b| {
                    sent.push(b);
                    Ok::<(), ()>(())
                })
                .unwrap();
        }
        for b in sent.drain(..) {
            samples += b.steps.len();
            sampling.recycle(b);
        }
        let after = allocations();
        // The first hand-over allocates the second set of blocks; after that, none.
        if step > frame_every {
            counted += after - before;
        }
    }
    assert!(samples > 300, "only {samples} samples");
    assert_eq!(counted, 0, "{counted} allocations while sampling");
}

#[test]
fn a_large_plane_is_captured_in_parallel_with_the_same_values() {
    // 70 x 70 automata in the layer: above the threshold of the parallel fill.
    let lat = lattice(Packing::Cubic, [70, 3, 70], [[FaceTopology::Open; 2]; 3]);
    let mut sys = System::from_lattice(
        &lat,
        steel(),
        rotation(RotationMode::Independent, Packing::Cubic),
    );
    for i in 0..sys.n_real {
        sys.vel.set(i, random_vec(i, 1));
        sys.omega.set(i, random_vec(i, 2) / D);
    }
    let mut sim = Simulation::new(sys, Constraints::default(), Vec::new(), dt_default());
    for _ in 0..3 {
        sim.step().unwrap();
    }
    let fields = [Field::Stress, Field::Velocity, Field::Rotation];
    let s = resolve_probe(
        &request("plane", ProbeShape::Plane { axis: 1, at: 0.0 }, &fields, 1),
        &lat,
        sim.dt,
    )
    .unwrap();
    let auto = probe_automata(&s).to_vec();
    assert_eq!(auto.len(), 4900);
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); fields.len()];
    s.capture(&sim, &mut values);
    for (k, &i) in auto.iter().enumerate() {
        let i = i as usize;
        assert_eq!(
            values[0][6 * k..6 * k + 6],
            mdca::observables::symmetric_stress(&sim.sys, i)
        );
        assert_eq!(values[1][3 * k..3 * k + 3], sim.sys.vel.get(i).to_array());
        assert_eq!(values[2][3 * k..3 * k + 3], sim.sys.theta.get(i).to_array());
    }
}

/// The loading diagrams of a scenario after `steps` steps: (name, force, displacement, area).
fn diagrams_of(toml: &str, steps: usize) -> Vec<(String, DVec3, DVec3, f64)> {
    let text = mdca::scenario::ScenarioText::new(toml.to_string(), &[]).unwrap();
    let setup = text.setup().unwrap();
    let mut built = setup.build().unwrap();
    for _ in 0..steps {
        built.sim.step().unwrap();
    }
    built
        .samplers
        .iter()
        .filter_map(|s| match &s.what {
            What::Layer(l) => {
                let (f, u) = layer_sample(&built.sim, l);
                let area = s
                    .layout
                    .fixed
                    .iter()
                    .find_map(|(n, d)| match d {
                        mdca::probes::FixedData::Float { data, .. } if n == "area" => Some(data[0]),
                        _ => None,
                    })
                    .unwrap_or(0.0);
                Some((s.name.clone(), f, u, area))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn a_half_model_reports_half_the_force_of_the_full_body() {
    // FCC: the symmetry plane passes through a layer, whose automata count ½. The full body
    // (9 layers in x) and its half (5 layers from the mid-plane, symmetry at x_min) must give
    // the same stress: half the force on half the area.
    let scenario = |layers_x: usize, x_min: &str| {
        format!(
            r#"version = 1
[specimen]
packing = "fcc"
size = "2.5 mm"
layers = [{layers_x}, 6, 6]
[material]
preset = "steel"
[rotation]
mode = "independent"
[boundary]
x_min = "{x_min}"
z_min = "fixed"
z_max = {{ type = "velocity", velocity = [0, 0, "0.1 m/s"], function = {{ type = "smooth_ramp", rise = "2 us" }} }}
[time]
end = "10 us"
[output]
file = "unused.h5"
"#
        )
    };
    let full = diagrams_of(&scenario(9, "free"), 100);
    let half = diagrams_of(&scenario(5, "symmetry"), 100);
    for name in ["boundary_z_min", "boundary_z_max"] {
        let f = full.iter().find(|d| d.0 == name).unwrap();
        let h = half.iter().find(|d| d.0 == name).unwrap();
        assert!(
            (h.3 / f.3 - 0.5).abs() < 1e-12,
            "{name}: areas {} and {}",
            f.3,
            h.3
        );
        let (sf, sh) = (f.1.z / f.3, h.1.z / h.3);
        assert!(sf.abs() > 1e3, "{name}: no stress ({sf} Pa)");
        assert!(
            (sh / sf - 1.0).abs() < 1e-9,
            "{name}: stress {sh:e} Pa in the half model, {sf:e} Pa in the full body"
        );
        assert!((h.2.z - f.2.z).abs() <= 1e-9 * f.2.z.abs().max(1e-300));
    }
    // The free y faces: the same mean displacement (x components cancel in the full body only).
    let f = full.iter().find(|d| d.0 == "boundary_y_max").unwrap();
    let h = half.iter().find(|d| d.0 == "boundary_y_max").unwrap();
    assert!(
        (h.2.y - f.2.y).abs() < 1e-9 * f.2.y.abs(),
        "{} vs {}",
        h.2,
        f.2
    );
    assert!(
        (h.2.z - f.2.z).abs() < 1e-9 * f.2.z.abs(),
        "{} vs {}",
        h.2,
        f.2
    );
}
