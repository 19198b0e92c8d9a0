//! Checkpoint and resume, end to end: a run stopped (by a flag's checkpoint, SIGTERM or
//! SIGKILL) and resumed, with another thread count, writes a file whose every dataset is
//! bit-identical to the uninterrupted run's (tests/h5_same.py compares them, the provenance
//! apart); a scenario that does not match its checkpoint is refused by key, and nothing is
//! written.
//!
//! Needs `python3` with `h5py` and `numpy`, as tests/cli.rs.

mod cli_common;

use cli_common::*;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::thread::sleep;
use std::time::{Duration, Instant};

/// A small block with everything a resume must carry across: a force pulse, a prescribed
/// velocity face (a loading diagram), a symmetry plane (ghosts), point and plane probes, the
/// rotation field (θ) where the mode has one, and optionally pair viscosity.
fn block(packing: &str, mode: &str, viscous: bool, steps_end: &str) -> String {
    let layers = if packing == "fcc" {
        "[6, 6, 8]"
    } else {
        "[9, 9, 12]"
    };
    let rotation = match mode {
        "cosserat" => "mode = \"cosserat\"\nalpha_c = \"7.9 GPa\"".to_string(),
        m => format!("mode = \"{m}\""),
    };
    let fields = if mode == "none" {
        r#"["position", "velocity", "displacement", "stress"]"#
    } else {
        r#"["position", "velocity", "angular_velocity", "rotation", "stress"]"#
    };
    let probe_fields = if mode == "none" {
        r#"["displacement", "velocity"]"#
    } else {
        r#"["displacement", "angular_velocity", "rotation"]"#
    };
    let damping = if viscous {
        "[damping]\ntype = \"pair\"\nratio = 0.05\n"
    } else {
        ""
    };
    format!(
        r#"version = 1
title = "checkpoint test block"

[specimen]
packing = "{packing}"
size = "2.5 mm"
layers = {layers}

[material]
preset = "steel"

[rotation]
{rotation}

[boundary]
x_min = "symmetry"
z_max = {{ type = "velocity", velocity = [0, 0, "0.5 m/s"], components = ["z"], function = {{ type = "smooth_ramp", rise = "2 us" }} }}

[[load]]
type = "force"
at = [0, "5 mm", 0]
amplitude = "2 kN"
direction = [0.3, 0, 1]
function = {{ type = "sine_dome", duration = "1.5 us" }}

{damping}
[time]
end = "{steps_end}"

[output]
file = "run.h5"
interval = "0.4 us"
fields = {fields}
observables_interval = "0.15 us"

[[probe]]
name = "receivers"
type = "points"
points = [["2.5 mm", "5 mm", "10 mm"], ["7.5 mm", "2.5 mm", "5 mm"]]
fields = {probe_fields}

[[probe]]
name = "mid_plane"
type = "plane"
axis = "y"
at = "10 mm"
fields = ["velocity"]
interval = "0.3 us"
"#
    )
}

fn write_scenario(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    fs::write(&p, text).expect("write scenario");
    p
}

/// Every dataset of `a` and `b` equal, bit for bit (provenance apart).
fn assert_same(a: &Path, b: &Path, what: &str) {
    assert_same_but(a, b, &[], what);
}

fn assert_same_but(a: &Path, b: &Path, skip: &[&str], what: &str) {
    require_h5py();
    let o = Command::new("python3")
        .arg(root().join("tests").join("h5_same.py"))
        .arg(a)
        .arg(b)
        .arg("--skip")
        .arg("parameters/provenance")
        .args(skip)
        .output()
        .expect("cannot start python3");
    assert!(
        o.status.success(),
        "{what}: the resumed file differs from the uninterrupted one:\n{}",
        describe(&o)
    );
}

/// `mdca run SCENARIO`.
fn mdca_run(scenario: &Path) -> Command {
    let mut c = mdca();
    c.arg("run").arg(scenario);
    c
}

/// The uninterrupted run of `scenario` to `out`, quiet, on two threads.
fn run_through(scenario: &Path, out: &Path, what: &str) {
    ok(
        mdca_run(scenario)
            .arg("-o")
            .arg(out)
            .args(["-q", "-j", "2"]),
        what,
    );
}

