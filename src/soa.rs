//! `Soa3`: an array of 3-vectors stored as three scalar arrays (structure of arrays), the
//! layout of the per-automaton and per-bond state, so that the kernels load and store the
//! components of four consecutive elements with one vector instruction each.

use glam::DVec3;
use rayon::prelude::*;
use std::marker::PhantomData;
use std::ops::Range;

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Soa3 {
    #[serde(deserialize_with = "exact")]
    pub x: Vec<f64>,
    #[serde(deserialize_with = "exact")]
    pub y: Vec<f64>,
    #[serde(deserialize_with = "exact")]
    pub z: Vec<f64>,
}

/// Deserialize a sequence into a vector of exactly its length. Serde's own grows the vector
/// by doubling beyond 1 MiB, which leaves up to half of a large array unused (the arrays of
/// a rank's part, `domain::LocalPart`).
pub fn exact<'de, D, T>(d: D) -> Result<Vec<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    struct Exact<T>(std::marker::PhantomData<T>);
    impl<'de, T: serde::Deserialize<'de>> serde::de::Visitor<'de> for Exact<T> {
        type Value = Vec<T>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a sequence")
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<T>, A::Error> {
            let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0));
            while let Some(x) = seq.next_element()? {
                v.push(x);
            }
            Ok(v)
        }
    }
    d.deserialize_seq(Exact(std::marker::PhantomData))
}

impl Soa3 {
    pub fn zeros(n: usize) -> Self {
        Soa3 {
            x: vec![0.0; n],
            y: vec![0.0; n],
            z: vec![0.0; n],
        }
    }
    pub fn from_vecs(v: &[DVec3]) -> Self {
        Soa3 {
            x: v.iter().map(|a| a.x).collect(),
            y: v.iter().map(|a| a.y).collect(),
            z: v.iter().map(|a| a.z).collect(),
        }
    }
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    #[inline(always)]
    pub fn get(&self, i: usize) -> DVec3 {
        DVec3::new(self.x[i], self.y[i], self.z[i])
    }
    /// The element i, or None past the end (an empty array in modes that do not keep it).
    #[inline]
    pub fn try_get(&self, i: usize) -> Option<DVec3> {
        (i < self.len()).then(|| self.get(i))
    }
    #[inline(always)]
    pub fn set(&mut self, i: usize, v: DVec3) {
        self.x[i] = v.x;
        self.y[i] = v.y;
        self.z[i] = v.z;
    }
    #[inline(always)]
    pub fn add(&mut self, i: usize, v: DVec3) {
        self.x[i] += v.x;
        self.y[i] += v.y;
        self.z[i] += v.z;
    }
    #[inline(always)]
    pub fn sub(&mut self, i: usize, v: DVec3) {
        self.x[i] -= v.x;
        self.y[i] -= v.y;
        self.z[i] -= v.z;
    }
    /// Component a (0 x, 1 y, 2 z).
    pub fn component(&self, a: usize) -> &[f64] {
        match a {
            0 => &self.x,
            1 => &self.y,
            _ => &self.z,
        }
    }
    pub fn component_mut(&mut self, a: usize) -> &mut [f64] {
        match a {
            0 => &mut self.x,
            1 => &mut self.y,
            _ => &mut self.z,
        }
    }
    #[inline]
    pub fn set_component(&mut self, i: usize, a: usize, v: f64) {
        self.component_mut(a)[i] = v;
    }
    #[inline]
    pub fn add_component(&mut self, i: usize, a: usize, v: f64) {
        self.component_mut(a)[i] += v;
    }
    #[inline]
    pub fn sub_component(&mut self, i: usize, a: usize, v: f64) {
        self.component_mut(a)[i] -= v;
    }
    /// Set every element to v.
    pub fn fill(&mut self, v: DVec3) {
        self.x.fill(v.x);
        self.y.fill(v.y);
        self.z.fill(v.z);
    }
    /// The first n elements as 3-vectors.
    pub fn head(&self, n: usize) -> Vec<DVec3> {
        (0..n).map(|i| self.get(i)).collect()
    }
    pub fn iter(&self) -> impl ExactSizeIterator<Item = DVec3> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }
    pub fn to_vecs(&self) -> Vec<DVec3> {
        self.iter().collect()
    }
    pub fn reverse(&mut self) {
        self.x.reverse();
        self.y.reverse();
        self.z.reverse();
    }
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        3 * 8 * self.len()
    }
    /// Parallel chunks of `chunk` elements: (chunk index, x, y, z).
    pub fn par_chunks_mut(
        &mut self,
        chunk: usize,
    ) -> impl IndexedParallelIterator<Item = Soa3Mut<'_>> {
        self.x
            .par_chunks_mut(chunk)
            .zip(self.y.par_chunks_mut(chunk))
            .zip(self.z.par_chunks_mut(chunk))
            .map(|((x, y), z)| Soa3Mut { x, y, z })
    }
    pub fn as_mut(&mut self) -> Soa3Mut<'_> {
        Soa3Mut {
            x: &mut self.x,
            y: &mut self.y,
            z: &mut self.z,
        }
    }
}

