//! CSV of rows of any serializable struct: one column per field, a header from the first row;
//! text quoted, an undefined number (JSON null) written as `NaN`.

use std::path::Path;

use anyhow::{anyhow, Result};
use serde::Serialize;

use crate::atomic::write_atomic;

/// Write `rows` to `path` as CSV (atomically).
pub fn write_rows_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let mut out = String::new();
    for (i, r) in rows.iter().enumerate() {
        let v = serde_json::to_value(r)?;
        let obj = v
            .as_object()
            .ok_or_else(|| anyhow!("csv rows must be objects"))?;
        if i == 0 {
            out.push_str(&obj.keys().cloned().collect::<Vec<_>>().join(","));
            out.push('\n');
        }
        let cells: Vec<String> = obj
            .values()
            .map(|c| match c {
                serde_json::Value::String(s) => format!("\"{}\"", s.replace('"', "'")),
                serde_json::Value::Null => "NaN".into(),
                other => other.to_string(),
            })
            .collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    write_atomic(path, out.as_bytes())
}
