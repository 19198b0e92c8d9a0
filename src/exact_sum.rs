//! Exact sums of f64 values, rounded once: the result does not depend on the order of the
//! terms, so a sum split over threads or ranks and merged gives the bits of one pass.
//!
//! A fixed-point superaccumulator (after R. M. Neal, "Fast exact summation using small and
//! large superaccumulators", 2015): the exact value is Σ limb[k] 2^(32k − 1074), which spans
//! every f64 from the smallest subnormal up. A term adds its 53-bit significand to two
//! limbs; carries are propagated only every 2^10 terms, when merging would risk overflow,
//! and before rounding. The `xsum` crate implements the same algorithm, but it cannot merge
//! two accumulators nor expose one to be sent to another process.

use serde::{Deserialize, Serialize};

/// 66 limbs of 32 bits hold 2^-1074 to 2^1038; one more holds the carries and the sign.
const LIMBS: usize = 67;
/// Terms (or merged counts) before a carry propagation: each adds less than 2^52 to a limb,
/// so 2^10 of them stay far from 2^63.
const BEFORE_CARRY: u32 = 1 << 10;

/// An exact sum of f64 values.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExactSum {
    #[serde(with = "serde_limbs")]
    limbs: [i64; LIMBS],
    /// Terms added since the last carry propagation.
    pending: u32,
    /// A NaN, +∞ or −∞ was added.
    nan: bool,
    pos_inf: bool,
    neg_inf: bool,
}

impl Default for ExactSum {
    fn default() -> Self {
        ExactSum {
            limbs: [0; LIMBS],
            pending: 0,
            nan: false,
            pos_inf: false,
            neg_inf: false,
        }
    }
}

impl ExactSum {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add one term, exactly.
    #[inline]
    pub fn add(&mut self, x: f64) {
        let bits = x.to_bits();
        if self.pending >= BEFORE_CARRY {
            self.propagate();
        }
        self.pending += 1;
        self.add_term(bits);
    }

    /// Add the terms of a slice, with one carry check per block of `BEFORE_CARRY`.
    pub fn add_all(&mut self, xs: &[f64]) {
        for block in xs.chunks(BEFORE_CARRY as usize) {
            if self.pending as usize + block.len() > BEFORE_CARRY as usize {
                self.propagate();
            }
            self.pending += block.len() as u32;
            for &x in block {
                self.add_term(x.to_bits());
            }
        }
    }

    /// A term's significand into two limbs, or a NaN or infinity into the flags.
    #[inline(always)]
    fn add_term(&mut self, bits: u64) {
        let biased = ((bits >> 52) & 0x7ff) as u32;
        let fraction = bits & ((1 << 52) - 1);
        if biased == 0x7ff {
            if fraction != 0 {
                self.nan = true;
            } else if (bits as i64) >= 0 {
                self.pos_inf = true;
            } else {
                self.neg_inf = true;
            }
            return;
        }
        // x = significand · 2^(position − 1074), position ≥ 0.
        let (significand, position) = if biased == 0 {
            (fraction, 0)
        } else {
            (fraction | (1 << 52), biased - 1)
        };
        // The low limb takes the bits below the next 32-bit boundary, the one above it the
        // rest (below 2^52).
        let k = (position / 32) as usize;
        let shift = position % 32;
        let low = ((significand << shift) & 0xffff_ffff) as i64;
        let high = (significand >> (32 - shift)) as i64;
        // Negated without a branch (the signs of terms need not be predictable): all ones
        // for a negative x.
        let sign = (bits as i64) >> 63;
        let (low, high) = ((low ^ sign) - sign, (high ^ sign) - sign);
        self.limbs[k] += low;
        self.limbs[k + 1] += high;
    }

    /// Add every term of another sum, exactly.
    pub fn merge(&mut self, other: &ExactSum) {
        let mut other = other.clone();
        if self.pending.saturating_add(other.pending) > BEFORE_CARRY {
            self.propagate();
            other.propagate();
        }
        for (a, b) in self.limbs.iter_mut().zip(other.limbs) {
            *a += b;
        }
        self.pending += other.pending;
        self.nan |= other.nan;
        self.pos_inf |= other.pos_inf;
        self.neg_inf |= other.neg_inf;
    }

