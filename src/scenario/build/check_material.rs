//! `[material]`: a preset or one elastic pair, with the density.

use super::{MaterialSpec, ScenarioError, in_range};
use crate::material::{self, Material};
use crate::units::num;

/// No wave is faster than light: a larger vp comes from a density far too small for the
/// moduli (or moduli far too large), and would make the time step absurdly small.
const SPEED_OF_LIGHT: f64 = 299_792_458.0;

pub(super) fn material(m: &MaterialSpec) -> Result<Material, ScenarioError> {
    let mat = material_unchecked(m)?;
    // Blame the density when it was given (a tiny density is the usual cause), else the
    // elastic pair.
    let key = if m.density.is_some() {
        "material.density"
    } else if m.young.is_some() {
        "material.E"
    } else if m.bulk.is_some() {
        "material.K"
    } else if m.vp.is_some() {
        "material.vp"
    } else {
        "material.preset"
    };
    let (vp, vs) = (mat.vp(), mat.vs());
    if !(vp.is_finite() && vp < SPEED_OF_LIGHT && vs > 0.0) {
        return Err(ScenarioError::at(
            key,
            format!(
                "density {} kg/m^3 with P-wave modulus {} Pa gives vp = {} m/s, faster than light: \
                 the density is far too small for these moduli",
                num(mat.density),
                num(mat.p_wave_modulus()),
                num(vp)
            ),
        ));
    }
    Ok(mat)
}

fn material_unchecked(m: &MaterialSpec) -> Result<Material, ScenarioError> {
    let base = match &m.preset {
        Some(name) => Some(material::preset(name).ok_or_else(|| {
            let names: Vec<&str> = material::PRESETS.iter().map(|p| p.0).collect();
            ScenarioError::at(
                "material.preset",
                format!(
                    "unknown preset `{name}`; known presets: {}",
                    names.join(", ")
                ),
            )
        })?),
        None => None,
    };
    let density = match (m.density, base) {
        (Some(d), _) => in_range("material.density", d.si, "kg/m^3")?,
        (None, Some(b)) => b.density,
        (None, None) => {
            return Err(ScenarioError::at(
                "material.density",
                "missing: give `density` or a `preset`",
            ));
        }
    };
    let pairs = [
        ("E", m.young.is_some(), "nu", m.nu.is_some()),
        ("K", m.bulk.is_some(), "G", m.shear.is_some()),
        ("vp", m.vp.is_some(), "vs", m.vs.is_some()),
    ];
    let mut given = Vec::new();
    for (a, ha, b, hb) in pairs {
        match (ha, hb) {
            (true, true) => given.push((a, b)),
            (true, false) => {
                return Err(ScenarioError::at(
                    format!("material.{a}"),
                    format!(
                        "`{a}` needs its partner `{b}` (give one complete pair: E and nu, K and G, or vp and vs)"
                    ),
                ));
            }
            (false, true) => {
                return Err(ScenarioError::at(
                    format!("material.{b}"),
                    format!(
                        "`{b}` needs its partner `{a}` (give one complete pair: E and nu, K and G, or vp and vs)"
                    ),
                ));
            }
            _ => {}
        }
    }
    if given.len() > 1 {
        return Err(ScenarioError::at(
            format!("material.{}", given[1].0),
            format!(
                "over-determined: both ({}, {}) and ({}, {}) are given; keep one elastic pair",
                given[0].0, given[0].1, given[1].0, given[1].1
            ),
        ));
    }
    let err = |key: &'static str| move |e: material::MaterialError| ScenarioError::at(key, e.0);
    // Check signs key by key, so that an error names the constant that is wrong.
    for (key, v, unit) in [
        ("material.E", m.young.map(|q| q.si), "Pa"),
        ("material.K", m.bulk.map(|q| q.si), "Pa"),
        ("material.G", m.shear.map(|q| q.si), "Pa"),
        ("material.vp", m.vp.map(|q| q.si), "m/s"),
        ("material.vs", m.vs.map(|q| q.si), "m/s"),
    ] {
        if let Some(v) = v {
            in_range(key, v, unit)?;
        }
    }
    match given.first().map(|p| p.0) {
        Some("E") => {
            let nu = m.nu.unwrap_or(0.0);
            if !(nu > -1.0 && nu < 0.5) {
                return Err(ScenarioError::at(
                    "material.nu",
                    format!(
                        "Poisson's ratio must satisfy -1 < nu < 0.5, got {}",
                        num(nu)
                    ),
                ));
            }
            Material::from_e_nu(density, m.young.unwrap().si, nu).map_err(err("material.E"))
        }
        Some("K") => Material::from_k_g(density, m.bulk.unwrap().si, m.shear.unwrap().si)
            .map_err(err("material.K")),
        Some(_) => Material::from_vp_vs(density, m.vp.unwrap().si, m.vs.unwrap().si)
            .map_err(err("material.vp")),
        None => match base {
            // A preset keeps its moduli when only the density is overridden.
            Some(b) => Material::from_k_g(density, b.bulk_modulus, b.shear_modulus)
                .map_err(err("material.density")),
            None => Err(ScenarioError::at(
                "material",
                "no elastic constants: give a `preset` or one pair of (E, nu), (K, G) or (vp, vs)",
            )),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::error_with;

    #[test]
    fn a_modulus_without_its_partner_names_the_key() {
        let e = error_with("quick.toml", &["material.E=\"200 GPa\""]);
        assert_eq!(e.key.as_deref(), Some("material.E"), "{e}");
        assert!(e.message.contains("needs its partner `nu`"), "{e}");
    }

    #[test]
    fn an_unknown_preset_is_refused() {
        let e = error_with("quick.toml", &["material.preset=\"cheese\""]);
        assert_eq!(e.key.as_deref(), Some("material.preset"), "{e}");
        assert!(e.message.starts_with("unknown preset `cheese`"), "{e}");
    }

    #[test]
    fn a_density_far_too_small_is_faster_than_light() {
        let e = error_with("quick.toml", &["material.density=\"1e-20 kg/m^3\""]);
        assert_eq!(e.key.as_deref(), Some("material.density"), "{e}");
        assert!(e.message.contains("faster than light"), "{e}");
    }
}
