//! The passes of one force evaluation of the `mca_elastic` law over a whole `System`.
//!
//! * Pass A (per bond): the stretch ½S(r − r0) of every bond added to εv of both ends
//!   (then εv_i = Σ/V_i); in the averaged modes r × (v_j − v_i) added to both ends
//!   (then Ω_i = A_i⁻¹ Σ).
//! * Pass B+C (per bond): the objective update of τ, Δφ, τ_c, then the bond force F_b and
//!   the relative-rotation moment K_b, added to the first end (F_b, (r/2) × F_b + K_b) and
//!   to the second (−F_b, (r/2) × F_b − K_b): Newton's third law holds exactly.
//!
//! Each bond is computed once. The bond passes follow the schedule of `Topology`: phases one
//! after the other, the tasks of a phase in parallel, each task in bond order. The tasks of
//! a phase write disjoint automata, so every automaton receives its contributions in one
//! fixed order, whatever the number of threads, with no atomics.
//!
//! The kernels compute N bonds at a time with the lane types of `simd` and add the results
//! lane by lane, in bond order; every N gives the same bits, N = 1 being the scalar
//! reference (tests/kernels.rs). Groups of bonds that join consecutive automata to
//! consecutive automata (the bulk of a regular packing) load them as contiguous vectors.

use super::mca_elastic::ElasticParams;
use crate::exact_sum::ExactSum;
use crate::rotation::RotationMode;
use crate::simd::{LANES, Lane, Portable, Vec3s};
use crate::soa::Soa3;
use crate::system::{CONTIGUOUS_SLOT, GatherTable, NO_BOND, Phase, SECOND_END, SingularA, System};
use glam::DVec3;
use rayon::prelude::*;
use std::marker::PhantomData;
use std::ops::Range;

/// Marker for the kernel passes of one force evaluation.
pub struct StepKernels;

/// Automata per task of the per-automaton passes.
const AUTOMATON_CHUNK: usize = 4096;

const MODE_NONE: u8 = 0;
const MODE_INDEPENDENT: u8 = 1;
const MODE_AVERAGED: u8 = 2;
const MODE_COSSERAT: u8 = 3;

fn mode_code(m: RotationMode) -> u8 {
    match m {
        RotationMode::None => MODE_NONE,
        RotationMode::Independent => MODE_INDEPENDENT,
        RotationMode::Averaged => MODE_AVERAGED,
        RotationMode::Cosserat => MODE_COSSERAT,
    }
}

/// `a[i]` without a bounds check.
///
/// Every index the kernels use comes from a validated `Topology` (bond ends < n_all,
/// images < 27) or from a task range of it (< n_bonds), and each pass first calls
/// `System::check_lengths`, which asserts that every array it reads has the length the
/// topology was validated for.
#[inline(always)]
fn ld<T: Copy>(a: &[T], i: usize) -> T {
    debug_assert!(i < a.len());
    // SAFETY: see above.
    unsafe { *a.get_unchecked(i) }
}

/// Lane l's index: `idx[0] + l` for a contiguous group (so that the compiler emits vector
/// loads and stores), else `idx[l]`.
#[inline(always)]
fn at<const CONTIG: bool>(idx: &[usize; LANES], l: usize) -> usize {
    if CONTIG { idx[0] + l } else { idx[l] }
}

#[inline(always)]
fn consecutive(idx: &[usize; LANES]) -> bool {
    (1..LANES).all(|l| idx[l] == idx[0] + l)
}

#[inline(always)]
fn lanes_of<L: Lane, const CONTIG: bool>(a: &[f64], idx: &[usize; LANES]) -> L {
    if CONTIG {
        debug_assert!(idx[0] + LANES <= a.len());
        // SAFETY: a contiguous group's lanes are LANES consecutive indices, each one valid
        // (see `ld`).
        L::load(unsafe { a.get_unchecked(idx[0]..idx[0] + LANES) })
    } else {
        L::from_fn(|l| ld(a, idx[l]))
    }
}

/// A read-only view of a `Soa3` for lane loads.
#[derive(Clone, Copy)]
struct View3<'a> {
    x: &'a [f64],
    y: &'a [f64],
    z: &'a [f64],
}

impl<'a> View3<'a> {
    fn of(a: &'a Soa3) -> Self {
        View3 {
            x: &a.x,
            y: &a.y,
            z: &a.z,
        }
    }
    #[inline(always)]
    fn get(&self, i: usize) -> DVec3 {
        DVec3::new(ld(self.x, i), ld(self.y, i), ld(self.z, i))
    }
    #[inline(always)]
    fn lanes<L: Lane, const CONTIG: bool>(&self, idx: &[usize; LANES]) -> Vec3s<L> {
        Vec3s {
            x: lanes_of::<L, CONTIG>(self.x, idx),
            y: lanes_of::<L, CONTIG>(self.y, idx),
            z: lanes_of::<L, CONTIG>(self.z, idx),
        }
    }
}

/// Per-automaton sums (or per-bond state) that the tasks of a phase write concurrently.
///
/// The tasks of one phase write disjoint automata (checked when the `Topology` is built),
/// each task writes only the bonds of its own range, and a task makes its writes one after
/// the other, so no element is ever accessed by two threads at once.
struct Shared<'a, const K: usize> {
    ptr: [*mut f64; K],
    len: usize,
    _data: PhantomData<&'a mut [f64]>,
}

// SAFETY: concurrent tasks touch disjoint elements (see the type's documentation).
unsafe impl<const K: usize> Sync for Shared<'_, K> {}
unsafe impl<const K: usize> Send for Shared<'_, K> {}

impl<'a> Shared<'a, 1> {
    fn scalars(a: &'a mut [f64]) -> Self {
        Shared {
            ptr: [a.as_mut_ptr()],
            len: a.len(),
            _data: PhantomData,
        }
    }
    /// `self[i] += v`.
    #[inline(always)]
    fn add(&self, i: usize, v: f64) {
        debug_assert!(i < self.len);
        // SAFETY: i < len (a real automaton of the running task) and no other thread
        // touches element i during this phase (see the type's documentation).
        unsafe { *self.ptr[0].add(i) += v }
    }
    /// `self[i0 + l] += v[l]` for the lanes.
    #[inline(always)]
    fn add_lanes<L: Lane>(&self, i0: usize, v: L) {
        debug_assert!(i0 + LANES <= self.len);
        // SAFETY: a contiguous group's lanes are consecutive valid automata (< len); as in
        // `add` no other thread touches these elements.
        let a = unsafe { std::slice::from_raw_parts_mut(self.ptr[0].add(i0), LANES) };
        (L::load(a) + v).store(a);
    }
}

