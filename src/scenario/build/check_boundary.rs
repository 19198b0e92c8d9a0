//! `[boundary]`: the six faces (free, symmetry, periodic, fixed or prescribed velocity).

use super::check_specimen::Geometry;
use super::{
    BoundarySpec, FACE_KEYS, FaceCondition, FaceName, FaceSpec, FaceTable, ScenarioError, function,
    vec3,
};
use crate::lattice::Packing;
use crate::loading::TimeFunction;
use crate::units::num;

/// The `components` of a velocity face: distinct names among "x", "y", "z", at least one.
fn face_components(key: &str, c: &Option<Vec<String>>) -> Result<[bool; 3], ScenarioError> {
    let Some(names) = c else {
        return Ok(crate::boundary::ALL_COMPONENTS);
    };
    if names.is_empty() {
        return Err(ScenarioError::at(
            key,
            "the list is empty: give at least one of \"x\", \"y\", \"z\" (leave the key out to prescribe all three)",
        ));
    }
    let mut out = [false; 3];
    for n in names {
        let a = match n.as_str() {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => {
                return Err(ScenarioError::at(
                    key,
                    format!("unknown component `{n}`; expected \"x\", \"y\" or \"z\""),
                ));
            }
        };
        if out[a] {
            return Err(ScenarioError::at(
                key,
                format!("component `{n}` is listed twice"),
            ));
        }
        out[a] = true;
    }
    Ok(out)
}

fn face(key: &str, f: &Option<FaceSpec>) -> Result<FaceCondition, ScenarioError> {
    Ok(match f {
        None => FaceCondition::Free,
        Some(FaceSpec::Named(n)) => match n {
            FaceName::Free => FaceCondition::Free,
            FaceName::Symmetry => FaceCondition::Symmetry,
            FaceName::Periodic => FaceCondition::Periodic,
            FaceName::Fixed => FaceCondition::Fixed,
        },
        Some(FaceSpec::Table(t)) => match t {
            FaceTable::Free => FaceCondition::Free,
            FaceTable::Symmetry => FaceCondition::Symmetry,
            FaceTable::Periodic => FaceCondition::Periodic,
            FaceTable::Fixed => FaceCondition::Fixed,
            FaceTable::Velocity {
                velocity,
                function: fun,
                start,
                components,
            } => FaceCondition::Velocity {
                components: {
                    let c = face_components(&format!("{key}.components"), components)?;
                    for (a, name) in ["x", "y", "z"].into_iter().enumerate() {
                        if !c[a] && velocity[a].si != 0.0 {
                            return Err(ScenarioError::at(
                                format!("{key}.velocity"),
                                format!(
                                    "the {name} component {} m/s has no effect: `components` leaves {name} free; set it to 0 or list \"{name}\"",
                                    num(velocity[a].si)
                                ),
                            ));
                        }
                    }
                    c
                },
                velocity: vec3(velocity),
                function: match fun {
                    Some(f) => function(&format!("{key}.function"), f)?,
                    None => TimeFunction::Constant,
                },
                start: start.map_or(0.0, |s| s.si),
            },
        },
    })
}

pub(super) fn faces(
    b: &BoundarySpec,
    geometry: &Geometry,
) -> Result<[[FaceCondition; 2]; 3], ScenarioError> {
    let Geometry {
        packing,
        two_d,
        layers,
        ..
    } = *geometry;
    let specs = [
        [&b.x_min, &b.x_max],
        [&b.y_min, &b.y_max],
        [&b.z_min, &b.z_max],
    ];
    let mut faces: [[FaceCondition; 2]; 3] = Default::default();
    for a in 0..3 {
        for s in 0..2 {
            let key = format!("boundary.{}", FACE_KEYS[a][s]);
            faces[a][s] = face(&key, specs[a][s])?;
            if two_d && a == 2 && faces[a][s] != FaceCondition::Free {
                return Err(ScenarioError::at(
                    key,
                    format!(
                        "a 2D {} packing has no z faces (the model is per unit thickness); `{}` can only be \"free\"",
                        packing.name(),
                        FACE_KEYS[a][s]
                    ),
                ));
            }
            if let (
                true,
                FaceCondition::Velocity {
                    components: [_, _, true],
                    ..
                },
            ) = (two_d, &faces[a][s])
                && specs[a][s].as_ref().is_some_and(|f| {
                    matches!(
                        f,
                        FaceSpec::Table(FaceTable::Velocity {
                            components: Some(_),
                            ..
                        })
                    )
                })
            {
                return Err(ScenarioError::at(
                    format!("{key}.components"),
                    "a 2D packing has no z component: list only \"x\" and \"y\"",
                ));
            }
            if let (true, FaceCondition::Velocity { velocity, .. }) = (two_d, &faces[a][s])
                && velocity.z != 0.0
            {
                return Err(ScenarioError::at(
                    format!("{key}.velocity"),
                    "a 2D packing moves in the plane z = 0: the z component must be 0",
                ));
            }
        }
        if two_d && a == 2 {
            continue;
        }
        let per = [
            faces[a][0] == FaceCondition::Periodic,
            faces[a][1] == FaceCondition::Periodic,
        ];
        if per[0] != per[1] {
            // Name the face that says "periodic": it is the one in the file.
            let bad = if per[0] { 0 } else { 1 };
            return Err(ScenarioError::at(
                format!("boundary.{}", FACE_KEYS[a][bad]),
                format!(
                    "axis {} is periodic on one face only: set both `{}` and `{}` to \"periodic\"",
                    ["x", "y", "z"][a],
                    FACE_KEYS[a][0],
                    FACE_KEYS[a][1]
                ),
            ));
        }
        if per[0] && packing.alternating() && layers[a] % 2 != 0 {
            return Err(ScenarioError::at(
                "specimen",
                format!(
                    "a periodic {} axis needs an even number of layers; axis {} has {}",
                    if packing == Packing::Fcc {
                        "FCC"
                    } else {
                        "hexagonal"
                    },
                    ["x", "y", "z"][a],
                    layers[a]
                ),
            ));
        }
        if per[0] && layers[a] < 3 {
            return Err(ScenarioError::at(
                "specimen",
                format!(
                    "a periodic axis needs at least 3 layers; axis {} has {}",
                    ["x", "y", "z"][a],
                    layers[a]
                ),
            ));
        }
    }
    Ok(faces)
}

#[cfg(test)]
mod tests {
    use super::super::tests::error_with;

    #[test]
    fn a_periodic_face_needs_its_partner() {
        let e = error_with("quick.toml", &["boundary.x_max=\"periodic\""]);
        assert_eq!(e.key.as_deref(), Some("boundary.x_max"), "{e}");
        assert!(e.message.contains("periodic on one face only"), "{e}");
    }

    #[test]
    fn a_listed_component_twice_is_refused() {
        let e = error_with(
            "quick.toml",
            &[
                "boundary.z_max.type=\"velocity\"",
                "boundary.z_max.velocity=[0, 0, \"1 m/s\"]",
                "boundary.z_max.components=[\"z\", \"z\"]",
            ],
        );
        assert_eq!(e.key.as_deref(), Some("boundary.z_max.components"), "{e}");
        assert!(e.message.contains("listed twice"), "{e}");
    }
}
