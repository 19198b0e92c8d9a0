//! `[[load]]`: forces and prescribed motions with their targets and time functions, and the
//! check that loads and prescribed faces act during the run at elastic speeds.

use super::check_specimen::Geometry;
use super::check_time::Stepping;
use super::{
    FACE_KEYS, FaceCondition, FaceId, FunctionSpec, LoadKind, LoadRequest, LoadSpec, Q,
    ScenarioError, Target, function, unit_vector, vec3,
};
use crate::lattice::Packing;
use crate::loading::TimeFunction;
use crate::material::Material;
use crate::rotation::RotationMode;
use crate::units::{Dim, num};
use glam::DVec3;

pub(super) fn loads(
    list: &[LoadSpec],
    mode: RotationMode,
    packing: Packing,
) -> Result<Vec<LoadRequest>, ScenarioError> {
    let mut loads = Vec::new();
    for (k, l) in list.iter().enumerate() {
        loads.push(load(k, l, mode, packing)?);
    }
    Ok(loads)
}

/// Loads and prescribed faces must act during the run, at speeds an elastic solid can take.
pub(super) fn act_in_run(
    loads: &[LoadRequest],
    faces: &[[FaceCondition; 2]; 3],
    material: &Material,
    geometry: &Geometry,
    stepping: &Stepping,
) -> Result<(), ScenarioError> {
    let Geometry {
        packing,
        two_d,
        d,
        dims,
        layers,
        ..
    } = *geometry;
    let Stepping { dt, run_end, .. } = *stepping;
    let vp = material.vp();
    for l in loads {
        acts_in_run(
            &format!("{}.function", l.key),
            &format!("{}.start", l.key),
            &l.function,
            l.start,
            dt,
            run_end,
        )?;
        // The largest value the time function reaches before the end of the run.
        let peak = l.function.peak_until(run_end - l.start);
        match l.kind {
            LoadKind::Velocity => below_runaway(
                &format!("{}.amplitude", l.key),
                l.amplitude.abs() * peak,
                "a prescribed speed",
                vp,
            )?,
            LoadKind::AngularVelocity => below_runaway(
                &format!("{}.amplitude", l.key),
                l.amplitude.abs() * peak * 0.5 * d,
                "the rim speed |ω| d/2 of",
                vp,
            )?,
            LoadKind::Force => {
                // The stress F/S on the loaded cross-section S, as a strain of the
                // P-wave modulus: from 0.5 on it is as absurd as a speed of vp/2.
                let area = match l.target {
                    Target::Face(a, _) => (0..dims)
                        .filter(|&b| b != a)
                        .map(|b| layers[b] as f64 * packing.layer_spacing_along(b, d))
                        .product(),
                    _ => d.powi(dims as i32 - 1),
                };
                let strain = l.amplitude.abs() * peak / (material.p_wave_modulus() * area);
                if strain >= 0.5 {
                    return Err(ScenarioError::at(
                        format!("{}.amplitude", l.key),
                        format!(
                            "{} {} on a cross-section of {} {} is a strain of about {:.3e} of the P-wave modulus: far beyond the elastic range (refused from 0.5)",
                            num(l.amplitude.abs() * peak),
                            if two_d { "N/m" } else { "N" },
                            num(area),
                            if two_d { "m" } else { "m^2" },
                            strain
                        ),
                    ));
                }
            }
        }
    }
    for a in 0..3 {
        for s in 0..2 {
            if let FaceCondition::Velocity {
                velocity,
                function,
                start,
                components,
            } = &faces[a][s]
            {
                let key = format!("boundary.{}", FACE_KEYS[a][s]);
                acts_in_run(
                    &format!("{key}.function"),
                    &format!("{key}.start"),
                    function,
                    *start,
                    dt,
                    run_end,
                )?;
                let prescribed = DVec3::from_array(
                    [0, 1, 2].map(|c| if components[c] { velocity[c] } else { 0.0 }),
                );
                below_runaway(
                    &format!("{key}.velocity"),
                    prescribed.length() * function.peak_until(run_end - start),
                    "the prescribed face speed",
                    vp,
                )?;
            }
        }
    }
    Ok(())
}

