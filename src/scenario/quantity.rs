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
    Force => Dim::FORCE,
    Frequency => Dim::FREQUENCY,
    Inertia => Dim::MOMENT_OF_INERTIA,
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