/// Elements per task of the parallel element-wise updates.
const CHUNK: usize = 8192;

/// `t[i] += s[i] · (h · w[i])` for i < n, in parallel (w per element).
pub fn par_add_scaled(t: &mut Soa3, n: usize, s: &Soa3, w: &[f64], h: f64) {
    let w = &w[..n];
    let each = |t: &mut [f64], s: &[f64]| {
        t[..n]
            .par_chunks_mut(CHUNK)
            .zip(s[..n].par_chunks(CHUNK))
            .zip(w.par_chunks(CHUNK))
            .for_each(|((t, s), w)| add_scaled(t, s, w, h))
    };
    each(&mut t.x, &s.x);
    each(&mut t.y, &s.y);
    each(&mut t.z, &s.z);
}

/// `t[i] += s[i] · h` for i < n, in parallel.
pub fn par_add_uniform(t: &mut Soa3, n: usize, s: &Soa3, h: f64) {
    let each = |t: &mut [f64], s: &[f64]| {
        t[..n]
            .par_chunks_mut(CHUNK)
            .zip(s[..n].par_chunks(CHUNK))
            .for_each(|(t, s)| add_uniform(t, s, h))
    };
    each(&mut t.x, &s.x);
    each(&mut t.y, &s.y);
    each(&mut t.z, &s.z);
}

// The element-wise bodies, shared by the passes over the first n elements and over pieces,
// so that both give the same bits.
#[inline(always)]
fn add_scaled(t: &mut [f64], s: &[f64], w: &[f64], h: f64) {
    for ((t, s), w) in t.iter_mut().zip(s).zip(w) {
        *t += s * (h * w);
    }
}

#[inline(always)]
fn kick_drift(v: &mut [f64], x: &mut [f64], f: &[f64], w: &[f64], h: f64, dt: f64) {
    for (((v, x), f), w) in v.iter_mut().zip(x.iter_mut()).zip(f).zip(w) {
        *v += f * (h * w);
        *x += *v * dt;
    }
}

#[inline(always)]
fn add_uniform(t: &mut [f64], s: &[f64], h: f64) {
    for (t, s) in t.iter_mut().zip(s) {
        *t += s * h;
    }
}

/// A part of the elements: ascending, disjoint ranges, none longer than the task size of the
/// element-wise passes. The passes `*_on` update only these elements (a rank updates the
/// automata its neighbours receive before the others; docs/architecture.md, "Domains").
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Pieces {
    ranges: Vec<Range<usize>>,
}

impl Pieces {
    /// The elements i < n, in tasks.
    pub fn all(n: usize) -> Pieces {
        let ranges = (0..n)
            .step_by(CHUNK)
            .map(|a| a..(a + CHUNK).min(n))
            .collect();
        Pieces { ranges }
    }

    /// The elements i < mask.len() with mask[i] == want, in runs cut to tasks.
    pub fn where_mask(mask: &[bool], want: bool) -> Pieces {
        let mut ranges: Vec<Range<usize>> = Vec::new();
        for (i, _) in mask.iter().enumerate().filter(|&(_, &m)| m == want) {
            match ranges.last_mut() {
                Some(r) if r.end == i && r.len() < CHUNK => r.end = i + 1,
                _ => ranges.push(i..i + 1),
            }
        }
        Pieces { ranges }
    }

    pub fn ranges(&self) -> &[Range<usize>] {
        &self.ranges
    }

    /// The number of elements.
    pub fn count(&self) -> usize {
        self.ranges.iter().map(|r| r.len()).sum()
    }

    /// One past the last element (0 when empty).
    fn end(&self) -> usize {
        self.ranges.last().map_or(0, |r| r.end)
    }
}

/// A slice that parallel tasks write at the disjoint ranges of one `Pieces`.
struct Disjoint<'a> {
    ptr: *mut f64,
    _slice: PhantomData<&'a mut [f64]>,
}

// SAFETY: tasks write through it only at disjoint ranges (`piece`).
unsafe impl Send for Disjoint<'_> {}
unsafe impl Sync for Disjoint<'_> {}

