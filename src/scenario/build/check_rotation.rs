//! `[rotation]`: the rotation mode, the relative-rotation moduli, the inertia and the
//! couple modulus.

use super::check_specimen::Geometry;
use super::{
    InertiaName, ModuliName, RotationModeName, RotationSpec, SI_RANGE, ScenarioError, in_range,
    positive,
};
use crate::material::Material;
use crate::rotation::{Inertia, Rotation, RotationMode};
use crate::units::{Dim, num};

pub(super) fn rotation(
    r: &RotationSpec,
    material: &Material,
    geometry: &Geometry,
) -> Result<Rotation, ScenarioError> {
    let Geometry {
        packing, two_d, d, ..
    } = *geometry;
    let mode = match r.mode {
        RotationModeName::None => RotationMode::None,
        RotationModeName::Independent => RotationMode::Independent,
        RotationModeName::Averaged => RotationMode::Averaged,
        RotationModeName::Cosserat => RotationMode::Cosserat,
    };
    let g = material.shear_modulus;
    // The default moduli of the relative-rotation moment: "two discs" (G, G), or a bar of
    // the contact's square section S and length r: E I/r and G J_t/r with I = S²/12 and
    // J_t = 0.1406 S² (2D, per unit thickness: E/12; no torsion).
    let (c_t_default, c_b_default) = match r.moduli {
        Some(ModuliName::Bar) => {
            let s_over_r2 = if two_d {
                1.0
            } else {
                packing.contact_area(d) / (d * d)
            };
            (
                0.1406 * g * s_over_r2,
                material.young_modulus() * s_over_r2 / 12.0,
            )
        }
        _ => (g, g),
    };
    let c_t = match r.c_t {
        Some(q) => in_range("rotation.c_t", q.si, "Pa")?,
        None => c_t_default,
    };
    let c_b = match r.c_b {
        Some(q) => in_range("rotation.c_b", q.si, "Pa")?,
        None => c_b_default,
    };
    if r.moduli.is_some() && !mode.has_relative_rotation_moment() {
        return Err(ScenarioError::at(
            "rotation.moduli",
            format!(
                "the relative-rotation moduli act only in modes \"independent\" and \"cosserat\", not \"{}\"",
                mode.name()
            ),
        ));
    }
    // Without an own rotational degree of freedom nothing uses the moment of inertia.
    if !mode.has_own_dof() && (r.inertia.is_some() || r.inertia_value.is_some()) {
        return Err(ScenarioError::at(
            if r.inertia.is_some() {
                "rotation.inertia"
            } else {
                "rotation.inertia_value"
            },
            format!(
                "the moment of inertia acts only in modes with an own rotation (\"independent\" and \"cosserat\"), not \"{}\"; remove it",
                mode.name()
            ),
        ));
    }
    let inertia = match (r.inertia, &r.inertia_value) {
        (Some(_), Some(_)) => {
            return Err(ScenarioError::at(
                "rotation.inertia_value",
                "give either `inertia` or `inertia_value`, not both",
            ));
        }
        (Some(InertiaName::Cube), None) => Inertia::Cube,
        (Some(InertiaName::Sphere), None) if two_d => {
            return Err(ScenarioError::at(
                "rotation.inertia",
                format!(
                    "\"sphere\" is a 3D inertia; a 2D {} automaton takes \"disc\" (m d^2/8, default) or \"cube\" (a square cell, m d^2/6)",
                    packing.name()
                ),
            ));
        }
        (Some(InertiaName::Sphere), None) => Inertia::Sphere,
        (Some(InertiaName::Disc), None) if !two_d => {
            return Err(ScenarioError::at(
                "rotation.inertia",
                format!(
                    "\"disc\" is the inertia of the 2D packings; a 3D {} automaton takes \"cube\" or \"sphere\"",
                    packing.name()
                ),
            ));
        }
        (Some(InertiaName::Disc), None) => Inertia::Disc,
        (None, Some(j)) => {
            let (dim, per) = if two_d {
                (Dim::INERTIA_PER_LENGTH, " per unit thickness")
            } else {
                (Dim::MOMENT_OF_INERTIA, "")
            };
            let v = j.expect(dim).map_err(|e| {
                ScenarioError::at(
                    "rotation.inertia_value",
                    format!("{e} (the moment of inertia of one automaton{per})"),
                )
            })?;
            let v = positive("rotation.inertia_value", v)?;
            // J = m d²/6 for a cube: far from that, the rotational step limit or the
            // rotation itself is meaningless.
            let m_d2 = material.density * packing.cell_volume(d) * d * d;
            if !(1e-12..=1e12).contains(&(v / m_d2)) {
                return Err(ScenarioError::at(
                    "rotation.inertia_value",
                    format!(
                        "{} {unit} is {:.3e} times m d^2 = {} {unit} of one automaton; a solid automaton has about 1/6 (allowed: 1e-12..1e12 times)",
                        num(v),
                        v / m_d2,
                        num(m_d2),
                        unit = if two_d { "kg m" } else { "kg m^2" }
                    ),
                ));
            }
            Inertia::Value(v)
        }
        (None, None) => Inertia::default_for(packing),
    };
    if two_d && r.c_t.is_some() {
        return Err(ScenarioError::at(
            "rotation.c_t",
            "the torsion modulus is 3D-only: in a 2D packing every rotation is about z, perpendicular to every pair axis, so only the bending modulus `c_b` acts",
        ));
    }
    if !mode.has_relative_rotation_moment() && (r.c_t.is_some() || r.c_b.is_some()) {
        return Err(ScenarioError::at(
            if r.c_t.is_some() {
                "rotation.c_t"
            } else {
                "rotation.c_b"
            },
            format!(
                "the relative-rotation moduli act only in modes \"independent\" and \"cosserat\", not \"{}\"",
                mode.name()
            ),
        ));
    }
    let alpha_c = match (mode, r.alpha_c) {
        (RotationMode::Cosserat, Some(q)) => {
            let a = q.si;
            if !a.is_finite() || a < 0.0 || a > SI_RANGE.1 {
                return Err(ScenarioError::at(
                    "rotation.alpha_c",
                    format!("the couple modulus must be zero or positive, got {a:e} Pa"),
                ));
            }
            a
        }
        (RotationMode::Cosserat, None) => {
            return Err(ScenarioError::at(
                "rotation",
                format!(
                    "mode \"cosserat\" needs the couple modulus `alpha_c` (α_c = G = {:.4} GPa is mode \"independent\", α_c = 0 decouples the micro-rotation)",
                    g * 1e-9
                ),
            ));
        }
        (_, Some(_)) => {
            return Err(ScenarioError::at(
                "rotation.alpha_c",
                format!(
                    "the couple modulus acts only in mode \"cosserat\", not \"{}\"",
                    mode.name()
                ),
            ));
        }
        (_, None) => g,
    };
    let conservative = match r.conservative {
        Some(_) if !mode.uses_average() => {
            return Err(ScenarioError::at(
                "rotation.conservative",
                format!(
                    "the choice of force law applies only to modes \"averaged\" and \"cosserat\" (Ω taken from the surroundings); mode \"{}\" is conservative as it is",
                    mode.name()
                ),
            ));
        }
        Some(c) => c,
        None => true,
    };
    if conservative && mode == RotationMode::Cosserat && alpha_c > g {
        return Err(ScenarioError::at(
            "rotation.alpha_c",
            format!(
                "{} GPa exceeds G = {} GPa: the conservative cosserat pair energy (S/r)[(G − α_c)|l_Ω|² + α_c|l_φ|²] is then indefinite and the lattice unstable; use α_c ≤ G, or `conservative = false` for the paper's (non-conservative) force law",
                num(alpha_c * 1e-9),
                num(g * 1e-9)
            ),
        ));
    }
    let rotation = Rotation {
        mode,
        c_t,
        c_b,
        inertia,
        alpha_c,
        conservative,
    };
    Ok(rotation)
}

#[cfg(test)]
mod tests {
    use super::super::tests::error_with;

    #[test]
    fn a_couple_modulus_outside_cosserat_names_the_key() {
        let e = error_with("quick.toml", &["rotation.alpha_c=\"1 GPa\""]);
        assert_eq!(e.key.as_deref(), Some("rotation.alpha_c"), "{e}");
        assert!(e.message.contains("only in mode \"cosserat\""), "{e}");
    }

    #[test]
    fn cosserat_needs_a_couple_modulus() {
        let e = error_with("quick.toml", &["rotation.mode=\"cosserat\""]);
        assert_eq!(e.key.as_deref(), Some("rotation"), "{e}");
    }

    #[test]
    fn a_sphere_inertia_in_2d_is_refused() {
        let e = error_with("quick_2d.toml", &["rotation.inertia=\"sphere\""]);
        assert_eq!(e.key.as_deref(), Some("rotation.inertia"), "{e}");
    }
}
