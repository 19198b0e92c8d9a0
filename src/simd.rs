//! Lane-wise f64 arithmetic for the bond kernels: `Lanes<N>` holds one value of N bonds,
//! `Vec3s<N>` one 3-vector of N bonds, structure of arrays.
//!
//! Every operation is the same IEEE operation applied lane by lane, in the order glam's
//! `DVec3` uses (`dot` = (x·x' + y·y') + z·z', `cross` as in glam). A kernel written with
//! these types therefore gives bit for bit the result of the scalar `DVec3` code for any N:
//! N = 1 is the scalar reference of the kernels, N = 4 fills one AVX register. No fused
//! multiply-add is used (Rust never contracts a·b + c), so the AVX2 build and the portable
//! build agree bit for bit as well.
//!
//! The kernels built from them are compiled twice with `multiversion` (AVX2 and the
//! baseline target) and pick one at run time.

use glam::DVec3;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};

/// Lanes of the vectorised kernels (one 256-bit register of f64).
pub const LANES: usize = 4;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes<const N: usize>(pub [f64; N]);

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vec3s<const N: usize> {
    pub x: Lanes<N>,
    pub y: Lanes<N>,
    pub z: Lanes<N>,
}

impl<const N: usize> Lanes<N> {
    #[inline(always)]
    pub fn splat(v: f64) -> Self {
        Lanes([v; N])
    }
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut o = self.0;
        for v in o.iter_mut() {
            *v = f(*v);
        }
        Lanes(o)
    }
    #[inline(always)]
    pub fn from_fn(f: impl Fn(usize) -> f64) -> Self {
        let mut o = [0.0; N];
        for (l, v) in o.iter_mut().enumerate() {
            *v = f(l);
        }
        Lanes(o)
    }
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    /// 1/x (a true division, not an estimate).
    #[inline(always)]
    pub fn recip(self) -> Self {
        Lanes::splat(1.0) / self
    }
    /// Lane l is `a` where `mask[l]` is set, else `b` (a bitwise blend: NaNs in the lanes
    /// not taken do not leak).
    #[inline(always)]
    pub fn select(mask: &Mask<N>, a: Self, b: Self) -> Self {
        let mut r = [0.0; N];
        for l in 0..N {
            let m = mask.0[l];
            r[l] = f64::from_bits((a.0[l].to_bits() & m) | (b.0[l].to_bits() & !m));
        }
        Lanes(r)
    }
    #[inline(always)]
    pub fn min(self, o: Self) -> Self {
        let mut r = self.0;
        for l in 0..N {
            r[l] = r[l].min(o.0[l]);
        }
        Lanes(r)
    }
}

macro_rules! lane_binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            #[allow(clippy::assign_op_pattern)]
            fn $f(self, o: Self) -> Self {
                let mut r = self.0;
                for l in 0..N {
                    r[l] = r[l] $op o.0[l];
                }
                Lanes(r)
            }
        }
        impl<const N: usize> $tr<f64> for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            #[allow(clippy::assign_op_pattern)]
            fn $f(self, o: f64) -> Self {
                let mut r = self.0;
                for l in 0..N {
                    r[l] = r[l] $op o;
                }
                Lanes(r)
            }
        }
        impl<const N: usize> $tr<Lanes<N>> for f64 {
            type Output = Lanes<N>;
            #[inline(always)]
            #[allow(clippy::assign_op_pattern)]
            fn $f(self, o: Lanes<N>) -> Lanes<N> {
                let mut r = o.0;
                for l in 0..N {
                    r[l] = self $op r[l];
                }
                Lanes(r)
            }
        }
    };
}
lane_binop!(Add, add, +);
lane_binop!(Sub, sub, -);
lane_binop!(Mul, mul, *);
lane_binop!(Div, div, /);

impl<const N: usize> Neg for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|v| -v)
    }
}

/// A lane mask: all bits set (true) or clear (false) per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mask<const N: usize>(pub [u64; N]);