/// The time function of a load or a prescribed face must act during the run: not start at or
/// after its end, and last at least one time step (a pulse or ramp shorter than dt is not
/// resolved: it falls between the steps or acts as a step).
fn acts_in_run(
    key: &str,
    start_key: &str,
    f: &TimeFunction,
    start: f64,
    dt: f64,
    end: f64,
) -> Result<(), ScenarioError> {
    if start < 0.0 {
        return Err(ScenarioError::at(
            start_key,
            format!("must be zero or positive, got {} s", num(start)),
        ));
    }
    if start >= end {
        return Err(ScenarioError::at(
            start_key,
            format!(
                "the load starts at {} s, at or after the end of the run at {} s: it never acts",
                num(start),
                num(end)
            ),
        ));
    }
    let (what, length) = match *f {
        TimeFunction::Constant => return Ok(()),
        TimeFunction::SineDome { duration } | TimeFunction::Bell { duration } => {
            ("duration", duration)
        }
        TimeFunction::Ramp { rise } | TimeFunction::SmoothRamp { rise } => ("rise", rise),
    };
    if length < dt {
        return Err(ScenarioError::at(
            format!("{key}.{what}"),
            format!(
                "{} s is shorter than the time step {} s: the function is not resolved{}",
                num(length),
                num(dt),
                if what == "rise" {
                    " (for a step, use type = \"constant\")"
                } else {
                    " and may act in no step at all"
                }
            ),
        ));
    }
    Ok(())
}

