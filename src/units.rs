//! Physical quantities written with units in scenario files, e.g. `"2.5 mm"`, `"7800 kg/m^3"`.
//!
//! Conversion to SI is exact: the power of ten contributed by prefixes is folded into the
//! number's own decimal exponent *before* the decimal-to-binary conversion, so `"0.084 us"`
//! gives the same `f64` as the literal `0.084e-6` (no extra rounding from a scale factor).

use std::f64::consts::PI;
use std::fmt;
use std::iter::Peekable;
use std::str::Chars;

/// Physical dimension as exponents of (mass kg, length m, time s). Angles are dimensionless.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dim {
    pub mass: i8,
    pub length: i8,
    pub time: i8,
}

impl Dim {
    const fn new(mass: i8, length: i8, time: i8) -> Dim {
        Dim { mass, length, time }
    }

    pub const DIMENSIONLESS: Dim = Dim::new(0, 0, 0);
    pub const LENGTH: Dim = Dim::new(0, 1, 0);
    pub const TIME: Dim = Dim::new(0, 0, 1);
    pub const MASS: Dim = Dim::new(1, 0, 0);
    pub const VELOCITY: Dim = Dim::new(0, 1, -1);
    pub const ACCELERATION: Dim = Dim::new(0, 1, -2);
    pub const FORCE: Dim = Dim::new(1, 1, -2);
    pub const PRESSURE: Dim = Dim::new(1, -1, -2);
    pub const DENSITY: Dim = Dim::new(1, -3, 0);
    pub const ENERGY: Dim = Dim::new(1, 2, -2);
    /// 1/s, also angular velocity (rad/s).
    pub const FREQUENCY: Dim = Dim::new(0, 0, -1);
    /// N·m (same exponents as energy).
    pub const MOMENT: Dim = Dim::new(1, 2, -2);
    /// kg m^2.
    pub const MOMENT_OF_INERTIA: Dim = Dim::new(1, 2, 0);
    /// N/m: a force per unit thickness (2D loads).
    pub const FORCE_PER_LENGTH: Dim = Dim::new(1, 0, -2);
    /// kg m: a moment of inertia per unit thickness (2D automata).
    pub const INERTIA_PER_LENGTH: Dim = Dim::new(1, 1, 0);
    pub const AREA: Dim = Dim::new(0, 2, 0);
    pub const VOLUME: Dim = Dim::new(0, 3, 0);
    const POWER: Dim = Dim::new(1, 2, -3);

    /// Human name plus SI unit for messages, e.g. "pressure (Pa)"; falls back to "kg^a m^b s^c".
    pub fn describe(&self) -> String {
        self.name().map_or_else(|| self.exponents(), str::to_string)
    }

    fn name(&self) -> Option<&'static str> {
        Some(match *self {
            Dim::DIMENSIONLESS => "dimensionless (1, rad, deg)",
            Dim::LENGTH => "length (m)",
            Dim::TIME => "time (s)",
            Dim::MASS => "mass (kg)",
            Dim::VELOCITY => "velocity (m/s)",
            Dim::ACCELERATION => "acceleration (m/s^2)",
            Dim::FORCE => "force (N)",
            Dim::PRESSURE => "pressure (Pa)",
            Dim::DENSITY => "density (kg/m^3)",
            Dim::ENERGY => "energy or moment (J, N·m)",
            Dim::FREQUENCY => "frequency or angular velocity (1/s, Hz, rad/s)",
            Dim::MOMENT_OF_INERTIA => "moment of inertia (kg m^2)",
            Dim::FORCE_PER_LENGTH => "force per unit thickness (N/m)",
            Dim::INERTIA_PER_LENGTH => "moment of inertia per unit thickness (kg m)",
            Dim::AREA => "area (m^2)",
            Dim::VOLUME => "volume (m^3)",
            Dim::POWER => "power (W)",
            _ => return None,
        })
    }

    fn exponents(&self) -> String {
        format!("kg^{} m^{} s^{}", self.mass, self.length, self.time)
    }

    /// Noun phrase for messages: "a length (m)", "an area (m^2)", "dimensionless".
    fn phrase(&self) -> String {
        match self.name() {
            _ if *self == Dim::DIMENSIONLESS => "dimensionless".to_string(),
            Some(name) if name.starts_with(['a', 'e', 'i', 'o', 'u']) => format!("an {name}"),
            Some(name) => format!("a {name}"),
            None => format!("of dimension {}", self.exponents()),
        }
    }
}

