//! Helpers shared by the end-to-end tests of the `mdca` binary (tests/cli*.rs).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::thread::sleep;
use std::time::{Duration, Instant};

pub fn mdca() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mdca"));
    // A panic would print a backtrace, which the bad-input test looks for.
    c.env("RUST_BACKTRACE", "1");
    c
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn scenario(name: &str) -> PathBuf {
    root().join("scenarios").join(name)
}

pub fn run(cmd: &mut Command) -> Output {
    cmd.output().expect("cannot start mdca")
}

pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

pub fn describe(o: &Output) -> String {
    format!(
        "exit {:?}\n--- stdout ---\n{}\n--- stderr ---\n{}",
        o.status.code(),
        text(&o.stdout),
        text(&o.stderr)
    )
}

pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("cannot create a temporary directory")
}

/// Fail unless python3 can import h5py and numpy.
pub fn require_h5py() {
    let o = Command::new("python3")
        .args(["-c", "import h5py, numpy"])
        .output();
    match o {
        Err(e) => panic!(
            "python3 is needed for the H5MD checks but cannot be started ({e}); \
             install Python 3 and run `pip install h5py numpy`"
        ),
        Ok(o) if !o.status.success() => panic!(
            "python3 cannot import h5py/numpy, needed for the H5MD checks; \
             run `pip install h5py numpy`\n{}",
            text(&o.stderr)
        ),
        Ok(_) => {}
    }
}

/// Run an inline h5py script with arguments; panic with its output unless it exits 0.
pub fn python(script: &str, args: &[&str]) -> String {
    require_h5py();
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("cannot start python3");
    assert!(o.status.success(), "h5py check failed: {}", describe(&o));
    text(&o.stdout)
}

/// Kills the child on drop so a failed assertion leaves no run behind.
pub struct Running(pub Option<Child>);

impl Running {
    pub fn pid(&self) -> u32 {
        self.0.as_ref().unwrap().id()
    }
    pub fn wait(mut self) -> Output {
        self.0
            .take()
            .unwrap()
            .wait_with_output()
            .expect("wait mdca")
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub fn kill(signal: &str, pid: u32) {
    let s = Command::new("kill")
        .arg(signal)
        .arg(pid.to_string())
        .status()
        .expect("cannot run `kill`");
    assert!(s.success(), "kill {signal} {pid} failed");
}

/// A run of ~110k automata for 60 us (tens of seconds, longer than any test waits), with
/// extra `--set` overrides; returns once the output file exists and 2 s have passed.
pub fn start_long_run_of(name: &str, out: &Path, sets: &[&str]) -> Running {
    let mut cmd = mdca();
    cmd.arg("run")
        .arg(scenario(name))
        .arg("-o")
        .arg(out)
        .arg("--quiet")
        .args(["--set", "specimen.layers=[48,48,48]"])
        .args(["--set", "time.end=\"60 us\""])
        .args(["--set", "output.interval=\"1 us\""]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cannot start mdca");
    let mut r = Running(Some(child));
    // The file appears once the run is set up (after the signal handler is installed).
    let t0 = Instant::now();
    while !out.exists() {
        if let Ok(Some(s)) = r.0.as_mut().unwrap().try_wait() {
            panic!("mdca ended before writing: {s}: {}", describe(&r.wait()));
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no output file after 60 s"
        );
        sleep(Duration::from_millis(20));
    }
    sleep(Duration::from_millis(2000));
    r
}
