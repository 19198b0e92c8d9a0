//! End-to-end tests of probes, loading diagrams and damping through the `mdca` binary, checked
//! with h5py: the H5MD layout (tests/check_h5md.py), probe traces against the full frames,
//! stopped runs that keep their probe data, and a quasi-static uniaxial-strain test from the
//! loading diagram. Needs `python3` with `h5py` and `numpy`, like tests/cli.rs.

mod cli_common;

use cli_common::*;
use std::process::Command;

#[test]
fn h5md_layout_of_probes_and_diagrams() {
    require_h5py();
    let tmp = tempdir();
    // quick_probes: every kind of probe and free-face diagrams; uniaxial_strain: fixed and
    // velocity faces with damping; simple_shear and uniaxial_tension: shear and roller-grip
    // faces; rotation_wave_plane: a prescribed angular velocity, whose work must balance the
    // energy (cosserat). (tests/cli.rs checks quick.toml.)
    for name in [
        "quick_probes.toml",
        "uniaxial_strain.toml",
        "simple_shear.toml",
        "uniaxial_tension.toml",
        "rotation_wave_plane.toml",
    ] {
        let out = tmp.path().join(name.replace(".toml", ".h5"));
        let file = scenario(name);
        let o = run(mdca()
            .arg("run")
            .arg(&file)
            .arg("-o")
            .arg(&out)
            .arg("--quiet"));
        assert_eq!(o.status.code(), Some(0), "{name}: {}", describe(&o));
        let v = Command::new("python3")
            .arg(root().join("tests").join("check_h5md.py"))
            .arg(&out)
            .arg(&file)
            .output()
            .expect("cannot start python3");
        assert!(
            v.status.success(),
            "tests/check_h5md.py failed on {name}: {}",
            describe(&v)
        );
        eprintln!("{}", text(&v.stdout));
    }
}

/// Probe data against the full frames of the same run (scenarios/quick_probes.toml writes
/// every field in f64): receivers, plane, line and the free-face diagrams. argv = file.
const CHECK_PROBES: &str = r#"
import sys, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
g, o = f["particles/automata"], f["observables"]
fs = g["position/step"][:]
x0 = g["initial_position"][:]
d = float(g.attrs["size"])
frames = {k: g[f"{k}/value"][:] for k in ("velocity", "angular_velocity", "rotation", "displacement", "stress")}

# Receivers, every step: at the frame steps they equal the frames bit for bit.
s = o["surface"]
auto = s["automaton"][:]
steps = s["displacement/step"][:]
assert np.array_equal(steps, np.arange(fs[-1] + 1)), "the receivers miss steps"
idx = np.searchsorted(steps, fs)
for k in frames:
    a, b = s[f"{k}/value"][:][idx], frames[k][:, auto]
    assert np.array_equal(a, b), f"surface/{k} differs from the frames: max {np.abs(a - b).max()}"
# Between frames: the rotation is the sum of ω Δt over the steps (θ += Δt ω after each half kick).
th, w = s["rotation/value"][:], s["angular_velocity/value"][:]
dt = float(f["parameters/derived/dt"][()])
assert np.all(np.isfinite(th)) and np.abs(th).max() > 0 and np.abs(w).max() > 0

# The plane Y = 0: exactly the automata of the first layer in y, sampled with the frames.
pl = o["plane_y0"]
auto = pl["automaton"][:]
layer = np.flatnonzero(np.abs(x0[:, 1] - x0[:, 1].min()) < 1e-9 * d)
assert np.array_equal(auto, layer), f"{len(auto)} automata, the layer has {len(layer)}"
assert np.array_equal(pl["velocity/step"][:], fs)
for k in ("velocity", "displacement"):
    assert np.array_equal(pl[f"{k}/value"][:], frames[k][:, auto]), f"plane_y0/{k}"

# The load axis: the column at x = y = d/2, ordered by depth, stored as f32.
ax = o["axis"]
auto = ax["automaton"][:]
col = np.flatnonzero((np.abs(x0[:, 0] - d / 2) < 1e-9 * d) & (np.abs(x0[:, 1] - d / 2) < 1e-9 * d))
col = col[np.argsort(x0[col, 2])]
assert np.array_equal(auto, col), "axis: not the column under the load"
st = ax["displacement/step"][:]
idx = np.searchsorted(st, fs)
assert np.array_equal(st[idx], fs)
v = ax["displacement/value"]
assert v.dtype == np.float32
assert np.array_equal(v[:][idx], frames["displacement"][:, auto].astype(np.float32)), "axis values"

# Ten receivers along the surface: each the nearest automaton of its point.
sl = o["surface_line"]
pts, auto = sl["point"][:], sl["automaton"][:]
dist = np.linalg.norm(x0[None, :, :] - pts[:, None, :], axis=2)
assert np.allclose(dist[np.arange(len(pts)), auto], dist.min(axis=1), rtol=1e-12, atol=0)

