//! Isotropic linear-elastic material: every derived constant from any one elastic pair.

use std::fmt;

/// An isotropic elastic material. All values in SI units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    pub density: f64,
    /// Shear modulus G (Pa).
    pub shear_modulus: f64,
    /// Bulk modulus K (Pa).
    pub bulk_modulus: f64,
}

/// How a two-dimensional model treats the out-of-plane direction (docs/theory.md §2.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Plane {
    /// ε_zz = 0 (σ_zz = ν(σ_xx + σ_yy)): the EV form with the areal strain and λ unchanged.
    #[default]
    Strain,
    /// σ_zz = 0: the EV form with λ* = 2Gλ/(λ + 2G) instead of λ.
    Stress,
}

impl Plane {
    pub fn name(self) -> &'static str {
        match self {
            Plane::Strain => "strain",
            Plane::Stress => "stress",
        }
    }
}

/// Why a set of elastic constants is not physical.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialError(pub String);

impl fmt::Display for MaterialError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for MaterialError {}

fn positive(name: &str, v: f64) -> Result<(), MaterialError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(MaterialError(format!(
            "{name} must be positive and finite, got {}",
            crate::units::num(v)
        )))
    }
}

impl Material {
    /// From density, bulk modulus K and shear modulus G.
    pub fn from_k_g(density: f64, k: f64, g: f64) -> Result<Self, MaterialError> {
        positive("density", density)?;
        positive("shear modulus G", g)?;
        positive("bulk modulus K", k)?;
        Ok(Material {
            density,
            shear_modulus: g,
            bulk_modulus: k,
        })
    }

    /// From density, Young's modulus E and Poisson's ratio ν (−1 < ν < 0.5).
    pub fn from_e_nu(density: f64, e: f64, nu: f64) -> Result<Self, MaterialError> {
        positive("Young's modulus E", e)?;
        if !(nu > -1.0 && nu < 0.5) {
            return Err(MaterialError(format!(
                "Poisson's ratio must satisfy -1 < nu < 0.5, got {} (nu = 0.5 is incompressible, which an explicit solver cannot run)",
                crate::units::num(nu)
            )));
        }
        let g = e / (2.0 * (1.0 + nu));
        let k = e / (3.0 * (1.0 - 2.0 * nu));
        Self::from_k_g(density, k, g)
    }

    /// From density and the P- and S-wave speeds.
    pub fn from_vp_vs(density: f64, vp: f64, vs: f64) -> Result<Self, MaterialError> {
        positive("density", density)?;
        positive("vp", vp)?;
        positive("vs", vs)?;
        // K > 0 requires vp² > 4/3 vs².
        if vp * vp <= 4.0 / 3.0 * vs * vs {
            return Err(MaterialError(format!(
                "vp = {} m/s and vs = {} m/s give a non-positive bulk modulus: vp must exceed 1.1547·vs",
                crate::units::num(vp),
                crate::units::num(vs)
            )));
        }
        let g = density * vs * vs;
        let m = density * vp * vp;
        Self::from_k_g(density, m - 4.0 / 3.0 * g, g)
    }

    pub fn lambda(&self) -> f64 {
        self.bulk_modulus - 2.0 / 3.0 * self.shear_modulus
    }
    /// P-wave modulus λ + 2G.
    pub fn p_wave_modulus(&self) -> f64 {
        self.bulk_modulus + 4.0 / 3.0 * self.shear_modulus
    }
    pub fn poisson_ratio(&self) -> f64 {
        let (k, g) = (self.bulk_modulus, self.shear_modulus);
        (3.0 * k - 2.0 * g) / (2.0 * (3.0 * k + g))
    }
    pub fn young_modulus(&self) -> f64 {
        2.0 * self.shear_modulus * (1.0 + self.poisson_ratio())
    }
    pub fn vp(&self) -> f64 {
        (self.p_wave_modulus() / self.density).sqrt()
    }
    pub fn vs(&self) -> f64 {
        (self.shear_modulus / self.density).sqrt()
    }
    /// λ* = 2Gλ/(λ + 2G): the Lamé constant of plane stress (docs/theory.md §2.5).
    pub fn plane_stress_lambda(&self) -> f64 {
        let (g, l) = (self.shear_modulus, self.lambda());
        2.0 * g * l / (l + 2.0 * g)
    }
    /// The coefficient of the volumetric (areal) strain in the normal law of the EV form:
    /// λ in 3D (`None`) and in plane strain, λ* in plane stress. The one place where the
    /// choice is made; the kernels take it through `ElasticParams`.
    pub fn normal_law_lambda(&self, plane: Option<Plane>) -> f64 {
        match plane {
            Some(Plane::Stress) => self.plane_stress_lambda(),
            _ => self.lambda(),
        }
    }
    /// The many-body coefficient D = λ/K (docs/theory.md §2.2; not the printed 1 − 2G/K).
    pub fn many_body_d(&self) -> f64 {
        self.lambda() / self.bulk_modulus
    }

