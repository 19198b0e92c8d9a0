//! Human-readable summaries of a setup (`mdca check`) and the metadata stored with a run.

use crate::material::Plane;
use crate::output::h5md::RunMetadata;
use crate::scenario::build::FACE_KEYS;
use crate::scenario::{Built, ScenarioText, Setup};
use std::fmt::Write;

fn si(v: f64, unit: &str) -> String {
    let prefixes = [
        (1e9, "G"),
        (1e6, "M"),
        (1e3, "k"),
        (1.0, ""),
        (1e-3, "m"),
        (1e-6, "u"),
        (1e-9, "n"),
    ];
    let a = v.abs();
    for (scale, p) in prefixes {
        if a >= scale * 0.9999 {
            return format!("{:.4} {p}{unit}", v / scale);
        }
    }
    format!("{v:.4e} {unit}")
}

/// Derived constants: (name, value, unit), for the report and for /parameters/derived.
pub fn derived_constants(setup: &Setup, built: &Built) -> Vec<(String, f64, String)> {
    let m = &setup.material;
    let sys = &built.sim.sys;
    let d = setup.lattice.size;
    // 2D values are per unit thickness.
    let two_d = setup.plane.is_some();
    let unit = |u3: &'static str, u2: &'static str| if two_d { u2 } else { u3 };
    let mut v = vec![
        ("density", m.density, "kg m-3"),
        ("young_modulus", m.young_modulus(), "Pa"),
        ("poisson_ratio", m.poisson_ratio(), ""),
        ("shear_modulus", m.shear_modulus, "Pa"),
        ("bulk_modulus", m.bulk_modulus, "Pa"),
        ("lambda", m.lambda(), "Pa"),
        ("many_body_d", m.many_body_d(), ""),
        ("vp", m.vp(), "m s-1"),
        ("vs", m.vs(), "m s-1"),
        ("rayleigh_speed", m.rayleigh_speed(), "m s-1"),
        ("automaton_size", d, "m"),
        ("cell_volume", 1.0 / sys.inv_volume[0], unit("m+3", "m+2")),
        (
            "contact_area",
            setup.lattice.packing.contact_area(d),
            unit("m+2", "m"),
        ),
        (
            "automaton_mass",
            1.0 / sys.inv_mass[0],
            unit("kg", "kg m-1"),
        ),
        (
            "moment_of_inertia",
            1.0 / sys.inv_inertia[0],
            unit("kg m+2", "kg m"),
        ),
        ("c_t", setup.rotation.c_t, "Pa"),
        ("c_b", setup.rotation.c_b, "Pa"),
        ("dt", setup.dt, "s"),
        ("dt_stability_limit", built.stability.dt_limit(), "s"),
        ("dt_stability_limit_damped", built.dt_limit_damped, "s"),
        ("end_time", setup.end_time(), "s"),
    ];
    if let Some(plane) = setup.plane {
        let lam = m.normal_law_lambda(Some(plane));
        v.push(("normal_law_lambda", lam, "Pa"));
        v.push(("in_plane_p_wave_modulus", lam + 2.0 * m.shear_modulus, "Pa"));
        v.push((
            "in_plane_vp",
            ((lam + 2.0 * m.shear_modulus) / m.density).sqrt(),
            "m s-1",
        ));
    }
    if setup.rotation.mode == crate::rotation::RotationMode::Cosserat {
        let (alpha, v_cell, j) = (
            setup.rotation.alpha_c,
            1.0 / sys.inv_volume[0],
            1.0 / sys.inv_inertia[0],
        );
        // docs/theory.md §4.3–4.4: ω0² = 4α/J with J = J_i/V_i (any isotropic second-order fabric).
        v.push(("alpha_c", alpha, "Pa"));
        v.push((
            "cosserat_cutoff_omega0",
            (4.0 * alpha * v_cell / j).sqrt(),
            "s-1",
        ));
        if setup.lattice.packing == crate::lattice::Packing::Cubic {
            // Simple cubic along an axis: β + 2γ = c_t d² exactly.
            v.push((
                "cosserat_c4_axis",
                (setup.rotation.c_t * d * d * v_cell / j).sqrt(),
                "m s-1",
            ));
        }
    }
    if !setup.rotation.mode.has_relative_rotation_moment() {
        v.retain(|c| c.0 != "c_t" && c.0 != "c_b");
    } else if two_d {
        // Rotations are about z, ⊥ every pair axis: the torsion modulus does not act.
        v.retain(|c| c.0 != "c_t");
    }
    v.into_iter()
        .map(|(a, b, c)| (a.to_string(), b, c.to_string()))
        .collect()
}