impl<'a> Shared<'a, 3> {
    /// The first n elements of a `Soa3` (an empty view of an empty one).
    fn vectors(a: &'a mut Soa3, n: usize) -> Self {
        if a.is_empty() {
            return Shared {
                ptr: [std::ptr::null_mut(); 3],
                len: 0,
                _data: PhantomData,
            };
        }
        Shared {
            ptr: [
                a.x[..n].as_mut_ptr(),
                a.y[..n].as_mut_ptr(),
                a.z[..n].as_mut_ptr(),
            ],
            len: n,
            _data: PhantomData,
        }
    }
    #[inline(always)]
    fn add(&self, i: usize, v: DVec3) {
        debug_assert!(i < self.len);
        // SAFETY: as in `Shared::<1>::add`.
        unsafe {
            *self.ptr[0].add(i) += v.x;
            *self.ptr[1].add(i) += v.y;
            *self.ptr[2].add(i) += v.z;
        }
    }
    #[inline(always)]
    fn add_lanes<L: Lane>(&self, i0: usize, v: &Vec3s<L>) {
        debug_assert!(i0 + LANES <= self.len);
        for (k, c) in [v.x, v.y, v.z].into_iter().enumerate() {
            // SAFETY: consecutive valid automata (< len), as above.
            let a = unsafe { std::slice::from_raw_parts_mut(self.ptr[k].add(i0), LANES) };
            (L::load(a) + c).store(a);
        }
    }
    /// Lane loads (bond state of the running task's own bonds).
    #[inline(always)]
    fn lanes<L: Lane, const CONTIG: bool>(&self, idx: &[usize; LANES]) -> Vec3s<L> {
        let get = |k: usize| {
            if CONTIG {
                debug_assert!(idx[0] + LANES <= self.len);
                // SAFETY: consecutive bonds of the running task (< len), which alone
                // writes them.
                L::load(unsafe { std::slice::from_raw_parts(self.ptr[k].add(idx[0]), LANES) })
            } else {
                // SAFETY: the indices are bonds of the running task (< len).
                L::from_fn(|l| unsafe { *self.ptr[k].add(idx[l]) })
            }
        };
        Vec3s {
            x: get(0),
            y: get(1),
            z: get(2),
        }
    }
    /// Store the first `valid` lanes at idx (bonds of the running task).
    #[inline(always)]
    fn store<L: Lane, const CONTIG: bool>(&self, idx: &[usize; LANES], valid: usize, v: &Vec3s<L>) {
        if CONTIG {
            debug_assert!(idx[0] + LANES <= self.len);
            for (k, c) in [v.x, v.y, v.z].into_iter().enumerate() {
                // SAFETY: consecutive bonds of the running task, as in `lanes`.
                c.store(unsafe { std::slice::from_raw_parts_mut(self.ptr[k].add(idx[0]), LANES) });
            }
            return;
        }
        let (x, y, z) = (v.x.to_array(), v.y.to_array(), v.z.to_array());
        for l in 0..valid {
            let k = idx[l];
            debug_assert!(k < self.len);
            // SAFETY: as in `lanes`.
            unsafe {
                *self.ptr[0].add(k) = x[l];
                *self.ptr[1].add(k) = y[l];
                *self.ptr[2].add(k) = z[l];
            }
        }
    }
}

/// Run `task` on every task range of the schedule, phase by phase.
fn run_phases(phases: &[Phase], task: impl Fn(Range<usize>) + Sync) {
    for phase in phases {
        if phase.parallel {
            phase.tasks.par_iter().for_each(|r| task(r.clone()));
        } else {
            phase.tasks.iter().for_each(|r| task(r.clone()));
        }
    }
}

/// The bonds of the group at `b` of a task ending at `end`: b, b + 1, … (lanes past the end
/// repeat the last bond: computed, never added or stored), their ends, and whether the
/// group is contiguous: a full group of one image joining consecutive automata to
/// consecutive automata that are all real or all ghosts.
#[inline(always)]
fn group<const FAST: bool>(
    ends: &[[u32; 2]],
    image: &[u8],
    n_real: usize,
    b: usize,
    end: usize,
) -> ([usize; LANES], [usize; LANES], [usize; LANES], bool) {
    let ids: [usize; LANES] = std::array::from_fn(|l| (b + l).min(end - 1));
    let i = ids.map(|x| ld(ends, x)[0] as usize);
    let j = ids.map(|x| ld(ends, x)[1] as usize);
    let contig = FAST
        && b + LANES <= end
        && consecutive(&i)
        && consecutive(&j)
        && (j[0] + LANES <= n_real || j[0] >= n_real)
        && (1..LANES).all(|l| ld(image, ids[l]) == ld(image, ids[0]));
    (ids, i, j, contig)
}

/// Geometry inputs shared by the bond kernels.
#[derive(Clone, Copy)]
struct Geometry<'a> {
    pos: View3<'a>,
    ends: &'a [[u32; 2]],
    image: &'a [u8],
    shifts: &'a [DVec3; 27],
    r0: &'a [f64],
    area: &'a [f64],
    n_real: usize,
}

impl Geometry<'_> {
    /// Pair vectors r = R_j + shift − R_i of a group.
    #[inline(always)]
    fn pair_vectors<L: Lane, const CONTIG: bool>(
        &self,
        ids: &[usize; LANES],
        i: &[usize; LANES],
        j: &[usize; LANES],
    ) -> Vec3s<L> {
        let shift = if CONTIG {
            Vec3s::splat(ld(self.shifts, ld(self.image, ids[0]) as usize))
        } else {
            Vec3s::from_fn(|l| ld(self.shifts, ld(self.image, ids[l]) as usize))
        };
        self.pos.lanes::<L, CONTIG>(j) + shift - self.pos.lanes::<L, CONTIG>(i)
    }
}

/// Add per-bond contributions to both ends of a group: all first ends in lane order, then
/// all second ends (real ones) in lane order; a contiguous group adds whole vectors.
#[inline(always)]
fn scatter3<L: Lane, const CONTIG: bool>(
    acc: &Shared<3>,
    i: &[usize; LANES],
    j: &[usize; LANES],
    valid: usize,
    n_real: usize,
    first: &Vec3s<L>,
    second: &Vec3s<L>,
) {
    if CONTIG {
        acc.add_lanes(i[0], first);
        if j[0] < n_real {
            acc.add_lanes(j[0], second);
        }
    } else {
        for l in 0..valid {
            acc.add(i[l], first.lane(l));
        }
        for l in 0..valid {
            if j[l] < n_real {
                acc.add(j[l], second.lane(l));
            }
        }
    }
}

/// Rotate x about unit axis n by a small angle (the operations of
/// `mca_elastic::rotate_about`).
#[inline(always)]
fn rotate_about_lanes<L: Lane>(x: Vec3s<L>, n: Vec3s<L>, angle: L) -> Vec3s<L> {
    let a2 = angle * angle;
    let sin = angle * (L::splat(1.0) - a2 / 6.0);
    let one_minus_cos = (a2 * 0.5) * (L::splat(1.0) - a2 / 12.0);
    let nx = n.cross(x);
    x + nx * sin + n.cross(nx) * one_minus_cos
}

/// Inputs of the stretch kernel (pass A without averaged rotations).
struct StrainInputs<'a> {
    geo: Geometry<'a>,
}

/// Pass A for one task: the stretch of every bond into `eps` of both ends.
fn strain_task<const FAST: bool>(inp: &StrainInputs, bonds: Range<usize>, eps: &Shared<1>) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::use_avx2() {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<const FAST: bool>(inp: &StrainInputs, bonds: Range<usize>, eps: &Shared<1>) {
            strain_body::<FAST, crate::simd::Avx>(inp, bonds, eps)
        }
        // SAFETY: the CPU has AVX2 (`use_avx2`).
        return unsafe { avx2::<FAST>(inp, bonds, eps) };
    }
    strain_body::<FAST, Portable>(inp, bonds, eps)
}

