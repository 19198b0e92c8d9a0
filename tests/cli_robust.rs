//! The `mdca` binary in a hostile environment (issue 8): a closed or full stdout/stderr,
//! scenario files that are not files, output paths that cannot be written, two runs on one
//! output, `--force` on what mdca did not write, a full disk, an absurd thread count.
//! The h5py checks need `python3` with `h5py` and `numpy`, like tests/cli.rs.

mod cli_common;

use cli_common::*;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn dev_full() -> Stdio {
    fs::File::options()
        .write(true)
        .open("/dev/full")
        .expect("open /dev/full")
        .into()
}

fn assert_no_panic(o: &Output) {
    let err = text(&o.stderr);
    assert!(
        !err.contains("panicked") && o.status.code() != Some(101),
        "{}",
        describe(o)
    );
}

/// Exit 2, a single line on stderr that contains every fragment, no panic.
fn assert_refused(o: &Output, fragments: &[&str]) {
    assert_eq!(o.status.code(), Some(2), "{}", describe(o));
    assert_no_panic(o);
    let err = text(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    for f in fragments {
        assert!(err.contains(f), "stderr lacks `{f}`: {err}");
    }
}

fn quick_run(out: &Path) -> Command {
    let mut c = mdca();
    c.arg("run")
        .arg(scenario("quick.toml"))
        .arg("-o")
        .arg(out)
        .arg("--quiet");
    c
}

#[test]
fn full_or_closed_stdout_and_stderr_do_not_panic() {
    let bad = root().join("tests/bad/typo_key.toml");
    let o = run(mdca().arg("check").arg(&bad).stderr(dev_full()));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    let o = run(mdca()
        .arg("check")
        .arg(scenario("quick.toml"))
        .stdout(dev_full()));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert_no_panic(&o);

    // A good run with its report going nowhere still succeeds and writes its file.
    let tmp = tempdir();
    let out = tmp.path().join("a.h5");
    let o = run(mdca()
        .arg("run")
        .arg(scenario("quick.toml"))
        .arg("-o")
        .arg(&out)
        .stdout(dev_full())
        .stderr(dev_full()));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert!(out.exists());

    // A bad input with stderr full still exits 2.
    let o = run(mdca()
        .arg("run")
        .arg(&bad)
        .current_dir(tmp.path())
        .stderr(dev_full()));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));

    // A closed pipe (EPIPE) on stdout.
    let out = tmp.path().join("b.h5");
    let mut child = mdca()
        .arg("run")
        .arg(scenario("quick.toml"))
        .arg("-o")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start mdca");
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("wait");
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
}

#[test]
fn scenario_files_that_are_not_files() {
    let tmp = tempdir();
    let start = Instant::now();
    let o = run(mdca().args(["check", "/dev/zero"]));
    assert_refused(&o, &["/dev/zero", "device"]);
    assert!(start.elapsed() < Duration::from_secs(10));
    let o = run(mdca().args(["check", "-"]).current_dir(tmp.path()));
    assert_refused(&o, &["standard input"]);
    let o = run(mdca().arg("run").arg(tmp.path()));
    assert_refused(&o, &["is a folder"]);

    // Over 16 MiB: a comment line repeated.
    let big = tmp.path().join("big.toml");
    let mut text = fs::read_to_string(scenario("quick.toml")).unwrap();
    let line = format!("# {}\n", "x".repeat(1000));
    while text.len() <= 16 << 20 {
        text.push_str(&line);
    }
    fs::write(&big, text).unwrap();
    let o = run(mdca().arg("check").arg(&big));
    assert_refused(&o, &["larger than 16 MiB"]);
    assert_eq!(entries(tmp.path()), vec!["big.toml".to_string()]);
}

#[test]
fn absurd_thread_count_is_refused_at_once() {
    let tmp = tempdir();
    let start = Instant::now();
    let o = run(quick_run(&tmp.path().join("a.h5")).args(["-j", "100000"]));
    assert_refused(&o, &["-j/--threads 100000", "at most"]);
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "took {:?}",
        start.elapsed()
    );
    assert!(entries(tmp.path()).is_empty());
}

