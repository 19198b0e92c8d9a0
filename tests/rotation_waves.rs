//! The paper's rotation waves (Fig. 2; docs/theory.md §3d, §4.3) through the `mdca` binary:
//! scenarios/rotation_wave_plane.toml against the exact lattice chain and the micropolar
//! speed c4, and the sign behaviour of the plane and the spherical (point-source) waves.
//! Needs python3 with h5py and numpy, like tests/cli.rs.

mod cli_common;
#[path = "common/record.rs"]
mod record;

use cli_common::*;
use record::{Claim, record};

/// The plane wave against the exact semi-discrete chain of the sc lattice along [100]
/// (every layer rotates as one, and the longitudinal micro-rotation does not couple to the
/// displacement): J φ̈_n = −4 α_c d³ φ_n + c_t d³ (φ_{n+1} − 2φ_n + φ_{n−1}), the face
/// layer n = 0 driven, the last layer free. Integrated here with RK4 at Δt/8, independently
/// of mdca's kernels. The constants come from the theory, not from what mdca writes: the
/// paper's steel (ρ = 7800 kg/m³, vs = 3.19 km/s, vp = 5.95 km/s), the scenario's d and α_c
/// (read from the scenario text stored in the file), c_t = G (the default), the cube's
/// J = ρ d⁵/6, Δt = 0.2 d/vp and the micropolar c4 = √(c_t d² d³/J) = √6·vs. argv = file.
const PLANE: &str = r#"
import sys, re, tomllib, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
o = f["observables/axis"]
w = o["angular_velocity/value"][:, :, 0]
t = o["angular_velocity/time"][:]
x = o["initial_position"][:, 0]
text = f["parameters/scenario_effective"][()]
scen = tomllib.loads(text.decode() if isinstance(text, bytes) else str(text))
UNITS = {"mm": 1e-3, "m": 1.0, "MPa": 1e6, "GPa": 1e9, "Pa": 1.0}
def si(v):
    if isinstance(v, (int, float)):
        return float(v)
    m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*(\S+)\s*", v)
    return float(m.group(1)) * UNITS[m.group(2)]
assert scen["material"] == {"preset": "steel"} and scen["specimen"]["packing"] == "cubic"
rho, vs, vp = 7800.0, 3190.0, 5950.0
G = rho * vs**2
d = si(scen["specimen"]["size"]); alpha = si(scen["rotation"]["alpha_c"]); ct = G
J = rho * d**5 / 6.0
dt = scen["time"].get("courant", 0.2) * d / vp
c4 = np.sqrt(6.0) * vs
n = len(x); amp = 100.0; T = 4e-6
def drive(s):   # prescribed ω on the face and its angle
    s = np.clip(s, 0.0, T)
    return amp * np.sin(np.pi * s / T) ** 2, amp * (s / 2 - T * np.sin(2 * np.pi * s / T) / (4 * np.pi))
kt, ka = ct * d**3 / J, 4 * alpha * d**3 / J
def rhs(s, y):
    th, om = y[:n].copy(), y[n:].copy()
    th[0] = drive(s)[1]
    lap = np.zeros(n)
    lap[1:-1] = th[2:] - 2 * th[1:-1] + th[:-2]
    lap[-1] = th[-2] - th[-1]
    acc = kt * lap - ka * th
    acc[0] = 0.0
    om[0] = drive(s)[0]
    return np.concatenate([om, acc])
y = np.zeros(2 * n); s = 0.0; h = dt / 8
chain = [np.zeros(n)]
for target in t[1:]:
    while s < target - 1e-3 * h:
        k1 = rhs(s, y); k2 = rhs(s + h/2, y + h/2*k1); k3 = rhs(s + h/2, y + h/2*k2); k4 = rhs(s + h, y + h*k3)
        y = y + h / 6 * (k1 + 2*k2 + 2*k3 + k4); s += h
    om = y[n:].copy(); om[0] = drive(s)[0]
    chain.append(om)
chain = np.array(chain)
err = np.abs(w - chain).max() / amp
# Peak position by a parabola through the three largest samples, at the last 3/4 of the run.
def peak(v):
    i = int(np.argmax(v)); i = min(max(i, 1), len(v) - 2)
    a, b, c = v[i-1], v[i], v[i+1]
    return x[i] + 0.5 * d * (a - c) / (a - 2*b + c)
k0, k1 = len(t) // 4, len(t) - 1
speed = (peak(w[k1]) - peak(w[k0])) / (t[k1] - t[k0])
speed_chain = (peak(chain[k1]) - peak(chain[k0])) / (t[k1] - t[k0])
ratio = -w[k1].min() / w[k1].max()
ratio_chain = -chain[k1].min() / chain[k1].max()
print(f"max |mdca - chain| / amplitude {err:.3e}")
print(f"peak speed {speed:.1f} m/s, micropolar c4 {c4:.1f} m/s, ratio {speed / c4:.4f}")
print(f"opposite-sign lobe at t = {t[k1]*1e6:.1f} us: {ratio:.4f} of the peak (chain {ratio_chain:.4f}); peak {w[k1].max():.2f} of {amp}")
print(f"chain peak speed {speed_chain:.1f} m/s ({speed_chain / c4:.4f} c4)")
print("RESULT", err, speed / c4, ratio, ratio_chain, w[k1].max() / amp, speed_chain / c4)
"#;

fn numbers(out: &str) -> Vec<f64> {
    let line = out
        .lines()
        .find(|l| l.starts_with("RESULT"))
        .unwrap_or_else(|| panic!("no RESULT line in:\n{out}"));
    line.split_whitespace()
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect()
}