#[inline(always)]
fn strain_body<const FAST: bool, L: Lane>(
    inp: &StrainInputs,
    bonds: Range<usize>,
    eps: &Shared<1>,
) {
    let g = &inp.geo;
    let mut b = bonds.start;
    while b < bonds.end {
        let (ids, i, j, contig) = group::<FAST>(g.ends, g.image, g.n_real, b, bonds.end);
        let valid = LANES.min(bonds.end - b);
        if contig {
            strain_group::<L, true>(inp, &ids, &i, &j, valid, eps);
        } else {
            strain_group::<L, false>(inp, &ids, &i, &j, valid, eps);
        }
        b += LANES;
    }
}

#[inline(always)]
fn strain_group<L: Lane, const CONTIG: bool>(
    inp: &StrainInputs,
    ids: &[usize; LANES],
    i: &[usize; LANES],
    j: &[usize; LANES],
    valid: usize,
    eps_sum: &Shared<1>,
) {
    let g = &inp.geo;
    let n_real = g.n_real;
    let r = g.pair_vectors::<L, CONTIG>(ids, i, j);
    let stretch = bond_stretch(
        r,
        lanes_of::<L, CONTIG>(g.area, ids),
        lanes_of::<L, CONTIG>(g.r0, ids),
    );
    if CONTIG {
        eps_sum.add_lanes(i[0], stretch);
        if j[0] < n_real {
            eps_sum.add_lanes(j[0], stretch);
        }
    } else {
        let s = stretch.to_array();
        for l in 0..valid {
            eps_sum.add(i[l], s[l]);
        }
        for l in 0..valid {
            if j[l] < n_real {
                eps_sum.add(j[l], s[l]);
            }
        }
    }
}

/// q0 S ε with q0 = r0/2 and ε = (r − r0)/r0: a bond's share of V εv.
#[inline(always)]
fn bond_stretch<L: Lane>(r: Vec3s<L>, area: L, r0: L) -> L {
    (area * 0.5) * (r.length() - r0)
}

/// Inputs of the averaged rotation (pass A, averaged modes): each automaton sums
/// r × (v_j − v_i) (and A = Σ r²𝟙 − r⊗r) over its own bonds (`GatherTable`) in registers
/// and finishes A⁻¹ and Ω at once. A scatter would need nine more per-automaton sums, and
/// passes to zero and finish them; the gather computes each bond's r twice, once from each
/// end, with the same operands.
struct GatherInputs<'a> {
    pos: View3<'a>,
    vel: View3<'a>,
    shifts: &'a [DVec3; 27],
    table: &'a GatherTable,
    singular: &'a [SingularA],
}

/// What the averaged rotation writes for the automata `first..first + a_inv.len()`.
struct GatherOut<'a> {
    first: usize,
    spin: [&'a mut [f64]; 3],
    a_inv: &'a mut [[f64; 6]],
}

/// The averaged rotation for one chunk of automata; `CURRENT_A` computes A⁻¹ of the
/// current positions (the conservative law), else applies the stored A⁻¹; `FAST` allows
/// the contiguous loads.
fn gather_task<const CURRENT_A: bool, const FAST: bool>(inp: &GatherInputs, out: GatherOut) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::use_avx2() {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<const CURRENT_A: bool, const FAST: bool>(
            inp: &GatherInputs,
            out: GatherOut,
        ) {
            gather_body::<CURRENT_A, FAST, crate::simd::Avx>(inp, out)
        }
        // SAFETY: the CPU has AVX2 (`use_avx2`).
        return unsafe { avx2::<CURRENT_A, FAST>(inp, out) };
    }
    gather_body::<CURRENT_A, FAST, Portable>(inp, out)
}

// No `Lane` method is called inside a closure here: closures do not inherit the AVX target
// feature, and the intrinsics would become out-of-line calls.
#[inline(always)]
fn gather_body<const CURRENT_A: bool, const FAST: bool, L: Lane>(
    inp: &GatherInputs,
    mut out: GatherOut,
) {
    let table = inp.table;
    let slots = table.slots;
    let n = out.a_inv.len();
    debug_assert!(out.first.is_multiple_of(LANES));
    assert!(out.spin.iter().all(|c| c.len() == n));
    let end_of_table = (out.first + n).div_ceil(LANES) * slots * LANES;
    assert!(table.other.len() >= end_of_table && table.image.len() >= end_of_table);
    let mut next_singular = inp
        .singular
        .partition_point(|&(i, _)| (i as usize) < out.first);
    for k in (0..n).step_by(LANES) {
        let i0 = out.first + k;
        let valid = LANES.min(n - k);
        let mut own = [0usize; LANES];
        for (l, o) in own.iter_mut().enumerate() {
            *o = i0 + l.min(valid - 1);
        }
        let mut spin = Vec3s::<L>::zero();
        let mut diag = Vec3s::<L>::zero();
        let mut off = Vec3s::<L>::zero();
        let base = (i0 / LANES) * slots * LANES;
        for s in 0..slots {
            let at = base + s * LANES;
            let image0 = ld(&table.image, at);
            let (r, v_first, v_second);
            if FAST && image0 & CONTIGUOUS_SLOT != 0 {
                let o = ld(&table.other, at);
                let other = (o & !SECOND_END) as usize;
                let (first, second) = if o & SECOND_END == 0 {
                    (i0, other)
                } else {
                    (other, i0)
                };
                let first = [first; LANES];
                let second = [second; LANES];
                let shift = Vec3s::splat(ld(inp.shifts, (image0 & !CONTIGUOUS_SLOT) as usize));
                r = inp.pos.lanes::<L, true>(&second) + shift - inp.pos.lanes::<L, true>(&first);
                v_first = inp.vel.lanes::<L, true>(&first);
                v_second = inp.vel.lanes::<L, true>(&second);
            } else {
                // Empty slots: r = 0 and Δv = 0, whose contributions (±0) leave the sums'
                // bits as they are.
                let mut first = own;
                let mut second = own;
                let mut shift = [DVec3::ZERO; LANES];
                let mut present = false;
                for l in 0..LANES {
                    let o = ld(&table.other, at + l);
                    if o != NO_BOND {
                        present = true;
                        let other = (o & !SECOND_END) as usize;
                        if o & SECOND_END == 0 {
                            second[l] = other;
                        } else {
                            first[l] = other;
                        }
                        let m = ld(&table.image, at + l) & !CONTIGUOUS_SLOT;
                        shift[l] = ld(inp.shifts, m as usize);
                    }
                }
                if !present {
                    continue;
                }
                let shift = Vec3s {
                    x: L::from_array(shift.map(|v| v.x)),
                    y: L::from_array(shift.map(|v| v.y)),
                    z: L::from_array(shift.map(|v| v.z)),
                };
                r = inp.pos.lanes::<L, false>(&second) + shift - inp.pos.lanes::<L, false>(&first);
                v_first = inp.vel.lanes::<L, false>(&first);
                v_second = inp.vel.lanes::<L, false>(&second);
            }
            spin += r.cross(v_second - v_first);
            if CURRENT_A {
                let (x, y, z) = (r.x, r.y, r.z);
                diag += Vec3s {
                    x: y * y + z * z,
                    y: x * x + z * z,
                    z: x * x + y * y,
                };
                off += -Vec3s {
                    x: x * y,
                    y: x * z,
                    z: y * z,
                };
            }
        }
        let mut m: [L; 6];
        if CURRENT_A {
            m = lanes_symmetric_inverse([diag.x, diag.y, diag.z, off.x, off.y, off.z]);
            let mut cols = [[0.0; LANES]; 6];
            for c in 0..6 {
                cols[c] = m[c].to_array();
            }
            let mut packed = [[0.0; 6]; LANES];
            for (l, p) in packed.iter_mut().enumerate() {
                for c in 0..6 {
                    p[c] = cols[c][l];
                }
            }
            let mut patched = false;
            while next_singular < inp.singular.len()
                && (inp.singular[next_singular].0 as usize) < i0 + valid
            {
                let (i, fixed) = inp.singular[next_singular];
                packed[i as usize - i0] = fixed;
                patched = true;
                next_singular += 1;
            }
            if patched {
                for c in 0..6 {
                    m[c] = L::from_array(packed.map(|p| p[c]));
                }
            }
            out.a_inv[k..k + valid].copy_from_slice(&packed[..valid]);
        } else {
            let mut cols = [[0.0; LANES]; 6];
            for l in 0..LANES {
                let a = out.a_inv[k + l.min(valid - 1)];
                for c in 0..6 {
                    cols[c][l] = a[c];
                }
            }
            m = [L::splat(0.0); 6];
            for c in 0..6 {
                m[c] = L::from_array(cols[c]);
            }
        }
        // x ← A⁻¹ x with the arithmetic of `apply_a_inv`.
        let (lx, ly, lz) = (spin.x, spin.y, spin.z);
        let omega = [
            m[0] * lx + m[3] * ly + m[4] * lz,
            m[3] * lx + m[1] * ly + m[5] * lz,
            m[4] * lx + m[5] * ly + m[2] * lz,
        ];
        if valid == LANES {
            for (c, w) in out.spin.iter_mut().zip(omega) {
                w.store(&mut c[k..k + LANES]);
            }
        } else {
            for (c, w) in out.spin.iter_mut().zip(omega) {
                let w = w.to_array();
                c[k..k + valid].copy_from_slice(&w[..valid]);
            }
        }
    }
}

