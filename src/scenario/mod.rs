//! Scenario files: TOML schema (`schema`), quantities with units (`quantity`), validation
//! into a `Setup` (`build`, one check per section in `build/check_*.rs`), errors with key,
//! line and message (`error`), and command-line overrides (`--set key=value`).

pub mod build;
pub mod error;
pub mod extensions;
pub mod quantity;
pub mod schema;
pub mod tagged;

pub use build::{Built, FaceCondition, Setup};
pub use error::ScenarioError;

/// A scenario text after `--set` overrides, ready to validate.
#[derive(Clone, Debug)]
pub struct ScenarioText {
    /// The file as given.
    pub original: String,
    /// The text with overrides applied (what is parsed and stored in the output).
    pub effective: String,
    pub overrides: Vec<String>,
}

impl ScenarioText {
    /// Apply `key=value` overrides; values are TOML values, or strings when they do not parse.
    pub fn new(original: String, overrides: &[String]) -> Result<Self, ScenarioError> {
        if overrides.is_empty() {
            return Ok(ScenarioText {
                effective: original.clone(),
                original,
                overrides: Vec::new(),
            });
        }
        let mut doc: toml_edit::DocumentMut =
            original
                .parse()
                .map_err(|e: toml_edit::TomlError| ScenarioError {
                    key: None,
                    message: e.message().to_string(),
                    span: e.span(),
                })?;
        for o in overrides {
            let (key, value) = o.split_once('=').ok_or_else(|| {
                ScenarioError::general(format!(
                    "--set `{o}`: expected KEY=VALUE, e.g. material.density=7850"
                ))
            })?;
            let value = value.trim();
            let parsed: toml_edit::Value = value
                .parse()
                .unwrap_or_else(|_| toml_edit::Value::from(value));
            let path = override_path(o, key.trim())?;
            set_in(doc.as_table_mut(), false, &path, parsed)
                .map_err(|m| ScenarioError::general(format!("--set `{o}`: {m}")))?;
        }
        Ok(ScenarioText {
            effective: doc.to_string(),
            original,
            overrides: overrides.to_vec(),
        })
    }

    /// Parse and validate.
    pub fn setup(&self) -> Result<Setup, ScenarioError> {
        if let Some((key, span)) = error::first_datetime(&self.effective) {
            return Err(ScenarioError {
                key: Some(key),
                message: "a TOML date or time is not a value of any scenario key; write a time \
                          as a quantity such as \"8 us\" (quote text values)"
                    .into(),
                span: Some(span),
            });
        }
        let file: schema::ScenarioFile =
            toml::from_str(&self.effective).map_err(|e| self.parse_error(&e))?;
        Setup::from_file(&file).map_err(|e| self.locate(e))
    }

    fn parse_error(&self, e: &toml::de::Error) -> ScenarioError {
        let message = e.message().trim().to_string();
        let span = e.span();
        // A missing top-level table is reported at the start of the document: say what is missing.
        if let (Some(s), Some(name)) = (&span, message.strip_prefix("missing field `"))
            && s.start == 0
        {
            let name = name.trim_end_matches('`');
            return ScenarioError::general(format!(
                "missing the required `{name}` {} (see docs/scenario.md)",
                if name == "version" { "key" } else { "table" }
            ));
        }
        let base = span
            .as_ref()
            .and_then(|s| error::key_at(&self.effective, s.start));
        // An error from a tagged table names the key below the table its span points at.
        let (sub, text) = tagged::decode(&message);
        match sub {
            Some(sub) => {
                let key = match base {
                    Some(b) => format!("{b}.{sub}"),
                    None => sub.to_string(),
                };
                ScenarioError {
                    span: error::span_of(&self.effective, &key).or(span),
                    key: Some(key),
                    message: text.to_string(),
                }
            }
            None => ScenarioError {
                key: base,
                message,
                span,
            },
        }
    }

