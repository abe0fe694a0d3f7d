//! Reading a scene: TOML text to a [`Scene`], with the `--set` overrides applied to the tree
//! before it is deserialized and validated, and errors located by file, key, line and column.

use std::path::{Path, PathBuf};

use crate::error::SceneError;
use crate::overrides::apply_override;
use crate::schema::Scene;

/// The top-level tables of a scene file (`[scene]`, `[particles]`, ...), as the schema has them.
pub const SCENE_TABLES: [&str; 11] = [
    "scene",
    "particles",
    "box",
    "belt",
    "contact",
    "obstacle",
    "integrator",
    "protocol",
    "output",
    "guards",
    "limits",
];

/// What a TOML file holds, told by its top-level tables: a study has `[study]`, a scene one of
/// [`SCENE_TABLES`] and no `[study]`. Every command that takes one kind names the other when it
/// is given it, rather than reporting an unknown field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    /// A scene file.
    Scene,
    /// A study file.
    Study,
    /// Neither (or not TOML).
    Other,
}

impl FileKind {
    /// The kind of the parsed file `tree`.
    pub fn of(tree: &toml::Table) -> Self {
        if tree.get("study").is_some_and(toml::Value::is_table) {
            FileKind::Study
        } else if tree.keys().any(|k| SCENE_TABLES.contains(&k.as_str())) {
            FileKind::Scene
        } else {
            FileKind::Other
        }
    }

    /// The kind of the file whose text is `text` ([`FileKind::Other`] where it is not TOML).
    pub fn of_text(text: &str) -> Self {
        text.parse::<toml::Table>()
            .map_or(FileKind::Other, |t| Self::of(&t))
    }
}

/// A scene with where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedScene {
    /// The scene, overrides applied.
    pub scene: Scene,
    /// Its file.
    pub path: PathBuf,
    /// The overrides applied, as given.
    pub overrides: Vec<String>,
}

/// Line and column (1-based) of byte `offset` in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |p| p + 1) + 1;
    (line, col)
}

/// Dotted key path of the TOML table entry at byte `offset` (best effort, from the text).
fn key_at(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let table = before
        .lines()
        .rev()
        .find_map(|l| {
            let t = l.trim();
            (t.starts_with('[') && t.ends_with(']')).then(|| t.trim_matches(['[', ']']).trim())
        })
        .unwrap_or("");
    let line_start = before.rfind('\n').map_or(0, |p| p + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    if line.trim_start().starts_with('[') {
        // A table header: the key is the table itself.
        return line.trim().trim_matches(['[', ']']).trim().to_string();
    }
    let key = line.split('=').next().unwrap_or("").trim();
    match (table.is_empty(), key.is_empty() || key.starts_with('[')) {
        (_, true) => table.to_string(),
        (true, false) => key.to_string(),
        (false, false) => format!("{table}.{key}"),
    }
}

/// Where a TOML error lies in `text`: the dotted key of the entry (empty where the file as a
/// whole is at fault) and ` (line L, column C)` (empty where the error has no span).
pub fn error_location(text: &str, e: &toml::de::Error) -> (String, String) {
    match e.span() {
        Some(s) => {
            let (l, c) = line_col(text, s.start);
            (key_at(text, s.start), format!(" (line {l}, column {c})"))
        }
        None => (String::new(), String::new()),
    }
}

impl Scene {
    /// Read, override, deserialize and validate a scene file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedScene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError {
            file: file.clone(),
            key: String::new(),
            reason: format!("cannot read the file: {e}"),
        })?;
        let scene = Self::from_str_with(&text, &file, overrides)?;
        Ok(LoadedScene {
            scene,
            path: path.to_path_buf(),
            overrides: overrides.to_vec(),
        })
    }

    /// Parse scene text (`file` names it in errors), apply `key=value` overrides, validate.
    pub fn from_str_with(text: &str, file: &str, overrides: &[String]) -> Result<Self, SceneError> {
        let mut tree: toml::Table = toml::from_str(text).map_err(|e| {
            let (key, at) = error_location(text, &e);
            SceneError {
                file: file.to_string(),
                key,
                reason: format!("{}{at}", e.message().trim()),
            }
        })?;
        if FileKind::of(&tree) == FileKind::Study {
            // A study file given where a scene belongs: say so, rather than "unknown field".
            let scene = tree
                .get("study")
                .and_then(|s| s.get("scene"))
                .and_then(toml::Value::as_str)
                .map(|s| format!("; its scene is `{s}` (study.scene), relative to the study file"))
                .unwrap_or_default();
            return Err(SceneError {
                file: file.to_string(),
                key: "study".into(),
                reason: format!(
                    "this is a study file, not a scene: run it with `beltsim run {file}`{scene}"
                ),
            });
        }
        for o in overrides {
            apply_override(&mut tree, o)?;
        }
        // Deserialize from text, so that errors carry a span: from the file itself when there
        // are no overrides (line numbers are the file's), else from the overridden tree.
        let src = if overrides.is_empty() {
            text.to_string()
        } else {
            toml::to_string(&tree).map_err(|e| SceneError {
                file: "--set".into(),
                key: String::new(),
                reason: e.to_string(),
            })?
        };
        let scene: Scene = toml::from_str(&src).map_err(|e| {
            let msg = e.message().trim().to_string();
            let (key, at) = match e.span() {
                Some(sp) if overrides.is_empty() => {
                    let (l, c) = line_col(&src, sp.start);
                    (key_at(&src, sp.start), format!(" (line {l}, column {c})"))
                }
                Some(sp) => (key_at(&src, sp.start), String::new()),
                None => (locate_key(&tree, &msg), String::new()),
            };
            SceneError {
                file: if overrides.is_empty() {
                    file.to_string()
                } else {
                    format!("{file} with --set")
                },
                key,
                reason: format!("{msg}{at}"),
            }
        })?;
        scene.validate(file)?;
        Ok(scene)
    }
}