/// Why a quantity string could not be parsed or has the wrong dimension.
#[derive(Debug, Clone, PartialEq)]
pub enum UnitError {
    /// The string is empty or only whitespace.
    Empty,
    /// The string does not start with a number.
    NoNumber { text: String },
    /// A bare number was given where a dimensional quantity is expected.
    MissingUnit { text: String, expected: Dim },
    /// A unit symbol is not recognised; `suggestions` are case-insensitive matches.
    UnknownUnit {
        symbol: String,
        suggestions: Vec<String>,
    },
    /// The unit expression is malformed (stray character, dangling operator, bad exponent).
    Syntax { text: String, reason: String },
    /// The number, or the value after conversion to SI, is infinite or NaN.
    NonFinite { text: String },
    /// The quantity parsed but has a different dimension than expected.
    WrongDimension {
        text: String,
        found: Dim,
        expected: Dim,
    },
}

impl fmt::Display for UnitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UnitError::Empty => write!(
                f,
                "empty quantity; expected a number followed by a unit, e.g. \"2.5 mm\""
            ),
            UnitError::NoNumber { text } => write!(
                f,
                "expected a number followed by a unit, e.g. \"2.5 mm\", got \"{text}\""
            ),
            UnitError::MissingUnit { text, expected } => {
                write!(
                    f,
                    "missing unit in `{text}`; expected {}",
                    expected.phrase()
                )
            }
            UnitError::UnknownUnit {
                symbol,
                suggestions,
            } => {
                write!(f, "unknown unit `{symbol}`")?;
                if !suggestions.is_empty() {
                    let quoted: Vec<String> =
                        suggestions.iter().map(|s| format!("`{s}`")).collect();
                    write!(f, "; did you mean {}?", quoted.join(" or "))?;
                }
                Ok(())
            }
            UnitError::Syntax { text, reason } => {
                write!(f, "invalid unit expression in `{text}`: {reason}")
            }
            UnitError::NonFinite { text } => write!(f, "`{text}` is not a finite number"),
            UnitError::WrongDimension {
                text,
                found,
                expected,
            } => write!(
                f,
                "`{text}` is {}, expected {}",
                found.phrase(),
                expected.phrase()
            ),
        }
    }
}

impl std::error::Error for UnitError {}

/// SI prefixes with their powers of ten; "da" precedes "d" so the longer one is tried first.
#[rustfmt::skip]
const PREFIXES: [(&str, i64); 20] = [
    ("Y", 24), ("Z", 21), ("E", 18), ("P", 15), ("T", 12), ("G", 9), ("M", 6), ("k", 3),
    ("h", 2), ("da", 1), ("d", -1), ("c", -2), ("m", -3), ("u", -6), ("µ", -6), ("μ", -6),
    ("n", -9), ("p", -12), ("f", -15), ("a", -18),
];

/// Base symbols: (symbol, power of ten relative to SI, dimension, accepts prefixes).
/// `deg` additionally carries the non-decimal factor π/180 (see `lookup`).
#[rustfmt::skip]
const BASES: [(&str, i64, Dim, bool); 11] = [
    ("m", 0, Dim::LENGTH, true), ("s", 0, Dim::TIME, true), ("g", -3, Dim::MASS, true),
    ("N", 0, Dim::FORCE, true), ("Pa", 0, Dim::PRESSURE, true), ("J", 0, Dim::ENERGY, true),
    ("W", 0, Dim::POWER, true), ("Hz", 0, Dim::FREQUENCY, true),
    ("rad", 0, Dim::DIMENSIONLESS, true), ("bar", 5, Dim::PRESSURE, true),
    ("deg", 0, Dim::DIMENSIONLESS, false),
];