pub fn settings(setup: &Setup, built: &Built) -> Vec<(String, String)> {
    let mut s = vec![
        (
            "packing".to_string(),
            setup.lattice.packing.name().to_string(),
        ),
        (
            "rotation_mode".to_string(),
            setup.rotation.mode.name().to_string(),
        ),
        ("inertia".to_string(), setup.rotation.inertia.describe()),
        ("damping".to_string(), built.sim.sys.damping.describe()),
        (
            "layers".to_string(),
            format!(
                "{} {} {}",
                setup.lattice.layers[0], setup.lattice.layers[1], setup.lattice.layers[2]
            ),
        ),
        (
            "dimension_of_model".to_string(),
            setup.lattice.packing.dimension().to_string(),
        ),
    ];
    if let Some(plane) = setup.plane {
        s.push(("plane".to_string(), plane.name().to_string()));
    }
    s.push((
        "boundary_surface".to_string(),
        setup.surface.name().to_string(),
    ));
    for a in 0..3 {
        for side in 0..2 {
            s.push((
                format!("boundary_{}", FACE_KEYS[a][side]),
                setup.faces[a][side].name().to_string(),
            ));
        }
    }
    s
}

/// The `mdca check` report.
pub fn check_report(text: &ScenarioText, setup: &Setup, built: &Built) -> String {
    let mut r = String::new();
    let sys = &built.sim.sys;
    let m = &setup.material;
    let d = setup.lattice.size;
    let _ = writeln!(
        r,
        "scenario: {}",
        if setup.title.is_empty() {
            "(untitled)"
        } else {
            &setup.title
        }
    );
    if !text.overrides.is_empty() {
        let _ = writeln!(r, "overrides: {}", text.overrides.join(", "));
    }
    let l = &setup.lattice;
    if setup.plane.is_some() {
        let _ = writeln!(
            r,
            "specimen: {} packing (2D, plane z = 0), d = {}, {} x {} layers, box {:.6} x {:.6} m from ({:.6}, {:.6})",
            l.packing.name(),
            si(d, "m"),
            l.layers[0],
            l.layers[1],
            built.box_hi.x - built.box_lo.x,
            built.box_hi.y - built.box_lo.y,
            built.box_lo.x,
            built.box_lo.y
        );
    } else {
        let _ = writeln!(
            r,
            "specimen: {} packing, d = {}, {} x {} x {} layers, box {:.6} x {:.6} x {:.6} m from ({:.6}, {:.6}, {:.6})",
            l.packing.name(),
            si(d, "m"),
            l.layers[0],
            l.layers[1],
            l.layers[2],
            built.box_hi.x - built.box_lo.x,
            built.box_hi.y - built.box_lo.y,
            built.box_hi.z - built.box_lo.z,
            built.box_lo.x,
            built.box_lo.y,
            built.box_lo.z
        );
    }
    let _ = writeln!(
        r,
        "automata: {} (+{} mirror ghosts), bonds: {} ({:.2} per automaton)",
        sys.n_real,
        sys.ghosts.len(),
        sys.n_bonds(),
        sys.n_bonds() as f64 / sys.n_real as f64
    );
    let mut faces = String::new();
    // 2D packings have no z faces.
    for a in 0..setup.lattice.packing.dimension() {
        for s in 0..2 {
            let _ = write!(faces, "{}={} ", FACE_KEYS[a][s], setup.faces[a][s].name());
        }
    }
    let _ = writeln!(r, "boundaries: {}", faces.trim_end());
    let _ = writeln!(
        r,
        "material: rho = {:.1} kg/m^3, E = {}, nu = {:.5}, G = {}, K = {}, lambda = {}, D = lambda/K = {:.5}",
        m.density,
        si(m.young_modulus(), "Pa"),
        m.poisson_ratio(),
        si(m.shear_modulus, "Pa"),
        si(m.bulk_modulus, "Pa"),
        si(m.lambda(), "Pa"),
        m.many_body_d()
    );
    let _ = writeln!(
        r,
        "speeds: vp = {:.2} m/s, vs = {:.2} m/s, Rayleigh = {:.2} m/s (c_R/vs = {:.5}), vp/vs = {:.5}",
        m.vp(),
        m.vs(),
        m.rayleigh_speed(),
        m.rayleigh_speed() / m.vs(),
        m.vp() / m.vs()
    );
    match setup.plane {
        Some(Plane::Strain) => {
            let _ = writeln!(
                r,
                "model: 2D plane strain (eps_zz = 0): normal law 2G eps + lambda eps_s with the areal strain eps_s and lambda = {} (exact), sigma_zz = nu (sigma_xx + sigma_yy); in-plane P speed = vp",
                si(m.lambda(), "Pa")
            );
        }
        Some(Plane::Stress) => {
            let ls = m.plane_stress_lambda();
            let _ = writeln!(
                r,
                "model: 2D plane stress (sigma_zz = 0): normal law 2G eps + lambda* eps_s with lambda* = 2G lambda/(lambda + 2G) = {}, E/(1 - nu^2) = {}; in-plane P speed = {:.2} m/s",
                si(ls, "Pa"),
                si(ls + 2.0 * m.shear_modulus, "Pa"),
                ((ls + 2.0 * m.shear_modulus) / m.density).sqrt()
            );
        }
        None => {}
    }
    if setup.plane.is_some() {
        let _ = writeln!(
            r,
            "note: 2D model per unit thickness (1 m): forces per unit thickness (N/m), cell areas m^2, contact lengths m, masses kg/m, moments of inertia kg m, energies J/m"
        );
    }
    if setup.surface != crate::surface::SurfaceTreatment::Paper {
        let _ = writeln!(
            r,
            "surface: {} ({} bonds weighed unequally by their ends; {} automata lack a bond direction on both sides and keep the paper's law there)",
            setup.surface.name(),
            sys.completion.len(),
            built.surface_incomplete
        );
    }
    let rot = &setup.rotation;
    let _ = write!(r, "rotation: mode {}", rot.mode.name());
    if rot.mode.has_own_dof() {
        if setup.plane.is_some() {
            let _ = write!(
                r,
                ", c_b = {} (rotations about z: no torsion), inertia {}",
                si(rot.c_b, "Pa"),
                rot.inertia.describe()
            );
        } else {
            let _ = write!(
                r,
                ", c_t = {}, c_b = {}, inertia {}",
                si(rot.c_t, "Pa"),
                si(rot.c_b, "Pa"),
                rot.inertia.describe()
            );
        }
        if rot.mode == crate::rotation::RotationMode::Cosserat {
            let w0 = (4.0 * rot.alpha_c / (sys.inv_volume[0] / sys.inv_inertia[0])).sqrt();
            let _ = write!(
                r,
                ", alpha_c = {} (cutoff of the micro-rotation waves omega0 = {} rad/s, f0 = {})",
                si(rot.alpha_c, "Pa"),
                si(w0, ""),
                si(w0 / std::f64::consts::TAU, "Hz")
            );
        }
    }
    let _ = writeln!(r);
    let limit = built.stability.dt_limit();
    let _ = writeln!(
        r,
        "time step: {} = {:.4} d/vp (from {}), stability limit estimate {} = {:.4} d/vp, margin {:.2}x",
        si(setup.dt, "s"),
        setup.dt * m.vp() / d,
        setup.dt_key,
        si(limit, "s"),
        limit * m.vp() / d,
        limit / setup.dt
    );
    if !matches!(sys.damping, crate::damping::Damping::None) {
        let _ = writeln!(
            r,
            "damping: {}; damped stability limit {} = {:.4} d/vp, margin {:.2}x",
            sys.damping.describe(),
            si(built.dt_limit_damped, "s"),
            built.dt_limit_damped * m.vp() / d,
            built.dt_limit_damped / setup.dt
        );
    }
    let _ = writeln!(
        r,
        "run: {} steps to {}, output every {} steps ({} frames incl. t = 0)",
        setup.steps,
        si(setup.end_time(), "s"),
        setup.output.every,
        frame_count(setup)
    );
    if let Some(c) = &setup.checkpoint {
        let mut when = Vec::new();
        if let Some(k) = c.every {
            when.push(format!(
                "every {k} steps ({})",
                si(k as f64 * setup.dt, "s")
            ));
        }
        if let Some(w) = c.wall {
            when.push(format!("every {:.0} s of wall time", w.as_secs_f64()));
        }
        when.push("at the end".into());
        let file = c
            .file
            .clone()
            .unwrap_or_else(|| crate::checkpoint::Plan::default_file(&setup.output.file));
        let _ = writeln!(r, "checkpoint: {} to {}", when.join(", "), file.display());
    }
    for note in &built.load_notes {
        let _ = writeln!(r, "load: {note}");
    }
    let mut series_bytes = 0.0;
    for s in &built.samplers {
        let samples = crate::probes::sample_count(setup.steps, s.every);
        let bytes = s.layout.file_bytes(samples) as f64;
        series_bytes += bytes;
        let kind = match &s.what {
            crate::probes::What::Probe(_) => "probe",
            crate::probes::What::Layer(_) => "diagram",
        };
        let what: Vec<&str> = s.layout.elements.iter().map(|e| e.name).collect();
        let _ = writeln!(
            r,
            "{kind} {}: {}; {} every {} steps ({}), {} samples, {}",
            s.name,
            s.description,
            what.join(", "),
            s.every,
            si(s.every as f64 * setup.dt, "s"),
            samples,
            human_bytes(bytes)
        );
    }
    if setup.output.mdanalysis_compat {
        let _ = writeln!(
            r,
            "diagrams: none (mdanalysis_compat: MDAnalysis cannot read grouped /observables)"
        );
    }
    let bpa = sys.bytes_per_automaton();
    let est = setup.memory_estimate();
    let _ = writeln!(
        r,
        "memory: {:.0} bytes per automaton, {:.1} MB for the state; about {} at the peak of the run{}",
        bpa,
        bpa * sys.n_real as f64 / 1e6,
        crate::scenario::build::gigabytes(est.peak),
        match setup.memory_limit.resolve() {
            Some((limit, what)) => format!(
                " ({} available, {what})",
                crate::scenario::build::gigabytes(limit)
            ),
            None => String::new(),
        }
    );
    let frame = setup.output.frame_bytes(sys.n_real);
    // Written once: initial positions, masses, moments of inertia and ids (48 bytes per
    // automaton), the bond lists (8 bytes per bond) and the parameters.
    let metadata = 48.0 * sys.n_real as f64 + 8.0 * sys.n_bonds() as f64 + 65536.0;
    let _ = writeln!(
        r,
        "output: {} ({} MB per frame, about {:.1} MB in total{})",
        if setup.output.file.as_os_str().is_empty() {
            "(the file of -o)".to_string()
        } else {
            setup.output.file.display().to_string()
        },
        frame as f64 / 1e6,
        (frame as f64 * frame_count(setup) as f64 + series_bytes + metadata) / 1e6,
        if setup.output.compression {
            " before compression"
        } else {
            ""
        }
    );
    r
}