/// The inverse of symmetric 3×3 matrices (xx, yy, zz, xy, xz, yz), lane by lane, by cofactors.
#[inline(always)]
fn lanes_symmetric_inverse<L: Lane>(a: [L; 6]) -> [L; 6] {
    let [xx, yy, zz, xy, xz, yz] = a;
    let c_xx = yy * zz - yz * yz;
    let c_xy = xz * yz - xy * zz;
    let c_xz = xy * yz - yy * xz;
    let inv_det = L::splat(1.0) / (xx * c_xx + xy * c_xy + xz * c_xz);
    [
        c_xx * inv_det,
        (xx * zz - xz * xz) * inv_det,
        (xx * yy - xy * xy) * inv_det,
        c_xy * inv_det,
        c_xz * inv_det,
        (xy * xz - xx * yz) * inv_det,
    ]
}

/// Inputs of the bond kernel (pass B+C).
struct BondInputs<'a> {
    geo: Geometry<'a>,
    p: ElasticParams,
    vel: View3<'a>,
    omega: View3<'a>,
    omega_macro: View3<'a>,
    eps_v: &'a [f64],
    visc: &'a [[f64; 4]],
    dt: f64,
    g2: f64,
    alpha2: f64,
    micro_share: f64,
    /// Whether the bonds add their Ω-reaction moments (`Rotation::has_reaction`).
    reaction: bool,
    /// Cosserat: the share of S τ whose moment acts through Ω (`Rotation::reaction_share`).
    reaction_share: f64,
}

/// The bond state and the per-automaton sums a bond pass writes.
struct BondOutputs<'a> {
    tau: Shared<'a, 3>,
    phi: Shared<'a, 3>,
    couple: Shared<'a, 3>,
    force: Shared<'a, 3>,
    moment: Shared<'a, 3>,
    reaction: Shared<'a, 3>,
    /// The pair-viscous parts alone (empty unless recorded for the dissipated work).
    visc_force: Shared<'a, 3>,
    visc_moment: Shared<'a, 3>,
}

/// What a bond pass does: update the bond state, and/or add the bond forces.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Work {
    Update,
    Forces,
    UpdateAndForces,
}
const WORK_UPDATE: u8 = 0;
const WORK_FORCES: u8 = 1;
const WORK_BOTH: u8 = 2;

/// Pass B+C for one task (see the module documentation). `VISC` adds the pair viscosity
/// (`damping`); `FAST` allows the contiguous variant.
fn bond_task<const MODE: u8, const WORK: u8, const VISC: u8, const FAST: bool>(
    inp: &BondInputs,
    out: &BondOutputs,
    bonds: Range<usize>,
) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::use_avx2() {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<const MODE: u8, const WORK: u8, const VISC: u8, const FAST: bool>(
            inp: &BondInputs,
            out: &BondOutputs,
            bonds: Range<usize>,
        ) {
            bond_body::<MODE, WORK, VISC, FAST, crate::simd::Avx>(inp, out, bonds)
        }
        // SAFETY: the CPU has AVX2 (`use_avx2`).
        return unsafe { avx2::<MODE, WORK, VISC, FAST>(inp, out, bonds) };
    }
    bond_body::<MODE, WORK, VISC, FAST, Portable>(inp, out, bonds)
}

#[inline(always)]
fn bond_body<const MODE: u8, const WORK: u8, const VISC: u8, const FAST: bool, L: Lane>(
    inp: &BondInputs,
    out: &BondOutputs,
    bonds: Range<usize>,
) {
    let g = &inp.geo;
    let mut b = bonds.start;
    while b < bonds.end {
        let (ids, i, j, contig) = group::<FAST>(g.ends, g.image, g.n_real, b, bonds.end);
        let valid = LANES.min(bonds.end - b);
        if contig {
            bond_group::<MODE, WORK, VISC, L, true>(inp, out, &ids, &i, &j, valid);
        } else {
            bond_group::<MODE, WORK, VISC, L, false>(inp, out, &ids, &i, &j, valid);
        }
        b += LANES;
    }
}