/// `mdca run SCENARIO --resume CHECKPOINT` on one thread (the runs before use two).
fn resume(scenario: &Path, checkpoint: &Path, what: &str) -> String {
    ok(
        mdca_run(scenario)
            .args(["-q", "-j", "1", "--resume"])
            .arg(checkpoint),
        what,
    )
}

/// Start `cmd` and return once `file` exists (at most `limit` seconds).
fn spawn_until(cmd: &mut Command, file: &Path, limit: u64) -> std::process::Child {
    let child = cmd.spawn().expect("cannot start mdca");
    let t0 = Instant::now();
    while !file.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(limit),
            "no {} after {limit} s",
            file.display()
        );
        sleep(Duration::from_millis(10));
    }
    child
}

fn ok(cmd: &mut Command, what: &str) -> String {
    let o = run(cmd);
    assert!(o.status.success(), "{what}: {}", describe(&o));
    text(&o.stderr)
}

fn status_of(file: &Path) -> String {
    python(
        "import h5py, sys; print(h5py.File(sys.argv[1])['parameters'].attrs['status'])",
        &[file.to_str().unwrap()],
    )
    .trim()
    .to_string()
}

#[test]
fn resume_equals_continue_for_every_mode_and_packing() {
    let tmp = tempdir();
    let dir = tmp.path();
    for (packing, mode, viscous) in [
        ("cubic", "none", false),
        ("cubic", "independent", true),
        ("cubic", "averaged", false),
        ("cubic", "cosserat", false),
        ("fcc", "independent", false),
        ("fcc", "cosserat", true),
    ] {
        let name = format!("{packing}_{mode}");
        let s = write_scenario(
            dir,
            &format!("{name}.toml"),
            &block(packing, mode, viscous, "3 us"),
        );
        let full = dir.join(format!("{name}_full.h5"));
        run_through(&s, &full, &name);
        // Stopped at 1.3 us, off the frame and sample grids: --set time.end ends the first
        // part there; the checkpoint at its end is resumed with the full end time.
        let part = dir.join(format!("{name}_part.h5"));
        let ckpt = dir.join(format!("{name}.ckpt.h5"));
        ok(
            mdca()
                .arg("run")
                .arg(&s)
                .arg("-o")
                .arg(&part)
                .args(["-q", "-j", "2", "--set", "time.end=\"1.3 us\""])
                .arg("--checkpoint")
                .arg(&ckpt),
            &name,
        );
        assert_eq!(status_of(&part), "completed", "{name}");
        let err = ok(
            mdca()
                .arg("run")
                .arg(&s)
                .args(["-j", "1", "--resume"])
                .arg(&ckpt),
            &name,
        );
        assert!(err.contains("resuming at step"), "{name}: {err}");
        assert_same(&full, &part, &name);
        assert_eq!(status_of(&part), "completed", "{name}");
    }
}

