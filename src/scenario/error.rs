//! Scenario errors that name the key, the line and what is wrong.

use crate::messages;
use std::fmt;
use std::ops::Range;

#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// Dotted key path such as `material.nu` or `load[0].amplitude`, when known.
    pub key: Option<String>,
    pub message: String,
    /// Byte span in the scenario text, when known.
    pub span: Option<Range<usize>>,
}

impl ScenarioError {
    pub fn at(key: impl Into<String>, message: impl Into<String>) -> Self {
        ScenarioError {
            key: Some(key.into()),
            message: message.into(),
            span: None,
        }
    }
    pub fn general(message: impl Into<String>) -> Self {
        ScenarioError {
            key: None,
            message: message.into(),
            span: None,
        }
    }

    /// Render as `file:line:col: key: message` followed by the offending line.
    pub fn render(&self, source_name: &str, text: &str) -> String {
        let mut out = String::new();
        let key = self
            .key
            .as_deref()
            .map(|k| format!("`{k}`: "))
            .unwrap_or_default();
        // Values echoed from the input may be of any length: keep every line short.
        let what = messages::shorten(&format!("{key}{}", self.message));
        match &self.span {
            Some(span) if span.start <= text.len() => {
                let (line, col) = line_col(text, span.start);
                out.push_str(&format!("{source_name}:{line}:{col}: {what}"));
                if let Some(l) = text.lines().nth(line - 1) {
                    let (l, col) = messages::excerpt(l, col);
                    out.push_str(&format!(
                        "\n  {line:>4} | {l}\n       | {}^",
                        " ".repeat(col - 1)
                    ));
                }
            }
            _ => out.push_str(&format!("{source_name}: {what}")),
        }
        out
    }
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(k) = &self.key {
            write!(f, "`{k}`: ")?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for ScenarioError {}

/// Same key and message; the span is found later from the key (`ScenarioText::locate`).
impl From<crate::probes::ProbeError> for ScenarioError {
    fn from(e: crate::probes::ProbeError) -> Self {
        ScenarioError::at(e.key, e.message)
    }
}

/// 1-based line and column (in characters) of a byte offset.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |s| s.chars().count()) + 1;
    (line, col)
}

/// Span of the value at a dotted key path (`a.b`, `load[1].amplitude`) in a TOML text.
pub fn span_of(text: &str, path: &str) -> Option<Range<usize>> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut table = root.get_ref();
    let mut span: Option<Range<usize>> = None;
    let parts: Vec<&str> = path.split('.').collect();
    for (k, part) in parts.iter().enumerate() {
        let (name, index) = match part.find('[') {
            Some(p) => (
                &part[..p],
                part[p + 1..part.len() - 1].parse::<usize>().ok(),
            ),
            None => (*part, None),
        };
        let (key, value) = table.get_key_value(name)?;
        let mut v = value;
        span = Some(value.span());
        if value.span().is_empty() || matches!(value.get_ref(), DeValue::Table(_)) {
            span = Some(key.span());
        }
        if let Some(i) = index
            && let DeValue::Array(a) = value.get_ref()
        {
            v = a.get(i)?;
            span = Some(v.span());
        }
        if k + 1 < parts.len() {
            match v.get_ref() {
                DeValue::Table(t) => table = t,
                _ => return span,
            }
        }
    }
    span
}

/// Dotted path of the innermost key whose value contains byte `offset`.
pub fn key_at(text: &str, offset: usize) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    fn walk(t: &DeTable, offset: usize, prefix: &str) -> Option<String> {
        for (k, v) in t.iter() {
            let path = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            let span = v.span();
            let inside = span.start <= offset && offset < span.end.max(span.start + 1);
            match v.get_ref() {
                DeValue::Table(inner) => {
                    if let Some(p) = walk(inner, offset, &path) {
                        return Some(p);
                    }
                    if inside || k.span().contains(&offset) {
                        return Some(path);
                    }
                }
                DeValue::Array(items) => {
                    for (n, item) in items.iter().enumerate() {
                        let p = format!("{path}[{n}]");
                        if let DeValue::Table(inner) = item.get_ref()
                            && let Some(found) = walk(inner, offset, &p)
                        {
                            return Some(found);
                        }
                    }
                    // An entry itself (the header of a `[[load]]` or an inline table): the
                    // array's own span is that of its first header.
                    for (n, item) in items.iter().enumerate() {
                        let s = item.span();
                        if s.start <= offset && offset < s.end.max(s.start + 1) {
                            return Some(format!("{path}[{n}]"));
                        }
                    }
                    if inside || k.span().contains(&offset) {
                        return Some(path);
                    }
                }
                _ => {
                    if inside || k.span().contains(&offset) {
                        return Some(path);
                    }
                }
            }
        }
        None
    }
    let root = DeTable::parse(text).ok()?;
    walk(root.get_ref(), offset, "")
}

/// The first TOML date or time in a text: its dotted key path and span. Scenarios use none
/// (times are quantities such as "8 us"), and serde would report one as a table with the
/// private key `$__toml_private_datetime`.
pub fn first_datetime(text: &str) -> Option<(String, Range<usize>)> {
    use toml::de::{DeTable, DeValue};
    fn value(v: &toml::Spanned<DeValue>, path: String) -> Option<(String, Range<usize>)> {
        match v.get_ref() {
            DeValue::Datetime(_) => Some((path, v.span())),
            DeValue::Table(t) => table(t, &path),
            DeValue::Array(items) => items
                .iter()
                .enumerate()
                .find_map(|(n, item)| value(item, format!("{path}[{n}]"))),
            _ => None,
        }
    }
    fn table(t: &DeTable, prefix: &str) -> Option<(String, Range<usize>)> {
        t.iter().find_map(|(k, v)| {
            let path = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            value(v, path)
        })
    }
    let root = DeTable::parse(text).ok()?;
    table(root.get_ref(), "")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_of_keys() {
        let text = "version = 1\n[material]\nnu = 0.6\n[[load]]\na = 1\n[[load]]\namplitude = 3\n";
        let s = span_of(text, "material.nu").unwrap();
        assert_eq!(line_col(text, s.start).0, 3);
        let s = span_of(text, "load[1].amplitude").unwrap();
        assert_eq!(line_col(text, s.start).0, 7);
        assert_eq!(key_at(text, s.start).as_deref(), Some("load[1].amplitude"));
        let nu = text.find("0.6").unwrap();
        assert_eq!(key_at(text, nu).as_deref(), Some("material.nu"));
        assert!(span_of(text, "time.end").is_none());
    }
}