#[inline(always)]
fn bond_group<const MODE: u8, const WORK: u8, const VISC: u8, L: Lane, const CONTIG: bool>(
    inp: &BondInputs,
    out: &BondOutputs,
    ids: &[usize; LANES],
    i: &[usize; LANES],
    j: &[usize; LANES],
    valid: usize,
) {
    let g = &inp.geo;
    let own = MODE == MODE_COSSERAT || MODE == MODE_INDEPENDENT;
    let r = g.pair_vectors::<L, CONTIG>(ids, i, j);
    let length = r.length();
    let n = r * length.recip();
    let mut tau = out.tau.lanes::<L, CONTIG>(ids);
    let mut phi = if own {
        out.phi.lanes::<L, CONTIG>(ids)
    } else {
        Vec3s::zero()
    };
    let mut couple = if MODE == MODE_COSSERAT {
        out.couple.lanes::<L, CONTIG>(ids)
    } else {
        Vec3s::zero()
    };
    if WORK != WORK_FORCES {
        let dt = inp.dt;
        let du = (inp.vel.lanes::<L, CONTIG>(j) - inp.vel.lanes::<L, CONTIG>(i)) * dt;
        // The axis before the drift is r − Δu (no stored normal needed). The increment
        // uses the mid-step vector r − Δu/2, which keeps it second order (an end-of-step
        // axis leaves an O(Δt²) error per step in a rotating pair).
        let n_old = (r - du).normalize();
        let r_mid = r - du * 0.5;
        let (wi, wj) = match MODE {
            MODE_NONE => (Vec3s::zero(), Vec3s::zero()),
            MODE_COSSERAT => (
                inp.omega_macro.lanes::<L, CONTIG>(i),
                inp.omega_macro.lanes::<L, CONTIG>(j),
            ),
            _ => (
                inp.omega.lanes::<L, CONTIG>(i),
                inp.omega.lanes::<L, CONTIG>(j),
            ),
        };
        let mut w_sum = wi + wj;
        // Δl = Δu⊥ − (r/2)(ω̃_i + ω̃_j)Δt × n at mid-step.
        let inv_len_mid = r_mid.length().recip();
        let dl = du
            - r_mid * (r_mid.dot(du) * inv_len_mid * inv_len_mid)
            - (w_sum * (0.5 * dt)).cross(r_mid);
        let (micro_i, micro_j) = if own {
            (
                inp.omega.lanes::<L, CONTIG>(i),
                inp.omega.lanes::<L, CONTIG>(j),
            )
        } else {
            (Vec3s::zero(), Vec3s::zero())
        };
        // Cosserat couple slip −(r/2)((φ̇_i − Ω_i) + (φ̇_j − Ω_j))Δt × n.
        let mut dl_couple = Vec3s::zero();
        if MODE == MODE_COSSERAT {
            let micro_sum = micro_i + micro_j;
            dl_couple = -((micro_sum - w_sum) * (0.5 * dt)).cross(r_mid);
            w_sum += (micro_sum - w_sum) * inp.micro_share;
        }
        // τ ⊥ n_old, so the rotation n_old → n reduces to τ − (τ·n)(n_old + n)/(1 + n_old·n).
        let inv_c1 = (n_old.dot(n) + 1.0).recip();
        let mut t = tau - (n_old + n) * (tau.dot(n) * inv_c1);
        let spin = w_sum.dot(r_mid) * 0.5 * inv_len_mid * dt;
        if MODE != MODE_NONE {
            t = rotate_about_lanes(t, n, spin);
        }
        // Compliance q_ij/(2G) + q_ji/(2G) = r/(2G) at mid-step.
        t += dl * (inv_len_mid * inp.g2);
        tau = t - n * t.dot(n);
        out.tau.store::<L, CONTIG>(ids, valid, &tau);
        if MODE == MODE_COSSERAT {
            let mut tc = couple - (n_old + n) * (couple.dot(n) * inv_c1);
            tc = rotate_about_lanes(tc, n, spin);
            tc += dl_couple * (inv_len_mid * inp.alpha2);
            couple = tc - n * tc.dot(n);
            out.couple.store::<L, CONTIG>(ids, valid, &couple);
        }
        if own {
            // Δφ has a twist part along n_old, so it takes the full Rodrigues rotation.
            let k = n_old.cross(n);
            let kp = k.cross(phi);
            let q = rotate_about_lanes(phi + kp + k.cross(kp) * inv_c1, n, spin);
            phi = q + (micro_i - micro_j) * dt;
            out.phi.store::<L, CONTIG>(ids, valid, &phi);
        }
    }
    if WORK == WORK_UPDATE {
        return;
    }
    // The force on i and the relative-rotation moment (the operations of `bond_force`).
    let p = &inp.p;
    let r0 = lanes_of::<L, CONTIG>(g.r0, ids);
    let area = lanes_of::<L, CONTIG>(g.area, ids);
    let eps = (length - r0) / r0;
    let eps_v_sum = lanes_of::<L, CONTIG>(inp.eps_v, i) + lanes_of::<L, CONTIG>(inp.eps_v, j);
    let sigma = eps * (2.0 * p.shear_modulus) + eps_v_sum * (0.5 * p.lambda);
    let shear = if MODE == MODE_COSSERAT {
        tau + couple
    } else {
        tau
    };
    let mut bond = (n * sigma + shear) * area;
    let mut kb = Vec3s::zero();
    if own {
        let twist = n * phi.dot(n);
        kb = -((twist * p.c_t + (phi - twist) * p.c_b) * (area * length));
    }
    if VISC != crate::damping::VISC_OFF {
        let (mut f, mut k) = ([DVec3::ZERO; LANES], [DVec3::ZERO; LANES]);
        // The viscous parts alone are also kept, for the dissipated work (`energy`).
        let keep = out.visc_force.len != 0;
        for l in 0..LANES {
            let (il, jl) = (at::<CONTIG>(i, l), at::<CONTIG>(j, l));
            let (fv, arm, kv) = crate::damping::pair_viscous(
                &ld(inp.visc, ids[l]),
                r.lane(l),
                inp.vel.get(jl) - inp.vel.get(il),
                inp.omega.get(il),
                inp.omega.get(jl),
                VISC == crate::damping::VISC_SPIN,
                own,
            );
            (f[l], k[l]) = (bond.lane(l) + fv, kb.lane(l) + kv);
            if keep && l < valid {
                out.visc_force.add(il, fv);
                if jl < g.n_real {
                    out.visc_force.add(jl, -fv);
                }
                if own {
                    out.visc_moment.add(il, arm + kv);
                    if jl < g.n_real {
                        out.visc_moment.add(jl, arm - kv);
                    }
                }
            }
        }
        bond = Vec3s::from_fn(|l| f[l]);
        kb = Vec3s::from_fn(|l| k[l]);
    }
    // Newton's third law exactly: the second end takes the negated force.
    let n_real = g.n_real;
    scatter3::<L, CONTIG>(&out.force, i, j, valid, n_real, &bond, &-bond);
    // The moment of F_b about either centre is (r/2) × F_b (q_ij = q_ji = r/2). In the
    // conservative averaged modes the part of it that the energy owes to Ω goes to the
    // Ω-reaction sum (Sτ in `averaged`, S(1 − α_c/G)τ in `cosserat`), the rest to the own
    // rotation.
    let half = r * 0.5;
    let mut micro = bond;
    if inp.reaction {
        // The elastic τ only: the pair viscosity keeps the paper's form (and its
        // dissipated work is booked from the viscous force alone).
        let through_omega = tau * (area * inp.reaction_share);
        micro = micro - through_omega;
        let arm = half.cross(through_omega);
        scatter3::<L, CONTIG>(&out.reaction, i, j, valid, n_real, &arm, &arm);
    }
    if own {
        let arm = half.cross(micro);
        scatter3::<L, CONTIG>(&out.moment, i, j, valid, n_real, &(arm + kb), &(arm - kb));
    }
}

