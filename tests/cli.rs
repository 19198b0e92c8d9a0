//! End-to-end tests of the `mdca` binary: bad inputs, overwriting, `--set`, `check`, the H5MD
//! file (validated with h5py by tests/check_h5md.py), interruption and instability.
//!
//! The h5py checks need `python3` with `h5py` and `numpy` (`pip install h5py numpy`); without
//! them those tests fail with a message saying so (CI installs them).

mod cli_common;

use cli_common::*;
use std::process::{Command, Output};

use std::fs;
use std::path::{Path, PathBuf};

/// The names in `dir`, sorted.
fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = fs::read_dir(dir)
        .expect("read temp dir")
        .map(|e| {
            e.expect("dir entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    names.sort();
    names
}

/// The `# expect: ...` fragments at the top of a bad scenario.
fn expectations(path: &Path) -> Vec<String> {
    let s = fs::read_to_string(path).expect("read bad scenario");
    s.lines()
        .take_while(|l| l.starts_with('#'))
        .filter_map(|l| l.strip_prefix("# expect: "))
        .map(|f| f.trim_end().to_string())
        .collect()
}

/// `mdca check` validates the scenario only; the output folder is checked by `mdca run`
/// (an `-o` path can redirect the output), so `check` accepts this file.
const CHECK_ACCEPTS: &[&str] = &["output_folder_missing.toml", "output_file_missing.toml"];

#[test]
fn bad_inputs_fail_cleanly() {
    let dir = root().join("tests").join("bad");
    let mut files: Vec<PathBuf> = fs::read_dir(&dir)
        .expect("tests/bad")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 20, "only {} files in tests/bad", files.len());
    let mut failures = Vec::new();
    for file in &files {
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let expect = expectations(file);
        assert!(
            !expect.is_empty(),
            "{name}: the first line must be `# expect: <fragment>`"
        );
        let tmp = tempdir();
        let o = run(mdca().arg("run").arg(file).current_dir(tmp.path()));
        let err = text(&o.stderr);
        let mut problems = Vec::new();
        if o.status.code() != Some(2) {
            problems.push(format!(
                "`mdca run` exit code {:?}, expected 2",
                o.status.code()
            ));
        }
        for f in &expect {
            if !err.contains(f.as_str()) {
                problems.push(format!("stderr lacks `{f}`"));
            }
        }
        if err.contains("panicked") || err.contains("stack backtrace") {
            problems.push("stderr shows a panic".into());
        }
        if let Some(l) = err.lines().find(|l| l.chars().count() > 400) {
            problems.push(format!(
                "a message line of {} characters",
                l.chars().count()
            ));
        }
        let left = entries(tmp.path());
        if !left.is_empty() {
            problems.push(format!("`mdca run` created {left:?}"));
        }
        let c = run(mdca().arg("check").arg(file).current_dir(tmp.path()));
        let want = if CHECK_ACCEPTS.contains(&name.as_str()) {
            0
        } else {
            2
        };
        if c.status.code() != Some(want) {
            problems.push(format!(
                "`mdca check` exit code {:?}, expected {want}: {}",
                c.status.code(),
                text(&c.stderr)
            ));
        }
        if text(&c.stderr).contains("panicked") {
            problems.push("`mdca check` panicked".into());
        }
        let left = entries(tmp.path());
        if !left.is_empty() {
            problems.push(format!("`mdca check` created {left:?}"));
        }
        if !problems.is_empty() {
            failures.push(format!(
                "{name}:\n  {}\n  stderr of run:\n{err}",
                problems.join("\n  ")
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn refuses_to_overwrite_without_force() {
    let tmp = tempdir();
    let out = tmp.path().join("q.h5");
    let quick = scenario("quick.toml");
    let first = run(mdca()
        .arg("run")
        .arg(&quick)
        .arg("-o")
        .arg(&out)
        .arg("--quiet"));
    assert_eq!(first.status.code(), Some(0), "{}", describe(&first));
    let before = fs::read(&out).expect("the first run wrote no file");
    let modified = fs::metadata(&out).unwrap().modified().unwrap();

    let second = run(mdca()
        .arg("run")
        .arg(&quick)
        .arg("-o")
        .arg(&out)
        .arg("--quiet"));
    assert_eq!(second.status.code(), Some(2), "{}", describe(&second));
    assert!(
        text(&second.stderr).contains("--force"),
        "the refusal does not mention --force: {}",
        describe(&second)
    );
    assert_eq!(
        fs::metadata(&out).unwrap().modified().unwrap(),
        modified,
        "the refused run touched the file"
    );
    assert!(
        fs::read(&out).unwrap() == before,
        "the refused run changed the file"
    );
    // The file and its XDMF sidecar.
    assert_eq!(
        entries(tmp.path()),
        vec!["q.h5".to_string(), "q.xdmf".into()]
    );

    let forced = run(mdca()
        .arg("run")
        .arg(&quick)
        .arg("-o")
        .arg(&out)
        .arg("--quiet")
        .arg("--force"));
    assert_eq!(forced.status.code(), Some(0), "{}", describe(&forced));
    assert!(fs::metadata(&out).unwrap().len() > 0);
}

#[test]
fn set_overrides_keys() {
    let quick = scenario("quick.toml");
    let o = run(mdca()
        .arg("check")
        .arg(&quick)
        .args(["--set", "material.density=7850"]));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let out = text(&o.stdout);
    assert!(
        out.contains("rho = 7850.0 kg/m^3"),
        "density not overridden: {out}"
    );
    assert!(out.contains("overrides: material.density=7850"), "{out}");

    let o = run(mdca()
        .arg("check")
        .arg(&quick)
        .args(["--set", "material.desnity=1"]));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    let err = text(&o.stderr);
    assert!(err.contains("desnity"), "the typo is not named: {err}");
    assert!(err.contains("expected one of"), "no list of keys: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn check_prints_derived_constants() {
    let o = run(mdca().arg("check").arg(scenario("lamb.toml")));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let out = text(&o.stdout);
    for want in [
        "automata: 1000000 ",
        "G = 79.37",
        "vp = 5950.00 m/s",
        "Rayleigh = 2957.6",
        "time step: 84.03",
        "ok: the scenario is valid",
    ] {
        assert!(out.contains(want), "`{want}` missing from:\n{out}");
    }
}

#[test]
fn h5md_end_to_end() {
    require_h5py();
    let tmp = tempdir();
    let out = tmp.path().join("q.h5");
    let quick = scenario("quick.toml");
    let o = run(mdca()
        .arg("run")
        .arg(&quick)
        .arg("-o")
        .arg(&out)
        .arg("--quiet"));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let v = Command::new("python3")
        .arg(root().join("tests").join("check_h5md.py"))
        .arg(&out)
        .arg(&quick)
        .output()
        .expect("cannot start python3");
    assert!(
        v.status.success(),
        "tests/check_h5md.py failed: {}",
        describe(&v)
    );
    eprintln!("{}", text(&v.stdout));
}

/// Checks a file left by a stopped run: argv = file, expected status.
/// Frames count as complete up to the shortest time series; each must be finite, at the
/// right step and time, and (position) within one automaton size of the initial position.
const CHECK_STOPPED: &str = r#"
import sys, h5py, numpy as np
path, want = sys.argv[1], sys.argv[2]
f = h5py.File(path, "r")
status = f["parameters"].attrs["status"]
assert status == want, f"status {status!r}, expected {want!r}"
g = f["particles/automata"]
d = float(g.attrs["size"])
dt = float(f["parameters/derived/dt"][()])
every = int(f["parameters/derived/output_every"][()])
lens = {k: g[k].shape[0] for k in ("position/step", "position/time", "position/value",
                                     "velocity/value", "angular_velocity/value")}
for o in f["observables"]:
    if "value" in f["observables"][o]:  # the energies; probes and diagrams have their own steps
        lens["observables/" + o] = f["observables"][o]["value"].shape[0]
n = min(lens.values())
if len(set(lens.values())) > 1:
    print(f"note: time series of unequal length {lens}")
assert n >= 1, f"no complete frame: {lens}"
x0 = g["initial_position"][:]
step = g["position/step"][:n]
time = g["position/time"][:n]
assert np.array_equal(step, np.arange(n) * every), f"steps {step.tolist()}"
assert np.allclose(time, step * dt, rtol=1e-12, atol=1e-12 * dt), "time != step * dt"
assert np.array_equal(g["position/value"][0], x0), "frame 0 != initial_position"
for k in range(n):
    p = g["position/value"][k]
    v = g["velocity/value"][k]
    w = g["angular_velocity/value"][k]
    assert np.isfinite(p).all() and np.isfinite(v).all() and np.isfinite(w).all(), f"frame {k} not finite"
    assert np.abs(p - x0).max() < d, f"frame {k}: positions far from the lattice"
for o in f["observables"]:
    if "value" in f["observables"][o]:
        assert np.isfinite(f["observables"][o]["value"][:n]).all(), f"{o} not finite"
print(f"{path}: status {status}, {n} complete frames, last step {int(step[-1])}")
"#;

#[test]
fn interrupted_run_keeps_frames() {
    require_h5py();
    let tmp = tempdir();

    // SIGINT, SIGTERM (a batch system's wall-time limit or scancel), SIGUSR1 (SLURM's
    // `--signal` before the limit) and SIGHUP: the run stops after the current step, writes
    // a checkpoint, records "interrupted" with the signal's name and exits 75 (resumable),
    // or 130 for Ctrl-C.
    for (sig, name, code) in [
        ("-INT", "SIGINT", 130),
        ("-TERM", "SIGTERM", 75),
        ("-USR1", "SIGUSR1", 75),
        ("-HUP", "SIGHUP", 75),
    ] {
        let out = tmp.path().join(format!("{name}.h5"));
        let r = start_long_run_of("quick.toml", &out, &[]);
        kill(sig, r.pid());
        let o = r.wait();
        assert_eq!(o.status.code(), Some(code), "{sig}: {}", describe(&o));
        let err = text(&o.stderr);
        assert!(
            err.contains(&format!("interrupted by {name} at step")),
            "{err}"
        );
        eprintln!(
            "{}",
            python(CHECK_STOPPED, &[out.to_str().unwrap(), "interrupted"])
        );
        let message = python(
            "import h5py, sys; print(h5py.File(sys.argv[1])['parameters'].attrs['status_message'])",
            &[out.to_str().unwrap()],
        );
        assert!(
            message.starts_with(&format!("stopped by {name} at step")),
            "{message}"
        );
    }

    // SIGKILL: no chance to clean up; the frames flushed so far must still be readable.
    let out = tmp.path().join("kill.h5");
    let r = start_long_run_of("quick.toml", &out, &[]);
    kill("-KILL", r.pid());
    let o = r.wait();
    assert_eq!(
        o.status.code(),
        None,
        "mdca was not killed: {}",
        describe(&o)
    );
    eprintln!(
        "{}",
        python(CHECK_STOPPED, &[out.to_str().unwrap(), "running"])
    );
}

/// The number after `marker` in `s`.
fn number_after(s: &str, marker: &str) -> Option<u64> {
    let rest = &s[s.find(marker)? + marker.len()..];
    let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
    digits.parse().ok()
}

/// Checks the file of an unstable run: argv = file, unstable step, frames reported.
const CHECK_UNSTABLE: &str = r#"
import sys, h5py, numpy as np
path, bad_step, frames = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
f = h5py.File(path, "r")
p = f["parameters"]
assert p.attrs["status"] == "unstable", f"status {p.attrs['status']!r}"
msg = p.attrs["status_message"]
assert f"step {bad_step} " in msg, f"status_message {msg!r} lacks step {bad_step}"
g = f["particles/automata"]
step = g["position/step"][:]
assert len(step) == frames, f"{len(step)} frames in the file, {frames} reported"
for k in ("position/value", "velocity/value", "angular_velocity/value"):
    assert g[k].shape[0] == frames, f"{k} has {g[k].shape[0]} frames"
    assert np.isfinite(g[k][:]).all(), f"{k} not finite"
for o in f["observables"]:
    if "value" in f["observables"][o]:
        assert f["observables"][o]["value"].shape == (frames,), o
assert step[0] == 0 and np.all(step < bad_step), f"steps {step.tolist()}"
assert np.array_equal(g["position/value"][0], g["initial_position"][:])
print(f"{path}: unstable at step {bad_step}, {frames} frames kept, last step {int(step[-1])}")
"#;

fn assert_unstable(o: &Output, out: &Path, min_frames: u64) {
    assert_eq!(o.status.code(), Some(1), "{}", describe(o));
    let err = text(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    let step = number_after(&err, "unstable at step ")
        .unwrap_or_else(|| panic!("stderr does not name the step: {err}"));
    assert!(
        err.contains("(t = "),
        "stderr does not name the time: {err}"
    );
    assert!(
        number_after(&err, "automaton ").is_some(),
        "stderr does not name the automaton: {err}"
    );
    let frames = number_after(&err, "; the ")
        .filter(|_| err.contains("frames written so far are kept"))
        .unwrap_or_else(|| panic!("stderr does not say which frames are kept: {err}"));
    assert!(frames >= min_frames, "{frames} frames kept: {err}");
    assert!(out.exists(), "no file after the unstable run");
    eprintln!(
        "{}",
        python(
            CHECK_UNSTABLE,
            &[
                out.to_str().unwrap(),
                &step.to_string(),
                &frames.to_string()
            ]
        )
    );
}

#[test]
fn unstable_run_exits_1_and_keeps_frames() {
    require_h5py();
    let tmp = tempdir();

    // The top face pushes in at 2.9 km/s, just below the vp/2 that `check` accepts; the
    // reflected and focused waves pass vp at the far corner, which the runaway-speed guard
    // reports at step 96, after 16 frames.
    let out = tmp.path().join("push.h5");
    let o = run(mdca()
        .arg("run")
        .arg(scenario("quick.toml"))
        .arg("-o")
        .arg(&out)
        .arg("--quiet")
        .args([
            "--set",
            r#"boundary.z_max={type="velocity", velocity=[0, 0, "-2.9 km/s"]}"#,
            "--set",
            r#"time.end="20 us""#,
        ]));
    assert_unstable(&o, &out, 2);

    // A 1e15 N point force would blow up in the first step: `check` refuses it.
    let o = run(mdca()
        .arg("check")
        .arg(scenario("quick.toml"))
        .args(["--set", r#"load[0].amplitude="1e15 N""#]));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(
        text(&o.stderr).contains("`load[0].amplitude`"),
        "{}",
        describe(&o)
    );
}

#[test]
fn check_prints_the_2d_model() {
    let o = run(mdca()
        .arg("check")
        .arg(scenario("lamb_2d_hex_norotation.toml")));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let out = text(&o.stdout);
    for want in [
        "hexagonal packing (2D, plane z = 0)",
        "200 x 115 layers",
        "automata: 11500 ",
        "model: 2D plane strain",
        "lambda = 117.3923 GPa (exact)",
        "forces per unit thickness (N/m)",
        "each (0e0, 4e6, 0e0) N/m",
        "ok: the scenario is valid",
    ] {
        assert!(out.contains(want), "`{want}` missing from:\n{out}");
    }
    // Plane stress: λ* = 2Gλ/(λ + 2G) and the in-plane P speed √((λ* + 2G)/ρ).
    let o = run(mdca()
        .arg("check")
        .arg(scenario("lamb_2d_square.toml"))
        .arg("--set")
        .arg("specimen.plane=\"stress\""));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let out = text(&o.stdout);
    for want in [
        "model: 2D plane stress",
        "lambda* = 2G lambda/(lambda + 2G) = 67.4865 GPa",
        "E/(1 - nu^2) = 226.2337 GPa",
        "in-plane P speed = 5385.57 m/s",
        "c_b = 79.3736 GPa (rotations about z: no torsion), inertia disc (m d^2/8)",
        "symmetry share 0.5",
    ] {
        assert!(out.contains(want), "`{want}` missing from:\n{out}");
    }
    for s in ["lamb_2d_hex.toml", "lamb_2d_square.toml", "quick_2d.toml"] {
        let o = run(mdca().arg("check").arg(scenario(s)));
        assert_eq!(o.status.code(), Some(0), "{s}: {}", describe(&o));
    }
}

#[test]
fn h5md_end_to_end_2d() {
    require_h5py();
    let tmp = tempdir();
    let out = tmp.path().join("q2.h5");
    let quick = scenario("quick_2d.toml");
    let o = run(mdca()
        .arg("run")
        .arg(&quick)
        .arg("-o")
        .arg(&out)
        .arg("--quiet"));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let v = Command::new("python3")
        .arg(root().join("tests").join("check_h5md.py"))
        .arg(&out)
        .arg(&quick)
        .output()
        .expect("cannot start python3");
    assert!(
        v.status.success(),
        "tests/check_h5md.py failed: {}",
        describe(&v)
    );
    let attrs = python(
        "import h5py, sys; g = h5py.File(sys.argv[1])['particles/automata']; \
         print(int(g.attrs['dimension_of_model']), int(g['box'].attrs['dimension']), \
         g['position/value'].shape[2], g['mass'].attrs['unit'].decode())",
        &[out.to_str().unwrap()],
    );
    assert_eq!(attrs.trim(), "2 3 3 kg m-1", "{attrs}");
}

#[test]
fn the_log_file_and_the_provenance_record_how_the_run_was_made() {
    let tmp = tempdir();
    let out = tmp.path().join("run.h5");
    let log = tmp.path().join("run.log");
    let o = run(mdca()
        .arg("run")
        .arg(scenario("quick_2d.toml"))
        .arg("-o")
        .arg(&out)
        .arg("-j")
        .arg("1")
        .arg("--log")
        .arg(&log));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let text = fs::read_to_string(&log).expect("the --log file");
    for fragment in ["mdca: mdca ", "automata", "performance:", "wrote "] {
        assert!(
            text.contains(fragment),
            "{fragment:?} not in the log:\n{text}"
        );
    }
    let attrs = python(
        "import h5py, sys; a = h5py.File(sys.argv[1])['parameters/provenance'].attrs; \
         print(int(a['threads'])); print(a['command_line'])",
        &[out.to_str().unwrap()],
    );
    let mut lines = attrs.lines();
    assert_eq!(lines.next(), Some("1"), "{attrs}");
    let cmd = lines.next().unwrap_or("");
    assert!(
        cmd.contains(" run ") && cmd.contains("quick_2d.toml") && cmd.contains("--log"),
        "{cmd}"
    );
    // A log that cannot be opened is bad input: exit 2, nothing written.
    let bad = tmp.path().join("missing").join("x.log");
    let out2 = tmp.path().join("run2.h5");
    let o = run(mdca()
        .arg("run")
        .arg(scenario("quick_2d.toml"))
        .arg("-o")
        .arg(&out2)
        .arg("--log")
        .arg(&bad));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--log"));
    assert!(!out2.exists());
}

#[test]
fn output_names_of_a_sweep_come_from_the_scenario_and_the_job_index() {
    let tmp = tempdir();
    let o = run(mdca()
        .current_dir(tmp.path())
        .env("SLURM_ARRAY_TASK_ID", "4")
        .arg("run")
        .arg(scenario("quick_2d.toml"))
        .arg("--set")
        .arg("material.density=\"7850 kg/m^3\"")
        .arg("-o")
        .arg("run_{specimen.packing}_{material.density}_{index}.h5")
        .arg("--quiet"));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert!(
        tmp.path().join("run_hexagonal_7850_kg_m_3_4.h5").is_file(),
        "{:?}",
        entries(tmp.path())
    );
    // A key the scenario does not have, or {index} outside a job array: exit 2, nothing written.
    for (name, fragment) in [
        ("run_{material.rho}.h5", "no key `material.rho`"),
        ("run_{index}.h5", "SLURM_ARRAY_TASK_ID"),
    ] {
        let dir = tempdir();
        let o = run(mdca()
            .current_dir(dir.path())
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("MDCA_INDEX")
            .arg("run")
            .arg(scenario("quick_2d.toml"))
            .arg("-o")
            .arg(name));
        assert_eq!(o.status.code(), Some(2), "{name}: {}", describe(&o));
        let err = text(&o.stderr);
        assert!(
            err.contains(fragment) && err.contains("-o/--output"),
            "{err}"
        );
        assert!(entries(dir.path()).is_empty(), "{:?}", entries(dir.path()));
    }
}

/// `output.file` may be left out when `-o` names the file (tests/bad/output_file_missing.toml
/// fails without it).
#[test]
fn the_output_file_may_come_from_the_option_alone() {
    let tmp = tempdir();
    let out = tmp.path().join("from_option.h5");
    let o = run(mdca()
        .arg("run")
        .arg(root().join("tests/bad/output_file_missing.toml"))
        .arg("-o")
        .arg(&out)
        .arg("--quiet"));
    assert!(o.status.success(), "{}", describe(&o));
    assert!(out.exists(), "no {}", out.display());
    assert_eq!(
        entries(tmp.path()),
        vec!["from_option.h5".to_string(), "from_option.xdmf".into()]
    );
}

/// A build without the `mpi` feature started by a launcher as several ranks refuses to run
/// (each rank would run the whole model and write the same file).
#[test]
fn a_build_without_mpi_refuses_to_run_as_several_ranks() {
    let tmp = tempdir();
    let out = tmp.path().join("ranks.h5");
    for var in ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"] {
        let o = run(mdca()
            .arg("run")
            .arg(scenario("quick.toml"))
            .arg("-o")
            .arg(&out)
            .env(var, "3"));
        assert_eq!(o.status.code(), Some(2), "{var}: {}", describe(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("started as 3 MPI ranks") && err.contains("--features mpi"),
            "{err}"
        );
        assert!(entries(tmp.path()).is_empty(), "{var}: a file was left");
    }
    // One rank is an ordinary run.
    let o = run(mdca()
        .arg("run")
        .arg(scenario("quick.toml"))
        .arg("-o")
        .arg(&out)
        .arg("--quiet")
        .args(["--set", r#"time.end="1 us""#])
        .env("OMPI_COMM_WORLD_SIZE", "1"));
    assert!(o.status.success(), "{}", describe(&o));
}
