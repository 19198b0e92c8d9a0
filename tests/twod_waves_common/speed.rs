//! The 2D plane-wave simulations and the spectral theory of their centroid speed
//! (as tests/waves_common/speed.rs).

use super::*;

// ---------------------------------------------------------------------------------------
// Spectral theory of the centroid speed (tests/waves_common/speed.rs).

/// Power spectrum |Σ f_n e^{−iω t_n}|² of a sampled signal (direct DTFT).
pub fn power(samples: &[f64], dt: f64, omega: f64) -> f64 {
    let mut acc = C::default();
    for (n, &f) in samples.iter().enumerate() {
        if f != 0.0 {
            acc = acc + C::cis(-omega * n as f64 * dt) * f;
        }
    }
    acc.norm2()
}

pub struct Prediction {
    /// 1/⟨1/v_g⟩ with the integrator's dispersion (the prediction that is tested).
    pub c_lat: f64,
    /// The same without the integrator correction (lattice only).
    pub c_lat_space: f64,
    /// Weighted with the spectrum recorded at the first receiver (diagnostic).
    pub c_lat_rx: f64,
    /// Fraction of the drive's spectral energy above the top of the branch.
    pub above_band: f64,
    /// Fraction of the in-band drive energy with v_g < v_slow (too slow for the window).
    pub slow: f64,
}

pub fn predict(
    omega_lat: &dyn Fn(f64) -> f64,
    h: f64,
    dt: f64,
    drive: &[f64],
    received: &[f64],
    v_slow: f64,
) -> Prediction {
    let num_of = |k: f64| (2.0 / dt) * (0.5 * dt * omega_lat(k)).asin();
    // The branch is used up to its first maximum k_top (π/h for a monotonic branch; along
    // the hexagonal rows it folds back beyond the zone corner K, k h = 2π/3). Above
    // ω_fold = min ω(k ≥ k_top) a frequency has several (or no) wave numbers: the drive
    // energy there is counted as `above_band` and must be negligible.
    let zone = PI / h;
    let scan = 6000;
    let mut k_top = zone;
    for i in 1..=scan {
        let k = zone * i as f64 / scan as f64;
        if num_of(k) <= num_of(zone * (i - 1) as f64 / scan as f64) {
            k_top = zone * (i - 1) as f64 / scan as f64;
            break;
        }
    }
    let fold = (0..=scan)
        .map(|i| k_top + (zone - k_top) * i as f64 / scan as f64)
        .map(num_of)
        .fold(f64::INFINITY, f64::min);
    let k_max = k_top;
    let n = 3000;
    let dk = k_max / n as f64;
    let centroid_speed = |w: &dyn Fn(f64) -> f64, samples: &[f64]| {
        let (mut a, mut b) = (0.0, 0.0);
        for i in 0..n {
            let k = (i as f64 + 0.5) * dk;
            let e = 1e-4 * dk;
            let vg = (w(k + e) - w(k - e)) / (2.0 * e);
            assert!(vg > 0.0, "branch not monotonic at k h = {}", k * h);
            let p = power(samples, dt, w(k));
            a += p;
            b += p * vg;
        }
        b / a
    };
    let c_lat = centroid_speed(&num_of, drive);
    let (mut all, mut slow) = (0.0, 0.0);
    for i in 0..n {
        let k = (i as f64 + 0.5) * dk;
        let e = 1e-4 * dk;
        let vg = (num_of(k + e) - num_of(k - e)) / (2.0 * e);
        let p = power(drive, dt, num_of(k)) * vg;
        all += p;
        if vg < v_slow {
            slow += p;
        }
    }
    let c_lat_space = centroid_speed(omega_lat, drive);
    let c_lat_rx = centroid_speed(&num_of, received);
    let top = fold;
    let nyq = PI / dt;
    let m = 20000;
    let (mut inside, mut outside) = (0.0, 0.0);
    for i in 0..m {
        let w = (i as f64 + 0.5) * nyq / m as f64;
        let p = power(drive, dt, w);
        if w < top {
            inside += p;
        } else {
            outside += p;
        }
    }
    Prediction {
        c_lat,
        c_lat_space,
        c_lat_rx,
        above_band: outside / (inside + outside),
        slow: slow / all,
    }
}

pub fn centroid(samples: &[f64], dt: f64, stride: usize) -> f64 {
    let (mut a, mut b) = (0.0, 0.0);
    for (n, v) in samples.iter().enumerate().step_by(stride) {
        a += n as f64 * dt * v * v;
        b += v * v;
    }
    a / b
}

// ---------------------------------------------------------------------------------------
// Simulation.

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wave {
    P,
    S,
}