#[test]
fn a_process_grid_that_does_not_fit_the_run_is_refused() {
    let tmp = tempdir();
    let out = tmp.path().join("g.h5");
    for (grid, fragments) in [
        ("2x1x1", &["--grid 2x1x1", "2 ranks", "1 MPI ranks"][..]),
        ("2x2", &["--grid", "\"2x2\"", "PXxPYxPZ"][..]),
        ("0x1x1", &["--grid", "\"0x1x1\""][..]),
    ] {
        let o = run(quick_run(&out).args(["--grid", grid]));
        assert_refused(&o, fragments);
        assert!(entries(tmp.path()).is_empty(), "--grid {grid} left a file");
    }
    // One process is the grid 1x1x1, and a bisection of one rank.
    for grid in ["1x1x1", "bisection"] {
        let o = run(quick_run(&out).args(["--grid", grid, "--set", "time.end=\"1 us\""]));
        assert_eq!(o.status.code(), Some(0), "--grid {grid}: {}", describe(&o));
        fs::remove_file(&out).unwrap();
    }
}

#[test]
fn output_path_problems_are_found_before_the_build() {
    let tmp = tempdir();
    let dir = tmp.path();
    fs::create_dir(dir.join("adir")).unwrap();
    std::os::unix::fs::symlink("nowhere.h5", dir.join("dangling.h5")).unwrap();
    // This scenario fails only when the lattice is built (a probe point outside the body),
    // so each output problem must be reported first.
    let late = |out: &str| {
        let mut c = mdca();
        c.arg("run")
            .arg(scenario("quick_probes.toml"))
            .args(["--set", "specimen.layers=[8,8,8]", "-o", out])
            .current_dir(dir);
        run(&mut c)
    };
    for (out, want) in [
        ("adir", "is a folder"),
        ("newdir/", "names a folder"),
        ("/proc/x.h5", "cannot create a file in `/proc`"),
        ("dangling.h5", "dangling symbolic link"),
        ("missing/x.h5", "the folder `missing`"),
    ] {
        let o = late(out);
        assert_refused(&o, &[&format!("-o/--output `{out}`"), want]);
        assert!(!text(&o.stderr).contains("output.file"), "{}", describe(&o));
    }
    assert_eq!(entries(dir), vec!["adir".to_string(), "dangling.h5".into()]);
    assert!(entries(&dir.join("adir")).is_empty());

    // A NUL in the scenario's output.file: refused by check and run, against that key.
    let quick = fs::read_to_string(scenario("quick.toml")).unwrap();
    let nul = dir.join("nul.toml");
    fs::write(
        &nul,
        quick.replace("file = \"quick.h5\"", "file = \"a\\u0000b.h5\""),
    )
    .unwrap();
    for cmd in ["check", "run"] {
        let o = run(mdca().arg(cmd).arg(&nul).current_dir(dir));
        assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
        assert_no_panic(&o);
        let err = text(&o.stderr);
        assert!(
            err.contains("`output.file`") && err.contains("NUL"),
            "{err}"
        );
    }
}

