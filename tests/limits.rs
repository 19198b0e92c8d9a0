//! Limits on counts and memory (issue items 1, 2, 3, 19, 20): absurd layer and probe counts
//! are refused with exit 2 before anything is allocated, the memory estimate matches the
//! built state and refuses what the machine cannot hold, probes and loads are located in
//! O(1), and the output-size estimate of many small probes is true.

mod cli_common;

use cli_common::*;
use mdca::lattice::Lattice;
use mdca::scenario::{ScenarioText, Setup};
use mdca::system::{DampingStore, MemoryLimit, System};
use std::time::{Duration, Instant};

/// `mdca check` with overrides: exit code and stderr.
fn check(file: &std::path::Path, set: &[&str]) -> (Option<i32>, String, Duration) {
    let mut c = mdca();
    c.arg("check").arg(file);
    for s in set {
        c.arg("--set").arg(s);
    }
    let t0 = Instant::now();
    let o = run(&mut c);
    (o.status.code(), text(&o.stderr), t0.elapsed())
}

fn assert_refused(file: &std::path::Path, set: &[&str], fragments: &[&str]) -> String {
    let (code, err, _) = check(file, set);
    assert_eq!(code, Some(2), "{set:?}: {err}");
    assert!(!err.contains("panicked"), "{set:?}: {err}");
    for f in fragments {
        assert!(err.contains(f), "{set:?}: `{f}` missing from: {err}");
    }
    err
}

fn setup_of(name: &str, set: &[&str]) -> Setup {
    let original = std::fs::read_to_string(scenario(name)).unwrap();
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    ScenarioText::new(original, &set).unwrap().setup().unwrap()
}

#[test]
fn overflowing_layer_counts_are_refused() {
    let quick = scenario("quick.toml");
    for layers in [
        "[4294967296,4294967296,2]",
        "[2097152,2097152,4194304]",
        "[9223372036854775807,8,8]",
        "[40000,40000,40000]",
    ] {
        assert_refused(
            &quick,
            &[&format!("specimen.layers={layers}")],
            &["specimen.layers", "lattice nodes"],
        );
    }
    assert_refused(
        &scenario("quick_2d.toml"),
        &["specimen.layers=[4294967296,4294967296]"],
        &["specimen.layers"],
    );
    // An extent of 1e308 m: infinitely many layers.
    let tmp = tempdir();
    let text = std::fs::read_to_string(scenario("quick_2d.toml"))
        .unwrap()
        .replace("layers = [48, 28]", "extent = [\"1e308 m\", \"1e308 m\"]");
    let file = tmp.path().join("huge_extent.toml");
    std::fs::write(&file, text).unwrap();
    let err = assert_refused(&file, &[], &["specimen.extent[0]"]);
    assert!(err.lines().all(|l| l.len() < 300), "{err}");
}

#[test]
fn huge_probe_counts_are_refused_before_allocating() {
    let file = scenario("quick_probes.toml");
    for n in ["9223372036854775807", "1000000000000", "10000001"] {
        assert_refused(
            &file,
            &[&format!("probe[3].n={n}")],
            &["probe[3].n", "points"],
        );
    }
}

#[test]
fn a_specimen_too_large_for_the_memory_is_refused_at_once() {
    // 500^3 automata need about 60 GB; on a machine with more, 1000^3 need about 500 GB.
    let mut layers = "[500,500,500]";
    let s = setup_of("quick.toml", &[&format!("specimen.layers={layers}")]);
    if let Some((avail, _)) = mdca::system::available_memory()
        && avail > s.memory_estimate().peak
    {
        layers = "[1000,1000,1000]";
    }
    let (code, err, t) = check(
        &scenario("quick.toml"),
        &[&format!("specimen.layers={layers}")],
    );
    assert_eq!(code, Some(2), "{err}");
    for f in [
        "specimen.layers",
        "GB of memory",
        "available",
        "--ignore-memory-limit",
    ] {
        assert!(err.contains(f), "`{f}` missing: {err}");
    }
    assert!(t < Duration::from_secs(10), "took {t:?}");
}

