//! `[specimen]`: packing, plane, automaton size, extent or layer counts and origin.

use super::{
    FaceCondition, MAX_AUTOMATA, PackingName, PlaneName, ScenarioError, in_range, positive,
};
use crate::lattice::{FaceTopology, LatticeSpec, MAX_NODES, Packing};
use crate::material::Plane;
use crate::units::num;
use glam::DVec3;

/// f64 resolves positions to 2^-52 of their magnitude. Keeping that below `RESOLUTION` · d at
/// every corner of the box keeps each initial spacing (a difference of two positions) within
/// about 1e-6 of d; farther out the lattice itself is wrong (a 2.5 mm lattice at 1e13 m gets
/// spacings of 1.95 and 3.91 mm).
const RESOLUTION: f64 = 1e-6;

/// The validated specimen: what the later sections check against.
#[derive(Clone, Copy, Debug)]
pub(super) struct Geometry {
    pub packing: Packing,
    pub two_d: bool,
    pub plane: Option<Plane>,
    /// The automaton size d.
    pub d: f64,
    pub dims: usize,
    pub layers: [usize; 3],
    pub origin: DVec3,
    /// The key that sets the specimen size ("specimen.layers" or "specimen.extent").
    pub size_key: &'static str,
}

impl Geometry {
    /// The lattice of the specimen with the topology of its faces.
    pub fn lattice(&self, faces: &[[FaceCondition; 2]; 3]) -> LatticeSpec {
        LatticeSpec {
            packing: self.packing,
            size: self.d,
            origin: self.origin,
            layers: self.layers,
            faces: [0, 1, 2].map(|a| [faces[a][0].topology(), faces[a][1].topology()]),
        }
    }
}

