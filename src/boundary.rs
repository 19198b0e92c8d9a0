//! Boundary conditions: the halo step that refreshes ghost mirror automata, the kinematic
//! constraints of symmetry planes through automata, fixed layers and prescribed motions.
//! Free faces need nothing; periodic faces live in the bond images.

use crate::loading::TimeFunction;
use crate::rotation::RotationMode;
use crate::system::System;
use glam::DVec3;

/// A velocity (or angular velocity) prescribed on a set of automata: `value · f(t − start)`.
#[derive(Clone, Debug)]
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
#[derive(Clone, Debug, Default)]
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
                    sys.vel[i][a] = 0.0;
                    if own {
                        for c in 0..3 {
                            if c != a {
                                sys.omega[i][c] = 0.0;
                            }
                        }
                    }
                }
            }
        }
        for &i in &self.fixed {
            sys.vel[i as usize] = DVec3::ZERO;
            if own {
                sys.omega[i as usize] = DVec3::ZERO;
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
                    target[i as usize] = v;
                }
            } else {
                for &i in &p.automata {
                    for c in 0..3 {
                        if p.components[c] {
                            target[i as usize][c] = v[c];
                        }
                    }
                }
            }
        }
    }

    /// Whether angular velocities are prescribed somewhere (needs an own rotational DOF).
    pub fn prescribes_rotation(&self) -> bool {
        self.prescribed.iter().any(|p| p.angular)
    }
}

/// Halo step, kinematics: ghosts take the mirrored position, velocity and angular velocity
/// of their source. (A domain-decomposed run would receive these from the neighbour rank.)
pub fn refresh_ghost_kinematics(sys: &mut System) {
    let n = sys.n_real;
    for (k, g) in sys.ghosts.iter().enumerate() {
        let s = g.source as usize;
        sys.pos[n + k] = g.position(sys.pos[s]);
        sys.vel[n + k] = g.polar(sys.vel[s]);
        sys.omega[n + k] = g.axial(sys.omega[s]);
    }
}

/// Halo step, derived fields: ghosts take the εv (and the averaged Ω) of their source.
pub fn refresh_ghost_strain(sys: &mut System) {
    refresh_ghost_volumetric(sys);
    refresh_ghost_rotation(sys);
}

/// Halo step: ghosts take the εv of their source.
pub fn refresh_ghost_volumetric(sys: &mut System) {
    let n = sys.n_real;
    for (k, g) in sys.ghosts.iter().enumerate() {
        sys.eps_v[n + k] = sys.eps_v[g.source as usize];
    }
}

/// Halo step: ghosts take the mirrored averaged Ω of their source (averaged, cosserat).
pub fn refresh_ghost_rotation(sys: &mut System) {
    let n = sys.n_real;
    let target = match sys.rotation.mode {
        RotationMode::Averaged => &mut sys.omega,
        RotationMode::Cosserat => &mut sys.omega_macro,
        _ => return,
    };
    for (k, g) in sys.ghosts.iter().enumerate() {
        target[n + k] = g.axial(target[g.source as usize]);
    }
}