impl<'a> Disjoint<'a> {
    fn new(s: &'a mut [f64], pieces: &Pieces) -> Self {
        assert!(pieces.end() <= s.len(), "pieces past the end of the array");
        Disjoint {
            ptr: s.as_mut_ptr(),
            _slice: PhantomData,
        }
    }

    /// # Safety
    /// `r` is one range of the `Pieces` given to `new`, and no other task holds it.
    #[allow(clippy::mut_from_ref)]
    unsafe fn piece(&self, r: &Range<usize>) -> &'a mut [f64] {
        // SAFETY: in bounds (checked in `new`), and disjoint from every other task's range.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(r.start), r.len()) }
    }
}

/// `par_add_scaled` on the elements of `pieces`.
pub fn par_add_scaled_on(t: &mut Soa3, pieces: &Pieces, s: &Soa3, w: &[f64], h: f64) {
    let each = |t: &mut [f64], s: &[f64]| {
        let t = Disjoint::new(t, pieces);
        pieces.ranges.par_iter().for_each(|r| {
            // SAFETY: each task takes its own range of the pieces.
            let t = unsafe { t.piece(r) };
            add_scaled(t, &s[r.clone()], &w[r.clone()], h);
        })
    };
    each(&mut t.x, &s.x);
    each(&mut t.y, &s.y);
    each(&mut t.z, &s.z);
}

/// The kick and the drift in one pass, on the elements of `pieces`: `v[i] += f[i]·(h·w[i])`,
/// then `x[i] += v[i]·dt` (the operations of `par_add_scaled` and `par_add_uniform` in turn).
pub fn par_kick_drift_on(
    v: &mut Soa3,
    x: &mut Soa3,
    f: &Soa3,
    w: &[f64],
    h: f64,
    dt: f64,
    pieces: &Pieces,
) {
    let each = |v: &mut [f64], x: &mut [f64], f: &[f64]| {
        let (v, x) = (Disjoint::new(v, pieces), Disjoint::new(x, pieces));
        pieces.ranges.par_iter().for_each(|r| {
            // SAFETY: each task takes its own range of the pieces.
            let (v, x) = unsafe { (v.piece(r), x.piece(r)) };
            kick_drift(v, x, &f[r.clone()], &w[r.clone()], h, dt);
        })
    };
    each(&mut v.x, &mut x.x, &f.x);
    each(&mut v.y, &mut x.y, &f.y);
    each(&mut v.z, &mut x.z, &f.z);
}

/// `par_add_uniform` on the elements of `pieces`.
pub fn par_add_uniform_on(t: &mut Soa3, pieces: &Pieces, s: &Soa3, h: f64) {
    let each = |t: &mut [f64], s: &[f64]| {
        let t = Disjoint::new(t, pieces);
        pieces.ranges.par_iter().for_each(|r| {
            // SAFETY: each task takes its own range of the pieces.
            let t = unsafe { t.piece(r) };
            add_uniform(t, &s[r.clone()], h);
        })
    };
    each(&mut t.x, &s.x);
    each(&mut t.y, &s.y);
    each(&mut t.z, &s.z);
}

/// `t[i] = f(i, t[i])` for i < n, in parallel (one element at a time).
pub fn par_map(t: &mut Soa3, n: usize, f: impl Fn(usize, DVec3) -> DVec3 + Sync) {
    let (x, y, z) = (&mut t.x[..n], &mut t.y[..n], &mut t.z[..n]);
    x.par_chunks_mut(CHUNK)
        .zip(y.par_chunks_mut(CHUNK))
        .zip(z.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(k, ((x, y), z))| {
            for l in 0..x.len() {
                let v = f(k * CHUNK + l, DVec3::new(x[l], y[l], z[l]));
                (x[l], y[l], z[l]) = (v.x, v.y, v.z);
            }
        });
}

/// `par_map` that also books a per-element value: `(t[i], s_i) = f(i, t[i])`, then
/// `book[i] -= s_i`. Each element keeps its own account, so nothing depends on the number of
/// threads or on how the elements are split into ranks, and nothing is allocated.
pub fn par_map_book(
    t: &mut Soa3,
    n: usize,
    book: &mut [f64],
    f: impl Fn(usize, DVec3) -> (DVec3, f64) + Sync,
) {
    let (x, y, z) = (&mut t.x[..n], &mut t.y[..n], &mut t.z[..n]);
    x.par_chunks_mut(CHUNK)
        .zip(y.par_chunks_mut(CHUNK))
        .zip(z.par_chunks_mut(CHUNK))
        .zip(book[..n].par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(k, (((x, y), z), book))| {
            for l in 0..x.len() {
                let (v, s) = f(k * CHUNK + l, DVec3::new(x[l], y[l], z[l]));
                (x[l], y[l], z[l]) = (v.x, v.y, v.z);
                book[l] -= s;
            }
        });
}

