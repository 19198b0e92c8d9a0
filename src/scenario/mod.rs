//! Scenario files: TOML schema (`schema`), quantities with units (`quantity`), validation
//! into a `Setup` (`build`), errors with key, line and message (`error`), and command-line
//! overrides (`--set key=value`).

pub mod build;
pub mod error;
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
            for p in &parts[..parts.len() - 1] {
                if item.get(p).is_none() {
                    item[p] = toml_edit::table();
                }
                item = &mut item[p];
                if !item.is_table_like() {
                    return Err(ScenarioError::general(format!(
                        "--set `{o}`: `{p}` is not a table"
                    )));
                }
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
            toml::from_str(&self.effective).map_err(|e| ScenarioError {
                key: None,
                message: e.message().trim().to_string(),
                span: e.span(),
            })?;
        Setup::from_file(&file).map_err(|e| self.locate(e))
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