impl<const N: usize> Mask<N> {
    #[inline(always)]
    pub fn from_fn(f: impl Fn(usize) -> bool) -> Self {
        Mask(std::array::from_fn(|l| if f(l) { u64::MAX } else { 0 }))
    }
}

impl<const N: usize> Vec3s<N> {
    /// Lane-wise `a` where `mask` is set, else `b`.
    #[inline(always)]
    pub fn select(mask: &Mask<N>, a: Self, b: Self) -> Self {
        Vec3s {
            x: Lanes::select(mask, a.x, b.x),
            y: Lanes::select(mask, a.y, b.y),
            z: Lanes::select(mask, a.z, b.z),
        }
    }
    #[inline(always)]
    pub fn zero() -> Self {
        Self::splat(DVec3::ZERO)
    }
    #[inline(always)]
    pub fn splat(v: DVec3) -> Self {
        Vec3s {
            x: Lanes::splat(v.x),
            y: Lanes::splat(v.y),
            z: Lanes::splat(v.z),
        }
    }
    /// Lane l takes `f(l)`.
    #[inline(always)]
    pub fn from_fn(f: impl Fn(usize) -> DVec3) -> Self {
        let mut o = Self::zero();
        for l in 0..N {
            let v = f(l);
            o.x.0[l] = v.x;
            o.y.0[l] = v.y;
            o.z.0[l] = v.z;
        }
        o
    }
    /// Lane l takes `src[idx[l]]`.
    #[inline(always)]
    pub fn gather(src: &[DVec3], idx: &[usize; N]) -> Self {
        Self::from_fn(|l| src[idx[l]])
    }
    #[inline(always)]
    pub fn lane(&self, l: usize) -> DVec3 {
        DVec3::new(self.x.0[l], self.y.0[l], self.z.0[l])
    }
    #[inline(always)]
    pub fn dot(self, o: Self) -> Lanes<N> {
        (self.x * o.x) + (self.y * o.y) + (self.z * o.z)
    }
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        Vec3s {
            x: self.y * o.z - o.y * self.z,
            y: self.z * o.x - o.z * self.x,
            z: self.x * o.y - o.x * self.y,
        }
    }
    #[inline(always)]
    pub fn length(self) -> Lanes<N> {
        self.dot(self).sqrt()
    }
    /// glam's `normalize`: self · (1/|self|).
    #[inline(always)]
    pub fn normalize(self) -> Self {
        self * self.length().recip()
    }
}

impl<const N: usize> Add for Vec3s<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Vec3s {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
}
impl<const N: usize> AddAssign for Vec3s<N> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl<const N: usize> Sub for Vec3s<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Vec3s {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
}
impl<const N: usize> Neg for Vec3s<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Vec3s {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
}
impl<const N: usize> Mul<Lanes<N>> for Vec3s<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: Lanes<N>) -> Self {
        Vec3s {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
}
impl<const N: usize> Mul<f64> for Vec3s<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: f64) -> Self {
        Vec3s {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_ops_match_glam_bit_for_bit() {
        let a = [
            DVec3::new(0.1, -2.3, 3.7),
            DVec3::new(1e-3, 4.5, -0.25),
            DVec3::new(7.0, 1.0 / 3.0, 2.0f64.sqrt()),
            DVec3::new(-5.5, 0.3, 1e8),
        ];
        let b = [
            DVec3::new(3.1, 0.7, -1.9),
            DVec3::new(-2.0, 1e-9, 8.8),
            DVec3::new(0.4, 0.6, 0.8),
            DVec3::new(1.0, -1.0, 1.0 / 7.0),
        ];
        let va = Vec3s::<4>::from_fn(|l| a[l]);
        let vb = Vec3s::<4>::from_fn(|l| b[l]);
        for l in 0..4 {
            assert_eq!(va.cross(vb).lane(l), a[l].cross(b[l]));
            assert_eq!(va.dot(vb).0[l], a[l].dot(b[l]));
            assert_eq!(va.normalize().lane(l), a[l].normalize());
            assert_eq!(va.length().0[l], a[l].length());
            assert_eq!(((va - vb) * 0.5).lane(l), (a[l] - b[l]) * 0.5);
        }
    }
}