    /// Rayleigh speed: root in (0, vs) of ξ³ − 8ξ² + (24 − 16k)ξ − 16(1 − k) = 0, ξ = c²/vs², k = vs²/vp².
    pub fn rayleigh_speed(&self) -> f64 {
        let k = (self.vs() / self.vp()).powi(2);
        let f = |x: f64| ((x - 8.0) * x + (24.0 - 16.0 * k)) * x - 16.0 * (1.0 - k);
        // f(0) = −16(1−k) < 0 and f(1) = 1 > 0: bisection on (0, 1) is robust for every ν.
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if f(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        self.vs() * (0.5 * (lo + hi)).sqrt()
    }
}

/// Named presets: (name, density kg/m³, K Pa, G Pa, description).
pub const PRESETS: &[(&str, f64, f64, f64, &str)] = &[
    // The founding paper's steel: ρ = 7800, vp = 5.95 km/s, vs = 3.19 km/s.
    (
        "steel",
        7800.0,
        7800.0 * (5950.0 * 5950.0 - 4.0 / 3.0 * 3190.0 * 3190.0),
        7800.0 * 3190.0 * 3190.0,
        "the founding paper's steel (vp 5.95 km/s, vs 3.19 km/s)",
    ),
    // E = 70 GPa, ν = 0.33.
    (
        "aluminium",
        2700.0,
        70e9 / (3.0 * (1.0 - 0.66)),
        70e9 / (2.0 * 1.33),
        "aluminium (E 70 GPa, nu 0.33)",
    ),
    // E = 117 GPa, ν = 0.34.
    (
        "copper",
        8960.0,
        117e9 / (3.0 * (1.0 - 0.68)),
        117e9 / (2.0 * 1.34),
        "copper (E 117 GPa, nu 0.34)",
    ),
    // E = 114 GPa, ν = 0.34.
    (
        "titanium",
        4430.0,
        114e9 / (3.0 * (1.0 - 0.68)),
        114e9 / (2.0 * 1.34),
        "Ti-6Al-4V (E 114 GPa, nu 0.34)",
    ),
    // E = 3.2 GPa, ν = 0.35.
    (
        "pmma",
        1190.0,
        3.2e9 / (3.0 * (1.0 - 0.70)),
        3.2e9 / (2.0 * 1.35),
        "PMMA (E 3.2 GPa, nu 0.35)",
    ),
];

/// Look up a preset by name.
pub fn preset(name: &str) -> Option<Material> {
    PRESETS
        .iter()
        .find(|p| p.0 == name)
        .map(|&(_, rho, k, g, _)| Material {
            density: rho,
            shear_modulus: g,
            bulk_modulus: k,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn paper_steel_constants() {
        // docs/theory.md §6.
        let m = Material::from_vp_vs(7800.0, 5950.0, 3190.0).unwrap();
        assert!(close(m.shear_modulus, 79.37e9, 1e-3));
        assert!(close(m.p_wave_modulus(), 276.14e9, 1e-4));
        assert!(close(m.lambda(), 117.39e9, 1e-4));
        assert!(close(m.bulk_modulus, 170.31e9, 1e-4));
        assert!(close(m.poisson_ratio(), 0.29830, 1e-4));
        assert!(close(m.young_modulus(), 206.10e9, 1e-4));
        assert!(close(m.many_body_d(), 0.68929, 1e-4));
        assert!(close(m.rayleigh_speed(), 2957.6, 1e-4));
        assert!(close(m.rayleigh_speed() / m.vs(), 0.92715, 1e-4));
    }

    #[test]
    fn plane_stress_constants() {
        // λ* + 2G = E/(1 − ν²) and λ*/(λ* + 2G) = ν (the plane-stress Hooke law).
        let m = Material::from_vp_vs(7800.0, 5950.0, 3190.0).unwrap();
        let (e, nu, g) = (m.young_modulus(), m.poisson_ratio(), m.shear_modulus);
        let ls = m.normal_law_lambda(Some(Plane::Stress));
        assert!(close(ls + 2.0 * g, e / (1.0 - nu * nu), 1e-12));
        assert!(close(ls / (ls + 2.0 * g), nu, 1e-12));
        assert_eq!(m.normal_law_lambda(Some(Plane::Strain)), m.lambda());
        assert_eq!(m.normal_law_lambda(None), m.lambda());
    }

    #[test]
    fn pairs_agree() {
        let a = Material::from_e_nu(7800.0, 206.1e9, 0.2983).unwrap();
        let b = Material::from_k_g(7800.0, a.bulk_modulus, a.shear_modulus).unwrap();
        let c = Material::from_vp_vs(7800.0, a.vp(), a.vs()).unwrap();
        assert!(close(b.young_modulus(), 206.1e9, 1e-12));
        assert!(close(c.poisson_ratio(), 0.2983, 1e-12));
    }

    #[test]
    fn rejects_non_physical() {
        assert!(Material::from_e_nu(7800.0, 200e9, 0.5).is_err());
        assert!(Material::from_e_nu(7800.0, -1.0, 0.3).is_err());
        assert!(Material::from_vp_vs(7800.0, 3000.0, 3000.0).is_err());
        assert!(Material::from_k_g(0.0, 1e9, 1e9).is_err());
    }

    #[test]
    fn presets_are_valid() {
        for p in PRESETS {
            let m = preset(p.0).unwrap();
            assert!(
                m.poisson_ratio() > 0.0 && m.poisson_ratio() < 0.5,
                "{}",
                p.0
            );
        }
        let s = preset("steel").unwrap();
        assert!(close(s.vp(), 5950.0, 1e-12) && close(s.vs(), 3190.0, 1e-12));
    }
}
