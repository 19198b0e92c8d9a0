//! Tables chosen by a `type` key (`[[load]]`, `[[probe]]`, `[damping]`, a face table, a time
//! function). serde's internally tagged enums buffer the table before choosing the variant:
//! unit variants then ignore extra keys, and errors lose the line of the value. Here each such
//! table is read straight from TOML into a "raw" struct that holds every key of every type
//! (so errors keep their spans), and the keys present are then checked against the type.

use serde::Deserialize;
use serde::de::{self, Deserializer, MapAccess, Visitor};
use std::fmt;
use std::marker::PhantomData;

/// One `type` of a tagged table: the keys it takes besides `type`, and which are required.
pub struct Variant {
    pub name: &'static str,
    pub keys: &'static [&'static str],
    pub required: &'static [&'static str],
}

/// A tagged table: where it appears (for messages and tests) and its types.
pub struct Tagged {
    pub what: &'static str,
    pub variants: &'static [Variant],
}

/// An error inside a tagged table, with the key below the table when it concerns one.
#[derive(Debug)]
pub struct FieldError {
    pub key: Option<&'static str>,
    pub message: String,
}

impl FieldError {
    pub fn at(key: &'static str, message: impl Into<String>) -> Self {
        FieldError {
            key: Some(key),
            message: message.into(),
        }
    }
}

/// Separates the sub-key from the text in an error message; `decode` takes it apart again
/// where the error gets its key and line (scenario::ScenarioText::parse_error).
const MARK: char = '\u{1f}';

fn encode(e: FieldError) -> String {
    match e.key {
        Some(k) => format!("{MARK}{k}{MARK}{}", e.message),
        None => e.message,
    }
}

/// The sub-key (relative to the table the error's span points at) and the message.
pub fn decode(message: &str) -> (Option<&str>, &str) {
    if let Some(rest) = message.strip_prefix(MARK)
        && let Some((key, text)) = rest.split_once(MARK)
    {
        return (Some(key), text);
    }
    (None, message)
}

