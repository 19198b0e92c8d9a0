//! Scenario files: TOML schema (`schema`), quantities with units (`quantity`), validation
//! into a `Setup` (`build`), errors with key, line and message (`error`), and command-line
//! overrides (`--set key=value`).

pub mod build;
pub mod error;
pub mod extensions;
pub mod quantity;
pub mod schema;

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
            let key = key.trim();
            let value = value.trim();
            let parsed: toml_edit::Value = value
                .parse()
                .unwrap_or_else(|_| toml_edit::Value::from(value));
            let parts: Vec<&str> = key.split('.').collect();
            if parts.iter().any(|p| p.is_empty()) {
                return Err(ScenarioError::general(format!(
                    "--set `{o}`: empty key segment"
                )));
            }
            let mut item = doc.as_item_mut();
            let mut continue_outer = false;
            for p in &parts[..parts.len() - 1] {
                // `load[1]` selects an element of an array of tables.
                let (name, index) = match p.split_once('[') {
                    Some((n, rest)) => {
                        let i = rest.trim_end_matches(']').parse::<usize>().map_err(|_| {
                            ScenarioError::general(format!("--set `{o}`: bad index in `{p}`"))
                        })?;
                        (n, Some(i))
                    }
                    None => (*p, None),
                };
                if item.get(name).is_none() {
                    if index.is_some() {
                        return Err(ScenarioError::general(format!(
                            "--set `{o}`: the scenario has no `{name}` array"
                        )));
                    }
                    item[name] = toml_edit::table();
                }
                item = &mut item[name];
                if let Some(i) = index {
                    let len = item.as_array_of_tables().map_or(0, |a| a.len());
                    match item.as_array_of_tables_mut().and_then(|a| a.get_mut(i)) {
                        Some(t) => {
                            // Re-enter through the table as an item.
                            let t: &mut toml_edit::Table = t;
                            let last = parts[parts.len() - 1];
                            if parts.len() > 2 && !std::ptr::eq(p, &parts[parts.len() - 2]) {
                                return Err(ScenarioError::general(format!(
                                    "--set `{o}`: indices are supported on the last table only"
                                )));
                            }
                            t[last] = toml_edit::value(parsed.clone());
                        }
                        None => {
                            return Err(ScenarioError::general(format!(
                                "--set `{o}`: `{name}` has {len} entries, no index {i}"
                            )));
                        }
                    }
                    continue_outer = true;
                    break;
                }
                if !item.is_table_like() {
                    return Err(ScenarioError::general(format!(
                        "--set `{o}`: `{p}` is not a table"
                    )));
                }
            }
            if continue_outer {
                continue;
            }
            item[parts[parts.len() - 1]] = toml_edit::value(parsed);
        }
        Ok(ScenarioText {
            effective: doc.to_string(),
            original,
            overrides: overrides.to_vec(),
        })
    }

    /// Parse and validate.
    pub fn setup(&self) -> Result<Setup, ScenarioError> {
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
        let key = span
            .as_ref()
            .and_then(|s| error::key_at(&self.effective, s.start));
        ScenarioError { key, message, span }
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
