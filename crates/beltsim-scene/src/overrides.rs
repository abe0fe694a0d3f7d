//! `--set key=value` overrides, applied to the parsed TOML tree so that they are validated
//! exactly like the file.

use crate::error::SceneError;

/// Apply `key.path=value` to a TOML tree; the value is parsed as TOML, or taken as a string.
pub fn apply_override(tree: &mut toml::Table, item: &str) -> Result<(), SceneError> {
    let bad = |reason: String| SceneError {
        file: "--set".into(),
        key: item.split('=').next().unwrap_or("").trim().to_string(),
        reason,
    };
    let (key, raw) = item
        .split_once('=')
        .ok_or_else(|| bad("expected key=value".into()))?;
    let key = key.trim();
    let raw = raw.trim();
    let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("empty key segment".into()));
    }
    let mut table = tree;
    for part in &parts[..parts.len() - 1] {
        let entry = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        table = entry
            .as_table_mut()
            .ok_or_else(|| bad(format!("`{part}` is not a table")))?;
    }
    if let Some(last) = parts.last() {
        table.insert(last.to_string(), value);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::Scene;

    #[test]
    fn override_sets_and_validates() {
        let s = Scene::from_str_with("", "x", &["belt.frequency_hz=20".into()]).expect("valid");
        assert_eq!(s.belt.frequency_hz, 20.0);
        let e = Scene::from_str_with("", "x", &["belt.frequency_hz=-1".into()]).unwrap_err();
        assert_eq!(e.key, "belt.frequency_hz");
        let e = Scene::from_str_with("", "x", &["belt.frequncy_hz=20".into()]).unwrap_err();
        assert!(e.reason.contains("unknown field"), "{e}");
        assert_eq!(e.key, "belt.frequncy_hz");
    }
}