impl Tagged {
    /// The variant named by `type`, after checking that every key present belongs to it.
    pub fn variant(&self, kind: &str, present: &[&'static str]) -> Result<&Variant, FieldError> {
        let names: Vec<String> = self
            .variants
            .iter()
            .map(|v| format!("\"{}\"", v.name))
            .collect();
        let v = self
            .variants
            .iter()
            .find(|v| v.name == kind)
            .ok_or_else(|| {
                FieldError::at(
                    "type",
                    format!(
                        "unknown {} type \"{kind}\"; expected one of {}",
                        self.what,
                        names.join(", ")
                    ),
                )
            })?;
        for &k in present {
            if !v.keys.contains(&k) {
                let takes = if v.keys.is_empty() {
                    "takes no other keys".to_string()
                } else {
                    format!(
                        "takes only {}",
                        v.keys
                            .iter()
                            .map(|k| format!("`{k}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                };
                return Err(FieldError::at(
                    k,
                    format!(
                        "`{k}` has no effect in a {} of type \"{kind}\", which {takes}; remove it",
                        self.what
                    ),
                ));
            }
        }
        for &k in v.required {
            if !present.contains(&k) {
                return Err(FieldError {
                    key: None,
                    message: format!(
                        "missing `{k}`: a {} of type \"{kind}\" needs {}",
                        self.what,
                        v.required
                            .iter()
                            .map(|k| format!("`{k}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                });
            }
        }
        Ok(v)
    }
}

/// The value of a key that `Tagged::variant` has checked to be present.
pub fn given<T>(v: Option<T>) -> T {
    v.expect("a required key checked by Tagged::variant")
}

/// Deserialize `T` from a table read as `R` and converted with `TryFrom`, inside the TOML
/// deserializer's own visit of the table, so that an error gets the table's span.
pub fn deserialize_via<'de, D, R, T>(de: D) -> Result<T, D::Error>
where
    D: Deserializer<'de>,
    R: Deserialize<'de>,
    T: TryFrom<R, Error = FieldError>,
{
    struct V<R, T>(PhantomData<(R, T)>);
    impl<'de, R, T> Visitor<'de> for V<R, T>
    where
        R: Deserialize<'de>,
        T: TryFrom<R, Error = FieldError>,
    {
        type Value = T;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a table with a `type` key")
        }
        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
            map_via(map)
        }
    }
    de.deserialize_any(V::<R, T>(PhantomData))
}

/// The same for a table already being visited (a face condition is a name or a table).
pub fn map_via<'de, A, R, T>(map: A) -> Result<T, A::Error>
where
    A: MapAccess<'de>,
    R: Deserialize<'de>,
    T: TryFrom<R, Error = FieldError>,
{
    let raw = R::deserialize(de::value::MapAccessDeserializer::new(map))?;
    T::try_from(raw).map_err(|e| de::Error::custom(encode(e)))
}

/// A raw tagged table: `type` and every key of every variant, each optional, with the list
/// of the keys present.
macro_rules! raw_table {
    ($(#[$m:meta])* $name:ident { $($field:ident : $ty:ty),* $(,)? }) => {
        $(#[$m])*
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            #[serde(rename = "type")]
            pub kind: String,
            $( #[serde(default)] pub $field: Option<$ty>, )*
        }
        impl $name {
            pub fn present(&self) -> Vec<&'static str> {
                let mut v = Vec::new();
                $( if self.$field.is_some() { v.push(stringify!($field)); } )*
                v
            }
        }
    };
}
pub(crate) use raw_table;

#[cfg(test)]
mod tests {
    use super::super::ScenarioText;
    use super::super::extensions::{DAMPING, PROBE};
    use super::super::schema::{FACE, FUNCTION, LOAD};
    use super::*;

    const BASE: &str = r#"version = 1
[specimen]
packing = "cubic"
size = "2.5 mm"
layers = [4, 4, 4]
[material]
preset = "steel"
[rotation]
mode = "independent"
[time]
end = "1 us"
[output]
file = "t.h5"
"#;

    /// A valid value of `key` in the table `what`.
    fn sample(what: &str, key: &str) -> &'static str {
        match (what, key) {
            ("probe", "at") => "\"1 mm\"",
            (_, "at" | "from") => "[0, 0, 0]",
            (_, "points") => "[[0, 0, 0]]",
            (_, "to") => "[\"5 mm\", 0, 0]",
            (_, "velocity" | "direction") => "[0, 0, 1]",
            (_, "function") => "{ type = \"constant\" }",
            (_, "start") => "0",
            (_, "components") => "[\"x\"]",
            (_, "duration" | "rise" | "interval") => "\"1 us\"",
            (_, "face") => "\"x_max\"",
            (_, "automaton" | "n") => "2",
            (_, "amplitude") => "1",
            (_, "name") => "\"p\"",
            (_, "fields") => "[\"velocity\"]",
            (_, "precision") => "\"f32\"",
            (_, "axis") => "\"x\"",
            (_, "ratio" | "normal" | "tangential" | "rotational" | "alpha") => "0.1",
            (_, "c") => "\"1e3 1/s\"",
            _ => panic!("no sample value for {what}.{key}"),
        }
    }

    /// The scenario with one tagged table written inline, and the key path of that table.
    fn scenario(t: &Tagged, body: &str) -> (String, &'static str) {
        match t.what {
            "face condition" => (
                BASE.replace(
                    "[time]",
                    &format!("[boundary]\nx_max = {{ {body} }}\n[time]"),
                ),
                "boundary.x_max",
            ),
            "time function" => (
                format!(
                    "{BASE}[[load]]\ntype = \"force\"\nat = [0, 0, 0]\namplitude = 1\ndirection = [0, 0, 1]\nfunction = {{ {body} }}\n"
                ),
                "load[0].function",
            ),
            "load" => (format!("{BASE}[[load]]\n{body}\n"), "load[0]"),
            "probe" => (format!("{BASE}[[probe]]\n{body}\n"), "probe[0]"),
            "damping" => (format!("{BASE}[damping]\n{body}\n"), "damping"),
            w => panic!("no scenario for {w}"),
        }
    }

    fn error_of(text: &str) -> super::super::ScenarioError {
        let s = ScenarioText::new(text.to_string(), &[]).unwrap();
        match s.setup() {
            Ok(_) => panic!("accepted:\n{text}"),
            Err(e) => e,
        }
    }

    /// Every tagged table and every type: an unknown key and every key of another type are
    /// refused, named with their full path and located on their own line.
    #[test]
    fn every_tagged_table_refuses_extra_keys() {
        let tables: [&Tagged; 5] = [&FACE, &FUNCTION, &LOAD, &PROBE, &DAMPING];
        let mut cases = 0;
        for t in tables {
            let all: Vec<&str> = t
                .variants
                .iter()
                .flat_map(|v| v.keys.iter().copied())
                .collect();
            for v in t.variants {
                let sep = if t.what == "face condition" || t.what == "time function" {
                    ", "
                } else {
                    "\n"
                };
                let mut parts = vec![format!("type = \"{}\"", v.name)];
                for k in v.required {
                    parts.push(format!("{k} = {}", sample(t.what, k)));
                }
                let mut extras: Vec<&str> = all
                    .iter()
                    .copied()
                    .filter(|k| !v.keys.contains(k))
                    .collect();
                extras.sort();
                extras.dedup();
                extras.push("bogus_key");
                for extra in extras {
                    let value = if extra == "bogus_key" {
                        "1"
                    } else {
                        sample(t.what, extra)
                    };
                    let body = format!("{}{sep}{extra} = {value}", parts.join(sep));
                    let (text, path) = scenario(t, &body);
                    let e = error_of(&text);
                    let want = format!("{path}.{extra}");
                    assert_eq!(e.key.as_deref(), Some(want.as_str()), "{e:?}\n{text}");
                    let span = e.span.clone().expect("a located error");
                    assert!(
                        text[span.start..].starts_with(value)
                            || text[span.start..].starts_with(extra),
                        "{e:?} points at {:?}",
                        &text[span.start..(span.start + 20).min(text.len())]
                    );
                    cases += 1;
                }
            }
        }
        assert!(cases > 40, "{cases} cases");
    }

    /// No serde internally tagged enum is left in the schema (they ignore extra keys).
    #[test]
    fn no_serde_tagged_enums() {
        for src in [include_str!("schema.rs"), include_str!("extensions.rs")] {
            assert!(!src.contains(concat!("tag = ", "\"type\"")));
        }
    }

    /// An error inside the second entry of an array of tables names that entry and points at
    /// its line.
    #[test]
    fn errors_in_later_entries_name_the_entry() {
        let load = "[[load]]\ntype = \"force\"\nat = [0, 0, 0]\namplitude = 1\ndirection = [0, 0, 1]\nfunction = { type = \"constant\" }\n";
        let bad = "[[load]]\ntype = \"force\"\nat = [0, 0, 0]\namplitude = 1\ndirection = [0, 0, 1]\nfunction = { type = \"sine_dome\", duration = \"5 kg\" }\n";
        let text = format!("{BASE}{load}{bad}");
        let e = error_of(&text);
        assert_eq!(e.key.as_deref(), Some("load[1].function.duration"), "{e:?}");
        assert!(text[e.span.unwrap().start..].starts_with("\"5 kg\""));
        let bad = bad
            .replace("\"5 kg\"", "\"5 us\"")
            .replace("amplitude = 1\n", "");
        let text = format!("{BASE}{load}{bad}");
        let e = error_of(&text);
        assert_eq!(e.key.as_deref(), Some("load[1]"), "{e:?}");
        assert!(e.message.contains("missing `amplitude`"), "{e:?}");
        let line = super::super::error::line_col(&text, e.span.unwrap().start).0;
        assert_eq!(
            line,
            text[..text.rfind("[[load]]").unwrap()].lines().count() + 1
        );
        let probe = "[[probe]]\ntype = \"points\"\nname = \"a\"\npoints = [[0, 0, 0]]\nfields = [\"velocity\"]\n";
        let text = format!(
            "{BASE}{probe}{}",
            probe
                .replace("\"a\"", "\"b\"")
                .replace("[[0, 0, 0]]", "[[0, 0, \"1 kg\"]]")
        );
        let e = error_of(&text);
        assert_eq!(e.key.as_deref(), Some("probe[1].points[0]"), "{e:?}");
        assert!(text[e.span.unwrap().start..].starts_with("\"1 kg\""));
    }

    #[test]
    fn datetimes_are_named() {
        let text = BASE.replace("end = \"1 us\"", "end = 1979-05-27T07:32:00Z");
        let e = error_of(&text);
        assert_eq!(e.key.as_deref(), Some("time.end"), "{e:?}");
        assert!(e.message.contains("date"), "{e:?}");
        let text = BASE.replace(
            "[time]",
            "[damping]\ntype = \"local\"\nalpha = 07:32:00\n[time]",
        );
        let e = error_of(&text);
        assert_eq!(e.key.as_deref(), Some("damping.alpha"), "{e:?}");
    }
}