#[test]
fn two_runs_on_one_output_one_is_refused() {
    require_h5py();
    let tmp = tempdir();
    let out = tmp.path().join("same.h5");
    let spawn = || {
        quick_run(&out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start mdca")
    };
    let (a, b) = (spawn(), spawn());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let mut codes = [a.status.code(), b.status.code()];
    codes.sort();
    assert_eq!(
        codes,
        [Some(0), Some(2)],
        "{}\n{}",
        describe(&a),
        describe(&b)
    );
    let loser = if a.status.code() == Some(2) { &a } else { &b };
    assert!(
        text(&loser.stderr).contains("--force"),
        "{}",
        describe(loser)
    );
    // The winner's file and its XDMF sidecar.
    assert_eq!(
        entries(tmp.path()),
        vec!["same.h5".to_string(), "same.xdmf".into()]
    );
    let s = python(
        "import h5py, sys; print(h5py.File(sys.argv[1])['parameters'].attrs['status'])",
        &[out.to_str().unwrap()],
    );
    assert_eq!(s.trim(), "completed");
}

#[test]
fn force_replaces_only_an_output_file_of_mdca() {
    let tmp = tempdir();
    let dir = tmp.path();
    let forced = |out: &Path| run(quick_run(out).arg("--force"));

    // Not regular files: a device node (a copy of /dev/null, if mknod is allowed), a FIFO,
    // a folder.
    let node = dir.join("null.h5");
    let fifo = dir.join("fifo.h5");
    let made_node = Command::new("mknod")
        .arg(&node)
        .args(["c", "1", "3"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let mut specials = vec![fifo.clone()];
    if made_node {
        specials.push(node.clone());
    } else {
        eprintln!("note: mknod not permitted; the device-node case is skipped");
    }
    for p in &specials {
        let o = forced(p);
        assert_refused(&o, &["not a regular file"]);
        let kind = fs::symlink_metadata(p).unwrap().file_type();
        assert!(!kind.is_file(), "{} was replaced", p.display());
    }
    let adir = dir.join("adir.h5");
    fs::create_dir(&adir).unwrap();
    assert_refused(&forced(&adir), &["is a folder"]);
    assert!(adir.is_dir());

    // A file mdca did not write, and a link to a file mdca did write.
    let notes = dir.join("notes.h5");
    fs::write(&notes, "precious\n").unwrap();
    assert_refused(&forced(&notes), &["not an HDF5 file", "--force"]);
    assert_eq!(fs::read_to_string(&notes).unwrap(), "precious\n");
    let good = dir.join("good.h5");
    let o = run(&mut quick_run(&good));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let link = dir.join("link.h5");
    std::os::unix::fs::symlink(&good, &link).unwrap();
    let before = fs::read(&good).unwrap();
    assert_refused(&forced(&link), &["symbolic link"]);
    assert!(
        fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );

    // A late bad input with --force keeps the previous result.
    let o = run(mdca()
        .arg("run")
        .arg(root().join("tests/bad/unstable_dt.toml"))
        .arg("-o")
        .arg(&good)
        .arg("--force"));
    assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
    assert!(
        fs::read(&good).unwrap() == before,
        "the refused run changed the file"
    );

    // An output file of mdca, and an empty file, may be replaced.
    let o = forced(&good);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let empty = dir.join("empty.h5");
    fs::write(&empty, "").unwrap();
    let o = forced(&empty);
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert!(fs::metadata(&empty).unwrap().len() > 0);

    // The replaced files come with their XDMF sidecars.
    let mut want: Vec<String> = [
        "adir.h5",
        "empty.h5",
        "empty.xdmf",
        "fifo.h5",
        "good.h5",
        "good.xdmf",
        "link.h5",
        "notes.h5",
    ]
    .map(String::from)
    .to_vec();
    if made_node {
        want.push("null.h5".into());
        want.sort();
    }
    assert_eq!(entries(dir), want, "temporary files left behind");
}

/// A tmpfs of the given size mounted on a fresh folder, unmounted on drop.
struct Tmpfs {
    path: PathBuf,
    _dir: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(kib: u64) -> Option<Tmpfs> {
        let dir = tempdir();
        let path = dir.path().join("disk");
        fs::create_dir(&path).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
            .arg(&path)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(Tmpfs { path, _dir: dir })
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.path).status();
    }
}

/// The file of a run stopped by a full disk: status "failed", every time series of the same
/// length (the frames reported), every value readable and finite.
const CHECK_FULL: &str = r#"
import sys, h5py, numpy as np
path, frames = sys.argv[1], int(sys.argv[2])
f = h5py.File(path, "r")
p = f["parameters"]
assert p.attrs["status"] == "failed", p.attrs["status"]
assert "no space left on device" in p.attrs["status_message"], p.attrs["status_message"]
g = f["particles/automata"]
assert g["position/step"].shape == (frames,), g["position/step"].shape
for k in g:
    if isinstance(g[k], h5py.Group) and "value" in g[k]:
        v = g[k]["value"]
        assert v.shape[0] == frames, (k, v.shape, frames)
        assert np.isfinite(v[()]).all(), k
samples = {}
for o in f["observables"]:
    grp = f["observables"][o]
    if "value" in grp:
        assert grp["value"].shape[0] == frames, (o, grp["value"].shape)
        continue
    lens = set()
    for k in grp:
        if isinstance(grp[k], h5py.Group) and "value" in grp[k]:
            lens.add(grp[k]["value"].shape[0])
            lens.add(grp[k]["step"].shape[0])
            assert np.isfinite(grp[k]["value"][()]).all(), (o, k)
    assert len(lens) <= 1, (o, lens)
    samples[o] = lens.pop() if lens else 0
print(f"{path}: {frames} frames kept, series {samples}")
"#;

fn full_disk_case(name: &str, kib: u64) {
    let Some(disk) = Tmpfs::mount(kib) else {
        eprintln!("note: mounting a tmpfs is not permitted here; the full-disk test is skipped");
        return;
    };
    let out = disk.path.join("out.h5");
    let o = run(mdca()
        .arg("run")
        .arg(scenario(name))
        .arg("-o")
        .arg(&out)
        .arg("--quiet"));
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert_no_panic(&o);
    let err = text(&o.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    let step = err
        .split(&format!(
            "no space left on device writing {} at step ",
            out.display()
        ))
        .nth(1)
        .and_then(|r| r.split(';').next())
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or_else(|| panic!("no step in: {err}"));
    assert!(step > 0, "the disk was full at the start: {err}");
    let frames = if err.contains("the frame completed before is kept") {
        1
    } else {
        err.split("the ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|s| s.parse::<u64>().ok())
            .unwrap_or_else(|| panic!("no frame count in: {err}"))
    };
    eprintln!(
        "{}",
        python(CHECK_FULL, &[out.to_str().unwrap(), &frames.to_string()])
    );
    // No temporary file: the output and its XDMF sidecars (the probes' one only if the disk
    // had room for it once the reserve was given back).
    let left = entries(&disk.path);
    let without_probes: Vec<&String> = left.iter().filter(|n| *n != "out.probes.xdmf").collect();
    assert_eq!(without_probes, ["out.h5", "out.xdmf"], "{left:?}");
}

#[test]
fn full_disk_keeps_the_completed_frames() {
    require_h5py();
    // quick: 663 kB a frame after about 1.2 MB of constants; quick_probes: 2.3 MB a frame.
    full_disk_case("quick.toml", 4096);
    full_disk_case("quick_probes.toml", 11000);
}

#[test]
fn full_disk_at_the_start_leaves_nothing() {
    let Some(disk) = Tmpfs::mount(300) else {
        eprintln!("note: mounting a tmpfs is not permitted here; the full-disk test is skipped");
        return;
    };
    let out = disk.path.join("out.h5");
    for _ in 0..2 {
        let o = run(&mut quick_run(&out));
        assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
        assert_no_panic(&o);
        let err = text(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
        assert!(
            err.contains("no space left on device writing") && err.contains("at step 0"),
            "{err}"
        );
        // Nothing that would block the next run.
        assert!(entries(&disk.path).is_empty(), "{:?}", entries(&disk.path));
    }
}

#[test]
fn a_run_killed_before_its_first_frame_leaves_a_file_that_the_next_run_removes() {
    let tmp = tempdir();
    let out = tmp.path().join("k.h5");
    // A model of 10^6 automata takes seconds to build: killed once its temporary file is
    // there, long before the first frame.
    let mut big = mdca()
        .arg("run")
        .arg(scenario("lamb.toml"))
        .arg("-o")
        .arg(&out)
        .args(["--quiet", "-j", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("cannot start mdca");
    let started = Instant::now();
    while entries(tmp.path()).is_empty() && started.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(20));
    }
    big.kill().unwrap();
    big.wait().unwrap();
    let left = entries(tmp.path());
    let stale = match &left[..] {
        [one] if one.starts_with(".k.h5.partial-") => one.clone(),
        _ => panic!("not one temporary file after the kill: {left:?}"),
    };
    // ".k.h5.partial-<host>-<pid>": files of the same host for a live process, of another
    // host, and of another output stay.
    let of_host = stale
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .to_string();
    let mut alive = Command::new("sleep").arg("30").spawn().unwrap();
    let kept = [
        format!("{of_host}{}", alive.id()),
        ".k.h5.partial-elsewhere-1".to_string(),
        format!(".other.h5{}", &of_host[".k.h5".len()..]) + &big.id().to_string(),
    ];
    for k in &kept {
        fs::write(tmp.path().join(k), b"").unwrap();
    }
    // A file of an ended process that a process holds a lock on (as HDF5 locks the files
    // it writes) stays too: a writer in another PID namespace of this host.
    let mut ended = Command::new("true").spawn().unwrap();
    ended.wait().unwrap();
    let locked_name = format!("{of_host}{}", ended.id());
    let locked = fs::File::create(tmp.path().join(&locked_name)).unwrap();
    locked.lock().unwrap();
    let o = run(quick_run(&out).args(["--set", "time.end=\"1 us\""]));
    drop(locked);
    alive.kill().unwrap();
    alive.wait().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let said = text(&o.stderr);
    assert!(
        said.contains(&format!("removed {}", tmp.path().join(&stale).display())),
        "{said}"
    );
    let after = entries(tmp.path());
    assert!(!after.contains(&stale), "{after:?}");
    for k in kept.iter().chain([&locked_name]) {
        assert!(after.contains(k), "{k} was removed: {after:?}");
    }
    assert!(after.contains(&"k.h5".to_string()), "{after:?}");
}