#[test]
fn periodic_checkpoints_and_a_sigterm_resume_bit_for_bit() {
    let tmp = tempdir();
    let dir = tmp.path();
    let s = write_scenario(
        dir,
        "b.toml",
        &block("cubic", "independent", false, "200 us")
            .replace("layers = [9, 9, 12]", "layers = [24, 24, 24]"),
    );
    let full = dir.join("full.h5");
    let term = dir.join("term.h5");
    let ckpt = dir.join("term.checkpoint.h5");
    let child = spawn_until(
        mdca_run(&s)
            .arg("-o")
            .arg(&term)
            .args(["-q", "-j", "2", "--checkpoint-every", "0.5 us"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
        &ckpt,
        60,
    );
    sleep(Duration::from_millis(300));
    kill("-TERM", child.id());
    let o = child.wait_with_output().expect("wait");
    assert_eq!(o.status.code(), Some(75), "SIGTERM: {}", describe(&o));
    let err = text(&o.stderr);
    assert!(err.contains("interrupted by SIGTERM at step"), "{err}");
    assert!(
        err.contains("--resume"),
        "the message says how to resume: {err}"
    );
    assert_eq!(status_of(&term), "interrupted");
    let message = python(
        "import h5py, sys; print(h5py.File(sys.argv[1])['parameters'].attrs['status_message'])",
        &[term.to_str().unwrap()],
    );
    assert!(
        message.starts_with("stopped by SIGTERM at step"),
        "{message}"
    );
    resume(&s, &ckpt, "resume after SIGTERM");
    run_through(&s, &full, "uninterrupted");
    assert_same(&full, &term, "SIGTERM, then resume");
    let resumes = python(
        "import h5py, sys; print(len(h5py.File(sys.argv[1])['parameters/provenance/resumes']))",
        &[term.to_str().unwrap()],
    );
    assert_eq!(resumes.trim(), "1", "one resume is recorded");
}

#[test]
fn sigkill_at_random_moments_then_resume_from_what_survived() {
    let tmp = tempdir();
    let dir = tmp.path();
    // Checkpoints every 3 steps: a kill often lands in the middle of one.
    let s = write_scenario(
        dir,
        "k.toml",
        &block("fcc", "cosserat", false, "40 us")
            .replace("layers = [6, 6, 8]", "layers = [12, 12, 12]"),
    );
    let full = dir.join("full.h5");
    run_through(&s, &full, "uninterrupted");
    let mut seed = std::process::id() as u64 ^ 0x9e37_79b9_7f4a_7c15;
    let mut resumed = 0;
    for trial in 0..6 {
        let out = dir.join(format!("kill{trial}.h5"));
        let ckpt = dir.join(format!("kill{trial}.checkpoint.h5"));
        let mut child = mdca_run(&s)
            .arg("-o")
            .arg(&out)
            .args(["-q", "-j", "2", "--checkpoint-every", "0.25 us"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start mdca");
        let t0 = Instant::now();
        while !ckpt.exists() && t0.elapsed() < Duration::from_secs(60) {
            sleep(Duration::from_millis(5));
        }
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        sleep(Duration::from_millis(50 + (seed >> 33) % 700));
        let _ = child.kill();
        let _ = child.wait();
        if !ckpt.exists() {
            continue;
        }
        resume(&s, &ckpt, &format!("resume after SIGKILL, trial {trial}"));
        assert_same(&full, &out, &format!("SIGKILL trial {trial}"));
        resumed += 1;
    }
    assert!(
        resumed >= 4,
        "only {resumed} of 6 killed runs had a checkpoint"
    );
}

#[test]
fn a_scenario_that_differs_from_its_checkpoint_is_refused() {
    let tmp = tempdir();
    let dir = tmp.path();
    let s = write_scenario(dir, "b.toml", &block("cubic", "independent", false, "1 us"));
    let out = dir.join("b.h5");
    let ckpt = dir.join("b.ckpt.h5");
    ok(
        mdca_run(&s)
            .arg("-o")
            .arg(&out)
            .args(["-q", "--checkpoint"])
            .arg(&ckpt),
        "first part",
    );
    let before = (fs::read(&out).unwrap(), fs::read(&ckpt).unwrap());
    for (sets, key) in [
        (
            vec!["material.density=\"7900 kg/m3\""],
            "`material.density`",
        ),
        (vec!["rotation.mode=\"averaged\""], "`rotation.mode`"),
        (vec!["output.interval=\"0.3 us\""], "`output.interval`"),
        (vec!["time.courant=0.1"], "`time.courant`"),
    ] {
        let mut cmd = mdca();
        cmd.arg("run").arg(&s).arg("--resume").arg(&ckpt);
        for x in &sets {
            cmd.args(["--set", x]);
        }
        let o = run(&mut cmd);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {}", describe(&o));
        let err = text(&o.stderr);
        assert!(err.contains("does not match the checkpoint"), "{err}");
        assert!(
            err.contains(key),
            "{sets:?}: the message names {key}: {err}"
        );
    }
    // An end before the checkpoint, and a checkpoint of another run's file.
    let o = run(mdca_run(&s)
        .args(["--set", "time.end=\"0.5 us\"", "--resume"])
        .arg(&ckpt));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(text(&o.stderr).contains("time.end"), "{}", describe(&o));
    let other = dir.join("other.h5");
    ok(
        mdca().arg("run").arg(&s).arg("-o").arg(&other).arg("-q"),
        "other run",
    );
    let o = run(mdca_run(&s)
        .arg("-o")
        .arg(&other)
        .arg("--resume")
        .arg(&ckpt));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(text(&o.stderr).contains("another run"), "{}", describe(&o));
    let o = run(mdca_run(&s).arg("--resume").arg(dir.join("none.h5")));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    let o = run(mdca().arg("run").arg(&s).arg("--resume").arg(&s));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(
        text(&o.stderr).contains("not an HDF5 file"),
        "{}",
        describe(&o)
    );
    assert_eq!(
        (fs::read(&out).unwrap(), fs::read(&ckpt).unwrap()),
        before,
        "a refused resume wrote to the output or the checkpoint"
    );
    // A checkpoint of a build that stores the model in another order (its layout hash).
    let other_build = dir.join("other_build.h5");
    fs::copy(&ckpt, &other_build).unwrap();
    python(
        "import h5py, sys; h5py.File(sys.argv[1], 'r+').attrs['layout_hash'] = '0123456789abcdef'",
        &[other_build.to_str().unwrap()],
    );
    let o = run(mdca_run(&s).arg("--resume").arg(&other_build));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(
        text(&o.stderr).contains("another order"),
        "{}",
        describe(&o)
    );
    assert_eq!(fs::read(&out).unwrap(), before.0, "the output was touched");
}

#[test]
fn a_finished_run_is_extended_by_a_later_end_time() {
    let tmp = tempdir();
    let dir = tmp.path();
    // 2 us is on the frame grid (0.4 us) and the diagram grid (0.15 us × k is not, but the
    // last step of a run is always sampled, so the extension starts from the same samples
    // only when the end is on both grids): 1.2 us is on both.
    let s = write_scenario(dir, "e.toml", &block("cubic", "averaged", false, "2.4 us"));
    let full = dir.join("full.h5");
    ok(
        mdca().arg("run").arg(&s).arg("-o").arg(&full).arg("-q"),
        "uninterrupted",
    );
    let short = dir.join("short.h5");
    ok(
        mdca().arg("run").arg(&s).arg("-o").arg(&short).args([
            "-q",
            "--set",
            "time.end=\"1.2 us\"",
            "--checkpoint-wall",
            "1 h",
        ]),
        "short run",
    );
    ok(
        mdca_run(&s)
            .args(["-q", "--resume"])
            .arg(dir.join("short.checkpoint.h5")),
        "extension",
    );
    assert_same(&full, &short, "extended run");
}

/// examples/slurm/requeue_lamb.sh under a stand-in for SLURM: SIGUSR1 to the batch shell
/// (what `--signal=B:USR1@120` does) makes mdca checkpoint and exit 75, the script requeues
/// the job (a stub `scontrol` records it), and its next start resumes to the end.
#[test]
fn the_slurm_requeue_example_resumes_after_the_warning_signal() {
    let tmp = tempdir();
    let dir = tmp.path();
    let bin = dir.join("bin");
    fs::create_dir(&bin).unwrap();
    let log = dir.join("requeued");
    fs::write(
        bin.join("scontrol"),
        format!("#!/bin/sh\necho \"scontrol $*\" >> '{}'\n", log.display()),
    )
    .unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_mdca"), bin.join("mdca")).unwrap();
    Command::new("chmod")
        .arg("+x")
        .arg(bin.join("scontrol"))
        .status()
        .unwrap();
    let s = write_scenario(
        dir,
        "long.toml",
        &block("cubic", "independent", false, "300 us")
            .replace("layers = [9, 9, 12]", "layers = [24, 24, 24]"),
    );
    let script = root().join("examples/slurm/requeue_lamb.sh");
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let job = |dir: &Path| {
        let mut c = Command::new("bash");
        c.arg(&script)
            .current_dir(dir)
            .env("PATH", &path)
            .env("SLURM_JOB_ID", "42")
            .env("SLURM_CPUS_PER_TASK", "2")
            .env("SCENARIO", &s)
            .env("OUT", "runs/lamb.h5");
        c
    };
    let first = job(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the job script");
    let ckpt = dir.join("runs/lamb.checkpoint.h5");
    let out = dir.join("runs/lamb.h5");
    let t0 = Instant::now();
    while !out.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no output after 60 s"
        );
        sleep(Duration::from_millis(20));
    }
    sleep(Duration::from_millis(1000));
    kill("-USR1", first.id());
    let o = first.wait_with_output().expect("wait");
    assert_eq!(o.status.code(), Some(75), "first job: {}", describe(&o));
    assert!(ckpt.exists(), "no checkpoint");
    assert_eq!(
        fs::read_to_string(&log).unwrap_or_default().trim(),
        "scontrol requeue 42"
    );
    let o = run(&mut job(dir));
    assert!(o.status.success(), "requeued job: {}", describe(&o));
    let full = dir.join("full.h5");
    run_through(&s, &full, "uninterrupted");
    assert_same(&full, &out, "requeued run");
    assert_eq!(status_of(&out), "completed");
}

/// The issue's acceptance case: the paper's Lamb scenario at d = 5 mm (125 000 automata,
/// 238 steps), stopped by SIGTERM halfway and resumed, and killed by SIGKILL and resumed from
/// its last checkpoint, each with another thread count; both files equal the uninterrupted
/// one, dataset for dataset.
#[test]
fn lamb_at_5_mm_resumed_after_sigterm_and_sigkill_is_bit_identical() {
    let tmp = tempdir();
    let dir = tmp.path();
    let lamb = root().join("scenarios/lamb.toml");
    let coarse = ["--set", "specimen.size=\"5 mm\""];
    let full = dir.join("full.h5");
    ok(
        mdca()
            .arg("run")
            .arg(&lamb)
            .args(coarse)
            .arg("-o")
            .arg(&full)
            .args(["-q", "-j", "2"]),
        "uninterrupted Lamb",
    );
    // SIGTERM as soon as the checkpoint at 20 us (half the run) is on disk.
    let term = dir.join("term.h5");
    let ckpt = dir.join("term.checkpoint.h5");
    let child = spawn_until(
        mdca_run(&lamb)
            .args(coarse)
            .arg("-o")
            .arg(&term)
            .args(["-q", "-j", "2", "--checkpoint-every", "20 us"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
        &ckpt,
        300,
    );
    kill("-TERM", child.id());
    let o = child.wait_with_output().expect("wait");
    assert_eq!(o.status.code(), Some(75), "SIGTERM: {}", describe(&o));
    let steps = python(
        "import h5py, sys; print(h5py.File(sys.argv[1])['parameters/derived/steps'][()])",
        &[term.to_str().unwrap()],
    );
    let total: u64 = steps.trim().parse().unwrap();
    let err = text(&o.stderr);
    let at = err
        .split("interrupted by SIGTERM at step ")
        .nth(1)
        .and_then(|r| r.split(';').next())
        .and_then(|n| n.parse::<u64>().ok())
        .unwrap_or_else(|| panic!("no step in: {err}"));
    assert!(
        at >= total / 2 && at < total,
        "stopped at step {at} of {total}, not in the second half"
    );
    ok(
        mdca()
            .arg("run")
            .arg(&lamb)
            .args(coarse)
            .args(["-q", "-j", "1", "--resume"])
            .arg(&ckpt),
        "resume after SIGTERM",
    );
    assert_same(&full, &term, "Lamb, SIGTERM halfway");
    // SIGKILL some time after the first of the checkpoints every 5 us.
    let kill9 = dir.join("kill.h5");
    let ckpt = dir.join("kill.checkpoint.h5");
    let mut child = spawn_until(
        mdca_run(&lamb)
            .args(coarse)
            .arg("-o")
            .arg(&kill9)
            .args(["-q", "-j", "2", "--checkpoint-every", "5 us"])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
        &ckpt,
        300,
    );
    sleep(Duration::from_millis(1500));
    let _ = child.kill();
    let _ = child.wait();
    ok(
        mdca()
            .arg("run")
            .arg(&lamb)
            .args(coarse)
            .args(["-q", "-j", "1", "--resume"])
            .arg(&ckpt),
        "resume after SIGKILL",
    );
    assert_same(&full, &kill9, "Lamb, SIGKILL");
}

/// Reads a live file in SWMR mode for up to 5 s: the frame count must grow and the last
/// frame be finite. argv = file.
const WATCH_LIVE: &str = r#"
import sys, time, h5py, numpy as np
f = h5py.File(sys.argv[1], "r", swmr=True)
step = f["particles/automata/position/step"]
pos = f["particles/automata/position/value"]
seen = []
t0 = time.time()
while time.time() - t0 < 5 and len(set(seen)) < 4:
    step.refresh(); pos.refresh()
    n = step.shape[0]
    seen.append(n)
    if n:
        assert np.isfinite(pos[n - 1]).all(), f"frame {n - 1} not finite"
    time.sleep(0.1)
assert seen == sorted(seen) and len(set(seen)) >= 2, f"frame counts seen: {seen}"
print(seen)
"#;

/// `output.live = true`: a second process reads the file with h5py while the run writes it
/// and sees the frames grow; a live run killed with SIGKILL resumes (mdca clears the flags a
/// killed SWMR writer leaves) and its file then equals that of a run that was not live.
#[test]
fn a_live_file_is_read_by_h5py_while_the_run_writes_it() {
    let tmp = tempdir();
    let dir = tmp.path();
    let s = write_scenario(
        dir,
        "live.toml",
        &block("cubic", "independent", false, "200 us")
            .replace("layers = [9, 9, 12]", "layers = [24, 24, 24]"),
    );
    let live = dir.join("live.h5");
    let ckpt = dir.join("live.checkpoint.h5");
    let mut child = spawn_until(
        mdca_run(&s)
            .arg("-o")
            .arg(&live)
            .args(["-q", "-j", "2", "--set", "output.live=true"])
            .args(["--checkpoint-every", "1 us"])
            .stdout(Stdio::null())
            .stderr(Stdio::null()),
        &live,
        60,
    );
    eprintln!(
        "frames seen: {}",
        python(WATCH_LIVE, &[live.to_str().unwrap()])
    );
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the reader was done; make it longer"
    );
    let _ = child.kill();
    let _ = child.wait();
    ok(
        mdca_run(&s)
            .args(["-q", "-j", "1", "--set", "output.live=true", "--resume"])
            .arg(&ckpt),
        "resume of a killed live run",
    );
    assert_eq!(status_of(&live), "completed");
    let full = dir.join("full.h5");
    run_through(&s, &full, "uninterrupted, not live");
    // The scenario texts differ by the override of output.live.
    assert_same_but(
        &full,
        &live,
        &["parameters/overrides", "parameters/scenario_effective"],
        "live, killed and resumed",
    );
}

/// A kill in the middle of a checkpoint write, made certain: the process kills itself when
/// the new checkpoint is complete under its temporary name and not yet renamed
/// (`MDCA_TEST_KILL_IN_CHECKPOINT`). The previous checkpoint must stand, and the run resumes
/// from it to the uninterrupted file.
#[test]
fn a_kill_during_a_checkpoint_write_leaves_the_previous_one() {
    let tmp = tempdir();
    let dir = tmp.path();
    let s = write_scenario(dir, "w.toml", &block("fcc", "independent", true, "3 us"));
    let full = dir.join("full.h5");
    run_through(&s, &full, "uninterrupted");
    let out = dir.join("w.h5");
    let ckpt = dir.join("w.checkpoint.h5");
    // Checkpoints every 3 steps (0.25 us); killed in the one at step 15 or later.
    let o = run(mdca_run(&s)
        .arg("-o")
        .arg(&out)
        .args(["-q", "-j", "2", "--checkpoint-every", "0.25 us"])
        .env("MDCA_TEST_KILL_IN_CHECKPOINT", "15"));
    assert_eq!(o.status.code(), None, "not killed: {}", describe(&o));
    let leftovers: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect();
    assert_eq!(
        leftovers.len(),
        1,
        "the killed write's temporary file: {leftovers:?}"
    );
    let step = python(
        "import h5py, sys; print(h5py.File(sys.argv[1]).attrs['step'])",
        &[ckpt.to_str().unwrap()],
    );
    assert_eq!(step.trim(), "12", "the checkpoint before the killed one");
    resume(&s, &ckpt, "resume");
    assert_same(&full, &out, "killed during a checkpoint write");
}
