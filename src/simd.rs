//! Four-lane f64 arithmetic for the bond kernels: a `Lane` holds one value of four bonds,
//! `Vec3s` one 3-vector of four bonds (structure of arrays).
//!
//! Two backends implement `Lane`: `Avx` (one AVX register, explicit intrinsics) and
//! `Portable` (an array, for any CPU). Every operation is the same IEEE operation applied
//! lane by lane, in the order glam's `DVec3` uses (`dot` = (x·x' + y·y') + z·z', `cross` as
//! in glam), and no fused multiply-add is used, so both backends, and the scalar `DVec3`
//! code of the reference, give the same bits. The kernels run the AVX backend when the CPU
//! has AVX2 (checked once at run time) and the portable one otherwise.

use glam::DVec3;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub};
use std::sync::atomic::{AtomicU8, Ordering};

/// Lanes of the vectorised kernels (one 256-bit register of f64).
pub const LANES: usize = 4;

/// One f64 per lane.
pub trait Lane:
    Copy
    + Send
    + Sync
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    fn splat(v: f64) -> Self;
    fn from_array(a: [f64; LANES]) -> Self;
    fn to_array(self) -> [f64; LANES];
    /// `a[0..LANES]` (a contiguous load).
    fn load(a: &[f64]) -> Self;
    /// Store into `a[0..LANES]`.
    fn store(self, a: &mut [f64]);
    fn sqrt(self) -> Self;
    #[inline(always)]
    fn from_fn(f: impl Fn(usize) -> f64) -> Self {
        Self::from_array(std::array::from_fn(f))
    }
    /// 1/x (a true division, not an estimate).
    #[inline(always)]
    fn recip(self) -> Self {
        Self::splat(1.0) / self
    }
    #[inline(always)]
    fn lane(self, l: usize) -> f64 {
        self.to_array()[l]
    }
}

/// The portable backend: an array, lane by lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Portable(pub [f64; LANES]);

macro_rules! portable_binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for Portable {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Portable(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
        impl $tr<f64> for Portable {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                Portable(std::array::from_fn(|l| self.0[l] $op o))
            }
        }
    };
}
portable_binop!(Add, add, +);
portable_binop!(Sub, sub, -);
portable_binop!(Mul, mul, *);
portable_binop!(Div, div, /);

impl Neg for Portable {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Portable(self.0.map(|v| -v))
    }
}

impl Lane for Portable {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Portable([v; LANES])
    }
    #[inline(always)]
    fn from_array(a: [f64; LANES]) -> Self {
        Portable(a)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; LANES] {
        self.0
    }
    #[inline(always)]
    fn load(a: &[f64]) -> Self {
        Portable(a[..LANES].try_into().expect("four lanes"))
    }
    #[inline(always)]
    fn store(self, a: &mut [f64]) {
        a[..LANES].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Portable(self.0.map(f64::sqrt))
    }
}