    /// Bring limbs 0..LIMBS−1 into [0, 2^32); the last takes the carries and the sign.
    fn propagate(&mut self) {
        for k in 0..LIMBS - 1 {
            let carry = self.limbs[k] >> 32;
            self.limbs[k] -= carry << 32;
            self.limbs[k + 1] += carry;
        }
        self.pending = 1;
    }

    /// The exact sum rounded to the nearest f64 (ties to even); NaN if a NaN or both
    /// infinities were added, ±∞ if one was or the sum overflows.
    pub fn value(&self) -> f64 {
        if self.nan || (self.pos_inf && self.neg_inf) {
            return f64::NAN;
        }
        if self.pos_inf {
            return f64::INFINITY;
        }
        if self.neg_inf {
            return f64::NEG_INFINITY;
        }
        let mut a = self.clone();
        a.propagate();
        let negative = a.limbs[LIMBS - 1] < 0;
        if negative {
            a.limbs.iter_mut().for_each(|l| *l = -*l);
            a.propagate();
        }
        let magnitude = a.magnitude();
        if negative { -magnitude } else { magnitude }
    }

    /// The value of non-negative propagated limbs, rounded once.
    fn magnitude(&self) -> f64 {
        let l = &self.limbs;
        if l[LIMBS - 1] != 0 {
            return f64::INFINITY;
        }
        // The top three limbs from the highest non-zero one (at least limbs 0..3, so that a
        // subnormal or small sum is taken whole and converted exactly), and a sticky bit for
        // any lower one, below the rounding position.
        let top = (0..LIMBS - 1)
            .rev()
            .find(|&k| l[k] != 0)
            .unwrap_or(0)
            .max(2);
        let mut bits = ((l[top] as u128) << 64) | ((l[top - 1] as u128) << 32) | l[top - 2] as u128;
        if l[..top - 2].iter().any(|&x| x != 0) {
            bits |= 1;
        }
        // Exact: a power of two times a 53-bit value, normal unless the sum is subnormal, and
        // then `bits` is the whole sum and below 2^53.
        (bits as f64) * power_of_two(32 * (top as i32 - 2) - 1074)
    }
}

/// 2^e as an f64, for −1074 ≤ e ≤ 1023.
fn power_of_two(e: i32) -> f64 {
    debug_assert!((-1074..=1023).contains(&e));
    if e >= -1022 {
        f64::from_bits(((e + 1023) as u64) << 52)
    } else {
        f64::from_bits(1u64 << (e + 1074))
    }
}

