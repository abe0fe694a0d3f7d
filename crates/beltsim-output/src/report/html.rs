//! The pieces of the report's HTML: escaping, tables, numbers, and the figures of a folder as
//! inline SVG (or a PNG as a data URI where a figure has no SVG).

use std::fmt::Write as _;
use std::path::Path;

use base64::Engine as _;

/// `s` with `&`, `<`, `>`, `"` and `'` escaped, for text and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A number to five significant digits (scientific below 1e-4 or from 1e6), "n/a" for NaN.
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return "n/a".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-4..1e6).contains(&a) {
        return format!("{v:.4e}");
    }
    let digits = (4 - a.log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

/// A table: a header row and rows of cells, each cell already HTML; `id` names the table. A
/// header may break after a `.` or a `+` (a swept key such as
/// `particles.mass_exponent+belt.wall_mass` would otherwise widen its column past the page).
pub fn table(id: &str, head: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!("<table id=\"{}\"><thead><tr>", esc(id));
    for h in head {
        let breakable = esc(h).replace('.', ".<wbr>").replace('+', "+<wbr>");
        let _ = write!(s, "<th>{breakable}</th>");
    }
    s.push_str("</tr></thead><tbody>\n");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            let _ = write!(s, "<td>{c}</td>");
        }
        s.push_str("</tr>\n");
    }
    s.push_str("</tbody></table>\n");
    s
}

/// A two-column table of names and values (values already HTML).
pub fn pairs(id: &str, rows: &[(&str, String)]) -> String {
    let mut s = format!("<table id=\"{}\" class=\"pairs\"><tbody>\n", esc(id));
    for (k, v) in rows {
        let _ = writeln!(s, "<tr><th>{}</th><td>{v}</td></tr>", esc(k));
    }
    s.push_str("</tbody></table>\n");
    s
}

/// The figure `stem` of `dir` as a `<figure>`: its `.svg` inline (the XML prolog dropped), else
/// its `.png` as a data URI; `None` when neither exists.
pub fn figure(dir: &Path, stem: &str, caption: &str) -> std::io::Result<Option<String>> {
    let svg = dir.join(format!("{stem}.svg"));
    let body = if svg.is_file() {
        let text = std::fs::read_to_string(&svg)?;
        let start = text.find("<svg").unwrap_or(0);
        text[start..].to_string()
    } else {
        let png = dir.join(format!("{stem}.png"));
        if !png.is_file() {
            return Ok(None);
        }
        let b64 = base64::engine::general_purpose::STANDARD.encode(std::fs::read(&png)?);
        format!(
            "<img src=\"data:image/png;base64,{b64}\" alt=\"{}\">",
            esc(stem)
        )
    };
    Ok(Some(format!(
        "<figure class=\"plot\" data-name=\"{}\">{body}<figcaption>{}</figcaption></figure>\n",
        esc(stem),
        esc(caption)
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escaping_and_numbers() {
        assert_eq!(esc("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
        assert_eq!(num(0.085512), "0.085512");
        assert_eq!(num(12.3456789), "12.346");
        assert_eq!(num(-3.2e-6), "-3.2000e-6");
        assert_eq!(num(f64::NAN), "n/a");
    }
}