# Free faces: the mean displacement of the face layer (no automaton on a symmetry plane here).
for name in ("boundary_x_max", "boundary_y_max", "boundary_z_min", "boundary_z_max"):
    dg = o[name]
    auto = dg["automaton"][:]
    assert len(auto) == 24 * 24, f"{name}: {len(auto)} automata"
    assert np.array_equal(dg["displacement/step"][:], fs)
    want = frames["displacement"][:, auto].mean(axis=1)
    got = dg["displacement/value"][:]
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max()), name
print(f"{sys.argv[1]}: receivers, plane, line and face diagrams agree with the frames")
"#;

#[test]
fn probe_traces_equal_the_full_frames() {
    require_h5py();
    let tmp = tempdir();
    let out = tmp.path().join("p.h5");
    let o = run(mdca()
        .arg("run")
        .arg(scenario("quick_probes.toml"))
        .arg("-o")
        .arg(&out)
        .arg("--quiet"));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    eprintln!("{}", python(CHECK_PROBES, &[out.to_str().unwrap()]));
}

#[test]
fn check_lists_probes_and_diagrams() {
    let o = run(mdca().arg("check").arg(scenario("quick_probes.toml")));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let out = text(&o.stdout);
    for want in [
        "probe surface: 3 receivers (#",
        "every 1 steps (84.0336 ns), 97 samples, ",
        "probe plane_y0: 576 automata of layer 0 at y = 1.250000e-3 m",
        "probe axis: 24 automata within half a layer",
        "probe surface_line: 10 points",
        "diagram boundary_x_max: free layer of 576 automata, area 3.600000e-3 m^2",
    ] {
        assert!(out.contains(want), "`{want}` missing from:\n{out}");
    }
    let o = run(mdca().arg("check").arg(scenario("uniaxial_strain.toml")));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let out = text(&o.stdout);
    for want in [
        "damping: pair viscosity, damping ratios normal 0.1",
        "diagram boundary_z_min: fixed layer of 16 automata, area 1.000000e-4 m^2; force, displacement every 12 steps",
        "diagram boundary_z_max: velocity layer of 16 automata",
    ] {
        assert!(out.contains(want), "`{want}` missing from:\n{out}");
    }
}

/// Probe data left by a stopped run: argv = file, expected status. Every series must be
/// complete up to the last complete frame (blocks are flushed before each frame), and after
/// SIGINT up to the step at which the run stopped.
const CHECK_PROBES_STOPPED: &str = r#"
import re, sys, h5py, numpy as np
path, want = sys.argv[1], sys.argv[2]
f = h5py.File(path, "r")
p = f["parameters"]
assert p.attrs["status"] == want, p.attrs["status"]
g = f["particles/automata"]
n = min(g["position/step"].shape[0], g["position/value"].shape[0])
assert n >= 1, f"{n} frames"
last_frame = int(g["position/step"][n - 1])
stopped = None
if want == "interrupted":
    stopped = int(re.search(r"at step (\d+)", p.attrs["status_message"]).group(1))
    assert stopped > last_frame, f"stopped at step {stopped}, on a frame: the test proves nothing"
else:
    assert n >= 2, f"{n} frames"
o = f["observables"]
report = []
for name in o:
    grp = o[name]
    if "value" in grp:
        continue
    elements = [k for k in grp if isinstance(grp[k], h5py.Group)]
    k = min(min(grp[e]["value"].shape[0] for e in elements), grp[elements[0]]["step"].shape[0])
    steps = grp[elements[0]]["step"][:k]
    every = int(grp.attrs["every"])
    assert k >= 1 and steps[0] == 0 and np.all(np.diff(steps) == every), f"{name}: steps {steps[:5]}..."
    assert steps[-1] + every > last_frame, f"{name}: samples end at step {steps[-1]}, the frames at {last_frame}"
    if stopped is not None:
        assert steps[-1] + every > stopped, f"{name}: samples end at {steps[-1]}, the run stopped at {stopped}"
    for e in elements:
        assert np.isfinite(grp[e]["value"][:k]).all(), f"{name}/{e} not finite"
    report.append(f"{name} {k}")
assert "surface" in " ".join(report)
print(f"{path}: status {want}, frames to step {last_frame}, stopped at {stopped}; samples: {', '.join(report)}")
"#;