pub(super) fn specimen(sp: &super::Specimen) -> Result<Geometry, ScenarioError> {
    let packing = match sp.packing {
        PackingName::Cubic => Packing::Cubic,
        PackingName::Fcc => Packing::Fcc,
        PackingName::Square => Packing::Square,
        PackingName::Hexagonal => Packing::Hexagonal,
    };
    let two_d = packing.is_2d();
    let plane = match (two_d, sp.plane) {
        (true, None | Some(PlaneName::Strain)) => Some(Plane::Strain),
        (true, Some(PlaneName::Stress)) => Some(Plane::Stress),
        (false, None) => None,
        (false, Some(_)) => {
            return Err(ScenarioError::at(
                "specimen.plane",
                format!(
                    "plane strain or stress applies only to the 2D packings \"square\" and \"hexagonal\", not \"{}\"",
                    packing.name()
                ),
            ));
        }
    };
    let d = in_range("specimen.size", sp.size.si, "m")?;
    let dims = packing.dimension();
    for (key, len) in [
        ("specimen.extent", sp.extent.as_ref().map(Vec::len)),
        ("specimen.layers", sp.layers.as_ref().map(Vec::len)),
        ("specimen.origin", sp.origin.as_ref().map(Vec::len)),
    ] {
        if let Some(len) = len
            && len != dims
        {
            return Err(ScenarioError::at(
                key,
                if two_d {
                    format!(
                        "a 2D {} packing takes 2 values [x, y] (the plane z = 0, per unit thickness), got {len}",
                        packing.name()
                    )
                } else {
                    format!("expected 3 values [x, y, z], got {len}")
                },
            ));
        }
    }
    let layers = match (&sp.extent, &sp.layers) {
        (Some(_), Some(_)) => {
            return Err(ScenarioError::at(
                "specimen.layers",
                "give either `extent` or `layers`, not both",
            ));
        }
        (None, None) => {
            return Err(ScenarioError::at(
                "specimen",
                "missing the specimen size: give `extent` (lengths) or `layers` (counts)",
            ));
        }
        (Some(e), None) => {
            let mut n = [1usize; 3];
            for a in 0..dims {
                let h = packing.layer_spacing_along(a, d);
                let l = positive(&format!("specimen.extent[{a}]"), e[a].si)?;
                let k = (l / h).round();
                if !k.is_finite() || k > MAX_NODES as f64 {
                    return Err(ScenarioError::at(
                        format!("specimen.extent[{a}]"),
                        format!(
                            "{l:e} m is {k:.3e} layers of spacing {h:.6e} m, more than the {MAX_NODES} lattice nodes this build supports"
                        ),
                    ));
                }
                if k < 2.0 {
                    return Err(ScenarioError::at(
                        format!("specimen.extent[{a}]"),
                        format!(
                            "{} m holds fewer than 2 layers of spacing {h:.6e} m (automaton size {} m)",
                            num(l),
                            num(d)
                        ),
                    ));
                }
                n[a] = k as usize;
            }
            n
        }
        (None, Some(n)) => {
            for (a, &k) in n.iter().enumerate() {
                if k < 1 {
                    return Err(ScenarioError::at(
                        format!("specimen.layers[{a}]"),
                        "must be at least 1",
                    ));
                }
            }
            let mut out = [1usize; 3];
            out[..dims].copy_from_slice(n);
            out
        }
    };
    // Checked counts before anything is sized from them.
    let size_key = if sp.layers.is_some() {
        "specimen.layers"
    } else {
        "specimen.extent"
    };
    let counts = LatticeSpec {
        packing,
        size: d,
        origin: DVec3::ZERO,
        layers,
        faces: [[FaceTopology::Open; 2]; 3],
    }
    .counts()
    .map_err(|e| ScenarioError::at(size_key, e.0))?;
    if counts.automata > MAX_AUTOMATA {
        return Err(ScenarioError::at(
            size_key,
            format!(
                "{} automata is more than this build supports ({MAX_AUTOMATA})",
                counts.automata
            ),
        ));
    }
    let origin = sp.origin.as_ref().map_or(DVec3::ZERO, |o| {
        let mut v = DVec3::ZERO;
        for (a, q) in o.iter().enumerate() {
            v[a] = q.si;
        }
        v
    });
    // The far corner, with a layer of margin, must keep positions resolved to RESOLUTION·d.
    for a in 0..dims {
        let length = (layers[a] as f64 + 1.0) * packing.layer_spacing_along(a, d);
        let far = origin[a].abs() + length;
        let limit = RESOLUTION * d / f64::EPSILON;
        if far > limit {
            let (key, what) = if origin[a].abs() > length {
                (format!("specimen.origin[{a}]"), "the origin")
            } else {
                (size_key.to_string(), "the extent")
            };
            return Err(ScenarioError::at(
                key,
                format!(
                    "{what} puts automata {} m from 0 along {}: f64 positions there are rounded to {} m, more than {RESOLUTION:e} of the size d = {} m; \
                     keep every coordinate within {} m (d · {RESOLUTION:e} / 2^-52), e.g. by moving the origin near 0",
                    num(far),
                    ["x", "y", "z"][a],
                    num(far * f64::EPSILON),
                    num(d),
                    num(limit)
                ),
            ));
        }
    }
    Ok(Geometry {
        packing,
        two_d,
        plane,
        d,
        dims,
        layers,
        origin,
        size_key,
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::error_with;

    #[test]
    fn a_wrong_number_of_layers_names_the_key() {
        let e = error_with("quick.toml", &["specimen.layers=[24, 24]"]);
        assert_eq!(
            e.to_string(),
            "`specimen.layers`: expected 3 values [x, y, z], got 2"
        );
    }

    #[test]
    fn extent_and_layers_together_are_refused() {
        let e = error_with(
            "quick.toml",
            &["specimen.extent=[\"1 cm\", \"1 cm\", \"1 cm\"]"],
        );
        assert_eq!(e.key.as_deref(), Some("specimen.layers"), "{e}");
        assert!(e.message.contains("not both"), "{e}");
    }

    #[test]
    fn a_plane_in_3d_is_refused() {
        let e = error_with("quick.toml", &["specimen.plane=\"stress\""]);
        assert_eq!(e.key.as_deref(), Some("specimen.plane"), "{e}");
    }
}