/// Inputs of the Ω-reaction kernel.
struct ReactionInputs<'a> {
    geo: Geometry<'a>,
    /// W = A⁻¹M of every automaton, ghosts included.
    w: View3<'a>,
}

/// The Ω-reaction of one task's bonds: Ω_i = A_i⁻¹ Σ r × (v_j − v_i) makes the shear energy
/// depend on every neighbour of i, and its gradient is the pair force (W_i + W_j) × r on j
/// and the opposite on i (docs/physics-notes.md, "Conservative averaged modes").
fn reaction_task<const FAST: bool>(inp: &ReactionInputs, bonds: Range<usize>, force: &Shared<3>) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::use_avx2() {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<const FAST: bool>(
            inp: &ReactionInputs,
            bonds: Range<usize>,
            force: &Shared<3>,
        ) {
            reaction_body::<FAST, crate::simd::Avx>(inp, bonds, force)
        }
        // SAFETY: the CPU has AVX2 (`use_avx2`).
        return unsafe { avx2::<FAST>(inp, bonds, force) };
    }
    reaction_body::<FAST, Portable>(inp, bonds, force)
}

#[inline(always)]
fn reaction_body<const FAST: bool, L: Lane>(
    inp: &ReactionInputs,
    bonds: Range<usize>,
    force: &Shared<3>,
) {
    let g = &inp.geo;
    let mut b = bonds.start;
    while b < bonds.end {
        let (ids, i, j, contig) = group::<FAST>(g.ends, g.image, g.n_real, b, bonds.end);
        let valid = LANES.min(bonds.end - b);
        if contig {
            reaction_group::<L, true>(inp, &ids, &i, &j, valid, force);
        } else {
            reaction_group::<L, false>(inp, &ids, &i, &j, valid, force);
        }
        b += LANES;
    }
}

#[inline(always)]
fn reaction_group<L: Lane, const CONTIG: bool>(
    inp: &ReactionInputs,
    ids: &[usize; LANES],
    i: &[usize; LANES],
    j: &[usize; LANES],
    valid: usize,
    force: &Shared<3>,
) {
    let g = &inp.geo;
    let r = g.pair_vectors::<L, CONTIG>(ids, i, j);
    let f = (inp.w.lanes::<L, CONTIG>(i) + inp.w.lanes::<L, CONTIG>(j)).cross(r);
    scatter3::<L, CONTIG>(force, i, j, valid, g.n_real, &-f, &f);
}

/// Inputs of the bond-energy kernel.
struct EnergyInputs<'a> {
    geo: Geometry<'a>,
    p: ElasticParams,
    tau: View3<'a>,
    couple: View3<'a>,
    phi: View3<'a>,
    /// S r0 |τ_c|² times this is the couple part's excess energy (cosserat, α_c > 0).
    couple_excess: f64,
}

/// Elastic energy of the bonds of one range into `energy` (a slot per bond), and the
/// largest U/(G S r0) of a bond (see `bond_energy_and_peak`); with `owned`, only of the bonds
/// whose first end it marks (the others' slots are zero).
fn energy_task<const MODE: u8>(
    inp: &EnergyInputs,
    bonds: Range<usize>,
    owned: Option<&[bool]>,
    energy: &mut [f64],
) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::use_avx2() {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<const MODE: u8>(
            inp: &EnergyInputs,
            bonds: Range<usize>,
            owned: Option<&[bool]>,
            energy: &mut [f64],
        ) -> f64 {
            energy_body::<MODE, crate::simd::Avx>(inp, bonds, owned, energy)
        }
        // SAFETY: the CPU has AVX2 (`use_avx2`).
        return unsafe { avx2::<MODE>(inp, bonds, owned, energy) };
    }
    energy_body::<MODE, Portable>(inp, bonds, owned, energy)
}

#[inline(always)]
fn energy_body<const MODE: u8, L: Lane>(
    inp: &EnergyInputs,
    bonds: Range<usize>,
    owned: Option<&[bool]>,
    energy: &mut [f64],
) -> f64 {
    let g = &inp.geo;
    let p = &inp.p;
    let own = MODE == MODE_COSSERAT || MODE == MODE_INDEPENDENT;
    let start = bonds.start;
    let mut peak: f64 = 0.0;
    let mut b = bonds.start;
    while b < bonds.end {
        let (ids, i, j, _) = group::<false>(g.ends, g.image, g.n_real, b, bonds.end);
        let valid = LANES.min(bonds.end - b);
        let r = g.pair_vectors::<L, false>(&ids, &i, &j);
        let length = r.length();
        let r0 = lanes_of::<L, false>(g.r0, &ids);
        let sr0 = lanes_of::<L, false>(g.area, &ids) * r0;
        let eps = (length - r0) / r0;
        let mut tau = inp.tau.lanes::<L, false>(&ids);
        let mut e = sr0 * eps * eps * p.shear_modulus;
        if MODE == MODE_COSSERAT {
            let c = inp.couple.lanes::<L, false>(&ids);
            e = e + sr0 * c.dot(c) * inp.couple_excess;
            tau += c;
        }
        e = e + sr0 * tau.dot(tau) / (4.0 * p.shear_modulus);
        if own {
            let n = r * length.recip();
            let phi = inp.phi.lanes::<L, false>(&ids);
            let t = phi.dot(n);
            let bend = phi - n * t;
            e = e + sr0 * 0.5 * (t * t * p.c_t + bend.dot(bend) * p.c_b);
        }
        // Lanes past the end repeat the last bond, and the bonds of other ranks' automata
        // are theirs: zero, which adds nothing to the exact sum nor to the max.
        let keep: [bool; LANES] =
            std::array::from_fn(|l| l < valid && owned.is_none_or(|o| o[i[l]]));
        let (lanes, strain2) = (e.to_array(), (e / (sr0 * p.shear_modulus)).to_array());
        for l in 0..valid {
            energy[b - start + l] = if keep[l] { lanes[l] } else { 0.0 };
            if keep[l] {
                peak = peak.max(strain2[l]);
            }
        }
        b += LANES;
    }
    peak
}

impl StepKernels {
    /// Pass A (per bond, then per real automaton): εv_i, and in the averaged modes Ω_i,
    /// from the current positions and velocities. Ghost values are filled by the halo step.
    pub fn strain_and_average(sys: &mut System) {
        Self::strain::<true>(sys)
    }

    /// Pass A without the contiguous variant (the reference of the fast path).
    pub fn strain_and_average_general(sys: &mut System) {
        Self::strain::<false>(sys)
    }

