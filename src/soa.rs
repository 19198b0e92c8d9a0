//! `Soa3`: an array of 3-vectors stored as three scalar arrays (structure of arrays), the
//! layout of the per-automaton and per-bond state, so that the kernels load and store the
//! components of four consecutive elements with one vector instruction each.

use glam::DVec3;
use rayon::prelude::*;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Soa3 {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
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
            .for_each(|((t, s), w)| {
                for ((t, s), w) in t.iter_mut().zip(s).zip(w) {
                    *t += s * (h * w);
                }
            })
    };
    each(&mut t.x, &s.x);
    each(&mut t.y, &s.y);
    each(&mut t.z, &s.z);
}

/// The kick and the drift in one pass, for i < n: `v[i] += f[i]·(h·w[i])`, then
/// `x[i] += v[i]·dt` (the operations of `par_add_scaled` and `par_add_uniform` in turn).
pub fn par_kick_drift(v: &mut Soa3, x: &mut Soa3, f: &Soa3, w: &[f64], h: f64, dt: f64, n: usize) {
    let w = &w[..n];
    let each = |v: &mut [f64], x: &mut [f64], f: &[f64]| {
        v[..n]
            .par_chunks_mut(CHUNK)
            .zip(x[..n].par_chunks_mut(CHUNK))
            .zip(f[..n].par_chunks(CHUNK))
            .zip(w.par_chunks(CHUNK))
            .for_each(|(((v, x), f), w)| {
                for (((v, x), f), w) in v.iter_mut().zip(x.iter_mut()).zip(f).zip(w) {
                    *v += f * (h * w);
                    *x += *v * dt;
                }
            })
    };
    each(&mut v.x, &mut x.x, &f.x);
    each(&mut v.y, &mut x.y, &f.y);
    each(&mut v.z, &mut x.z, &f.z);
}

/// `t[i] += s[i] · h` for i < n, in parallel.
pub fn par_add_uniform(t: &mut Soa3, n: usize, s: &Soa3, h: f64) {
    let each = |t: &mut [f64], s: &[f64]| {
        t[..n]
            .par_chunks_mut(CHUNK)
            .zip(s[..n].par_chunks(CHUNK))
            .for_each(|(t, s)| {
                for (t, s) in t.iter_mut().zip(s) {
                    *t += s * h;
                }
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