/// serde has no arrays of 67: the limbs as a sequence.
mod serde_limbs {
    use super::LIMBS;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(limbs: &[i64; LIMBS], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(limbs.iter())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[i64; LIMBS], D::Error> {
        let v = Vec::<i64>::deserialize(d)?;
        v.try_into()
            .map_err(|v: Vec<i64>| serde::de::Error::invalid_length(v.len(), &"67 limbs"))
    }
}

/// The exact sum of an iterator's values, rounded once.
pub fn exact_sum(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut s = ExactSum::new();
    values.into_iter().for_each(|x| s.add(x));
    s.value()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reproducible stream of values of every magnitude and sign.
    fn values(n: usize, seed: u64) -> Vec<f64> {
        let mut state = seed;
        (0..n)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let mantissa = (state >> 11) as f64 / (1u64 << 53) as f64;
                let exponent = ((state >> 3) % 120) as i32 - 60;
                let sign = if state & 1 == 0 { 1.0 } else { -1.0 };
                sign * mantissa * 2f64.powi(exponent)
            })
            .collect()
    }

    #[test]
    fn cancellation_is_exact() {
        assert_eq!(exact_sum([1e100, 1.0, -1e100]), 1.0);
        assert_eq!(exact_sum([1.0, 1e-300, -1.0]), 1e-300);
        // The doubles nearest 0.1, 0.2 and 0.3 sum to 2^-55 exactly (in f64 order, 2^-54).
        assert_eq!(exact_sum([0.1, 0.2, -0.3]), 2f64.powi(-55));
        assert_eq!(exact_sum([f64::MAX, f64::MAX, -f64::MAX]), f64::MAX);
        assert_eq!(exact_sum([]), 0.0);
        assert_eq!(exact_sum([-2.5]), -2.5);
    }

    #[test]
    fn integers_sum_exactly() {
        // Integers below 2^53 whose sum is below 2^53: every partial sum is exact too.
        let v: Vec<f64> = (0..100_000)
            .map(|k| ((k * 7919) % 100_003) as f64)
            .collect();
        let expected: u64 = (0..100_000u64).map(|k| (k * 7919) % 100_003).sum();
        assert_eq!(exact_sum(v.iter().copied()), expected as f64);
    }

    #[test]
    fn rounds_to_nearest_even() {
        // 1 + 2^-53 is halfway between 1 and 1 + 2^-52: ties to the even 1.
        let half_ulp = 2f64.powi(-53);
        assert_eq!(exact_sum([1.0, half_ulp]), 1.0);
        // Anything above the half rounds up.
        assert_eq!(exact_sum([1.0, half_ulp, 1e-300]), 1.0 + 2.0 * half_ulp);
        // 1 + 3·2^-53 is halfway between 1 + 2^-52 and 1 + 2^-51: ties to the even upper.
        assert_eq!(
            exact_sum([1.0, half_ulp, 2.0 * half_ulp]),
            1.0 + 4.0 * half_ulp
        );
        // Just below the half rounds down.
        assert_eq!(exact_sum([1.0, half_ulp, -1e-300]), 1.0);
    }

    #[test]
    fn subnormals_and_overflow() {
        let tiny = f64::from_bits(1);
        assert_eq!(exact_sum([tiny, tiny, tiny]), f64::from_bits(3));
        assert_eq!(
            exact_sum([f64::MIN_POSITIVE, -tiny]),
            f64::from_bits((1 << 52) - 1)
        );
        assert_eq!(exact_sum([f64::MAX, f64::MAX]), f64::INFINITY);
        assert_eq!(exact_sum([-f64::MAX, -f64::MAX]), f64::NEG_INFINITY);
        assert_eq!(exact_sum([f64::INFINITY, 1.0]), f64::INFINITY);
        assert!(exact_sum([f64::INFINITY, f64::NEG_INFINITY]).is_nan());
        assert!(exact_sum([1.0, f64::NAN]).is_nan());
    }

    #[test]
    fn order_and_splits_do_not_matter() {
        let v = values(20_000, 7);
        let whole = exact_sum(v.iter().copied());
        let mut reversed = v.clone();
        reversed.reverse();
        assert_eq!(exact_sum(reversed), whole);
        // Sorted by magnitude, then pairwise-compensated in f64 as a check of the value.
        let mut sorted = v.clone();
        sorted.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
        let naive: f64 = sorted.iter().sum();
        assert!((naive - whole).abs() <= 1e-12 * v.iter().map(|x| x.abs()).sum::<f64>());
        for parts in [2, 3, 7, 64] {
            let mut total = ExactSum::new();
            for chunk in v.chunks(v.len().div_ceil(parts)) {
                let mut s = ExactSum::new();
                chunk.iter().for_each(|&x| s.add(x));
                total.merge(&s);
            }
            assert_eq!(total.value(), whole, "{parts} parts");
        }
    }

    #[test]
    fn many_terms_carry_without_overflow() {
        // n copies of x sum to x·n exactly, and one f64 product rounds that once: the same
        // value, across and past the carry interval (a limb takes up to 2^52 per term).
        let full = f64::from_bits(0x433f_ffff_ffff_ffff); // 2^53 − 1
        for x in [
            full,
            -full * 1e200,
            full * 1e-300,
            f64::from_bits(0x000f_ffff_ffff_ffff),
        ] {
            for n in [1023usize, 1024, 1025, 5000, 100_000] {
                let sum = exact_sum(std::iter::repeat_n(x, n));
                assert_eq!(sum, x * n as f64, "{n} × {x:e}");
            }
        }
        // Merging two accumulators that are both nearly due carries first.
        let mut a = ExactSum::new();
        a.add(1.5);
        a.pending = BEFORE_CARRY;
        let b = a.clone();
        a.merge(&b);
        assert_eq!(a.value(), 3.0);
    }

    #[test]
    fn serialises_whole() {
        let mut s = ExactSum::new();
        values(100, 3).into_iter().for_each(|x| s.add(x));
        let bytes = postcard::to_allocvec(&s).unwrap();
        let back: ExactSum = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back, s);
        assert_eq!(back.value(), s.value());
    }
}
