//! Quantities in scenario files: an SI number or a string with units ("2.5 mm", "79 GPa").

use crate::units::{self, Dim};
use serde::de::{self, Deserialize, Deserializer, Visitor};
use std::fmt;
use std::marker::PhantomData;

/// A physical dimension known at compile time.
pub trait Dimension {
    const DIM: Dim;
}

macro_rules! dimensions {
    ($($name:ident => $dim:expr),* $(,)?) => {
        $(
            #[derive(Clone, Copy, Debug, PartialEq)]
            pub struct $name;
            impl Dimension for $name {
                const DIM: Dim = $dim;
            }
        )*
    };
}

dimensions! {
    Length => Dim::LENGTH,
    Time => Dim::TIME,
    Pressure => Dim::PRESSURE,
    Density => Dim::DENSITY,
    Velocity => Dim::VELOCITY,
    Frequency => Dim::FREQUENCY,
    Dimensionless => Dim::DIMENSIONLESS,
}

/// A quantity of dimension D, stored in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Q<D> {
    pub si: f64,
    _dim: PhantomData<D>,
}

impl<D> Q<D> {
    pub fn new(si: f64) -> Self {
        Q {
            si,
            _dim: PhantomData,
        }
    }
}

struct QVisitor<D>(PhantomData<D>);

impl<D: Dimension> Visitor<'_> for QVisitor<D> {
    type Value = Q<D>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        if D::DIM == Dim::DIMENSIONLESS {
            write!(f, "a number")
        } else {
            write!(
                f,
                "a {} as a number in SI units or a string with units such as \"{}\"",
                D::DIM.describe(),
                example(D::DIM)
            )
        }
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Q<D>, E> {
        Ok(Q::new(v as f64))
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Q<D>, E> {
        Ok(Q::new(v as f64))
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Q<D>, E> {
        if v.is_finite() {
            Ok(Q::new(v))
        } else {
            Err(E::custom(format!("{v} is not a finite number")))
        }
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<Q<D>, E> {
        units::parse_quantity(v, D::DIM)
            .map(Q::new)
            .map_err(E::custom)
    }
}

fn example(d: Dim) -> &'static str {
    match d {
        Dim::LENGTH => "2.5 mm",
        Dim::TIME => "5 us",
        Dim::PRESSURE => "79 GPa",
        Dim::DENSITY => "7800 kg/m^3",
        Dim::VELOCITY => "5.95 km/s",
        Dim::FORCE => "1 kN",
        Dim::FREQUENCY => "1e5 rad/s",
        Dim::MOMENT_OF_INERTIA => "1e-9 kg m^2",
        _ => "1",
    }
}

impl<'de, D: Dimension> Deserialize<'de> for Q<D> {
    fn deserialize<De: Deserializer<'de>>(de: De) -> Result<Self, De::Error> {
        de.deserialize_any(QVisitor(PhantomData))
    }
}

/// A quantity whose dimension depends on the model (e.g. a force in 3D, a force per unit
/// thickness in 2D): the SI value and the dimension of its unit, checked in `build`.
#[derive(Clone, Debug, PartialEq)]
pub struct AnyQ {
    pub si: f64,
    /// The dimension of the unit and the text as written; `None` for a plain number (SI).
    pub unit: Option<(Dim, String)>,
}

impl AnyQ {
    /// The SI value if the dimension is `expected` (a plain number always is).
    pub fn expect(&self, expected: Dim) -> Result<f64, units::UnitError> {
        match &self.unit {
            Some((dim, text)) if *dim != expected => Err(units::UnitError::WrongDimension {
                text: text.clone(),
                found: *dim,
                expected,
            }),
            _ => Ok(self.si),
        }
    }
}

struct AnyVisitor;

impl Visitor<'_> for AnyVisitor {
    type Value = AnyQ;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "a number in SI units or a string with units such as \"1 kN\""
        )
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<AnyQ, E> {
        self.visit_f64(v as f64)
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<AnyQ, E> {
        self.visit_f64(v as f64)
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<AnyQ, E> {
        if v.is_finite() {
            Ok(AnyQ { si: v, unit: None })
        } else {
            Err(E::custom(format!("{v} is not a finite number")))
        }
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<AnyQ, E> {
        let (si, dim) = units::parse_any(v).map_err(E::custom)?;
        Ok(AnyQ {
            si,
            unit: Some((dim, v.trim().to_string())),
        })
    }
}

impl<'de> Deserialize<'de> for AnyQ {
    fn deserialize<De: Deserializer<'de>>(de: De) -> Result<Self, De::Error> {
        de.deserialize_any(AnyVisitor)
    }
}