/// A resolved unit symbol: (power of ten, dimension, is degrees).
type Unit = (i64, Dim, bool);

fn lookup(sym: &str) -> Option<Unit> {
    let base = |s: &str| BASES.iter().find(|b| b.0 == s);
    // Whole-token match first so "Pa" is pascal, not peta-"a", and "m" is metre.
    if let Some(b) = base(sym) {
        return Some((b.1, b.2, b.0 == "deg"));
    }
    PREFIXES.iter().find_map(|&(p, e)| {
        let b = base(sym.strip_prefix(p)?)?;
        b.3.then_some((b.1 + e, b.2, false))
    })
}

/// Valid symbols equal to `sym` ignoring case (e.g. "Gpa" -> "GPa"), plus a few common slips.
fn suggestions(sym: &str) -> Vec<String> {
    let lower = sym.to_lowercase();
    let prefixed = PREFIXES.iter().flat_map(|&(p, _)| {
        BASES
            .iter()
            .filter(|b| b.3)
            .map(move |b| format!("{p}{}", b.0))
    });
    let mut out: Vec<String> = BASES
        .iter()
        .map(|b| b.0.to_string())
        .chain(prefixed)
        .filter(|c| c.to_lowercase() == lower)
        .collect();
    if out.is_empty() {
        let hint = match lower.as_str() {
            "sec" | "secs" | "second" | "seconds" => "s",
            "degree" | "degrees" | "degs" => "deg",
            "micron" | "microns" => "um",
            _ => return out,
        };
        out.push(hint.to_string());
    }
    out
}

/// Accumulated unit scale: power of ten, power of (π/180), and dimension exponents.
#[derive(Default)]
struct Scale {
    exp10: i64,
    deg: i64,
    dim: [i64; 3],
}

impl Scale {
    fn add(&mut self, (exp10, dim, deg): Unit, power: i64) {
        self.exp10 += exp10 * power;
        self.deg += i64::from(deg) * power;
        for (acc, e) in self.dim.iter_mut().zip([dim.mass, dim.length, dim.time]) {
            *acc += i64::from(e) * power;
        }
    }
}

/// A number for a message: plain where that is short, else in scientific notation, so that
/// 1e300 never prints as 301 digits.
pub fn num(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-3..1e6).contains(&a) || !a.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Parse "number [unit expression]" into the SI value, checking the dimension.
/// A bare number is accepted only when `expected` is dimensionless.
pub fn parse_quantity(text: &str, expected: Dim) -> Result<f64, UnitError> {
    let (value, dim, has_unit) = parse_inner(text)?;
    let text = text.trim().to_string();
    if !has_unit && expected != Dim::DIMENSIONLESS {
        return Err(UnitError::MissingUnit { text, expected });
    }
    if dim != expected {
        return Err(UnitError::WrongDimension {
            text,
            found: dim,
            expected,
        });
    }
    Ok(value)
}

/// Parse and return the SI value and its dimension without checking.
pub fn parse_any(text: &str) -> Result<(f64, Dim), UnitError> {
    parse_inner(text).map(|(value, dim, _)| (value, dim))
}

fn parse_inner(text: &str) -> Result<(f64, Dim, bool), UnitError> {
    let text = text.trim();
    if text.is_empty() {
        return Err(UnitError::Empty);
    }
    let t = text.to_string();
    let Some((mantissa, num_exp, rest)) = split_number(text) else {
        return Err(UnitError::NoNumber { text: t });
    };
    let rest = rest.trim_start();
    let scale = if rest.is_empty() {
        Scale::default()
    } else {
        parse_unit_expr(rest, text)?
    };
    let syntax = |reason: &str| UnitError::Syntax {
        text: t.clone(),
        reason: reason.into(),
    };
    let exp = num_exp.saturating_add(scale.exp10);
    let mut value: f64 = format!("{mantissa}e{exp}")
        .parse()
        .map_err(|_| syntax("malformed number"))?;
    if scale.deg != 0 {
        value *= (PI / 180.0).powi(scale.deg.clamp(-1000, 1000) as i32);
    }
    if !value.is_finite() {
        return Err(UnitError::NonFinite { text: t });
    }
    let [mass, length, time] = scale.dim.map(i8::try_from);
    let dim = match (mass, length, time) {
        (Ok(mass), Ok(length), Ok(time)) => Dim { mass, length, time },
        _ => return Err(syntax("dimension exponent out of range")),
    };
    Ok((value, dim, !rest.is_empty()))
}