    fn strain<const FAST: bool>(sys: &mut System) {
        sys.check_lengths();
        let n = sys.n_real;
        let t = &sys.topology;
        let geo = Geometry {
            pos: View3::of(&sys.pos),
            ends: t.ends(),
            image: t.image(),
            shifts: &sys.image_shifts,
            r0: &sys.r0,
            area: &sys.area,
            n_real: n,
        };
        {
            let inp = StrainInputs { geo };
            sys.eps_v[..n].par_iter_mut().for_each(|e| *e = 0.0);
            {
                let eps = Shared::scalars(&mut sys.eps_v[..n]);
                run_phases(t.phases(), |r| strain_task::<FAST>(&inp, r, &eps));
            }
            let inv_v = &sys.inv_volume;
            sys.eps_v[..n]
                .par_iter_mut()
                .enumerate()
                .with_min_len(AUTOMATON_CHUNK)
                .for_each(|(i, e)| *e *= inv_v[i]);
        }
        if sys.rotation.mode.uses_average() {
            // The conservative law uses the A of the current positions (the same A as its
            // Ω-reaction, which makes the angular momentum balance exact).
            let current_a = sys.rotation.has_reaction();
            let inp = GatherInputs {
                pos: View3::of(&sys.pos),
                vel: View3::of(&sys.vel),
                shifts: &sys.image_shifts,
                table: t.gather(),
                singular: &sys.a_singular,
            };
            let spin = if sys.rotation.mode == RotationMode::Cosserat {
                &mut sys.omega_macro
            } else {
                &mut sys.omega
            };
            let (sx, sy, sz) = (&mut spin.x[..n], &mut spin.y[..n], &mut spin.z[..n]);
            sx.par_chunks_mut(AUTOMATON_CHUNK)
                .zip(sy.par_chunks_mut(AUTOMATON_CHUNK))
                .zip(sz.par_chunks_mut(AUTOMATON_CHUNK))
                .zip(sys.a_inv[..n].par_chunks_mut(AUTOMATON_CHUNK))
                .enumerate()
                .for_each(|(c, (((x, y), z), a_inv))| {
                    let out = GatherOut {
                        first: c * AUTOMATON_CHUNK,
                        spin: [x, y, z],
                        a_inv,
                    };
                    if current_a {
                        gather_task::<true, FAST>(&inp, out)
                    } else {
                        gather_task::<false, FAST>(&inp, out)
                    }
                });
        }
        if !sys.completion.is_empty() {
            crate::surface::add_strain(sys);
        }
    }

    /// Pass B (per bond): the objective update of τ (and Δφ, τ_c) over one step. Positions
    /// are at the end of the drift, velocities at the half step, Ω (averaged, cosserat)
    /// from pass A.
    pub fn update_bonds(sys: &mut System, dt: f64) {
        Self::bond_pass::<true>(sys, dt, Work::Update)
    }

    /// Pass C: forces and moments of the current state.
    pub fn gather_forces(sys: &mut System) {
        Self::bond_pass::<true>(sys, 0.0, Work::Forces)
    }

    /// Passes B and C fused: each bond is updated and its force added in one visit (the
    /// same result as `update_bonds` followed by `gather_forces`).
    pub fn update_bonds_and_forces(sys: &mut System, dt: f64) {
        Self::bond_pass::<true>(sys, dt, Work::UpdateAndForces)
    }

    /// `update_bonds_and_forces` without the contiguous variant (the reference of the fast
    /// path: the same bits).
    pub fn update_bonds_and_forces_general(sys: &mut System, dt: f64) {
        Self::bond_pass::<false>(sys, dt, Work::UpdateAndForces)
    }

    fn bond_pass<const FAST: bool>(sys: &mut System, dt: f64, work: Work) {
        macro_rules! by_work {
            ($mode:expr) => {
                match work {
                    Work::Update => Self::bond_pass_mode::<{ $mode }, WORK_UPDATE, FAST>(sys, dt),
                    Work::Forces => Self::bond_pass_mode::<{ $mode }, WORK_FORCES, FAST>(sys, dt),
                    Work::UpdateAndForces => {
                        Self::bond_pass_mode::<{ $mode }, WORK_BOTH, FAST>(sys, dt)
                    }
                }
            };
        }
        match mode_code(sys.rotation.mode) {
            MODE_NONE => by_work!(MODE_NONE),
            MODE_INDEPENDENT => by_work!(MODE_INDEPENDENT),
            MODE_COSSERAT => by_work!(MODE_COSSERAT),
            _ => by_work!(MODE_AVERAGED),
        }
        if work != Work::Update && !sys.completion.is_empty() {
            crate::surface::add_forces(sys);
        }
    }

    fn bond_pass_mode<const MODE: u8, const WORK: u8, const FAST: bool>(sys: &mut System, dt: f64) {
        use crate::damping::{VISC_NO_SPIN, VISC_OFF, VISC_SPIN};
        match sys.damping.visc_code(sys.rotation.mode) {
            VISC_OFF => Self::bond_pass_visc::<MODE, WORK, VISC_OFF, FAST>(sys, dt),
            VISC_NO_SPIN => Self::bond_pass_visc::<MODE, WORK, VISC_NO_SPIN, FAST>(sys, dt),
            _ => Self::bond_pass_visc::<MODE, WORK, VISC_SPIN, FAST>(sys, dt),
        }
    }

    fn bond_pass_visc<const MODE: u8, const WORK: u8, const VISC: u8, const FAST: bool>(
        sys: &mut System,
        dt: f64,
    ) {
        sys.check_lengths();
        let n = sys.n_real;
        let nb = sys.n_bonds();
        let g = sys.material.shear_modulus;
        assert!(
            VISC == crate::damping::VISC_OFF || sys.damping.pair_coefficients().len() == nb,
            "pair viscosity needs the coefficients of every bond"
        );
        let p = ElasticParams::of(sys);
        let t = &sys.topology;
        let inp = BondInputs {
            geo: Geometry {
                pos: View3::of(&sys.pos),
                ends: t.ends(),
                image: t.image(),
                shifts: &sys.image_shifts,
                r0: &sys.r0,
                area: &sys.area,
                n_real: n,
            },
            p,
            vel: View3::of(&sys.vel),
            omega: View3::of(&sys.omega),
            omega_macro: View3::of(&sys.omega_macro),
            eps_v: &sys.eps_v,
            visc: sys.damping.pair_coefficients(),
            dt,
            g2: 2.0 * g,
            // Cosserat: the symmetric part follows Ω (modulus G), the couple part φ̇ − Ω (α_c).
            alpha2: 2.0 * sys.rotation.alpha_c,
            // The stored τ turns with the micro spin at α_c ≥ G, with the macro spin at
            // α_c = 0, and in between with the blend: exact in both limits (modes b and c),
            // and objective, because a superposed rigid rotation shifts φ̇ and Ω alike.
            micro_share: (sys.rotation.alpha_c / g).min(1.0),
            reaction: WORK != WORK_UPDATE && sys.rotation.has_reaction(),
            reaction_share: sys.rotation.reaction_share(g),
        };
        let reaction = inp.reaction;
        if WORK != WORK_UPDATE {
            par_fill(&mut sys.force, n, DVec3::ZERO);
            par_fill(&mut sys.moment, n, DVec3::ZERO);
            if reaction {
                par_fill(&mut sys.reaction, n, DVec3::ZERO);
            }
        }
        // The viscous parts are kept where `Simulation::new` sized their arrays.
        let own = MODE == MODE_COSSERAT || MODE == MODE_INDEPENDENT;
        let visc_n = if VISC != crate::damping::VISC_OFF
            && WORK != WORK_UPDATE
            && sys.visc_force.len() == n
            && (!own || sys.visc_moment.len() == n)
        {
            par_fill(&mut sys.visc_force, n, DVec3::ZERO);
            par_fill(&mut sys.visc_moment, n, DVec3::ZERO);
            n
        } else {
            0
        };
        let out = BondOutputs {
            tau: Shared::vectors(&mut sys.tau, nb),
            phi: Shared::vectors(&mut sys.phi, nb),
            couple: Shared::vectors(&mut sys.tau_couple, nb),
            force: Shared::vectors(&mut sys.force, n),
            moment: Shared::vectors(&mut sys.moment, n),
            reaction: Shared::vectors(&mut sys.reaction, n),
            visc_force: Shared::vectors(&mut sys.visc_force, visc_n),
            visc_moment: Shared::vectors(&mut sys.visc_moment, visc_n),
        };
        if WORK == WORK_UPDATE {
            // No automaton is written: every task may run at once.
            t.phases()
                .par_iter()
                .flat_map(|p| p.tasks.par_iter())
                .for_each(|r| bond_task::<MODE, WORK, VISC, FAST>(&inp, &out, r.clone()));
        } else {
            run_phases(t.phases(), |r| {
                bond_task::<MODE, WORK, VISC, FAST>(&inp, &out, r)
            });
        }
        if reaction {
            Self::add_reaction::<FAST>(sys);
        }
    }

