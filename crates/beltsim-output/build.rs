//! The commit beltsim is built from, for the study report: `BELTSIM_COMMIT`, the output of
//! `git rev-parse HEAD`, or "unknown" where git or the repository is absent.

use std::path::Path;
use std::process::Command;

fn main() {
    let commit = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=BELTSIM_COMMIT={commit}");
    // Build again when HEAD moves: HEAD itself, the branch it names, and the packed refs (only
    // files that exist: cargo reruns a build script on every build for a missing one).
    let git = Path::new("../../.git");
    let mut watch = vec!["HEAD".to_string(), "packed-refs".to_string()];
    if let Ok(head) = std::fs::read_to_string(git.join("HEAD")) {
        if let Some(r) = head.trim().strip_prefix("ref: ") {
            watch.push(r.to_string());
        }
    }
    for w in watch {
        if git.join(&w).is_file() {
            println!("cargo:rerun-if-changed=../../.git/{w}");
        }
    }
    if !git.join("HEAD").is_file() {
        println!("cargo:rerun-if-changed=build.rs");
    }
}