#[cfg(target_arch = "x86_64")]
pub use avx::Avx;

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{LANES, Lane};
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// The AVX backend: one 256-bit register. Only used inside functions compiled with
    /// AVX2 enabled, on a CPU that has it (`use_avx2`).
    #[derive(Clone, Copy, Debug)]
    pub struct Avx(__m256d);

    // SAFETY (every intrinsic below): the AVX backend is only instantiated in functions
    // with `#[target_feature(enable = "avx2")]`, which run only after `use_avx2()`.
    macro_rules! avx_binop {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for Avx {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: Self) -> Self {
                    Avx(unsafe { $intr(self.0, o.0) })
                }
            }
            impl $tr<f64> for Avx {
                type Output = Self;
                #[inline(always)]
                fn $f(self, o: f64) -> Self {
                    Avx(unsafe { $intr(self.0, _mm256_set1_pd(o)) })
                }
            }
        };
    }
    avx_binop!(Add, add, _mm256_add_pd);
    avx_binop!(Sub, sub, _mm256_sub_pd);
    avx_binop!(Mul, mul, _mm256_mul_pd);
    avx_binop!(Div, div, _mm256_div_pd);

    impl Neg for Avx {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            // Flip the sign bit, as scalar negation does (also for zeros and NaN).
            Avx(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl Lane for Avx {
        #[inline(always)]
        fn splat(v: f64) -> Self {
            Avx(unsafe { _mm256_set1_pd(v) })
        }
        #[inline(always)]
        fn from_array(a: [f64; LANES]) -> Self {
            Avx(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; LANES] {
            let mut a = [0.0; LANES];
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        fn load(a: &[f64]) -> Self {
            let a = &a[..LANES];
            Avx(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, a: &mut [f64]) {
            let a = &mut a[..LANES];
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            Avx(unsafe { _mm256_sqrt_pd(self.0) })
        }
    }
}

/// A 3-vector per lane.
#[derive(Clone, Copy, Debug)]
pub struct Vec3s<L> {
    pub x: L,
    pub y: L,
    pub z: L,
}

impl<L: Lane> Vec3s<L> {
    #[inline(always)]
    pub fn zero() -> Self {
        Self::splat(DVec3::ZERO)
    }
    #[inline(always)]
    pub fn splat(v: DVec3) -> Self {
        Vec3s {
            x: L::splat(v.x),
            y: L::splat(v.y),
            z: L::splat(v.z),
        }
    }
    /// Lane l takes `f(l)`.
    #[inline(always)]
    pub fn from_fn(f: impl Fn(usize) -> DVec3) -> Self {
        let v: [DVec3; LANES] = std::array::from_fn(f);
        Vec3s {
            x: L::from_fn(|l| v[l].x),
            y: L::from_fn(|l| v[l].y),
            z: L::from_fn(|l| v[l].z),
        }
    }
    #[inline(always)]
    pub fn lane(&self, l: usize) -> DVec3 {
        DVec3::new(self.x.lane(l), self.y.lane(l), self.z.lane(l))
    }
    #[inline(always)]
    pub fn dot(self, o: Self) -> L {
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
    pub fn length(self) -> L {
        self.dot(self).sqrt()
    }
    /// glam's `normalize`: self · (1/|self|).
    #[inline(always)]
    pub fn normalize(self) -> Self {
        self * self.length().recip()
    }
}

impl<L: Lane> Add for Vec3s<L> {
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
impl<L: Lane> AddAssign for Vec3s<L> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl<L: Lane> Sub for Vec3s<L> {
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
impl<L: Lane> Neg for Vec3s<L> {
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
impl<L: Lane> Mul<L> for Vec3s<L> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: L) -> Self {
        Vec3s {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }
}
impl<L: Lane> Mul<f64> for Vec3s<L> {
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

/// Which backend the kernels use: 0 undecided, 1 AVX, 2 portable.
static BACKEND: AtomicU8 = AtomicU8::new(0);

/// Whether the kernels run the AVX backend: the CPU has AVX2, and neither `MDCA_NO_AVX2`
/// nor `force_portable` asked for the portable one.
#[inline]
pub fn use_avx2() -> bool {
    match BACKEND.load(Ordering::Relaxed) {
        1 => true,
        2 => false,
        _ => {
            #[cfg(target_arch = "x86_64")]
            let avx =
                std::env::var_os("MDCA_NO_AVX2").is_none() && std::is_x86_feature_detected!("avx2");
            #[cfg(not(target_arch = "x86_64"))]
            let avx = false;
            BACKEND.store(if avx { 1 } else { 2 }, Ordering::Relaxed);
            avx
        }
    }
}

/// Run the kernels on the portable backend from now on (`true`), or on the best one the
/// CPU has (`false`). Both give the same bits; tests use this to compare them.
pub fn force_portable(portable: bool) {
    BACKEND.store(if portable { 2 } else { 0 }, Ordering::Relaxed);
}

/// Name of the backend in use, for reports.
pub fn backend_name() -> &'static str {
    if use_avx2() { "avx2" } else { "portable" }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check<L: Lane>() {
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
        let va = Vec3s::<L>::from_fn(|l| a[l]);
        let vb = Vec3s::<L>::from_fn(|l| b[l]);
        for l in 0..4 {
            assert_eq!(va.cross(vb).lane(l), a[l].cross(b[l]));
            assert_eq!(va.dot(vb).lane(l), a[l].dot(b[l]));
            assert_eq!(va.normalize().lane(l), a[l].normalize());
            assert_eq!(va.length().lane(l), a[l].length());
            assert_eq!(((va - vb) * 0.5).lane(l), (a[l] - b[l]) * 0.5);
            assert_eq!((-va).lane(l), -a[l]);
        }
    }

    #[test]
    fn lane_ops_match_glam_bit_for_bit() {
        check::<Portable>();
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            #[target_feature(enable = "avx2")]
            unsafe fn with_avx() {
                check::<Avx>()
            }
            // SAFETY: the CPU has AVX2 (checked above).
            unsafe { with_avx() }
        }
    }
}