/// Split a leading float into (mantissa without underscores, decimal exponent, rest).
fn split_number(s: &str) -> Option<(String, i64, &str)> {
    let b = s.as_bytes();
    let mut i = 0;
    let mut mantissa = String::new();
    if let Some(&c @ (b'+' | b'-')) = b.first() {
        mantissa.push(c as char);
        i = 1;
    }
    // Digits with `_` separators allowed after the first digit of a run ("1_000").
    let take_digits = |i: &mut usize, out: &mut String| {
        let start = out.len();
        while let Some(&c) = b.get(*i) {
            if c.is_ascii_digit() {
                out.push(c as char);
            } else if c != b'_' || out.len() == start {
                break;
            }
            *i += 1;
        }
        out.len() - start
    };
    let mut digits = take_digits(&mut i, &mut mantissa);
    if b.get(i) == Some(&b'.') {
        mantissa.push('.');
        i += 1;
        digits += take_digits(&mut i, &mut mantissa);
    }
    if digits == 0 {
        return None;
    }
    let mut exp = 0i64;
    // An `e` only starts an exponent if digits follow, so "1em" leaves the unit "em".
    if matches!(b.get(i), Some(b'e' | b'E')) {
        let mut j = i + 1;
        let negative = b.get(j) == Some(&b'-');
        if matches!(b.get(j), Some(b'+' | b'-')) {
            j += 1;
        }
        if b.get(j).is_some_and(u8::is_ascii_digit) {
            while let Some(&d) = b.get(j).filter(|d| d.is_ascii_digit()) {
                exp = exp.saturating_mul(10).saturating_add(i64::from(d - b'0'));
                j += 1;
            }
            exp = if negative { -exp } else { exp };
            i = j;
        }
    }
    // Only ASCII was consumed, so `i` is a char boundary.
    Some((mantissa, exp, &s[i..]))
}

fn parse_unit_expr(expr: &str, text: &str) -> Result<Scale, UnitError> {
    let syntax = |reason: String| UnitError::Syntax {
        text: text.to_string(),
        reason,
    };
    let mut scale = Scale::default();
    let mut chars = expr.chars().peekable();
    let mut denominator = false;
    let mut need_factor = true; // at the start and after an explicit operator
    let mut first = true;
    loop {
        let mut spaced = false;
        while chars.next_if(|c| c.is_whitespace()).is_some() {
            spaced = true;
        }
        let Some(&c) = chars.peek() else { break };
        match c {
            '*' | '·' | '⋅' | '/' => {
                if need_factor {
                    return Err(syntax(format!("expected a unit before `{c}`")));
                }
                chars.next();
                // Everything after a `/` is in the denominator: "kg/m^3", "m/s/s".
                denominator |= c == '/';
                need_factor = true;
            }
            _ if !need_factor && !spaced => {
                return Err(syntax(format!("missing separator before `{c}`")));
            }
            _ if c.is_alphabetic() => {
                let mut sym = String::new();
                while let Some(c) = chars.next_if(|c| c.is_alphabetic()) {
                    sym.push(c);
                }
                let unit = lookup(&sym).ok_or_else(|| UnitError::UnknownUnit {
                    suggestions: suggestions(&sym),
                    symbol: sym.clone(),
                })?;
                let power = parse_power(&mut chars)
                    .map_err(|reason| syntax(format!("{reason} after `{sym}`")))?;
                scale.add(unit, if denominator { -power } else { power });
                need_factor = false;
            }
            // A leading "1" is allowed as the numerator of "1/s".
            '1' if first && chars.clone().skip(1).find(|c| !c.is_whitespace()) == Some('/') => {
                chars.next();
                need_factor = false;
            }
            _ => return Err(syntax(format!("unexpected character `{c}`"))),
        }
        first = false;
    }
    if need_factor {
        return Err(syntax(
            "expected a unit after the last operator".to_string(),
        ));
    }
    Ok(scale)
}