    /// The Ω-reaction of the conservative averaged modes, after the bond pass has summed
    /// the moments M_i: W_i = A_i⁻¹ M_i, the halo step for W, then the pair forces
    /// (W_i + W_j) × r of every bond.
    fn add_reaction<const FAST: bool>(sys: &mut System) {
        let n = sys.n_real;
        apply_a_inv(&sys.a_inv[..n], &mut sys.reaction, n);
        crate::boundary::refresh_ghost_reaction(sys);
        let t = &sys.topology;
        let inp = ReactionInputs {
            geo: Geometry {
                pos: View3::of(&sys.pos),
                ends: t.ends(),
                image: t.image(),
                shifts: &sys.image_shifts,
                r0: &sys.r0,
                area: &sys.area,
                n_real: n,
            },
            w: View3::of(&sys.reaction),
        };
        let force = Shared::vectors(&mut sys.force, n);
        run_phases(t.phases(), |r| reaction_task::<FAST>(&inp, r, &force));
    }
}

impl StepKernels {
    /// Elastic energy stored in the bonds (normal, shear, relative rotation and the couple
    /// part's excess compliance in cosserat mode), unweighted and summed exactly, so the
    /// result does not depend on the thread count.
    pub fn bond_energy(sys: &System) -> f64 {
        Self::bond_energy_and_peak(sys, None).0.value()
    }

    /// The exact sum of `bond_energy`, and from the same pass the largest strain amplitude
    /// of a bond, max_b √(U_b / (G S r0)): |ε| of a stretched bond, |τ|/2G of a sheared one.
    /// With `owned`, of the bonds whose first end it marks (a rank's own bonds).
    pub fn bond_energy_and_peak(sys: &System, owned: Option<&[bool]>) -> (ExactSum, f64) {
        sys.check_lengths();
        let t = &sys.topology;
        let alpha = sys.rotation.alpha_c;
        let inp = EnergyInputs {
            geo: Geometry {
                pos: View3::of(&sys.pos),
                ends: t.ends(),
                image: t.image(),
                shifts: &sys.image_shifts,
                r0: &sys.r0,
                area: &sys.area,
                n_real: sys.n_real,
            },
            p: ElasticParams::of(sys),
            tau: View3::of(&sys.tau),
            couple: View3::of(&sys.tau_couple),
            phi: View3::of(&sys.phi),
            couple_excess: if alpha > 0.0 {
                0.25 / alpha - 0.25 / sys.material.shear_modulus
            } else {
                0.0
            },
        };
        let nb = sys.n_bonds();
        type Task = fn(&EnergyInputs, Range<usize>, Option<&[bool]>, &mut [f64]) -> f64;
        let run = |f: Task| -> (ExactSum, f64) {
            let (energy, peak) = (0..nb.div_ceil(ENERGY_CHUNK))
                .into_par_iter()
                .map(|k| {
                    // The vector pass, then the exact sum of its results: the sum's integer
                    // work kept out of the vector loop runs faster.
                    let range = k * ENERGY_CHUNK..((k + 1) * ENERGY_CHUNK).min(nb);
                    let mut energy = vec![0.0; range.len()];
                    let peak = f(&inp, range, owned, &mut energy);
                    let mut sum = ExactSum::new();
                    sum.add_all(&energy);
                    (sum, peak)
                })
                .reduce(
                    || (ExactSum::new(), 0.0),
                    |(mut a, pa), (b, pb)| {
                        a.merge(&b);
                        (a, f64::max(pa, pb))
                    },
                );
            // Exact sums and a max: neither depends on the order of the parts.
            (energy, peak.sqrt())
        };
        match mode_code(sys.rotation.mode) {
            MODE_NONE => run(energy_task::<MODE_NONE>),
            MODE_INDEPENDENT => run(energy_task::<MODE_INDEPENDENT>),
            MODE_COSSERAT => run(energy_task::<MODE_COSSERAT>),
            _ => run(energy_task::<MODE_AVERAGED>),
        }
    }
}

/// x_i ← A_i⁻¹ x_i for the first n automata (A⁻¹ stored as xx, yy, zz, xy, xz, yz).
fn apply_a_inv(a_inv: &[[f64; 6]], v: &mut Soa3, n: usize) {
    let (x, y, z) = (&mut v.x[..n], &mut v.y[..n], &mut v.z[..n]);
    x.par_chunks_mut(AUTOMATON_CHUNK)
        .zip(y.par_chunks_mut(AUTOMATON_CHUNK))
        .zip(z.par_chunks_mut(AUTOMATON_CHUNK))
        .zip(a_inv.par_chunks(AUTOMATON_CHUNK))
        .for_each(|(((x, y), z), a)| {
            for (((x, y), z), m) in x.iter_mut().zip(y.iter_mut()).zip(z.iter_mut()).zip(a) {
                let (lx, ly, lz) = (*x, *y, *z);
                *x = m[0] * lx + m[3] * ly + m[4] * lz;
                *y = m[3] * lx + m[1] * ly + m[5] * lz;
                *z = m[4] * lx + m[5] * ly + m[2] * lz;
            }
        });
}

/// Bonds per partial sum of the bond energy.
const ENERGY_CHUNK: usize = 8192;

/// Set the first n elements of a `Soa3` to v, in parallel.
fn par_fill(a: &mut Soa3, n: usize, v: DVec3) {
    if a.is_empty() {
        return;
    }
    let (x, y, z) = (&mut a.x[..n], &mut a.y[..n], &mut a.z[..n]);
    rayon::join(
        || x.par_chunks_mut(AUTOMATON_CHUNK).for_each(|c| c.fill(v.x)),
        || {
            rayon::join(
                || y.par_chunks_mut(AUTOMATON_CHUNK).for_each(|c| c.fill(v.y)),
                || z.par_chunks_mut(AUTOMATON_CHUNK).for_each(|c| c.fill(v.z)),
            )
        },
    );
}
