//! Every shipped scene parses, validates and passes the stability check; every scene of the
//! bad corpus fails with the key and the reason written on its first line
//! (`# expect: KEY: REASON`). The stress scenes of `configs/stress/`, some of which are meant to
//! be refused, have their own test with their own expectations (`tests/stress.rs`).

use std::path::{Path, PathBuf};

use beltsim_scene::{Scene, SceneError};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn toml_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            toml_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "toml") {
            out.push(p);
        }
    }
}

fn load_and_check(p: &Path) -> Result<Scene, SceneError> {
    let s = Scene::load(p, &[])?.scene;
    s.check_stability(&p.display().to_string())?;
    Ok(s)
}

/// Scene files of `configs/` (study files, which carry a `[study]` table, are not scenes;
/// `configs/stress/` is checked by `tests/stress.rs`).
fn is_scene(p: &Path) -> bool {
    if p.starts_with(root().join("configs/stress")) {
        return false;
    }
    let text = std::fs::read_to_string(p).expect("read");
    !text.lines().any(|l| l.trim() == "[study]")
}

#[test]
fn shipped_and_good_scenes_are_valid() {
    let mut files = Vec::new();
    toml_files(&root().join("configs"), &mut files);
    toml_files(&root().join("tests/scenes/good"), &mut files);
    let files: Vec<_> = files.into_iter().filter(|p| is_scene(p)).collect();
    assert!(files.len() >= 25, "found only {} scenes", files.len());
    for p in &files {
        if let Err(e) = load_and_check(p) {
            panic!("{e}");
        }
    }
}

#[test]
fn paper_configs_cover_figures_1_to_7() {
    for fig in [
        "fig1a", "fig1b", "fig1c", "fig2a", "fig2b", "fig2c", "fig3a", "fig3b", "fig3c", "fig4a",
        "fig4b", "fig4c", "fig4d", "fig4e", "fig5a", "fig5b", "fig5c", "fig5d", "fig6", "fig7a",
        "fig7b", "fig7c",
    ] {
        let p = root()
            .join("configs/paper/scenes")
            .join(format!("{fig}.toml"));
        let s = load_and_check(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.scene.name, fig);
    }
}

#[test]
fn bad_scenes_fail_with_their_own_error() {
    let mut files = Vec::new();
    toml_files(&root().join("tests/scenes/bad"), &mut files);
    assert!(files.len() >= 20, "found only {} bad scenes", files.len());
    for p in &files {
        let text = std::fs::read_to_string(p).expect("read");
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| {
                panic!(
                    "{}: first line must be `# expect: KEY: REASON`",
                    p.display()
                )
            });
        let (key, reason) = expect.split_once(": ").unwrap_or((expect, ""));
        match load_and_check(p) {
            Ok(_) => panic!("{}: accepted, expected {expect}", p.display()),
            Err(e) => {
                assert_eq!(e.key, key, "{}: wrong key in `{e}`", p.display());
                assert!(
                    e.reason.contains(reason.trim()),
                    "{}: `{e}` does not say `{reason}`",
                    p.display()
                );
                assert!(e
                    .file
                    .ends_with(&*p.file_name().expect("name").to_string_lossy()));
            }
        }
    }
}