pub struct Case {
    pub name: &'static str,
    pub packing: Packing,
    pub mode: RotationMode,
    /// The paper's force law of the averaged mode instead of the conservative one.
    pub papers_law: bool,
    pub plane: Plane,
    pub wave: Wave,
    /// Propagation axis: 0 = x (along the rows), 1 = y (normal to the rows).
    pub axis: usize,
    /// Continuum speed the test expects (m/s).
    pub c: f64,
    /// Pulse duration in units of (layer spacing)/c.
    pub pulse_layers: f64,
    pub receivers: [usize; 2],
    pub n_layers: usize,
}

pub const ENERGY_TOL: f64 = 5e-5;

pub const RX_TOL: f64 = 4e-4;

pub struct Outcome {
    pub c_meas: f64,
}

pub fn check(case: &Case) -> Outcome {
    let start = Instant::now();
    let m = steel();
    let mut rot = rotation(case.mode);
    rot.conservative = !case.papers_law;
    let axis = case.axis;
    let across = 1 - axis;
    let h = case.packing.layer_spacing_along(axis, D);
    // Periodic across the strip: 4 grid layers (hexagonal along y: 2 automata per row;
    // along x: 4 rows).
    let mut layers = [0, 0, 1];
    layers[axis] = case.n_layers;
    layers[across] = 4;
    let mut faces = [[FaceTopology::Open; 2]; 3];
    faces[across] = [FaceTopology::Periodic; 2];
    let lat = Lattice::build(&LatticeSpec {
        packing: case.packing,
        size: D,
        origin: DVec3::ZERO,
        layers,
        faces,
    })
    .expect("lattice");
    let mut sys = System::from_lattice(&lat, m, rot);
    sys.plane = Some(case.plane);
    let dt = COURANT * D / m.vp();
    let duration = case.pulse_layers * h / case.c;
    let pulse = TimeFunction::Bell { duration };
    let mut pol = DVec3::ZERO;
    let pol_axis = if case.wave == Wave::P { axis } else { across };
    pol[pol_axis] = 1.0;
    let constraints = Constraints {
        prescribed: vec![PrescribedMotion {
            automata: lat.face_layer(axis, 0),
            value: pol * V0,
            function: pulse,
            start: 0.0,
            angular: false,
            components: [true; 3],
        }],
        ..Constraints::default()
    };
    let receivers: Vec<Vec<usize>> = case
        .receivers
        .iter()
        .map(|&l| {
            (0..lat.n_real)
                .filter(|&i| lat.grid[i][axis] as usize == l)
                .collect()
        })
        .collect();
    assert!(receivers.iter().all(|r| r.len() >= 2));
    let length = (case.n_layers - 1) as f64 * h;
    let t_window = length / case.c + 0.5 * duration;
    let steps = (t_window / dt).ceil() as usize;
    let mut sim = Simulation::new(sys, constraints, vec![], dt);
    let mut rec = vec![vec![0.0]; 2];
    for _ in 0..steps {
        sim.step().expect("stable run");
        for (r, list) in receivers.iter().enumerate() {
            let v = list
                .iter()
                .map(|&i| sim.sys.vel.get(i)[pol_axis])
                .sum::<f64>();
            rec[r].push(v / list.len() as f64);
        }
    }
    let drive: Vec<f64> = (0..=(duration / dt).ceil() as usize)
        .map(|n| pulse.value(n as f64 * dt))
        .collect();
    let dz = (case.receivers[1] - case.receivers[0]) as f64 * h;
    assert!(dz >= 40.0 * D - 1e-12, "path shorter than 40 d");
    let t1 = centroid(&rec[0], dt, 1);
    let t2 = centroid(&rec[1], dt, 1);
    let c_meas = dz / (t2 - t1);
    let c_meas_half = dz / (centroid(&rec[1], dt, 2) - centroid(&rec[0], dt, 2));
    let e1: f64 = rec[0].iter().map(|v| v * v).sum();
    let e2: f64 = rec[1].iter().map(|v| v * v).sum();
    let mut truncation = 0.0;
    let mut tails = [0.0; 2];
    for (r, s) in rec.iter().enumerate() {
        let total: f64 = s.iter().map(|v| v * v).sum();
        let tail: f64 = s[s.len() - s.len() / 10..].iter().map(|v| v * v).sum();
        tails[r] = tail / total;
        truncation += tails[r] * t_window / (t2 - t1);
    }
    let model = Bloch2::new(case.packing, m, case.plane, rot);
    let omega_lat = |k: f64| model.omega2(k, axis, pol_axis).sqrt();
    let pred = predict(
        &omega_lat,
        h,
        dt,
        &drive,
        &rec[0],
        case.receivers[1] as f64 * h / t_window,
    );
    let (c, c_lat) = (case.c, pred.c_lat);
    let err_lat = (c_meas - c_lat).abs() / c_lat;
    let err_cont = (c_meas - c).abs() / c;
    let disp = (c_lat - c).abs() / c;
    let err_rx = (c_meas - pred.c_lat_rx).abs() / pred.c_lat_rx;
    let mut log = String::new();
    writeln!(
        log,
        "{}: {} automata, {steps} steps, T = {:.3} µs, Δ = {:.1} d, tails {:.1e}/{:.1e}, above band {:.1e}, slow {:.1e}, every-2nd-sample change {:.1e}, ∫v² rx2/rx1 − 1 = {:.1e}",
        case.name,
        lat.n_real,
        duration * 1e6,
        dz / D,
        tails[0],
        tails[1],
        pred.above_band,
        pred.slow,
        c_meas_half / c_meas - 1.0,
        e2 / e1 - 1.0
    )
    .unwrap();
    write!(
        log,
        "  c = {c:.3} m/s, c_lat = {c_lat:.3} m/s (space only {:.3}, rx spectrum {:.3}), c_meas = {c_meas:.3} m/s | \
         |c_meas−c_lat|/c_lat = {:.4} %, |c_meas−c|/c = {:.4} %, |c_lat−c|/c = {:.4} %, rx {:.1e} | {:.2} s",
        pred.c_lat_space,
        pred.c_lat_rx,
        100.0 * err_lat,
        100.0 * err_cont,
        100.0 * disp,
        err_rx,
        start.elapsed().as_secs_f64()
    )
    .unwrap();
    println!("{log}");
    for (r, &t) in tails.iter().enumerate() {
        assert!(
            t < 1e-5,
            "{}: window not quiet at receiver {r} ({t:.2e})",
            case.name
        );
    }
    assert!(pred.above_band < 1e-4, "{}: pulse too short", case.name);
    assert!(truncation < 1e-4, "{}: window truncation", case.name);
    assert!(pred.slow < 2e-5, "{}: too slow for the window", case.name);
    assert!(
        disp > MEASUREMENT_TOL,
        "{}: the lattice correction {:.3} % does not exceed the tolerance: shorten the pulse",
        case.name,
        100.0 * disp
    );
    assert!(
        err_lat < MEASUREMENT_TOL,
        "{}: c_meas = {c_meas} vs lattice prediction {c_lat} ({:.3} %)",
        case.name,
        100.0 * err_lat
    );
    // (|c_meas − c| ≤ |c_meas − c_lat| + |c_lat − c| follows from the two checks above, so it
    // is not asserted; the check on `disp` is what makes the lattice check able to fail.)
    assert!(
        err_rx < RX_TOL,
        "{}: vs received spectrum {err_rx:e}",
        case.name
    );
    assert!(
        (e2 / e1 - 1.0).abs() < ENERGY_TOL,
        "{}: ∫v²dt changes by {:.2e}",
        case.name,
        e2 / e1 - 1.0
    );
    record(&Claim {
        key: &format!("twod-waves.{}", slug(case.name)),
        claim: &format!("2D plane wave {}: centroid speed", case.name),
        measured: c_meas,
        reference: c_lat,
        reference_from: "Bloch model of the 2D lattice, spectrum-weighted group velocity",
        unit: "m/s",
        tolerance: MEASUREMENT_TOL,
        note: &format!(
            "continuum {c:.2} m/s ({:+.2} %); lattice correction at the pulse {:.2} %",
            100.0 * (c_meas - c) / c,
            100.0 * disp
        ),
        test: "tests/twod_waves_common/speed.rs::check",
    });
    Outcome { c_meas }
}

pub fn along_y(
    name: &'static str,
    packing: Packing,
    mode: RotationMode,
    wave: Wave,
    c: f64,
    pulse_layers: f64,
) -> Case {
    // Hexagonal rows are (√3/2)d apart: 60 rows = 52 d, 200 rows = 173 d.
    Case {
        name,
        packing,
        mode,
        papers_law: false,
        plane: Plane::Strain,
        wave,
        axis: 1,
        c,
        pulse_layers,
        receivers: [40, 100],
        n_layers: 200,
    }
}

pub fn hex_along_x(name: &'static str, mode: RotationMode, wave: Wave, c: f64, pulse: f64) -> Case {
    // Along the rows the layers are the grid columns, d/2 apart (each holds alternate rows;
    // the driven face takes the outermost automaton of every row, columns 0 and 1): 100
    // columns = 50 d between the receivers.
    Case {
        name,
        packing: Packing::Hexagonal,
        mode,
        papers_law: false,
        plane: Plane::Strain,
        wave,
        axis: 0,
        c,
        pulse_layers: pulse,
        receivers: [60, 160],
        n_layers: 360,
    }
}