/// A prescribed speed must stay below vp/2: a face driven at v launches a wave of particle
/// velocity v (strain v/vp), reflections can double it, and the run stops as a runaway at vp.
fn below_runaway(key: &str, speed: f64, what: &str, vp: f64) -> Result<(), ScenarioError> {
    if speed >= 0.5 * vp {
        return Err(ScenarioError::at(
            key,
            format!(
                "{what} {} m/s is not below vp/2 = {} m/s: it imposes a strain of order v/vp = {:.3} \
                 (far beyond the elastic range), and reflections reach the runaway limit vp",
                num(speed),
                num(0.5 * vp),
                speed / vp
            ),
        ));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn load_parts(
    k: usize,
    kind: LoadKind,
    at: &Option<[Q<crate::scenario::quantity::Length>; 3]>,
    face: &Option<FaceId>,
    automaton: &Option<u32>,
    amplitude: f64,
    direction: &[f64; 3],
    fun: &FunctionSpec,
    start: &Option<Q<crate::scenario::quantity::Time>>,
) -> Result<LoadRequest, ScenarioError> {
    let key = format!("load[{k}]");
    let targets = at.is_some() as u8 + face.is_some() as u8 + automaton.is_some() as u8;
    if targets != 1 {
        return Err(ScenarioError::at(
            key,
            "give exactly one target: `at` (a point), `face` or `automaton`",
        ));
    }
    let target = if let Some(p) = at {
        Target::Point(vec3(p))
    } else if let Some(f) = face {
        let (a, s) = f.axis_side();
        Target::Face(a, s)
    } else {
        Target::Automaton(automaton.unwrap())
    };
    let dir = unit_vector(&format!("{key}.direction"), *direction)?;
    if !amplitude.is_finite() {
        return Err(ScenarioError::at(
            format!("{key}.amplitude"),
            "must be finite",
        ));
    }
    Ok(LoadRequest {
        key: key.clone(),
        kind,
        target,
        amplitude,
        direction: dir,
        function: function(&format!("{key}.function"), fun)?,
        start: start.map_or(0.0, |s| s.si),
    })
}

/// A 2D packing lies in the plane z = 0 and moves in it: points and translations have no z
/// component, rotations are about z, and there are no z faces.
fn check_planar(r: &LoadRequest, at_z: Option<f64>, packing: Packing) -> Result<(), ScenarioError> {
    if !packing.is_2d() {
        return Ok(());
    }
    let name = packing.name();
    if let Target::Face(2, s) = r.target {
        return Err(ScenarioError::at(
            format!("{}.face", r.key),
            format!(
                "a 2D {name} packing has no z faces; `{}` is not a face of the model",
                FACE_KEYS[2][s]
            ),
        ));
    }
    if let Some(z) = at_z
        && z != 0.0
    {
        return Err(ScenarioError::at(
            format!("{}.at", r.key),
            format!("a 2D {name} packing lies in the plane z = 0: the z coordinate must be 0"),
        ));
    }
    let d = r.direction;
    if r.kind == LoadKind::AngularVelocity {
        if d.x != 0.0 || d.y != 0.0 {
            return Err(ScenarioError::at(
                format!("{}.direction", r.key),
                format!(
                    "in a 2D {name} packing automata rotate about z only: use [0, 0, 1] or [0, 0, -1]"
                ),
            ));
        }
    } else if d.z != 0.0 {
        return Err(ScenarioError::at(
            format!("{}.direction", r.key),
            format!("a 2D {name} packing moves in the plane z = 0: the z component must be 0"),
        ));
    }
    Ok(())
}

fn load(
    k: usize,
    l: &LoadSpec,
    mode: RotationMode,
    packing: Packing,
) -> Result<LoadRequest, ScenarioError> {
    let at_z = match l {
        LoadSpec::Force { at, .. }
        | LoadSpec::Velocity { at, .. }
        | LoadSpec::AngularVelocity { at, .. } => at.as_ref().map(|p| p[2].si),
    };
    let r = load_unchecked(k, l, mode, packing)?;
    check_planar(&r, at_z, packing)?;
    Ok(r)
}

fn load_unchecked(
    k: usize,
    l: &LoadSpec,
    mode: RotationMode,
    packing: Packing,
) -> Result<LoadRequest, ScenarioError> {
    match l {
        LoadSpec::Force {
            at,
            face,
            automaton,
            amplitude,
            direction,
            function,
            start,
        } => {
            let (dim, what) = if packing.is_2d() {
                (
                    Dim::FORCE_PER_LENGTH,
                    format!(
                        "a 2D {} model is per unit thickness: give the force per unit thickness, e.g. \"4 MN/m\"",
                        packing.name()
                    ),
                )
            } else {
                (Dim::FORCE, "give a force, e.g. \"10 kN\"".to_string())
            };
            let amplitude = amplitude.expect(dim).map_err(|e| {
                ScenarioError::at(format!("load[{k}].amplitude"), format!("{e}; {what}"))
            })?;
            load_parts(
                k,
                LoadKind::Force,
                at,
                face,
                automaton,
                amplitude,
                direction,
                function,
                start,
            )
        }
        LoadSpec::Velocity {
            at,
            face,
            automaton,
            amplitude,
            direction,
            function,
            start,
        } => load_parts(
            k,
            LoadKind::Velocity,
            at,
            face,
            automaton,
            amplitude.si,
            direction,
            function,
            start,
        ),
        LoadSpec::AngularVelocity {
            at,
            face,
            automaton,
            amplitude,
            direction,
            function,
            start,
        } => {
            if !mode.has_own_dof() {
                return Err(ScenarioError::at(
                    format!("load[{k}].type"),
                    format!(
                        "a prescribed angular velocity needs an own rotational degree of freedom (rotation.mode = \"independent\"), not \"{}\"",
                        mode.name()
                    ),
                ));
            }
            load_parts(
                k,
                LoadKind::AngularVelocity,
                at,
                face,
                automaton,
                amplitude.si,
                direction,
                function,
                start,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::error_with;
    use super::*;

    #[test]
    fn a_zero_direction_names_the_key() {
        let e = error_with("quick.toml", &["load[0].direction=[0, 0, 0]"]);
        assert_eq!(e.key.as_deref(), Some("load[0].direction"), "{e}");
    }

    #[test]
    fn a_pulse_shorter_than_the_step_is_refused() {
        let e = error_with("quick.toml", &["load[0].function.duration=\"1 ps\""]);
        assert_eq!(e.key.as_deref(), Some("load[0].function.duration"), "{e}");
        assert!(e.message.contains("shorter than the time step"), "{e}");
    }

    #[test]
    fn a_force_far_beyond_the_elastic_range_is_refused() {
        let e = error_with("quick.toml", &["load[0].amplitude=\"1e12 kN\""]);
        assert_eq!(e.key.as_deref(), Some("load[0].amplitude"), "{e}");
        assert!(e.message.contains("far beyond the elastic range"), "{e}");
    }

    #[test]
    fn a_huge_direction_is_normalised() {
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/quick.toml"))
                .unwrap();
        let set = ["load[0].direction=[1e200,1e200,0]".to_string()];
        let setup = crate::scenario::ScenarioText::new(text, &set)
            .unwrap()
            .setup()
            .unwrap();
        let u = setup.loads[0].direction;
        assert!(
            (u - DVec3::new(1.0, 1.0, 0.0) / 2f64.sqrt()).length() < 1e-15,
            "{u}"
        );
    }
}
