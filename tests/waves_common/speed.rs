//! The plane-wave simulations and the spectral theory of their centroid speed
//! (tests/waves_common/mod.rs).

use super::*;

// ---------------------------------------------------------------------------------------
// Spectral theory of the centroid speed.

/// Power spectrum |Σ f_n e^{−iω t_n}|² of a sampled signal (direct DTFT).
pub fn power(samples: &[f64], dt: f64, omega: f64) -> f64 {
    let mut acc = C::default();
    for (n, &f) in samples.iter().enumerate() {
        if f != 0.0 {
            acc = acc + C::cis(-omega * n as f64 * dt) * f;
        }
    }
    acc.re * acc.re + acc.im * acc.im
}

/// Centroid speed predictions for a branch ω_lat(k), k ∈ (0, π/h].
pub struct Prediction {
    /// 1/⟨1/v_g⟩ with the integrator's dispersion (the prediction that is tested).
    pub c_lat: f64,
    /// The same without the integrator correction (lattice only).
    pub c_lat_space: f64,
    /// 1/⟨1/v_g⟩ weighted with the spectrum recorded at the first receiver (diagnostic).
    pub c_lat_rx: f64,
    /// Fraction of the drive's spectral energy above the top of the branch (not carried).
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
    let k_max = PI / h;
    let n = 3000;
    let dk = k_max / n as f64;
    let num_of = |k: f64| (2.0 / dt) * (0.5 * dt * omega_lat(k)).asin();
    // Σ P(ω(k)) dk / Σ P(ω(k)) v_g(k) dk = ⟨1/v_g⟩ over the power spectrum (dω = v_g dk).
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
    // Spectral energy of the drive above the branch top, up to the Nyquist frequency.
    let top = num_of(k_max);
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
    pub wave: Wave,
    /// Continuum speed the test expects (m/s).
    pub c: f64,
    /// Pulse duration in units of (layer spacing)/c.
    pub pulse_layers: f64,
    /// Receiver layers and the number of layers.
    pub receivers: [usize; 2],
    pub nz: usize,
}

pub struct Outcome {
    pub c_meas: f64,
    /// The same from every second sample (sampling check).
    pub c_meas_half: f64,
    /// ∫v² dt at the second receiver over that at the first (1 if lossless, by Parseval).
    pub energy_ratio: f64,
    /// Bound on the relative centroid-speed error from the window (see `run`).
    pub truncation: f64,
    /// Energy fraction in the last tenth of each window.
    pub tails: [f64; 2],
    pub pred: Prediction,
    pub elapsed: f64,
    /// Per-run details, printed with the result.
    pub log: String,
}

pub fn rotation(packing: Packing, mode: RotationMode) -> Rotation {
    let g = steel().shear_modulus;
    Rotation {
        mode,
        c_t: g,
        c_b: g,
        inertia: Inertia::default_for(packing),
        // Cosserat: a couple modulus well away from both limits (0 and G).
        alpha_c: if mode == RotationMode::Cosserat {
            0.25 * g
        } else {
            g
        },
        conservative: true,
    }
}

/// Energy centroid Σ t v² / Σ v² (every `stride`-th sample).
pub fn centroid(samples: &[f64], dt: f64, stride: usize) -> f64 {
    let (mut a, mut b) = (0.0, 0.0);
    for (n, v) in samples.iter().enumerate().step_by(stride) {
        a += n as f64 * dt * v * v;
        b += v * v;
    }
    a / b
}

