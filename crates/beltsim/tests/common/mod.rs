//! Set-ups shared by the command-line tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The beltsim binary under test.
pub fn beltsim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_beltsim"))
}

/// A fresh, empty folder `beltsim-<suite>-<pid>-<name>` in the temporary directory.
pub fn tmp(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("beltsim-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

/// A study file in `dir`: the paper's scene at `freqs` x `seeds`, short runs of `cycles`
/// averaged cycles.
pub fn study(dir: &Path, name: &str, freqs: &[f64], seeds: u32, cycles: u64) -> PathBuf {
    let scene = root().join("configs/paper/scenes/default.toml");
    let values: Vec<String> = freqs.iter().map(|f| format!("{f:.1}")).collect();
    let text = format!(
        "[study]\nname = \"{name}\"\nscene = \"{}\"\nseeds = {seeds}\nretries = 2\n\
         set = [\"protocol.transient_cycles=2\", \"protocol.average_cycles={cycles}\", \
         \"protocol.settle_max_s=0.3\", \"output.bin_count=15\"]\n\n\
         [[axis]]\nkey = \"belt.frequency_hz\"\nvalues = [{}]\n",
        scene.display(),
        values.join(", ")
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).expect("write study");
    p
}

/// A study's `results.json`.
pub fn results_json(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("results.json")).expect("results.json");
    serde_json::from_str(&text).expect("json")
}
