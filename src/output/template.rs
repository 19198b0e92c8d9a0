//! Output names for sweeps: `{a.b}` in an output path is replaced by the value of the
//! scenario key `a.b` (after `--set`), `{index}` by the job-array index (SLURM_ARRAY_TASK_ID,
//! else MDCA_INDEX), `{{` and `}}` by braces. A job array then needs no shell string building:
//! `mdca run lamb.toml --set material.density=$D -o 'runs/lamb_{material.density}.h5'`.

/// The characters kept from a value in a file name; any other run becomes one `_`.
fn file_safe(value: &str) -> String {
    let mut out = String::new();
    for c in value.chars() {
        if c.is_ascii_alphanumeric() || ".+-".contains(c) {
            out.push(c);
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_string()
}

/// The text of a TOML value as a file-name part: strings without their quotes.
fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Array(a) => a.iter().map(value_text).collect::<Vec<_>>().join("_"),
        other => other.to_string(),
    }
}

/// The array index of a job: SLURM_ARRAY_TASK_ID, else MDCA_INDEX.
fn job_index(env: &dyn Fn(&str) -> Option<String>) -> Result<String, String> {
    for var in ["SLURM_ARRAY_TASK_ID", "MDCA_INDEX"] {
        if let Some(v) = env(var).filter(|v| !v.is_empty()) {
            return Ok(file_safe(&v));
        }
    }
    Err("{index} needs SLURM_ARRAY_TASK_ID (a SLURM job array) or MDCA_INDEX to be set".into())
}

/// Expand the placeholders of `template` from the effective scenario text and the
/// environment. A template without braces is returned as it is.
pub fn expand(
    template: &str,
    scenario: &str,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<String, String> {
    if !template.contains(['{', '}']) {
        return Ok(template.to_string());
    }
    let table: Option<toml::Table> = scenario.parse().ok();
    let mut out = String::new();
    let mut rest = template;
    while let Some(i) = rest.find(['{', '}']) {
        out.push_str(&rest[..i]);
        let tail = &rest[i..];
        if let Some(r) = tail.strip_prefix("{{") {
            out.push('{');
            rest = r;
            continue;
        }
        if let Some(r) = tail.strip_prefix("}}") {
            out.push('}');
            rest = r;
            continue;
        }
        if tail.starts_with('}') {
            return Err(format!(
                "`{template}`: a `}}` without its `{{` (write `}}}}` for a brace)"
            ));
        }
        let Some(end) = tail.find('}') else {
            return Err(format!(
                "`{template}`: a `{{` without its `}}` (write `{{{{` for a brace)"
            ));
        };
        let key = &tail[1..end];
        let value = if key == "index" {
            job_index(env)?
        } else {
            let mut v: Option<&toml::Value> = None;
            for (k, part) in key.split('.').enumerate() {
                v = if k == 0 {
                    table.as_ref().and_then(|t| t.get(part))
                } else {
                    v.and_then(|x| x.get(part))
                };
            }
            match v {
                Some(toml::Value::Table(_)) => {
                    return Err(format!("`{{{key}}}` is a table, not a value"));
                }
                Some(v) => file_safe(&value_text(v)),
                None => {
                    return Err(format!(
                        "`{{{key}}}`: the scenario has no key `{key}` (use a key of the scenario, as in --set, or {{index}})"
                    ));
                }
            }
        };
        if value.is_empty() {
            return Err(format!("`{{{key}}}` gives an empty name part"));
        }
        out.push_str(&value);
        rest = &tail[end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCEN: &str =
        "[material]\ndensity = \"7800 kg/m^3\"\nvp = 5950.0\n[rotation]\nmode = \"cosserat\"\n";

    fn no_env(_: &str) -> Option<String> {
        None
    }

    #[test]
    fn keys_index_and_braces() {
        let env = |k: &str| (k == "SLURM_ARRAY_TASK_ID").then(|| "7".to_string());
        assert_eq!(
            expand(
                "runs/lamb_{material.density}_{rotation.mode}_{index}.h5",
                SCEN,
                &env
            )
            .unwrap(),
            "runs/lamb_7800_kg_m_3_cosserat_7.h5"
        );
        assert_eq!(
            expand("a_{material.vp}.h5", SCEN, &no_env).unwrap(),
            "a_5950.0.h5"
        );
        assert_eq!(expand("{{x}}.h5", SCEN, &no_env).unwrap(), "{x}.h5");
        assert_eq!(expand("plain.h5", SCEN, &no_env).unwrap(), "plain.h5");
        let mdca = |k: &str| (k == "MDCA_INDEX").then(|| "3".to_string());
        assert_eq!(expand("r{index}.h5", SCEN, &mdca).unwrap(), "r3.h5");
    }

    #[test]
    fn errors_name_what_is_wrong() {
        let e = expand("a_{material.rho}.h5", SCEN, &no_env).unwrap_err();
        assert!(e.contains("no key `material.rho`"), "{e}");
        let e = expand("a_{index}.h5", SCEN, &no_env).unwrap_err();
        assert!(e.contains("SLURM_ARRAY_TASK_ID"), "{e}");
        let e = expand("a_{material}.h5", SCEN, &no_env).unwrap_err();
        assert!(e.contains("is a table"), "{e}");
        assert!(expand("a_{material.vp.h5", SCEN, &no_env).is_err());
        assert!(expand("a_}.h5", SCEN, &no_env).is_err());
    }
}