pub fn run(case: &Case) -> Outcome {
    let start = Instant::now();
    let steel = steel();
    let rot = rotation(case.packing, case.mode);
    let h = case.packing.layer_spacing(D);
    let spec = LatticeSpec {
        packing: case.packing,
        size: D,
        origin: DVec3::ZERO,
        layers: [4, 4, case.nz],
        faces: [
            [FaceTopology::Periodic; 2],
            [FaceTopology::Periodic; 2],
            [FaceTopology::Open; 2],
        ],
    };
    let lat = Lattice::build(&spec).expect("lattice");
    let sys = System::from_lattice(&lat, steel, rot);
    let dt = COURANT * D / steel.vp();
    let duration = case.pulse_layers * h / case.c;
    let pulse = TimeFunction::Bell { duration };
    let (pol, axis) = match case.wave {
        Wave::P => (DVec3::Z, 2),
        Wave::S => (DVec3::X, 0),
    };
    let constraints = Constraints {
        prescribed: vec![PrescribedMotion {
            automata: lat.face_layer(2, 0),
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
                .filter(|&i| lat.grid[i][2] as usize == l)
                .collect()
        })
        .collect();
    assert!(receivers.iter().all(|r| r.len() == 16 || r.len() == 8));
    // Window end: halfway between the end of the direct pulse and the start of the
    // reflection from the free end (at distance L from the source), the same for both
    // receivers: ((z_r/c + T) + (2L − z_r)/c)/2 = L/c + T/2.
    let length = (case.nz - 1) as f64 * h;
    let t_window = length / case.c + 0.5 * duration;
    let steps = (t_window / dt).ceil() as usize;
    let mut sim = Simulation::new(sys, constraints, vec![], dt);
    // Layer-averaged velocity at t_n = n Δt, n = 0..=steps (at rest at n = 0).
    let mut rec = vec![vec![0.0]; 2];
    for _ in 0..steps {
        sim.step().expect("stable run");
        for (r, list) in receivers.iter().enumerate() {
            let v = list.iter().map(|&i| sim.sys.vel.get(i)[axis]).sum::<f64>();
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

    // Window check: the last tenth of each window carries a negligible part of the energy
    // (the whole direct pulse is inside and the reflection outside). Energy fraction ε at
    // most t_window away from the centroid moves the centroid by at most ε·t_window.
    let mut log = String::new();
    let mut truncation = 0.0;
    let mut tails = [0.0; 2];
    for (r, s) in rec.iter().enumerate() {
        let total: f64 = s.iter().map(|v| v * v).sum();
        let tail: f64 = s[s.len() - s.len() / 10..].iter().map(|v| v * v).sum();
        let peak = s.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        tails[r] = tail / total;
        truncation += tails[r] * t_window / (t2 - t1);
        writeln!(
            log,
            "  receiver {r} (layer {}): peak v = {:.4e} m/s, energy in the last tenth of the window = {:.1e}",
            case.receivers[r], peak, tails[r]
        )
        .unwrap();
    }

    let model = BlochModel::new(case.packing, D, steel, rot);
    let omega_lat = |k: f64| model.omega2(k, axis).sqrt();
    let pred = predict(
        &omega_lat,
        h,
        dt,
        &drive,
        &rec[0],
        case.receivers[1] as f64 * h / t_window,
    );
    let elapsed = start.elapsed().as_secs_f64();
    writeln!(
        log,
        "  {} automata, {steps} steps, T = {:.3} µs, dt = {:.4} µs, Δz = {:.1} d, t_c = {:.4} / {:.4} µs",
        lat.n_real,
        duration * 1e6,
        dt * 1e6,
        dz / D,
        t1 * 1e6,
        t2 * 1e6
    )
    .unwrap();
    Outcome {
        c_meas,
        c_meas_half,
        energy_ratio: e2 / e1,
        truncation,
        tails,
        pred,
        elapsed,
        log,
    }
}

/// Lossless propagation: ∫v²dt is the same at both receivers (Parseval: |V(ω)| does not
/// change along the bar). Only the window can change the ratio: the energy outside it
/// (< 10⁻⁵ per receiver, asserted) and the components too slow to reach the second receiver
/// inside its window (< 2·10⁻⁵ of the drive spectrum, computed and asserted).
pub const ENERGY_TOL: f64 = 5e-5;

/// Check against the prediction weighted with the spectrum recorded at the first receiver,
/// which removes item (3) of the budget. What remains: (1), (2) ≤ 10⁻⁴, and the slow
/// components recorded at the first receiver but missing at the second: fraction
/// ≤ ENERGY_TOL, each with c/v_g − 1 ≤ t_window·c/z_1 − 1 ≈ 4.3, i.e. ≤ 2.2·10⁻⁴.
pub const RX_TOL: f64 = 4e-4;

/// The cases whose lattice correction at their pulse is below MEASUREMENT_TOL, so that (a)
/// cannot tell them from a dispersion-free result: the S waves of the averaged mode are
/// nearly dispersion-free (sc 0.22 %, FCC 0.065 % at their pulses; FCC reaches only 0.20 %
/// with a pulse of 8 layers, where its correction changes sign).
pub const WEAKLY_DISPERSIVE: [&str; 2] = ["S, sc, averaged", "S, fcc, averaged"];

/// Run a case, print the numbers and assert (a) agreement with the lattice prediction,
/// (b) that (a) can fail for a dispersion-free result, (c) agreement with the prediction
/// for the received spectrum and (d) lossless propagation.
pub fn check(case: &Case) -> Outcome {
    let o = run(case);
    let (c, c_lat, c_meas) = (case.c, o.pred.c_lat, o.c_meas);
    let err_lat = (c_meas - c_lat).abs() / c_lat;
    let err_cont = (c_meas - c).abs() / c;
    let disp = (c_lat - c).abs() / c;
    let err_rx = (c_meas - o.pred.c_lat_rx).abs() / o.pred.c_lat_rx;
    let mut log = format!("{}:\n{}", case.name, o.log);
    writeln!(
        log,
        "  c_lat(space only) = {:.3} m/s, c_lat(rx spectrum) = {:.3} m/s, drive energy above the band = {:.1e}, too slow for the window = {:.1e}",
        o.pred.c_lat_space, o.pred.c_lat_rx, o.pred.above_band, o.pred.slow
    )
    .unwrap();
    writeln!(
        log,
        "  sampling: every 2nd sample changes c_meas by {:.1e}; truncation bound {:.1e}; ∫v² rx2/rx1 − 1 = {:.1e}",
        o.c_meas_half / c_meas - 1.0,
        o.truncation,
        o.energy_ratio - 1.0
    )
    .unwrap();
    write!(
        log,
        "  c = {c:.3} m/s, c_lat = {c_lat:.3} m/s, c_meas = {c_meas:.3} m/s | \
         |c_meas−c_lat|/c_lat = {:.4} %, |c_meas−c|/c = {:.4} %, |c_lat−c|/c = {:.4} %, \
         |c_meas−c_lat(rx)|/c_lat(rx) = {:.1e} | {:.2} s",
        100.0 * err_lat,
        100.0 * err_cont,
        100.0 * disp,
        err_rx,
        o.elapsed
    )
    .unwrap();
    // One print per case, so that parallel tests do not interleave their lines.
    println!("{log}");
    for (r, &t) in o.tails.iter().enumerate() {
        assert!(
            t < 1e-5,
            "{}: the window is not quiet at its end at receiver {r} ({t:.2e})",
            case.name
        );
    }
    assert!(
        o.pred.above_band < 1e-4,
        "{}: the pulse is too short for the lattice",
        case.name
    );
    assert!(o.truncation < 1e-4, "{}: window truncation", case.name);
    assert!(
        o.pred.slow < 2e-5,
        "{}: too much of the pulse is slower than the window allows",
        case.name
    );
    assert!(
        err_lat < MEASUREMENT_TOL,
        "{}: c_meas = {c_meas} m/s vs lattice prediction {c_lat} m/s ({:.3} % > {:.1} %)",
        case.name,
        100.0 * err_lat,
        100.0 * MEASUREMENT_TOL
    );
    // (b) The test tells the lattice from the continuum: a dispersion-free result would fail
    // (a), because the lattice correction exceeds the tolerance, except for the cases listed
    // as weakly dispersive at their pulse (and those must stay below it, so the list is true).
    if WEAKLY_DISPERSIVE.contains(&case.name) {
        assert!(
            disp <= MEASUREMENT_TOL,
            "{}: the lattice correction {:.3} % now exceeds the tolerance: remove it from WEAKLY_DISPERSIVE",
            case.name,
            100.0 * disp
        );
    } else {
        assert!(
            disp > MEASUREMENT_TOL,
            "{}: the lattice correction {:.3} % does not exceed the tolerance, so a dispersion-free result would pass: shorten the pulse",
            case.name,
            100.0 * disp
        );
    }
    assert!(
        err_rx < RX_TOL,
        "{}: c_meas = {c_meas} m/s vs {} m/s predicted for the received spectrum",
        case.name,
        o.pred.c_lat_rx
    );
    assert!(
        (o.energy_ratio - 1.0).abs() < ENERGY_TOL,
        "{}: ∫v²dt changes by {:.2e} between the receivers (lossless: 0)",
        case.name,
        o.energy_ratio - 1.0
    );
    let note = format!(
        "continuum {c:.2} m/s ({:+.2} %); lattice correction at the pulse {:.2} %{}",
        100.0 * (c_meas - c) / c,
        100.0 * disp,
        if WEAKLY_DISPERSIVE.contains(&case.name) {
            ", below the tolerance (weakly dispersive)"
        } else {
            ""
        }
    );
    record(&Claim {
        key: &format!("waves.{}", slug(case.name)),
        claim: &format!("plane wave {}: centroid speed", case.name),
        measured: c_meas,
        reference: c_lat,
        reference_from: "Bloch model of the lattice, spectrum-weighted group velocity",
        unit: "m/s",
        tolerance: MEASUREMENT_TOL,
        note: &note,
        test: "tests/waves_common/speed.rs::check",
    });
    o
}

pub fn sc(name: &'static str, mode: RotationMode, wave: Wave, c: f64, pulse_layers: f64) -> Case {
    Case {
        name,
        packing: Packing::Cubic,
        mode,
        wave,
        c,
        pulse_layers,
        receivers: [40, 100],
        nz: 200,
    }
}

pub fn fcc(name: &'static str, mode: RotationMode, wave: Wave, c: f64, pulse_layers: f64) -> Case {
    Case {
        name,
        packing: Packing::Fcc,
        mode,
        wave,
        c,
        pulse_layers,
        // 60 layers of d/√2 = 42.4 d.
        receivers: [40, 100],
        nz: 200,
    }
}
