//! Mutation fuzzer over the shipped scenarios (issue: robustness against any input).
//!
//! Each case takes a scenario from `scenarios/`, applies one to three mutations (a value
//! replaced by a hostile one, a quantity rescaled or given another unit, a key deleted,
//! an unknown or misplaced key added, a tag swapped, an array-of-tables entry duplicated, or
//! a raw edit of the text) and runs `mdca check` on it. Every outcome must be exit 0, or exit 2
//! with a short `error:` message; never a panic, an abort, a signal or a hang, and `check`
//! writes nothing. A share of the accepted cases is then run (interrupted after a few
//! seconds): exit 2 must leave the folder as it was, any other outcome must leave an output
//! that h5py opens with a final status.
//!
//! Bounded in time for CI: `MDCA_FUZZ_SECONDS` (check phase, default 100) and
//! `MDCA_FUZZ_RUN_SECONDS` (run phase, default 60); `MDCA_FUZZ_SEED` picks the sequence.
//! Failing cases are written to `target/fuzz-failures/`.

mod cli_common;

use cli_common::*;
use std::collections::BTreeMap;
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::thread::sleep;
use std::time::{Duration, Instant};
use toml::Value;

/// Scenarios that build in well under a second (the 10^6-automaton ones are left out).
const SEEDS: &[&str] = &[
    "quick.toml",
    "quick_2d.toml",
    "quick_probes.toml",
    "lamb_2d_hex.toml",
    "lamb_2d_square.toml",
    "rotation_wave_plane.toml",
    "simple_shear.toml",
    "simple_shear_fcc.toml",
    "simple_shear_norotation.toml",
    "uniaxial_compression.toml",
    "uniaxial_strain.toml",
    "uniaxial_tension.toml",
];

/// Address space given to each mdca process, so that a lattice the memory check lets
/// through cannot take the CI machine down (mdca must honour this limit too).
const ADDRESS_SPACE_KB: u64 = 6 * 1024 * 1024;
/// A check longer than this is a hang.
const CHECK_TIMEOUT: Duration = Duration::from_secs(60);
/// A run is interrupted after this, and must then stop within `STOP_TIMEOUT`.
const RUN_TIME: Duration = Duration::from_secs(4);
const STOP_TIMEOUT: Duration = Duration::from_secs(30);
/// Longest acceptable line of an error message.
const MAX_LINE: usize = 400;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // SplitMix64.
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
    fn chance(&mut self, p: f64) -> bool {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }
}

/// Keys, tags and values seen in all seeds, for misplaced keys and swapped tags.
struct Vocabulary {
    keys: Vec<String>,
    strings: Vec<String>,
    values: Vec<Value>,
}

fn collect(v: &Value, voc: &mut Vocabulary) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                voc.keys.push(k.clone());
                collect(x, voc);
            }
        }
        Value::Array(a) => a.iter().for_each(|x| collect(x, voc)),
        Value::String(s) => {
            voc.strings.push(s.clone());
            voc.values.push(v.clone());
        }
        _ => voc.values.push(v.clone()),
    }
}

#[derive(Clone, Debug)]
enum Seg {
    Key(String),
    Index(usize),
}