#[test]
fn the_memory_limit_is_a_setting() {
    let mut s = setup_of("quick.toml", &[]);
    let need = s.memory_estimate().peak;
    s.memory_limit = MemoryLimit::Bytes(need - 1);
    let e = s.build().err().expect("refused").to_string();
    assert!(e.contains("is allowed"), "{e}");
    s.memory_limit = MemoryLimit::Bytes(need);
    assert!(s.build().is_ok());
    s.memory_limit = MemoryLimit::Unlimited;
    assert!(s.build().is_ok());
    // The check command reports the estimate; the flag is accepted.
    let o = run(mdca()
        .args(["check", "--ignore-memory-limit"])
        .arg(scenario("quick.toml")));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    assert!(text(&o.stdout).contains("at the peak of the run"));
}

#[test]
fn the_state_estimate_equals_the_built_state() {
    for (name, set) in [
        ("quick.toml", vec![]),
        ("quick.toml", vec!["rotation.mode=\"averaged\""]),
        ("quick_2d.toml", vec!["rotation.mode=\"averaged\""]),
        ("quick_2d.toml", vec![]),
        ("lamb_2d_square.toml", vec!["specimen.size=\"10 mm\""]),
        ("lamb_fcc.toml", vec!["specimen.size=\"20 mm\""]),
        ("simple_shear_fcc.toml", vec![]),
        ("rotation_wave_plane.toml", vec![]),
        ("uniaxial_strain.toml", vec![]),
        ("lamb_norotation.toml", vec!["specimen.size=\"25 mm\""]),
    ] {
        let s = setup_of(name, &set);
        let built = s.build().unwrap();
        let sys = &built.sim.sys;
        let c = s.lattice.counts().unwrap();
        assert_eq!(c.automata, sys.n_real as u64, "{name}");
        assert_eq!(c.bonds(), sys.n_bonds() as u64, "{name}");
        let measured = sys.bytes_per_automaton() * sys.n_real as f64
            + (sys.ghosts.len() * std::mem::size_of::<mdca::lattice::Ghost>()) as f64;
        // What an estimated ghost that the lattice did not need costs: its state and
        // bond, and in the averaged modes its Ω-reaction and (cosserat) Ω.
        let per_ghost = 136.0 + if sys.mode().uses_average() { 48.0 } else { 0.0 };
        let ghost_bound = (c.ghosts - sys.ghosts.len() as u64) as f64 * per_ghost;
        let estimate = s.memory_estimate().state as f64;
        assert!(
            estimate >= measured && estimate <= measured + ghost_bound,
            "{name}: estimate {estimate}, built {measured}"
        );
        // Without building: the same from the counts.
        let again = System::estimate_bytes(&c, s.rotation.mode, false, DampingStore::None);
        assert!(again <= s.memory_estimate().state, "{name}");
    }
}