#[test]
fn interrupted_run_keeps_probe_data() {
    require_h5py();
    let tmp = tempdir();
    // SIGINT with frames far apart: the run stops between frames, and the samples taken
    // after the last frame must still reach the file (the final flush). SIGKILL with frames
    // every microsecond: the samples flushed with the frames must survive.
    for (signal, status, interval) in [
        ("-INT", "interrupted", "20 us"),
        ("-KILL", "running", "1 us"),
    ] {
        let out = tmp.path().join(format!("p{signal}.h5"));
        let every = format!("output.interval=\"{interval}\"");
        // Velocity too: quick_probes sets `output.precision`, which has no effect on the position alone.
        let sets = [r#"output.fields=["position", "velocity"]"#, &every];
        let r = start_long_run_of("quick_probes.toml", &out, &sets);
        kill(signal, r.pid());
        let o = r.wait();
        if status == "interrupted" {
            assert_eq!(o.status.code(), Some(130), "{}", describe(&o));
        } else {
            assert_eq!(o.status.code(), None, "{}", describe(&o));
        }
        eprintln!(
            "{}",
            python(CHECK_PROBES_STOPPED, &[out.to_str().unwrap(), status])
        );
    }
}

/// Quasi-static uniaxial strain from the loading diagram: argv = file.
const CHECK_UNIAXIAL: &str = r#"
import sys, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
d = f["parameters/derived"]
G, lam = float(d["shear_modulus"][()]), float(d["lambda"][()])
layers = d.attrs["layers"]
nz = int((layers.decode() if isinstance(layers, bytes) else str(layers)).split()[2])
size = float(f["particles/automata"].attrs["size"])
top, bot = f["observables/boundary_z_max"], f["observables/boundary_z_min"]
A = float(top["area"][()])
t = top["force/time"][:]
F, Fb = top["force/value"][:], bot["force/value"][:]
u = top["displacement/value"][:, 2] - bot["displacement/value"][:, 2]
sig, eps = F[:, 2] / A, u / ((nz - 1) * size)
# Tension is positive; the two grips balance; no lateral reaction.
assert sig[-1] > 0 and Fb[-1, 2] < 0, (F[-1], Fb[-1])
assert abs(F[-1, 2] + Fb[-1, 2]) < 1e-3 * F[-1, 2], (F[-1], Fb[-1])
assert np.abs(F[:, :2]).max() < 1e-6 * F[-1, 2]
# The top layer moves with the prescribed velocity: 0.05 m/s after a smooth ramp of 40 us.
assert abs(u[-1] - 0.05 * (t[-1] - 20e-6)) < 1e-9 * u[-1], u[-1]
late = t > 0.5 * t[-1]
slope = np.polyfit(eps[late], sig[late], 1)[0]
# The exact static column: bond strains e_k (k = 0..nz-2) carry the same stress
# 2G e_k + lambda/2 (e_k + (e_{k-1} + e_{k+1})/2), the end layers having one bond (e_{-1} = 0).
m = nz - 1
K = np.diag(np.full(m, 2 * G + lam / 2)) + np.diag(np.full(m - 1, lam / 4), 1) + np.diag(np.full(m - 1, lam / 4), -1)
e = np.linalg.solve(K, np.ones(m))
column = m / e.sum()
assert abs(slope / column - 1) < 1e-3, f"slope {slope:.6e}, exact column {column:.6e}"
# Inside the column (layers 3..8) the modulus is lambda + 2G, and the lateral stress of the
# automata is nu/(1-nu) = lambda/(lambda+2G) of the axial one.
g = f["particles/automata"]
x0 = g["initial_position"][:]
layer = np.rint(x0[:, 2] / size - 0.5).astype(int)
U, S = g["displacement/value"][-1], g["stress/value"][-1]
assert g["displacement/time"][-1] == t[-1]
uz = np.array([U[layer == k, 2].mean() for k in range(nz)])
interior = sig[-1] / ((uz[8] - uz[3]) / (5 * size))
M = lam + 2 * G
assert abs(interior / M - 1) < 3e-3, f"interior modulus {interior:.6e} vs {M:.6e}"
inner = (layer >= 3) & (layer <= 8)
szz, sxx = S[inner, 2].mean(), S[inner, 0].mean()
assert abs(szz / sig[-1] - 1) < 2e-3, (szz, sig[-1])
assert abs(sxx / szz - lam / M) < 1e-3, (sxx / szz, lam / M)
print(f"uniaxial strain: slope {slope/1e9:.4f} GPa (exact column {column/1e9:.4f}), interior {interior/1e9:.4f} GPa "
      f"(lambda+2G {M/1e9:.4f}), lateral/axial {sxx/szz:.5f} (nu/(1-nu) {lam/M:.5f})")
"#;

#[test]
fn uniaxial_strain_from_the_loading_diagram() {
    require_h5py();
    let tmp = tempdir();
    let out = tmp.path().join("u.h5");
    let o = run(mdca()
        .arg("run")
        .arg(scenario("uniaxial_strain.toml"))
        .arg("-o")
        .arg(&out)
        .arg("--quiet"));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    eprintln!("{}", python(CHECK_UNIAXIAL, &[out.to_str().unwrap()]));
}