/// Paths of every value (tables and arrays included) below `v`.
fn paths(v: &Value, prefix: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                prefix.push(Seg::Key(k.clone()));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(Seg::Index(i));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn at_mut<'a>(v: &'a mut Value, path: &[Seg]) -> Option<&'a mut Value> {
    let mut cur = v;
    for s in path {
        cur = match (s, cur) {
            (Seg::Key(k), Value::Table(t)) => t.get_mut(k)?,
            (Seg::Index(i), Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

fn datetime() -> Value {
    Value::Datetime("1979-05-27T07:32:00Z".parse().expect("a TOML datetime"))
}

const UNITS: &[&str] = &[
    "m", "mm", "um", "nm", "km", "s", "us", "ns", "ms", "kg", "g", "N", "kN", "MN", "Pa", "GPa",
    "MPa", "kg/m^3", "m/s", "N/m", "N/m^2", "rad", "deg", "1/s", "J", "furlong", "", "m m", "s^-1",
];
const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "2.5",
    "-2.5",
    "1e-300",
    "1e300",
    "1e308",
    "-1e308",
    "1e13",
    "1e14",
    "1e-9",
    "nan",
    "inf",
    "-inf",
    "4294967296",
    "9223372036854775808",
    "0.999999",
    "1e-16",
];

fn hostile(rng: &mut Rng, voc: &Vocabulary) -> Value {
    match rng.below(12) {
        0 => Value::Integer(*rng.pick(&[
            0,
            1,
            -1,
            2,
            3,
            7,
            1000,
            1 << 31,
            1 << 32,
            1 << 40,
            i64::MAX,
            i64::MIN,
            1_000_000_000_000,
            2_097_152,
        ])),
        1 => Value::Float(*rng.pick(&[
            0.0,
            -0.0,
            1e-300,
            1e300,
            1e308,
            -1e308,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.5,
            1e13,
            1e-16,
        ])),
        2 | 3 => Value::String(format!("{} {}", rng.pick(NUMBERS), rng.pick(UNITS))),
        4 => Value::String(
            rng.pick(&[
                "", " ", "\u{0}", "a\nb", "é", "position", "symmetry", "fixed", "free", "cubic",
                "fcc", "hex", "x", "none", "../../x",
            ])
            .to_string(),
        ),
        5 => Value::String("x".repeat(5000)),
        6 => {
            let n = rng.below(5);
            Value::Array((0..n).map(|_| scalar(rng, voc)).collect())
        }
        7 => Value::Array(
            rng.pick(&[
                vec![1e200, 1e200, 0.0],
                vec![0.0, 0.0, 0.0],
                vec![f64::NAN, 0.0, 1.0],
                vec![1e-320, 0.0, 0.0],
                vec![1.0, 2.0],
            ])
            .iter()
            .map(|&x| Value::Float(x))
            .collect(),
        ),
        8 => {
            let mut t = toml::Table::new();
            t.insert("type".into(), Value::String(rng.pick(&voc.strings).clone()));
            if rng.chance(0.5) {
                t.insert(rng.pick(&voc.keys).clone(), scalar(rng, voc));
            }
            Value::Table(t)
        }
        9 => Value::Boolean(rng.chance(0.5)),
        10 => datetime(),
        _ => rng.pick(&voc.values).clone(),
    }
}

fn scalar(rng: &mut Rng, voc: &Vocabulary) -> Value {
    match rng.below(4) {
        0 => Value::Float(*rng.pick(&[0.0, 1.0, -1.0, 1e200, 1e-300, f64::NAN])),
        1 => Value::Integer(*rng.pick(&[0, 1, -1, 8, 1 << 32])),
        2 => Value::String(format!("{} {}", rng.pick(NUMBERS), rng.pick(UNITS))),
        _ => rng.pick(&voc.values).clone(),
    }
}

/// Rescale or re-unit an existing value.
fn perturb(v: &Value, rng: &mut Rng, voc: &Vocabulary) -> Value {
    let scale = 10f64.powi(*rng.pick(&[-300, -30, -12, -6, -3, -1, 1, 3, 6, 12, 30, 300]));
    match v {
        Value::Integer(i) => match rng.below(4) {
            0 => Value::Integer(-i),
            1 => Value::Integer(i.saturating_mul(1 << rng.below(40))),
            2 => Value::Integer(0),
            _ => Value::Float(*i as f64 * scale),
        },
        Value::Float(x) => Value::Float(if rng.chance(0.3) { -x } else { x * scale }),
        Value::String(s) => {
            let (num, unit) = s.split_once(' ').unwrap_or((s.as_str(), ""));
            match (num.parse::<f64>(), rng.below(3)) {
                (Ok(x), 0) => Value::String(format!("{:e} {unit}", x * scale)),
                (Ok(x), 1) => Value::String(format!("{x} {}", rng.pick(UNITS))),
                (Ok(x), _) => Value::String(format!("{} {unit}", -x)),
                (Err(_), _) => Value::String(rng.pick(&voc.strings).clone()),
            }
        }
        Value::Array(a) if !a.is_empty() => {
            let mut a = a.clone();
            match rng.below(3) {
                0 => {
                    a.pop();
                }
                1 => a.push(a[0].clone()),
                _ => {
                    let i = rng.below(a.len());
                    a[i] = perturb(&a[i], rng, voc);
                }
            }
            Value::Array(a)
        }
        _ => hostile(rng, voc),
    }
}

/// One structural or value mutation of the parsed scenario; false when it did not apply.
fn mutate_value(doc: &mut Value, rng: &mut Rng, voc: &Vocabulary) -> bool {
    let mut all = Vec::new();
    paths(doc, &mut Vec::new(), &mut all);
    if all.is_empty() {
        return false;
    }
    let path = rng.pick(&all).clone();
    let (parent_path, last) = path.split_at(path.len() - 1);
    let kind = rng.below(10);
    let Some(target) = at_mut(doc, &path) else {
        return false;
    };
    match kind {
        0..=2 => *target = hostile(rng, voc),
        3..=5 => *target = perturb(target, rng, voc),
        6 => {
            // A tag or a word from another scenario.
            *target = Value::String(rng.pick(&voc.strings).clone());
        }
        _ => {
            let Some(parent) = at_mut(doc, parent_path) else {
                return false;
            };
            match (parent, &last[0], kind) {
                (Value::Table(t), Seg::Key(k), 7) => {
                    t.remove(k);
                }
                (Value::Table(t), _, 8) => {
                    // A typo or a key that belongs elsewhere.
                    let key = if rng.chance(0.5) {
                        let k = rng.pick(&voc.keys).clone();
                        let mut c: Vec<char> = k.chars().collect();
                        if c.len() > 2 {
                            let i = rng.below(c.len() - 1);
                            c.swap(i, i + 1);
                        }
                        c.into_iter().collect()
                    } else {
                        rng.pick(&voc.keys).clone()
                    };
                    let v = scalar(rng, voc);
                    t.insert(key, v);
                }
                (Value::Array(a), Seg::Index(i), _) => {
                    let x = a[*i].clone();
                    a.push(x);
                }
                (Value::Table(t), Seg::Key(k), _) => {
                    // Move the key one level up or into the root's first table.
                    if let Some(x) = t.remove(k)
                        && let Value::Table(root) = doc
                    {
                        root.insert(k.clone(), x);
                    }
                }
                _ => return false,
            }
        }
    }
    true
}

/// A raw edit of the text: truncation, a stray byte, a lost or repeated line.
fn mutate_text(s: &str, rng: &mut Rng) -> String {
    let bytes = s.as_bytes();
    let at = rng.below(bytes.len());
    let at = (0..=at).rev().find(|&i| s.is_char_boundary(i)).unwrap_or(0);
    match rng.below(5) {
        0 => s[..at].to_string(),
        1 => {
            let junk = *rng.pick(&["=", "[", "]", "\"", "{", "é", "\u{1F600}", "\t", "#", "\\"]);
            format!("{}{junk}{}", &s[..at], &s[at..])
        }
        2 | 3 => {
            let mut lines: Vec<&str> = s.lines().collect();
            let i = rng.below(lines.len());
            if rng.chance(0.5) {
                lines.remove(i);
            } else {
                let l = lines[i];
                lines.insert(i, l);
            }
            lines.join("\n")
        }
        _ => {
            // A quantity with its unit glued or a number with a comma.
            s.replacen(" mm\"", "mm\"", 1).replacen("2.5", "2,5", 1)
        }
    }
}

fn make_case(seed_text: &str, rng: &mut Rng, voc: &Vocabulary) -> String {
    if rng.chance(0.12) {
        return mutate_text(seed_text, rng);
    }
    let mut doc: Value = toml::from_str(seed_text).expect("seed scenarios parse");
    let n = 1 + rng.below(3);
    let mut done = 0;
    for _ in 0..4 * n {
        if done == n {
            break;
        }
        if mutate_value(&mut doc, rng, voc) {
            done += 1;
        }
    }
    toml::to_string(&doc).unwrap_or_else(|_| seed_text.to_string())
}

struct Finished {
    code: Option<i32>,
    stderr: String,
    timed_out: bool,
}

/// mdca under an address-space limit, in `dir`.
fn limited(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new("sh");
    c.arg("-c")
        .arg(format!("ulimit -v {ADDRESS_SPACE_KB}; exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_mdca"))
        .args(args)
        .current_dir(dir)
        .env("RUST_BACKTRACE", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

fn wait_for(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("wait for mdca") {
            return Some(s);
        }
        if t0.elapsed() >= limit {
            return None;
        }
        sleep(Duration::from_millis(5));
    }
}

fn finish(mut child: Child, status: Option<std::process::ExitStatus>) -> Finished {
    let timed_out = status.is_none();
    let status = status.or_else(|| {
        let _ = child.kill();
        child.wait().ok()
    });
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut stderr);
    }
    Finished {
        code: status.and_then(|s| s.code()),
        stderr,
        timed_out,
    }
}

fn spawn(mut cmd: Command) -> Child {
    cmd.spawn().expect("cannot start mdca")
}

/// Problems with an exit-2 message.
fn message_faults(stderr: &str) -> Option<String> {
    if stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE") {
        return Some("panic".into());
    }
    if !stderr.trim_start().starts_with("error:") {
        return Some("exit 2 without an `error:` message".into());
    }
    if let Some(l) = stderr.lines().find(|l| l.chars().count() > MAX_LINE) {
        return Some(format!(
            "a message line of {} characters",
            l.chars().count()
        ));
    }
    None
}

fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .map(|r| {
            r.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn env_secs(name: &str, default: f64) -> Duration {
    let s = std::env::var(name)
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(default);
    Duration::from_secs_f64(s.max(0.0))
}

struct Failure {
    what: String,
    case: String,
    stderr: String,
}

fn save_failures(failures: &[Failure]) -> PathBuf {
    let dir = root().join("target").join("fuzz-failures");
    let _ = fs::create_dir_all(&dir);
    for (i, f) in failures.iter().enumerate() {
        let _ = fs::write(
            dir.join(format!("case-{i:03}.toml")),
            format!(
                "# fault: {}\n# stderr:\n{}\n{}",
                f.what,
                f.stderr
                    .lines()
                    .take(20)
                    .map(|l| format!("#   {l}\n"))
                    .collect::<String>(),
                f.case
            ),
        );
    }
    dir
}

const H5_CHECK: &str = r#"
import sys, h5py
bad = []
for path in sys.argv[1:]:
    try:
        with h5py.File(path, "r") as f:
            status = f["parameters"].attrs["status"]
            status = status.decode() if isinstance(status, bytes) else str(status)
            automata = f["particles/automata"]
            series = [g for g in automata.values() if isinstance(g, h5py.Group) and "step" in g]
            steps = series[0]["step"][()] if series else []
            if status not in ("completed", "unstable", "interrupted", "failed"):
                bad.append(f"{path}: status {status!r}")
            if len(steps) == 0:
                bad.append(f"{path}: no frame")
    except Exception as e:
        bad.append(f"{path}: {type(e).__name__}: {e}")
print("\n".join(bad))
sys.exit(1 if bad else 0)
"#;

#[test]
fn mutated_scenarios_never_crash() {
    let seed = std::env::var("MDCA_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20261217u64);
    let check_budget = env_secs("MDCA_FUZZ_SECONDS", 100.0);
    let run_budget = env_secs("MDCA_FUZZ_RUN_SECONDS", 60.0);
    let mut rng = Rng(seed);

    let seeds: Vec<String> = SEEDS
        .iter()
        .map(|s| fs::read_to_string(scenario(s)).expect("read a seed scenario"))
        .collect();
    let mut voc = Vocabulary {
        keys: Vec::new(),
        strings: Vec::new(),
        values: Vec::new(),
    };
    for s in &seeds {
        collect(&toml::from_str(s).expect("seed parses"), &mut voc);
    }

    let work = tempdir();
    let mut failures: Vec<Failure> = Vec::new();
    let mut outcomes: BTreeMap<String, usize> = BTreeMap::new();
    let mut accepted: Vec<String> = Vec::new();
    let t0 = Instant::now();
    let mut cases = 0usize;
    while t0.elapsed() < check_budget && failures.len() < 50 {
        let which = rng.below(seeds.len());
        let case = make_case(&seeds[which], &mut rng, &voc);
        cases += 1;
        let dir = work.path().join(format!("c{cases}"));
        fs::create_dir(&dir).expect("case folder");
        fs::write(dir.join("s.toml"), &case).expect("write case");
        let mut child = spawn(limited(&dir, &["check", "s.toml"]));
        let status = wait_for(&mut child, CHECK_TIMEOUT);
        let f = finish(child, status);
        let mut fault = None;
        match (f.timed_out, f.code) {
            (true, _) => fault = Some(format!("check did not finish in {CHECK_TIMEOUT:?}")),
            (_, Some(0)) => {
                *outcomes.entry("check ok".into()).or_default() += 1;
                accepted.push(case.clone());
            }
            (_, Some(2)) => {
                *outcomes.entry("check refused (exit 2)".into()).or_default() += 1;
                fault = message_faults(&f.stderr);
            }
            (_, c) => fault = Some(format!("check exit {c:?} (signal or crash)")),
        }
        if listing(&dir) != ["s.toml"] {
            fault = Some(format!("check wrote files: {:?}", listing(&dir)));
        }
        if let Some(what) = fault {
            failures.push(Failure {
                what,
                case,
                stderr: f.stderr,
            });
        }
        let _ = fs::remove_dir_all(&dir);
    }
    let check_cases = cases;

    // Runs: a spread of the accepted cases, each interrupted after RUN_TIME.
    let t1 = Instant::now();
    let mut h5 = Vec::new();
    let mut runs = 0usize;
    let stride = (accepted.len() / 200).max(1);
    for case in accepted.iter().step_by(stride) {
        if t1.elapsed() >= run_budget || failures.len() >= 50 {
            break;
        }
        runs += 1;
        let dir = work.path().join(format!("r{runs}"));
        fs::create_dir(&dir).expect("run folder");
        fs::write(dir.join("s.toml"), case).expect("write case");
        let mut child = spawn(limited(&dir, &["run", "s.toml", "-o", "out.h5", "-q"]));
        let mut status = wait_for(&mut child, RUN_TIME);
        if status.is_none() {
            let _ = Command::new("kill")
                .args(["-INT", &child.id().to_string()])
                .status();
            status = wait_for(&mut child, STOP_TIMEOUT);
        }
        let f = finish(child, status);
        let mut fault = None;
        let key = match f.code {
            Some(0) => "run completed (exit 0)",
            Some(1) => "run failed during the run (exit 1)",
            Some(2) => "run refused (exit 2)",
            Some(130) => "run interrupted (exit 130)",
            _ => "run crashed",
        };
        *outcomes.entry(key.into()).or_default() += 1;
        if f.timed_out {
            fault = Some("the run did not stop after SIGINT".into());
        } else {
            match f.code {
                Some(2) => {
                    fault = message_faults(&f.stderr);
                    if listing(&dir) != ["s.toml"] {
                        fault = Some(format!("refused run left {:?}", listing(&dir)));
                    }
                }
                Some(0 | 1 | 130) => {
                    let out = dir.join("out.h5");
                    if out.exists() {
                        h5.push((out, case.clone()));
                    } else if f.code != Some(1) {
                        fault = Some("no output file".into());
                    }
                    if f.stderr.contains("panicked") {
                        fault = Some("panic".into());
                    }
                }
                c => fault = Some(format!("run exit {c:?} (signal or crash)")),
            }
        }
        if let Some(what) = fault {
            failures.push(Failure {
                what,
                case: case.clone(),
                stderr: f.stderr,
            });
        }
    }
    if !h5.is_empty() {
        require_h5py();
        let o = Command::new("python3")
            .arg("-c")
            .arg(H5_CHECK)
            .args(h5.iter().map(|(p, _)| p))
            .output()
            .expect("python3");
        for line in text(&o.stdout).lines().filter(|l| !l.is_empty()) {
            let case = h5
                .iter()
                .find(|(p, _)| line.starts_with(&*p.to_string_lossy()))
                .map(|(_, c)| c.clone())
                .unwrap_or_default();
            failures.push(Failure {
                what: format!("output not readable as a finished H5MD file: {line}"),
                case,
                stderr: String::new(),
            });
        }
    }

    println!(
        "fuzz: seed {seed}, {check_cases} check cases in {:.0} s, {runs} runs in {:.0} s",
        check_budget.min(t0.elapsed()).as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    for (k, n) in &outcomes {
        println!("  {k}: {n}");
    }
    if !failures.is_empty() {
        let dir = save_failures(&failures);
        let summary: Vec<String> = failures.iter().map(|f| f.what.clone()).collect();
        panic!(
            "{} failing cases (written to {}):\n{}",
            failures.len(),
            dir.display(),
            summary.join("\n")
        );
    }
    assert!(check_cases > 0, "no case ran");
}