#[test]
fn a_million_probe_points_and_many_loads_are_located_quickly() {
    // Every point of a line with n = 10^6 is located in O(1) (19 s by a full search each).
    let (code, err, t) = check(&scenario("quick_probes.toml"), &["probe[3].n=1000000"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(t < Duration::from_secs(15), "took {t:?}");
    // 20,000 point and face loads.
    let mut text = std::fs::read_to_string(scenario("quick.toml")).unwrap();
    for k in 0..20_000 {
        let x = (k % 97) as f64 * 0.6e-3;
        let z = (k % 89) as f64 * 0.6e-3;
        if k % 2 == 0 {
            text.push_str(&format!(
                "\n[[load]]\ntype = \"force\"\nat = [\"{x} m\", \"{z} m\", \"{z} m\"]\namplitude = \"1 N\"\ndirection = [0, 0, 1]\nfunction = {{ type = \"constant\" }}\n"
            ));
        } else {
            text.push_str("\n[[load]]\ntype = \"force\"\nface = \"z_max\"\namplitude = \"1 N\"\ndirection = [0, 0, 1]\nfunction = { type = \"constant\" }\n");
        }
    }
    let tmp = tempdir();
    let file = tmp.path().join("many_loads.toml");
    std::fs::write(&file, text).unwrap();
    let (code, err, t) = check(&file, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(t < Duration::from_secs(20), "took {t:?}");
}

#[test]
fn located_loads_and_probes_match_the_brute_force_search() {
    // The build resolves a point load and a probe to the automaton the full search finds.
    for (name, at) in [
        ("quick.toml", "[\"7.1 mm\", \"13.7 mm\", \"2.2 mm\"]"),
        ("lamb_fcc.toml", "[\"7.1 mm\", \"13.7 mm\", \"2.2 mm\"]"),
        ("quick_2d.toml", "[\"7.1 mm\", \"13.7 mm\", 0]"),
        ("lamb_2d_square.toml", "[\"7.1 mm\", \"13.7 mm\", 0]"),
    ] {
        let mut set = vec![format!("load[0].at={at}")];
        if name.starts_with("lamb") {
            set.push("specimen.size=\"5 mm\"".into());
        }
        let set: Vec<&str> = set.iter().map(String::as_str).collect();
        let s = setup_of(name, &set);
        let built = s.build().unwrap();
        let lat = Lattice::build(&s.lattice).unwrap();
        let p = match s.loads[0].target {
            mdca::scenario::build::Target::Point(p) => p,
            _ => unreachable!(),
        };
        let want = lat.nearest_brute(p);
        assert_eq!(lat.nearest(p), want, "{name}");
        let note = &built
            .load_notes
            .iter()
            .find(|n| n.starts_with("load[0]"))
            .unwrap();
        assert!(note.contains("on 1 automata"), "{name}: {note}");
        assert_eq!(built.sim.loads[0].automata, vec![want], "{name}");
    }
}

#[test]
fn many_small_probes_write_what_check_estimates() {
    // 1,000 single-point probes over 12 steps: 56 MB written against 2.5 MB estimated, and
    // 20 s of flushes, before the chunks fitted the run and the flush went to the frames.
    let mut scenario_text = std::fs::read_to_string(scenario("quick.toml"))
        .unwrap()
        .replace("end = \"8 us\"", "end = \"1 us\"");
    for k in 0..1000 {
        let x = (k % 24) as f64 * 2.5e-3 + 1.25e-3;
        let y = (k / 24 % 24) as f64 * 2.5e-3 + 1.25e-3;
        scenario_text.push_str(&format!(
            "\n[[probe]]\nname = \"p{k}\"\ntype = \"points\"\npoints = [[\"{x} m\", \"{y} m\", \"1.25 mm\"]]\nfields = [\"velocity\"]\n"
        ));
    }
    let tmp = tempdir();
    let file = tmp.path().join("probes.toml");
    std::fs::write(&file, scenario_text).unwrap();
    let o = run(mdca().arg("check").arg(&file));
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let out = text(&o.stdout);
    let line = out.lines().find(|l| l.starts_with("output:")).unwrap();
    let mb: f64 = line
        .split("about ")
        .nth(1)
        .and_then(|r| r.split(" MB").next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    let h5 = tmp.path().join("probes.h5");
    let t0 = Instant::now();
    let o = run(mdca()
        .arg("run")
        .arg(&file)
        .arg("-o")
        .arg(&h5)
        .arg("--quiet"));
    let t = t0.elapsed();
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let written = std::fs::metadata(&h5).unwrap().len() as f64 / 1e6;
    assert!(
        (written / mb - 1.0).abs() < 0.2,
        "estimated {mb} MB, wrote {written} MB"
    );
    assert!(t < Duration::from_secs(15), "took {t:?}");
}

#[test]
fn the_address_space_limit_counts_as_available_memory() {
    // About 6 GB for 1.15e7 automata (a 2D strip 1000 times longer); `ulimit -v` 4 GB, as a
    // batch system may set, must refuse it at check instead of an abort in the build.
    let file = scenario("lamb_2d_hex.toml");
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 4194304; exec \"$0\" check \"$1\" --set 'specimen.extent=[\"0.25 m\", \"0.25 km\"]'")
        .arg(env!("CARGO_BIN_EXE_mdca"))
        .arg(&file)
        .output()
        .expect("sh");
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for f in ["specimen.extent", "GB of memory", "(ulimit -v)"] {
        assert!(err.contains(f), "`{f}` missing: {err}");
    }
}
