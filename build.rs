//! Records the git commit of the build (MDCA_GIT_COMMIT) for the provenance of the output
//! files: `<40 hex digits>`, with `-dirty` when the sources of the binary (src/, Cargo.toml,
//! Cargo.lock, build.rs) differ from it, or `unknown` outside a git checkout.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = match git(&["rev-parse", "HEAD"]) {
        Some(c) if !c.is_empty() => {
            let dirty = git(&[
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                "src",
                "Cargo.toml",
                "Cargo.lock",
                "build.rs",
            ])
            .is_some_and(|s| !s.is_empty());
            if dirty { format!("{c}-dirty") } else { c }
        }
        _ => "unknown".to_string(),
    };
    println!("cargo:rustc-env=MDCA_GIT_COMMIT={commit}");
    // A new commit, a checkout or an edit of the sources re-runs this script.
    for path in [
        ".git/HEAD",
        ".git/refs/heads",
        "src",
        "Cargo.toml",
        "Cargo.lock",
    ] {
        if std::path::Path::new(path).exists() {
            println!("cargo:rerun-if-changed={path}");
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