/// `book[i] -= scale · (a[i]·b[i])` for i < n, in parallel.
pub fn par_book_dot(book: &mut [f64], a: &Soa3, b: &Soa3, n: usize, scale: f64) {
    let (ax, ay, az) = (&a.x[..n], &a.y[..n], &a.z[..n]);
    let (bx, by, bz) = (&b.x[..n], &b.y[..n], &b.z[..n]);
    book[..n]
        .par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(k, book)| {
            let first = k * CHUNK;
            for (l, d) in book.iter_mut().enumerate() {
                let i = first + l;
                *d -= scale * (ax[i] * bx[i] + ay[i] * by[i] + az[i] * bz[i]);
            }
        });
}

/// A mutable window of a `Soa3`.
pub struct Soa3Mut<'a> {
    pub x: &'a mut [f64],
    pub y: &'a mut [f64],
    pub z: &'a mut [f64],
}

impl Soa3Mut<'_> {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    #[inline(always)]
    pub fn get(&self, i: usize) -> DVec3 {
        DVec3::new(self.x[i], self.y[i], self.z[i])
    }
    #[inline(always)]
    pub fn set(&mut self, i: usize, v: DVec3) {
        self.x[i] = v.x;
        self.y[i] = v.y;
        self.z[i] = v.z;
    }
}

/// An empty window (for the state a mode does not keep).
pub fn empty_mut<'a>() -> Soa3Mut<'a> {
    Soa3Mut {
        x: &mut [],
        y: &mut [],
        z: &mut [],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(n: usize, k: f64) -> Soa3 {
        let v: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new(k * i as f64, 1.0 / (i as f64 + k), (i as f64 * k).sin()))
            .collect();
        Soa3::from_vecs(&v)
    }

    #[test]
    fn pieces_cover_a_mask_in_runs_cut_to_tasks() {
        let n = 2 * CHUNK + 37;
        let mask: Vec<bool> = (0..n).map(|i| i % 7 == 3 || i < CHUNK + 5).collect();
        let on = Pieces::where_mask(&mask, true);
        let off = Pieces::where_mask(&mask, false);
        assert_eq!(on.count() + off.count(), n);
        for (p, want) in [(&on, true), (&off, false)] {
            let mut last = 0;
            for r in p.ranges() {
                assert!(r.start >= last && !r.is_empty() && r.len() <= CHUNK);
                assert!(r.clone().all(|i| mask[i] == want));
                last = r.end;
            }
        }
        // The leading run of CHUNK + 5 elements is cut in two.
        assert_eq!(on.ranges()[0], 0..CHUNK);
        assert_eq!(on.ranges()[1], CHUNK..CHUNK + 5);
    }

    #[test]
    fn two_complementary_parts_give_the_bits_of_one_pass() {
        let n = CHUNK + 1000;
        let mask: Vec<bool> = (0..n).map(|i| (i / 3) % 5 == 1).collect();
        let (f, w) = (ramp(n, 0.7), ramp(n, 1.3).x);
        let (mut v1, mut x1) = (ramp(n, 0.2), ramp(n, 0.9));
        let (mut v2, mut x2) = (v1.clone(), x1.clone());
        let (h, dt) = (0.37, 0.74);
        par_add_scaled(&mut v1, n, &f, &w, h);
        par_add_uniform(&mut x1, n, &v1, dt);
        par_add_scaled(&mut x1, n, &f, &w, h);
        par_add_uniform(&mut v1, n, &f, dt);
        for want in [true, false] {
            let p = Pieces::where_mask(&mask, want);
            par_kick_drift_on(&mut v2, &mut x2, &f, &w, h, dt, &p);
            par_add_scaled_on(&mut x2, &p, &f, &w, h);
            par_add_uniform_on(&mut v2, &p, &f, dt);
        }
        assert_eq!(v1, v2);
        assert_eq!(x1, x2);
        // One part alone leaves the other's elements as they were.
        let (before, mut v3) = (ramp(n, 0.2), ramp(n, 0.2));
        par_add_uniform_on(&mut v3, &Pieces::where_mask(&mask, true), &f, dt);
        assert!((0..n).all(|i| mask[i] || v3.get(i) == before.get(i)));
        assert!((0..n).any(|i| mask[i] && v3.get(i) != before.get(i)));
    }
}