fn superscript(c: char) -> Option<char> {
    if c == '⁻' {
        return Some('-');
    }
    let d = "⁰¹²³⁴⁵⁶⁷⁸⁹".chars().position(|s| s == c)?;
    char::from_digit(d as u32, 10)
}

/// Optional exponent after a symbol: "^-3", "^2", "-3", "3", "²", "⁻¹"; default 1.
fn parse_power(chars: &mut Peekable<Chars>) -> Result<i64, &'static str> {
    let caret = chars.next_if_eq(&'^').is_some();
    let mut digits = String::new();
    if let Some(sign) = chars.next_if(|&c| c == '-' || (caret && c == '+')) {
        digits.push(sign);
    }
    while let Some(d) = chars.next_if(char::is_ascii_digit) {
        digits.push(d);
    }
    if digits.is_empty() && !caret {
        while let Some(d) = chars.peek().and_then(|&c| superscript(c)) {
            chars.next();
            digits.push(d);
        }
        if digits.is_empty() {
            return Ok(1);
        }
    }
    // i8 bounds keep the accumulated exponents far from overflow.
    digits
        .parse::<i8>()
        .map(i64::from)
        .map_err(|_| "expected an integer exponent in -128..=127")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    fn err(text: &str, dim: Dim) -> UnitError {
        parse_quantity(text, dim).expect_err(text)
    }

    #[test]
    fn exact_values() {
        use Dim as D;
        let cases = [
            ("2.5 mm", 2.5e-3, D::LENGTH),
            ("5 us", 5e-6, D::TIME),
            ("5 µs", 5e-6, D::TIME),
            ("5 μs", 5e-6, D::TIME),
            ("79 GPa", 79e9, D::PRESSURE),
            ("7800 kg/m^3", 7800.0, D::DENSITY),
            ("5.95 km/s", 5950.0, D::VELOCITY),
            ("1e-7 s", 1e-7, D::TIME),
            ("0.3 rad/s", 0.3, D::FREQUENCY),
            ("100 kHz", 1e5, D::FREQUENCY),
            ("2 kN", 2000.0, D::FORCE),
            ("-0.25 m", -0.25, D::LENGTH),
            ("1.2e3 J", 1200.0, D::ENERGY),
            // The prefix exponent is folded into the decimal literal, so this is exact too.
            ("0.084 us", 0.084e-6, D::TIME),
            ("0.3", 0.3, D::DIMENSIONLESS),
            // Number syntax.
            ("2.5mm", 2.5e-3, D::LENGTH),
            ("+3 m", 3.0, D::LENGTH),
            ("2.5E3 m", 2500.0, D::LENGTH),
            ("1_000 m", 1000.0, D::LENGTH),
            (".5 m", 0.5, D::LENGTH),
            ("5. m", 5.0, D::LENGTH),
            ("  7 s  ", 7.0, D::TIME),
            ("1e3m", 1000.0, D::LENGTH),
            ("1e-99999999999999999999 m", 0.0, D::LENGTH),
            ("1e309 mm", 1e306, D::LENGTH),
            // Compound expressions.
            ("1 m/s^2", 1.0, D::ACCELERATION),
            ("1 m/s/s", 1.0, D::ACCELERATION),
            ("3 N/m^2", 3.0, D::PRESSURE),
            ("3 m s-1", 3.0, D::VELOCITY),
            ("3 m s^-1", 3.0, D::VELOCITY),
            ("1 kg m^-3", 1.0, D::DENSITY),
            ("1 kg m-3", 1.0, D::DENSITY),
            ("1 kg*m^-3", 1.0, D::DENSITY),
            ("1 kg·m⁻³", 1.0, D::DENSITY),
            ("1 kg / m^3", 1.0, D::DENSITY),
            ("2 m²", 2.0, D::AREA),
            ("2 m³", 2.0, D::VOLUME),
            ("2 m3", 2.0, D::VOLUME),
            ("2 cm^2", 2e-4, D::AREA),
            ("1 g/cm^3", 1000.0, D::DENSITY),
            ("4 N m", 4.0, D::MOMENT),
            ("4 kN·m", 4000.0, D::MOMENT),
            ("2 kg m^2", 2.0, D::MOMENT_OF_INERTIA),
            ("5 1/s", 5.0, D::FREQUENCY),
            ("1 Hz s", 1.0, D::DIMENSIONLESS),
            ("3 W", 3.0, D::POWER),
            // Symbol ambiguities: whole-token base match before prefix + base.
            ("1 m", 1.0, D::LENGTH),
            ("1 mm", 1e-3, D::LENGTH),
            ("1 ms", 1e-3, D::TIME),
            ("1 Pa", 1.0, D::PRESSURE),
            ("1 hPa", 100.0, D::PRESSURE),
            ("1 dam", 10.0, D::LENGTH),
            ("1 dm", 0.1, D::LENGTH),
            ("1 Em", 1e18, D::LENGTH),
            ("1 kg", 1.0, D::MASS),
            ("1 Mg", 1000.0, D::MASS),
            ("1 bar", 1e5, D::PRESSURE),
            ("1 mbar", 100.0, D::PRESSURE),
            ("2 kbar", 2e8, D::PRESSURE),
            ("3 mrad", 3e-3, D::DIMENSIONLESS),
        ];
        for (text, value, dim) in cases {
            assert_eq!(parse_any(text), Ok((value, dim)), "{text}");
            assert_eq!(parse_quantity(text, dim), Ok(value), "{text}");
        }
    }

    #[test]
    fn degrees_and_rounding() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-15 * b.abs();
        assert!(close(
            parse_quantity("0.084 us", Dim::TIME).unwrap(),
            8.4e-8
        ));
        assert!(close(
            parse_quantity("45 deg", Dim::DIMENSIONLESS).unwrap(),
            FRAC_PI_4
        ));
        assert!(close(
            parse_quantity("90 deg/s", Dim::FREQUENCY).unwrap(),
            FRAC_PI_2
        ));
    }

    #[test]
    fn missing_unit_empty_and_no_number() {
        let e = err("2.5", Dim::LENGTH);
        assert_eq!(
            e,
            UnitError::MissingUnit {
                text: "2.5".into(),
                expected: Dim::LENGTH
            }
        );
        assert_eq!(
            e.to_string(),
            "missing unit in `2.5`; expected a length (m)"
        );
        assert_eq!(err("", Dim::LENGTH), UnitError::Empty);
        assert_eq!(err("   ", Dim::LENGTH), UnitError::Empty);
        assert!(UnitError::Empty.to_string().starts_with("empty quantity"));
        let e = err("mm", Dim::LENGTH);
        assert_eq!(e, UnitError::NoNumber { text: "mm".into() });
        let msg = "expected a number followed by a unit, e.g. \"2.5 mm\", got \"mm\"";
        assert_eq!(e.to_string(), msg);
        for text in ["-", ".", "- 3 m", "_1 m", "e3 m", "inf m"] {
            assert!(
                matches!(parse_any(text), Err(UnitError::NoNumber { .. })),
                "{text}"
            );
        }
    }

    #[test]
    fn unknown_units_and_suggestions() {
        let e = err("79 Gpa", Dim::PRESSURE);
        let suggestions = vec!["GPa".to_string()];
        assert_eq!(
            e,
            UnitError::UnknownUnit {
                symbol: "Gpa".into(),
                suggestions
            }
        );
        let cases = [
            ("79 Gpa", "unknown unit `Gpa`; did you mean `GPa`?"),
            ("1 MPA", "unknown unit `MPA`; did you mean `MPa` or `mPa`?"),
            ("1 Kg", "unknown unit `Kg`; did you mean `kg`?"),
            ("1 hz", "unknown unit `hz`; did you mean `Hz`?"),
            ("1 sec", "unknown unit `sec`; did you mean `s`?"),
            ("1 degrees", "unknown unit `degrees`; did you mean `deg`?"),
            ("1 min", "unknown unit `min`"),
            ("1 mdeg", "unknown unit `mdeg`"),
            ("1 kkg", "unknown unit `kkg`"),
            ("1 kg/furlong", "unknown unit `furlong`"),
        ];
        for (text, msg) in cases {
            assert_eq!(parse_any(text).expect_err(text).to_string(), msg);
        }
    }

    #[test]
    fn wrong_dimension() {
        let e = err("2.5 mm", Dim::PRESSURE);
        let (found, expected) = (Dim::LENGTH, Dim::PRESSURE);
        assert_eq!(
            e,
            UnitError::WrongDimension {
                text: "2.5 mm".into(),
                found,
                expected
            }
        );
        let cases = [
            (
                "2.5 mm",
                Dim::PRESSURE,
                "`2.5 mm` is a length (m), expected a pressure (Pa)",
            ),
            (
                "1 J",
                Dim::AREA,
                "`1 J` is an energy or moment (J, N·m), expected an area (m^2)",
            ),
            (
                "45 deg",
                Dim::LENGTH,
                "`45 deg` is dimensionless, expected a length (m)",
            ),
            (
                "3 m",
                Dim::DIMENSIONLESS,
                "`3 m` is a length (m), expected dimensionless",
            ),
            (
                "3 m/s^3",
                Dim::VELOCITY,
                "`3 m/s^3` is of dimension kg^0 m^1 s^-3, expected a velocity (m/s)",
            ),
        ];
        for (text, dim, msg) in cases {
            assert_eq!(err(text, dim).to_string(), msg);
        }
    }

    #[test]
    fn non_finite() {
        for text in ["1e400 m", "1e99999999999999999999 m", "1e300 Ym^2"] {
            let e = parse_any(text).expect_err(text);
            assert_eq!(e, UnitError::NonFinite { text: text.into() });
            assert_eq!(e.to_string(), format!("`{text}` is not a finite number"));
        }
    }

    #[test]
    fn syntax_errors() {
        let cases = [
            ("1 m/", "expected a unit after the last operator"),
            ("1 m//s", "expected a unit before `/`"),
            ("1 *m", "expected a unit before `*`"),
            (
                "1 m^",
                "expected an integer exponent in -128..=127 after `m`",
            ),
            ("1 m^x", "expected an integer exponent"),
            ("1 m-s", "expected an integer exponent"),
            ("1 m^300", "expected an integer exponent"),
            ("1 m^100 m^100", "dimension exponent out of range"),
            ("1 m2s", "missing separator before `s`"),
            ("2.5.3 m", "unexpected character `.`"),
            ("5 (m)", "unexpected character `(`"),
            ("1,5 m", "unexpected character `,`"),
            ("5 2 m", "unexpected character `2`"),
        ];
        for (text, reason) in cases {
            let e = parse_any(text).expect_err(text);
            assert!(matches!(e, UnitError::Syntax { .. }), "{text}: {e:?}");
            let prefix = format!("invalid unit expression in `{text}`: ");
            assert!(e.to_string().starts_with(&prefix), "{text}: {e}");
            assert!(e.to_string().contains(reason), "{text}: {e}");
        }
    }

    #[test]
    fn describe_and_error_trait() {
        assert_eq!(Dim::PRESSURE.describe(), "pressure (Pa)");
        assert_eq!(Dim::LENGTH.describe(), "length (m)");
        assert_eq!(Dim::VELOCITY.describe(), "velocity (m/s)");
        let freq = "frequency or angular velocity (1/s, Hz, rad/s)";
        assert_eq!(Dim::FREQUENCY.describe(), freq);
        assert_eq!(Dim::MOMENT.describe(), Dim::ENERGY.describe());
        assert_eq!(Dim::new(2, 1, -3).describe(), "kg^2 m^1 s^-3");
        let e: Box<dyn std::error::Error> = Box::new(UnitError::Empty);
        assert!(!e.to_string().is_empty());
    }
}
