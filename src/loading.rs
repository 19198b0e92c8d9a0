//! Loads: point or face forces with a time function.

use glam::DVec3;

/// A dimensionless time function f(t) that scales a load or a prescribed motion.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum TimeFunction {
    /// f = 1.
    Constant,
    /// f = sin(π t/T) for 0 ≤ t ≤ T, else 0 (the paper's pulse).
    SineDome { duration: f64 },
    /// f = sin²(π t/T) for 0 ≤ t ≤ T, else 0 (a bell with a smooth start and end).
    Bell { duration: f64 },
    /// f = t/T_r up to T_r, then 1.
    Ramp { rise: f64 },
    /// f = (1 − cos(π t/T_r))/2 up to T_r, then 1 (quasi-static loading, docs/theory.md §7.3).
    SmoothRamp { rise: f64 },
}

impl TimeFunction {
    /// Value at time t after the start of the load.
    pub fn value(&self, t: f64) -> f64 {
        use std::f64::consts::PI;
        if t < 0.0 {
            return 0.0;
        }
        match *self {
            TimeFunction::Constant => 1.0,
            TimeFunction::SineDome { duration } => {
                if t <= duration {
                    (PI * t / duration).sin()
                } else {
                    0.0
                }
            }
            TimeFunction::Bell { duration } => {
                if t <= duration {
                    (PI * t / duration).sin().powi(2)
                } else {
                    0.0
                }
            }
            TimeFunction::Ramp { rise } => (t / rise).min(1.0),
            TimeFunction::SmoothRamp { rise } => {
                if t < rise {
                    0.5 * (1.0 - (PI * t / rise).cos())
                } else {
                    1.0
                }
            }
        }
    }

    /// The largest |f| over 0 ≤ t ≤ `until` (every function rises to its maximum 1 and a
    /// pulse peaks at half its duration).
    pub fn peak_until(&self, until: f64) -> f64 {
        match *self {
            TimeFunction::SineDome { duration } | TimeFunction::Bell { duration }
                if until >= 0.5 * duration =>
            {
                1.0
            }
            _ => self.value(until.max(0.0)).abs(),
        }
    }

    /// The time after which the function no longer changes (None: never ends).
    pub fn duration(&self) -> Option<f64> {
        match *self {
            TimeFunction::Constant => Some(0.0),
            TimeFunction::SineDome { duration } | TimeFunction::Bell { duration } => Some(duration),
            TimeFunction::Ramp { rise } | TimeFunction::SmoothRamp { rise } => Some(rise),
        }
    }

    pub fn describe(&self) -> String {
        match *self {
            TimeFunction::Constant => "constant".into(),
            TimeFunction::SineDome { duration } => format!("sine dome of {duration:e} s"),
            TimeFunction::Bell { duration } => format!("sin^2 bell of {duration:e} s"),
            TimeFunction::Ramp { rise } => format!("linear ramp over {rise:e} s"),
            TimeFunction::SmoothRamp { rise } => format!("smooth ramp over {rise:e} s"),
        }
    }
}

/// A force applied to a set of automata: each gets `force · f(t − start)`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ForceLoad {
    pub automata: Vec<u32>,
    /// Force on each automaton at f = 1 (N).
    pub force: DVec3,
    pub function: TimeFunction,
    pub start: f64,
}

impl ForceLoad {
    pub fn force_at(&self, t: f64) -> DVec3 {
        self.force * self.function.value(t - self.start)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_functions() {
        let d = TimeFunction::SineDome { duration: 2.0 };
        assert_eq!(d.value(-1.0), 0.0);
        assert!((d.value(1.0) - 1.0).abs() < 1e-15);
        assert_eq!(d.value(2.5), 0.0);
        let r = TimeFunction::SmoothRamp { rise: 4.0 };
        assert!((r.value(2.0) - 0.5).abs() < 1e-15);
        assert_eq!(r.value(5.0), 1.0);
        assert_eq!(TimeFunction::Ramp { rise: 4.0 }.value(1.0), 0.25);
        assert!((TimeFunction::Bell { duration: 2.0 }.value(0.5) - 0.5).abs() < 1e-15);
        assert_eq!(TimeFunction::Ramp { rise: 4.0 }.peak_until(1.0), 0.25);
        assert_eq!(TimeFunction::Ramp { rise: 4.0 }.peak_until(9.0), 1.0);
        assert_eq!(d.peak_until(1.5), 1.0);
        assert!((d.peak_until(0.5) - (std::f64::consts::PI / 4.0).sin()).abs() < 1e-15);
    }
}