/// Find the dotted key a serde message is about (`unknown field `x``, `invalid type ... for
/// key `a.b``, `missing field `x``), searching the tree for the field name.
fn locate_key(tree: &toml::Table, msg: &str) -> String {
    let field = msg
        .split('`')
        .nth(1)
        .map(str::to_string)
        .unwrap_or_default();
    if field.contains('.') {
        return field;
    }
    fn walk(t: &toml::Table, prefix: &str, field: &str, out: &mut Option<String>) {
        for (k, v) in t {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            if k == field && out.is_none() {
                *out = Some(path.clone());
            }
            if let toml::Value::Table(inner) = v {
                walk(inner, &path, field, out);
            }
        }
    }
    let mut found = None;
    walk(tree, "", &field, &mut found);
    found.unwrap_or(field)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_tables_are_the_schemas() {
        // Each listed table is one the schema takes; an unlisted one is refused, and the
        // refusal's list of the schema's tables is this list.
        for t in SCENE_TABLES {
            let text = if t == "obstacle" {
                "[obstacle]\ndiameter_d = 1.0\n".to_string()
            } else {
                format!("[{t}]\n")
            };
            toml::from_str::<Scene>(&text).unwrap_or_else(|e| panic!("[{t}]: {e}"));
        }
        let e = toml::from_str::<Scene>("[bogus]\n").expect_err("unknown table");
        let msg = e.message();
        let listed: Vec<&str> = msg.split('`').skip(3).step_by(2).collect();
        assert_eq!(listed, SCENE_TABLES, "{msg}");
    }

    #[test]
    fn a_file_is_told_by_its_tables() {
        assert_eq!(
            FileKind::of_text("[study]\nname = \"s\"\n"),
            FileKind::Study
        );
        assert_eq!(FileKind::of_text("[study]\n[belt]\n"), FileKind::Study);
        assert_eq!(
            FileKind::of_text("[belt]\nfrequency_hz = 20.0\n"),
            FileKind::Scene
        );
        assert_eq!(FileKind::of_text("# all defaults\n"), FileKind::Other);
        assert_eq!(FileKind::of_text("[studdy]\n"), FileKind::Other);
        assert_eq!(FileKind::of_text("not = = toml"), FileKind::Other);
    }
}