/// Run a scenario with `--set` overrides and return the RESULT numbers of an h5py script.
fn run_and_analyse(name: &str, sets: &[String], script: &str) -> Vec<f64> {
    let tmp = tempdir();
    let out = tmp.path().join(name.replace(".toml", ".h5"));
    let mut cmd = mdca();
    cmd.arg("run")
        .arg(scenario(name))
        .arg("-o")
        .arg(&out)
        .arg("--quiet");
    for s in sets {
        cmd.args(["--set", s]);
    }
    let o = run(&mut cmd);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let text = python(script, &[out.to_str().unwrap()]);
    eprintln!("{name} {sets:?}:\n{text}");
    numbers(&text)
}

fn plane_run(courant: f64) -> Vec<f64> {
    run_and_analyse(
        "rotation_wave_plane.toml",
        &[format!("time.courant={courant}")],
        PLANE,
    )
}

#[test]
fn plane_rotation_wave_matches_the_lattice_chain_and_keeps_its_sign() {
    require_h5py();
    let r = plane_run(0.2);
    let fine = plane_run(0.1);
    // mdca is the chain up to velocity Verlet's phase error (ωΔt)²/24 per radian: with
    // ωΔt ≤ 0.13 over the pulse spectrum it accumulates over the 24 µs run to ~2 % of the
    // amplitude, and it must fall as Δt²: a model error would not.
    assert!(
        r[0] < 0.03,
        "mdca differs from the exact chain by {} of the amplitude",
        r[0]
    );
    let order = (r[0] / fine[0]).log2();
    assert!(
        (order - 2.0).abs() < 0.2,
        "error falls as dt^{order}, not dt^2"
    );
    // The pulse (12.5 d long) moves at the lattice group velocity c4 cos(s/2) of its
    // spectrum, s = kd ≲ 0.5: the exact chain's own peak speed (0.98 c4). mdca's differs by
    // velocity Verlet's phase error, (ωΔt)²/24 ≤ 7e-4 of the speed at ωΔt ≤ 0.13: allow 2e-3.
    assert!(r[5] > 0.97 && r[5] < 1.0, "chain peak speed {} c4", r[5]);
    assert!(
        (r[1] - r[5]).abs() < 2e-3,
        "peak speed {} c4 against the chain's {} c4",
        r[1],
        r[5]
    );
    // It keeps its sign (the paper's Fig. 2a): the only opposite-sign part is the lattice
    // dispersion's trailing lobe, as in the exact chain; the cutoff (3 kHz) lies far below
    // the spectrum, so the amplitude is kept.
    assert!(
        r[2] < 0.15 && (r[2] - r[3]).abs() < 0.02,
        "opposite lobe {}",
        r[2]
    );
    assert!(r[4] > 0.9, "peak amplitude {}", r[4]);
    let test =
        "tests/rotation_waves.rs::plane_rotation_wave_matches_the_lattice_chain_and_keeps_its_sign";
    record(&Claim {
        key: "rotation-waves.plane.peak-speed",
        claim: "plane longitudinal rotation wave (cosserat, α_c = 1e-5 G): peak speed over c4",
        measured: r[1],
        reference: r[5],
        reference_from: "the exact lattice chain (RK4, constants from theory and the scenario text)",
        unit: "",
        tolerance: 2e-3 / r[5],
        note: "velocity Verlet's phase error (ωΔt)²/24 ≤ 7e-4 of the speed",
        test,
    });
    record(&Claim {
        key: "rotation-waves.plane.trace",
        claim: "plane longitudinal rotation wave: largest difference from the exact lattice chain over the amplitude",
        measured: r[0],
        reference: 0.0,
        reference_from: "the exact lattice chain",
        unit: "",
        tolerance: 0.03,
        note: &format!(
            "falls as Δt^{:.2} (Verlet's phase error; a model error would not fall)",
            (r[0] / fine[0]).log2()
        ),
        test,
    });
}

/// Largest opposite-sign value over the largest value of ω_x in the plane through the source
/// at the last sample, and the same along the rotation axis. argv = file.
const SPHERE: &str = r#"
import sys, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
o = f["observables/plane_z0"]
w = o["angular_velocity/value"][-1, :, 0]
x = o["initial_position"][:]
c = x[np.argmax(np.abs(o["angular_velocity/value"][2, :, 0]))]
on_axis = np.abs(x[:, 1] - c[1]) < 1e-6
ratio = -w.min() / w.max()
v = w[on_axis][np.argsort(x[on_axis, 0])]
big = v[np.abs(v) > 0.1 * np.abs(v).max()]
changes = int(np.sum(np.sign(big[1:]) != np.sign(big[:-1])))
print(f"opposite-sign zone {ratio:.3f} of the peak; sign changes along the axis (|v| > 10 %): {changes}")
print("RESULT", ratio, changes)
"#;

#[test]
fn point_rotation_source_gives_zones_of_alternating_sign() {
    require_h5py();
    // The scenario at 48³ instead of 72³ layers, to 5 µs (the front stays inside the box).
    let c = "\"43.3109 mm\"";
    let r = run_and_analyse(
        "rotation_wave_spherical.toml",
        &[
            "specimen.layers=[48,48,48]".to_string(),
            format!("load[0].at=[{c},{c},{c}]"),
            format!("probe[0].at={c}"),
            "time.end=\"5 us\"".to_string(),
        ],
        SPHERE,
    );
    // The paper's Fig. 2b: unlike the plane wave (opposite lobe < 0.15, test above), the
    // point source leaves zones of both signs of comparable strength, alternating along
    // the rotation axis.
    assert!(r[0] > 0.2, "opposite-sign zone only {} of the peak", r[0]);
    assert!(r[1] >= 2.0, "{} sign changes along the axis", r[1]);
}