    /// Render an error; with overrides, say that lines refer to the overridden text.
    pub fn render(&self, e: &ScenarioError, source_name: &str) -> String {
        let mut r = e.render(source_name, &self.effective);
        if !self.overrides.is_empty() {
            r.push_str(&format!(
                "\n(line numbers refer to the scenario after the --set overrides: {})",
                self.overrides.join(", ")
            ));
        }
        r
    }

    /// Attach the span of the error's key.
    pub fn locate(&self, mut e: ScenarioError) -> ScenarioError {
        if e.span.is_none()
            && let Some(k) = &e.key
        {
            e.span = error::span_of(&self.effective, k);
        }
        e
    }
}

/// One segment of an override key: a name and, for an array of tables, an index.
struct Segment<'a> {
    name: &'a str,
    index: Option<usize>,
}

/// Split `a.b[2].c` into segments; names are TOML bare keys.
fn override_path<'a>(o: &str, key: &'a str) -> Result<Vec<Segment<'a>>, ScenarioError> {
    let bad = |what: String| ScenarioError::general(format!("--set `{o}`: {what}"));
    let mut out = Vec::new();
    for part in key.split('.') {
        let part = part.trim();
        let (name, index) = match part.split_once('[') {
            None => (part, None),
            Some((name, rest)) => {
                let Some(digits) = rest.strip_suffix(']') else {
                    return Err(bad(format!(
                        "`{part}` lacks its closing `]` (write NAME[INDEX], e.g. load[0])"
                    )));
                };
                let i = digits.parse::<usize>().map_err(|_| {
                    bad(format!(
                        "bad index in `{part}`: expected a number from 0, e.g. load[0]"
                    ))
                })?;
                (name, Some(i))
            }
        };
        if name.is_empty() {
            return Err(bad("empty key segment".into()));
        }
        if !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(bad(format!(
                "`{part}` is not a key: use letters, digits, `_` and `-`, and [INDEX] after an array name"
            )));
        }
        out.push(Segment { name, index });
    }
    if out.last().is_some_and(|s| s.index.is_some()) {
        return Err(bad(
            "the key ends in an index: name a key inside the entry, e.g. load[0].amplitude".into(),
        ));
    }
    Ok(out)
}

/// Set `value` at `path` below `table`, creating missing tables (inline ones inside an
/// inline table).
fn set_in(
    table: &mut dyn toml_edit::TableLike,
    inline: bool,
    path: &[Segment],
    value: toml_edit::Value,
) -> Result<(), String> {
    let (seg, rest) = path.split_first().expect("a non-empty override path");
    if rest.is_empty() {
        table.insert(seg.name, toml_edit::Item::Value(value));
        return Ok(());
    }
    if table.get(seg.name).is_none() {
        if seg.index.is_some() {
            return Err(format!("the scenario has no `{}` array", seg.name));
        }
        let new = if inline {
            toml_edit::Item::Value(toml_edit::Value::InlineTable(Default::default()))
        } else {
            toml_edit::table()
        };
        table.insert(seg.name, new);
    }
    let item = table.get_mut(seg.name).expect("inserted above");
    match seg.index {
        Some(i) => {
            let len;
            let entry: Option<(&mut dyn toml_edit::TableLike, bool)> =
                if let Some(a) = item.as_array_of_tables_mut() {
                    len = a.len();
                    a.get_mut(i)
                        .map(|t| (t as &mut dyn toml_edit::TableLike, false))
                } else if let Some(a) = item.as_array_mut() {
                    len = a.len();
                    a.get_mut(i)
                        .and_then(|v| v.as_inline_table_mut())
                        .map(|t| (t as &mut dyn toml_edit::TableLike, true))
                } else {
                    return Err(format!("`{}` is not an array of tables", seg.name));
                };
            match entry {
                Some((t, inline)) => set_in(t, inline, rest, value),
                None => Err(format!("`{}` has {len} entries, no index {i}", seg.name)),
            }
        }
        None => {
            let inline = item.is_inline_table();
            match item.as_table_like_mut() {
                Some(t) => set_in(t, inline, rest, value),
                None => Err(format!("`{}` is not a table", seg.name)),
            }
        }
    }
}