fn human_bytes(b: f64) -> String {
    if b >= 1e9 {
        format!("{:.2} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.2} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.1} kB", b / 1e3)
    } else {
        format!("{b:.0} B")
    }
}

pub fn frame_count(setup: &Setup) -> u64 {
    let every = setup.output.every;
    setup.steps / every + 1 + u64::from(!setup.steps.is_multiple_of(every))
}

/// The counts of /parameters/derived, stored as integers.
pub fn derived_counts(setup: &Setup, built: &Built) -> Vec<(String, i64)> {
    let sys = &built.sim.sys;
    let mut v = vec![
        ("observables_every", setup.observables_every as i64),
        ("steps", setup.steps as i64),
        ("output_every", setup.output.every as i64),
        ("automata", sys.n_real as i64),
        ("bonds", sys.n_bonds() as i64),
        ("ghosts", sys.ghosts.len() as i64),
    ];
    if setup.plane.is_some() {
        v.push(("dimension_of_model", 2));
    }
    v.into_iter().map(|(k, n)| (k.to_string(), n)).collect()
}

/// The metadata written once into the output file.
pub fn run_metadata(text: &ScenarioText, setup: &Setup, built: &Built) -> RunMetadata {
    let sys = &built.sim.sys;
    let n = sys.n_real as u32;
    let (bonds, mirror_bonds): (Vec<[u32; 2]>, Vec<[u32; 2]>) =
        sys.ends().iter().partition(|e| e[1] < n);
    let mirror_bonds = mirror_bonds
        .into_iter()
        .map(|e| [e[0], sys.ghosts[(e[1] - n) as usize].source])
        .collect();
    RunMetadata {
        title: setup.title.clone(),
        packing: setup.lattice.packing.name().to_string(),
        dimension: setup.lattice.packing.dimension() as u8,
        size: setup.lattice.size,
        initial_position: sys.pos0.to_vecs(),
        mass: sys.inv_mass.iter().map(|x| 1.0 / x).collect(),
        inertia: sys.inv_inertia.iter().map(|x| 1.0 / x).collect(),
        bonds,
        mirror_bonds,
        box_lo: built.box_lo,
        box_hi: built.box_hi,
        periodic: [0, 1, 2].map(|a| setup.faces[a][0] == crate::scenario::FaceCondition::Periodic),
        scenario: text.original.clone(),
        scenario_effective: text.effective.clone(),
        overrides: text.overrides.clone(),
        constants: derived_constants(setup, built),
        counts: derived_counts(setup, built),
        provenance: crate::provenance::Provenance::now(rayon::current_num_threads()),
        settings: settings(setup, built),
        series: built.samplers.iter().map(|s| s.layout.clone()).collect(),
    }
}
