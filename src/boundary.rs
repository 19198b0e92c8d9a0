//! Boundary conditions: the halo step that refreshes ghost mirror automata, the kinematic
//! constraints of symmetry planes through automata, fixed layers and prescribed motions.
//! Free faces need nothing; periodic faces live in the bond images.

use crate::domain::Halo;
use crate::loading::TimeFunction;
use crate::rotation::RotationMode;
use crate::system::System;
use glam::DVec3;

/// A velocity (or angular velocity) prescribed on a set of automata: `value · f(t − start)`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct PrescribedMotion {
    pub automata: Vec<u32>,
    pub value: DVec3,
    pub function: TimeFunction,
    pub start: f64,
    /// Prescribe the angular velocity instead of the translational one.
    pub angular: bool,
    /// The prescribed components (x, y, z); the others stay free (a roller grip). All three
    /// by default ([`ALL_COMPONENTS`]).
    pub components: [bool; 3],
}

/// Every component prescribed.
pub const ALL_COMPONENTS: [bool; 3] = [true; 3];

impl PrescribedMotion {
    pub fn value_at(&self, t: f64) -> DVec3 {
        self.value * self.function.value(t - self.start)
    }
}

/// All kinematic constraints of a run.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Constraints {
    /// Automata held at rest (v = 0, ω = 0).
    pub fixed: Vec<u32>,
    pub prescribed: Vec<PrescribedMotion>,
    /// Automata on symmetry planes (bit a: plane normal to axis a): v_a = 0, in-plane ω = 0.
    pub on_plane: Vec<(u32, u8)>,
}

impl Constraints {
    /// Enforce the constraints on the velocities at time t.
    pub fn apply(&self, sys: &mut System, t: f64) {
        let own = sys.rotation.mode.has_own_dof();
        for &(i, mask) in &self.on_plane {
            let i = i as usize;
            for a in 0..3 {
                if mask & (1 << a) != 0 {
                    sys.vel.set_component(i, a, 0.0);
                    if own {
                        for c in 0..3 {
                            if c != a {
                                sys.omega.set_component(i, c, 0.0);
                            }
                        }
                    }
                }
            }
        }
        for &i in &self.fixed {
            sys.vel.set(i as usize, DVec3::ZERO);
            if own {
                sys.omega.set(i as usize, DVec3::ZERO);
            }
        }
        for p in &self.prescribed {
            let v = p.value_at(t);
            let target = if p.angular {
                &mut sys.omega
            } else {
                &mut sys.vel
            };
            if p.components == ALL_COMPONENTS {
                for &i in &p.automata {
                    target.set(i as usize, v);
                }
            } else {
                for &i in &p.automata {
                    for c in 0..3 {
                        if p.components[c] {
                            target.set_component(i as usize, c, v[c]);
                        }
                    }
                }
            }
        }
    }

    /// Every automaton a constraint touches (with repetitions), in a fixed order.
    pub fn automata(&self) -> impl Iterator<Item = usize> + '_ {
        self.on_plane
            .iter()
            .map(|&(i, _)| i)
            .chain(self.fixed.iter().copied())
            .chain(
                self.prescribed
                    .iter()
                    .flat_map(|p| p.automata.iter().copied()),
            )
            .map(|i| i as usize)
    }

    /// Whether angular velocities are prescribed somewhere (needs an own rotational DOF).
    pub fn prescribes_rotation(&self) -> bool {
        self.prescribed.iter().any(|p| p.angular)
    }
}

/// Halo step, kinematics: ghosts take the mirrored position, velocity and angular velocity
/// of their source, after the halo exchange of a decomposed model has filled the halo
/// automata (mirror sources may be among them).
pub fn refresh_ghost_kinematics(sys: &mut System) {
    post_kinematics(sys);
    finish_ghost_kinematics(sys);
}

/// The first half of `refresh_ghost_kinematics`: send the positions and velocities that
/// other ranks receive (final for this step) and post the receives.
pub fn post_kinematics(sys: &mut System) {
    let (halo, fields) = kinematics(sys);
    halo.post(&fields);
}

/// The second half of `refresh_ghost_kinematics`: the halo automata take their owners'
/// values, then the ghosts their sources'.
pub fn finish_ghost_kinematics(sys: &mut System) {
    let (halo, mut fields) = kinematics(sys);
    halo.complete(&mut fields);
    let n = sys.n_real;
    for (k, g) in sys.ghosts.iter().enumerate() {
        let s = g.source as usize;
        sys.pos.set(n + k, g.position(sys.pos.get(s)));
        sys.vel.set(n + k, g.polar(sys.vel.get(s)));
        sys.omega.set(n + k, g.axial(sys.omega.get(s)));
    }
}

/// The halo exchange and the arrays of the kinematic halo step, in the order of its
/// messages.
fn kinematics(sys: &mut System) -> (&Halo, [&mut [f64]; 9]) {
    let System {
        halo,
        pos,
        vel,
        omega,
        ..
    } = sys;
    let fields = [
        &mut pos.x[..],
        &mut pos.y,
        &mut pos.z,
        &mut vel.x,
        &mut vel.y,
        &mut vel.z,
        &mut omega.x,
        &mut omega.y,
        &mut omega.z,
    ];
    (halo, fields)
}

/// Halo step, the Ω-reaction of the conservative averaged modes: ghosts take the
/// W = A⁻¹M of their source (an axial vector, like Ω).
pub fn refresh_ghost_reaction(sys: &mut System) {
    let r = &mut sys.reaction;
    sys.halo.exchange(&mut [&mut r.x, &mut r.y, &mut r.z]);
    let n = sys.n_real;
    for (k, g) in sys.ghosts.iter().enumerate() {
        let s = g.source as usize;
        sys.reaction.set(n + k, g.axial(sys.reaction.get(s)));
    }
}

/// Halo step, derived fields: ghosts take the εv (and the averaged Ω) of their source.
pub fn refresh_ghost_strain(sys: &mut System) {
    let n = sys.n_real;
    let mode = sys.rotation.mode;
    let System {
        halo,
        eps_v,
        omega,
        omega_macro,
        ..
    } = sys;
    match mode {
        RotationMode::Averaged => {
            halo.exchange(&mut [eps_v, &mut omega.x, &mut omega.y, &mut omega.z])
        }
        RotationMode::Cosserat => halo.exchange(&mut [
            eps_v,
            &mut omega_macro.x,
            &mut omega_macro.y,
            &mut omega_macro.z,
        ]),
        _ => halo.exchange(&mut [eps_v]),
    }
    for (k, g) in sys.ghosts.iter().enumerate() {
        let s = g.source as usize;
        sys.eps_v[n + k] = sys.eps_v[s];
        match mode {
            RotationMode::Averaged => sys.omega.set(n + k, g.axial(sys.omega.get(s))),
            RotationMode::Cosserat => sys.omega_macro.set(n + k, g.axial(sys.omega_macro.get(s))),
            _ => {}
        }
    }
}
