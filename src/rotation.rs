//! The rotation modes of the founding paper (docs/theory.md §3): one tangential law with two
//! switches. The mode decides the rotation rate ω̃ that drives the shear increment, whether
//! Euler's equation is integrated, and which moments exist.

/// How automata rotate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum RotationMode {
    /// (a) No rotation: ω̃ = 0, no Euler equation.
    None,
    /// (b) Own rotational degree of freedom with Euler's equation and the relative-rotation moment.
    Independent,
    /// (c) Rotation taken from the best-fit rigid motion of the linked neighbours (ω̃ = Ω).
    Averaged,
    /// (d) Cosserat: the macro-rotation Ω of (c) drives the symmetric shear (modulus G) and an
    /// independent micro-rotation φ (Euler's equation, as in (b)) the couple part (α_c).
    Cosserat,
}

impl RotationMode {
    pub fn name(self) -> &'static str {
        match self {
            RotationMode::None => "none",
            RotationMode::Independent => "independent",
            RotationMode::Averaged => "averaged",
            RotationMode::Cosserat => "cosserat",
        }
    }
    /// Whether the automaton carries an angular velocity integrated by Euler's equation.
    pub fn has_own_dof(self) -> bool {
        matches!(self, RotationMode::Independent | RotationMode::Cosserat)
    }
    /// Whether the macro-rotation of the surroundings Ω is computed.
    pub fn uses_average(self) -> bool {
        matches!(self, RotationMode::Averaged | RotationMode::Cosserat)
    }
    /// Whether pairs carry the relative-rotation moment K (moduli c_t, c_b).
    pub fn has_relative_rotation_moment(self) -> bool {
        self.has_own_dof()
    }
}

/// Moment of inertia of one automaton as a fraction of m·d².
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Inertia {
    /// Cube: J = m d²/6.
    Cube,
    /// Sphere: J = m d²/10.
    Sphere,
    /// Disc (2D packings, per unit thickness): J = m d²/8.
    Disc,
    /// An explicit value (kg·m²).
    Value(f64),
}

impl Inertia {
    pub fn moment(self, mass: f64, d: f64) -> f64 {
        match self {
            Inertia::Cube => mass * d * d / 6.0,
            Inertia::Sphere => mass * d * d / 10.0,
            Inertia::Disc => mass * d * d / 8.0,
            Inertia::Value(j) => j,
        }
    }
    /// The default of a packing: cube for simple cubic, sphere for FCC, disc in 2D.
    pub fn default_for(packing: crate::lattice::Packing) -> Inertia {
        use crate::lattice::Packing;
        match packing {
            Packing::Cubic => Inertia::Cube,
            Packing::Fcc => Inertia::Sphere,
            Packing::Square | Packing::Hexagonal => Inertia::Disc,
        }
    }
    pub fn describe(self) -> String {
        match self {
            Inertia::Cube => "cube (m d^2/6)".into(),
            Inertia::Sphere => "sphere (m d^2/10)".into(),
            Inertia::Disc => "disc (m d^2/8)".into(),
            Inertia::Value(j) => format!("{j:e} kg m^2"),
        }
    }
}

/// Rotation settings after validation.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Rotation {
    pub mode: RotationMode,
    /// Torsion modulus of the relative-rotation moment (Pa).
    pub c_t: f64,
    /// Bending modulus of the relative-rotation moment (Pa).
    pub c_b: f64,
    pub inertia: Inertia,
    /// Cosserat couple modulus α_c (Pa): the stiffness of micro- against macro-rotation.
    /// Only `cosserat` reads it; mode (b) is the case α_c = G.
    pub alpha_c: f64,
    /// Averaged modes: the tangential forces are the gradient of the shear energy, which
    /// includes the reaction through Ω on every neighbour that enters it (docs/physics-notes.md,
    /// "Conservative averaged modes"). `false` is the paper's force law, which is not
    /// conservative at free surfaces.
    pub conservative: bool,
}

impl Rotation {
    /// The share of the stored shear stress τ whose moment acts back through Ω on the
    /// neighbours (the Ω-reaction): 1 in `averaged`, 1 − α_c/G in `cosserat` (the pair energy
    /// is (S/r)[(G − α_c)|l_Ω|² + α_c|l_φ|²], see `mca_elastic`), 0 otherwise and in the
    /// paper's law.
    pub fn reaction_share(&self, shear_modulus: f64) -> f64 {
        if !self.conservative {
            return 0.0;
        }
        match self.mode {
            RotationMode::Averaged => 1.0,
            RotationMode::Cosserat => 1.0 - self.alpha_c / shear_modulus,
            _ => 0.0,
        }
    }
    /// Whether the forces include the Ω-reaction (a per-automaton sum and one more bond pass).
    pub fn has_reaction(&self) -> bool {
        self.conservative && self.mode.uses_average()
    }
}
