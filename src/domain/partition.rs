//! Which rank owns each real automaton: index slabs, the blocks of a process grid
//! (px × py × pz) over the reference positions, or a recursive bisection of them (for rank
//! counts, such as primes, that no grid divides well), balanced by the number of automata.
//!
//! Any partition gives the one-process state bit for bit (the local bond order is the
//! global one); the shape only sets the halo volume. Cuts fall between lattice layers when
//! one is near the balanced cut, so that block faces are planes of the lattice.

use crate::system::System;
use std::ops::Range;

/// The owner rank of every real automaton, and the grid it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Partition {
    owner: Vec<u32>,
    ranks: usize,
    /// Ranks along x, y and z ([1, 1, N] for slabs by index; `BISECTION` for a bisection).
    grid: [usize; 3],
}

/// The `grid` of a partition by recursive bisection, which has no process grid.
pub const BISECTION: [usize; 3] = [0, 0, 0];

impl Partition {
    /// Balanced index ranges: slabs of a lattice in grid order along its slowest axis.
    pub fn slabs(n_real: usize, ranks: usize) -> Partition {
        let mut owner = vec![0u32; n_real];
        for r in 0..ranks {
            owner[r * n_real / ranks..(r + 1) * n_real / ranks].fill(r as u32);
        }
        Partition {
            owner,
            ranks,
            grid: [1, 1, ranks],
        }
    }

    /// The blocks of the process grid `grid` (ranks along x, y, z): the automata split by
    /// x into grid[0] columns of equal count, each of them by y, each of those by z. Rank
    /// (ix · py + iy) · pz + iz owns block (ix, iy, iz).
    pub fn grid(sys: &System, grid: [usize; 3]) -> Result<Partition, String> {
        let n = sys.n_real;
        let ranks = grid.iter().product::<usize>();
        if grid.contains(&0) {
            return Err(format!("process grid {}: a zero count", show(grid)));
        }
        if ranks > n.max(1) {
            return Err(format!(
                "process grid {}: {ranks} ranks for {n} automata",
                show(grid)
            ));
        }
        if sys.dimension() == 2 && grid[2] != 1 {
            return Err(format!(
                "process grid {}: a 2D model has one layer along z, so the grid needs pz = 1",
                show(grid)
            ));
        }
        let coord = |a: u32, axis: usize| sys.pos0.get(a as usize)[axis];
        let tol = layer_gap(sys);
        let mut owner = vec![0u32; n];
        let mut all: Vec<u32> = (0..n as u32).collect();
        for (ix, xs) in cuts(&mut all, |a| coord(a, 0), grid[0], tol)
            .into_iter()
            .enumerate()
        {
            let column = &mut all[xs];
            for (iy, ys) in cuts(column, |a| coord(a, 1), grid[1], tol)
                .into_iter()
                .enumerate()
            {
                let row = &mut column[ys];
                for (iz, zs) in cuts(row, |a| coord(a, 2), grid[2], tol)
                    .into_iter()
                    .enumerate()
                {
                    let rank = ((ix * grid[1] + iy) * grid[2] + iz) as u32;
                    for &a in &row[zs] {
                        owner[a as usize] = rank;
                    }
                }
            }
        }
        Ok(Partition { owner, ranks, grid })
    }

    /// Recursive coordinate bisection: the automata cut in two by count in the ratio
    /// ⌈p/2⌉ : ⌊p/2⌋ of their p ranks, across the axis where the cut costs the least halo
    /// (the model's cut in two across it, `halves`, scaled to the part's cross-section:
    /// `cheapest_axis`), and each side again, down to one
    /// rank. Any rank count gets blocks in 3D; cuts fall between layers as in `grid`. The
    /// lower side of a cut takes the lower ranks.
    pub fn bisection(sys: &System, ranks: usize) -> Result<Partition, String> {
        Partition::bisect(sys, ranks, &cut_halo(sys, ranks))
    }

    fn bisect(sys: &System, ranks: usize, cut_halo: &[f64; 3]) -> Result<Partition, String> {
        let n = sys.n_real;
        if ranks == 0 || ranks > n.max(1) {
            return Err(format!("bisection: {ranks} ranks for {n} automata"));
        }
        let layers = layers(sys);
        let costs: [f64; 3] =
            std::array::from_fn(|k| cut_halo[k] / (n as f64 / layers[k].max(1) as f64));
        let spacing = layer_spacings(sys);
        let tol = layer_gap(sys);
        let mut owner = vec![0u32; n];
        let mut all: Vec<u32> = (0..n as u32).collect();
        let mut todo = vec![(0..n, 0u32, ranks)];
        while let Some((span, first, p)) = todo.pop() {
            let list = &mut all[span.clone()];
            if p == 1 {
                list.iter().for_each(|&a| owner[a as usize] = first);
                continue;
            }
            let axis = cheapest_axis(sys, list, &costs, spacing, tol);
            let coord = |a: u32| sys.pos0.get(a as usize)[axis];
            let (low, high) = (p - p / 2, p / 2);
            let sides = cuts_in_shares(list, coord, &[low, high], tol);
            let (a, b) = (sides[0].clone(), sides[1].clone());
            todo.push((
                span.start + b.start..span.start + b.end,
                first + low as u32,
                high,
            ));
            todo.push((span.start + a.start..span.start + a.end, first, low));
        }
        Ok(Partition {
            owner,
            ranks,
            grid: BISECTION,
        })
    }

    /// The process grid `grid` as `Partition::grid`, or the bisection of `ranks` if it is
    /// `BISECTION`.
    pub fn given(sys: &System, grid: [usize; 3], ranks: usize) -> Result<Partition, String> {
        if grid == BISECTION {
            Partition::bisection(sys, ranks)
        } else {
            Partition::grid(sys, grid)
        }
    }

    /// The partition of `ranks` blocks with the least exchanged halo: the best process grid
    /// (`auto_grid`; ties: more cuts along z, then y, the slow axes of the lattice order;
    /// slabs if no grid fits the layers), or the bisection where its halo, counted, is less.
    pub fn auto(sys: &System, ranks: usize) -> Partition {
        let cut_halo = cut_halo(sys, ranks);
        let grid = auto_grid(sys, ranks, &cut_halo);
        let best_grid =
            Partition::grid(sys, grid).unwrap_or_else(|_| Partition::slabs(sys.n_real, ranks));
        if ranks < 3 {
            return best_grid;
        }
        let Ok(bisected) = Partition::bisect(sys, ranks, &cut_halo) else {
            return best_grid;
        };
        let halo = |p: &Partition| -> usize {
            super::split(sys, p)
                .iter()
                .map(super::Subdomain::received)
                .sum()
        };
        if halo(&bisected) < halo(&best_grid) {
            bisected
        } else {
            best_grid
        }
    }

    pub fn ranks(&self) -> usize {
        self.ranks
    }

    pub fn grid_shape(&self) -> [usize; 3] {
        self.grid
    }

    /// The rank that owns real automaton `g`.
    pub fn owner(&self, g: usize) -> usize {
        self.owner[g] as usize
    }

    /// The automata of every rank.
    pub fn counts(&self) -> Vec<usize> {
        let mut c = vec![0; self.ranks];
        for &r in &self.owner {
            c[r as usize] += 1;
        }
        c
    }
}

/// "2x1x1", or "bisection".
pub fn show(grid: [usize; 3]) -> String {
    if grid == BISECTION {
        return "bisection".to_string();
    }
    format!("{}x{}x{}", grid[0], grid[1], grid[2])
}

/// "grid 2x1x1", or "recursive bisection".
pub fn layout(grid: [usize; 3]) -> String {
    if grid == BISECTION {
        "recursive bisection".to_string()
    } else {
        format!("grid {}", show(grid))
    }
}

/// A process grid written "PXxPYxPZ" (for 2D models PZ is 1), or "bisection" (`BISECTION`).
pub fn parse_grid(text: &str) -> Result<[usize; 3], String> {
    if text.trim() == "bisection" {
        return Ok(BISECTION);
    }
    let bad = || format!("process grid \"{text}\": expected PXxPYxPZ, such as 2x2x1, or bisection");
    let parts: Vec<usize> = text
        .split(['x', 'X'])
        .map(|p| p.trim().parse::<usize>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    match parts[..] {
        [px, py, pz] if px > 0 && py > 0 && pz > 0 => Ok([px, py, pz]),
        _ => Err(bad()),
    }
}

/// Sort `list` by (coordinate, index) and cut it into `parts` ranges of nearly equal
/// count, each cut moved to the nearest gap between layers if that costs at most half a
/// part of balance.
fn cuts(list: &mut [u32], coord: impl Fn(u32) -> f64, parts: usize, tol: f64) -> Vec<Range<usize>> {
    cuts_in_shares(list, coord, &vec![1; parts], tol)
}

/// `cuts` into ranges whose counts are in the ratio of `shares` (ranks each), each with at
/// least its share of automata; a cut moves to a gap between layers if that costs at most
/// half a share of balance.
fn cuts_in_shares(
    list: &mut [u32],
    coord: impl Fn(u32) -> f64,
    shares: &[usize],
    tol: f64,
) -> Vec<Range<usize>> {
    let len = list.len();
    if shares.len() == 1 {
        return std::iter::once(0..len).collect();
    }
    let total: usize = shares.iter().sum();
    list.sort_by(|&a, &b| coord(a).total_cmp(&coord(b)).then(a.cmp(&b)));
    let gaps: Vec<usize> = (1..len)
        .filter(|&p| coord(list[p]) - coord(list[p - 1]) > tol)
        .collect();
    let slack = len / (2 * total);
    let mut bounds = vec![0];
    let mut before = 0;
    for &share in &shares[..shares.len() - 1] {
        before += share;
        let ideal = before * len / total;
        let least = *bounds.last().expect("a start") + share;
        let most = len - (total - before);
        let at = gaps.partition_point(|&g| g < ideal);
        let near = [at.checked_sub(1), Some(at)]
            .into_iter()
            .flatten()
            .filter_map(|i| gaps.get(i).copied())
            .filter(|&g| g >= least && g <= most)
            .min_by_key(|&g| g.abs_diff(ideal));
        let cut = match near {
            Some(g) if g.abs_diff(ideal) <= slack => g,
            _ => ideal.max(least).min(most),
        };
        bounds.push(cut);
    }
    bounds.push(len);
    bounds.windows(2).map(|w| w[0]..w[1]).collect()
}

/// The exchanged halo of the model cut in two across each axis (`halves`; 0 for one rank).
fn cut_halo(sys: &System, ranks: usize) -> [f64; 3] {
    let layers = layers(sys);
    std::array::from_fn(|axis| {
        if ranks > 1 {
            halves(sys, &layers, axis)
        } else {
            0.0
        }
    })
}

/// The mean distance of neighbouring layers along each axis (0 with one layer).
fn layer_spacings(sys: &System) -> [f64; 3] {
    let layers = layers(sys);
    let mut out = [0.0; 3];
    for (axis, o) in out.iter_mut().enumerate() {
        if layers[axis] > 1 {
            let (lo, hi) = extent(sys, 0..sys.n_real as u32, axis);
            *o = (hi - lo) / (layers[axis] - 1) as f64;
        }
    }
    out
}

/// The least and greatest reference coordinate of `list` along `axis`.
fn extent(sys: &System, list: impl IntoIterator<Item = u32>, axis: usize) -> (f64, f64) {
    list.into_iter()
        .map(|a| sys.pos0.get(a as usize)[axis])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
            (lo.min(c), hi.max(c))
        })
}

/// The axis across which cutting `list` in two costs the least halo: its cost per
/// automaton of a cross-section (`costs`: the halo of the model's cut over the automata
/// of one of its layers) times the automata of one of the part's layers
/// across the axis. Ties go to z, then y; an axis along which the part has one layer is
/// not cut (if no axis has two, x: the cut goes by index).
fn cheapest_axis(
    sys: &System,
    list: &[u32],
    costs: &[f64; 3],
    spacing: [f64; 3],
    tol: f64,
) -> usize {
    let mut best: Option<(f64, usize)> = None;
    for axis in (0..3).rev() {
        let (lo, hi) = extent(sys, list.iter().copied(), axis);
        if hi - lo <= tol || !costs[axis].is_finite() {
            continue;
        }
        let layers = 1.0 + ((hi - lo) / spacing[axis]).round();
        let cost = costs[axis] * list.len() as f64 / layers;
        if best.is_none_or(|(c, _)| cost < c) {
            best = Some((cost, axis));
        }
    }
    best.map_or(0, |(_, axis)| axis)
}

/// The least gap between two lattice layers along an axis: layers are at least d/2 apart,
/// and rounding errors of the positions far less.
fn layer_gap(sys: &System) -> f64 {
    1e-3 * sys.size
}

/// The layers of the reference positions along each axis.
fn layers(sys: &System) -> [usize; 3] {
    let tol = layer_gap(sys);
    let mut out = [0; 3];
    for (axis, o) in out.iter_mut().enumerate() {
        let mut c: Vec<f64> = (0..sys.n_real).map(|a| sys.pos0.get(a)[axis]).collect();
        c.sort_by(f64::total_cmp);
        *o = usize::from(!c.is_empty()) + c.windows(2).filter(|w| w[1] - w[0] > tol).count();
    }
    out
}

/// The grid of least halo traffic: a cut along an axis costs the exchanged halo of the model
/// cut in two along it, measured, since the bond directions of a packing reach across some
/// cuts more than across others. Edges and corners of blocks add little to the sum of the
/// cuts.
fn auto_grid(sys: &System, ranks: usize, per_cut: &[f64; 3]) -> [usize; 3] {
    let layers = layers(sys);
    let mut best: Option<(f64, [usize; 3])> = None;
    for pz in (1..=ranks).rev().filter(|p| ranks.is_multiple_of(*p)) {
        for py in (1..=ranks / pz)
            .rev()
            .filter(|p| (ranks / pz).is_multiple_of(*p))
        {
            let g = [ranks / pz / py, py, pz];
            // More blocks than layers along an axis would cut inside layers.
            if (0..3).any(|k| g[k] > layers[k].max(1)) {
                continue;
            }
            let cost: f64 = (0..3)
                .filter(|&k| g[k] > 1)
                .map(|k| (g[k] - 1) as f64 * per_cut[k])
                .sum();
            if cost.is_finite() && best.is_none_or(|(c, _)| cost < c) {
                best = Some((cost, g));
            }
        }
    }
    best.map_or([1, 1, ranks], |(_, g)| g)
}

/// The exchanged halo of the model cut in two across `axis` (infinite where it cannot be).
fn halves(sys: &System, layers: &[usize; 3], axis: usize) -> f64 {
    if layers[axis] < 2 || (axis == 2 && sys.dimension() == 2) {
        return f64::INFINITY;
    }
    let mut g = [1; 3];
    g[axis] = 2;
    Partition::grid(sys, g).map_or(f64::INFINITY, |p| {
        super::split(sys, &p)
            .iter()
            .map(super::Subdomain::received)
            .sum::<usize>() as f64
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuts_fall_between_layers_and_balance_the_counts() {
        // 6 layers of 4 automata at x = 0, 1, ..., 5: three parts of two layers each.
        let xs: Vec<f64> = (0..24).map(|i| (i / 4) as f64).collect();
        let mut list: Vec<u32> = (0..24).rev().collect();
        let parts = cuts(&mut list, |a| xs[a as usize], 3, 1e-3);
        assert_eq!(parts, vec![0..8, 8..16, 16..24]);
        // Four parts of 6 layers: the cuts at 6 and 18 are mid-layer, moved to 4/8 and 16/20
        // (a layer's imbalance), never to an empty part.
        let parts = cuts(&mut list, |a| xs[a as usize], 4, 1e-3);
        assert!(parts.iter().all(|p| !p.is_empty()), "{parts:?}");
        assert_eq!(parts.iter().map(|p| p.len()).sum::<usize>(), 24);
        for p in &parts[1..] {
            assert_eq!(p.start % 4, 0, "a cut inside a layer: {parts:?}");
        }
        // One layer: cuts by index, balanced.
        let mut flat: Vec<u32> = (0..10).collect();
        let parts = cuts(&mut flat, |_| 0.0, 3, 1e-3);
        assert_eq!(parts, vec![0..3, 3..6, 6..10]);
    }

    #[test]
    fn cuts_in_shares_follow_the_ratio_and_leave_every_rank_an_automaton() {
        // 9 layers of 4: shares 2 : 1 cut after layer 6, 1 : 1 : 1 after 3 and 6.
        let xs: Vec<f64> = (0..36).map(|i| (i / 4) as f64).collect();
        let mut list: Vec<u32> = (0..36).collect();
        let parts = cuts_in_shares(&mut list, |a| xs[a as usize], &[2, 1], 1e-3);
        assert_eq!(parts, vec![0..24, 24..36]);
        let parts = cuts_in_shares(&mut list, |a| xs[a as usize], &[3, 2], 1e-3);
        // 3/5 of 36 is 21 (rounded down): the gap at 20 is within half a share (3).
        assert_eq!(parts, vec![0..20, 20..36]);
        // More ranks than layers on a side: the cut leaves each side its ranks' automata.
        let mut few: Vec<u32> = (0..5).collect();
        let parts = cuts_in_shares(&mut few, |a| (a / 4) as f64, &[4, 1], 1e-3);
        assert_eq!(parts, vec![0..4, 4..5]);
        let parts = cuts_in_shares(&mut few, |_| 0.0, &[1, 4], 1e-3);
        assert_eq!(parts, vec![0..1, 1..5]);
    }

    #[test]
    fn a_grid_is_parsed_or_the_text_is_named() {
        assert_eq!(parse_grid("bisection"), Ok(BISECTION));
        assert_eq!(layout(BISECTION), "recursive bisection");
        assert_eq!(layout([2, 1, 1]), "grid 2x1x1");
        assert_eq!(parse_grid("2x3x1"), Ok([2, 3, 1]));
        for bad in ["2x2", "2x0x1", "axbxc", "2x2x2x1", ""] {
            let e = parse_grid(bad).unwrap_err();
            assert!(e.contains(&format!("\"{bad}\"")), "{e}");
        }
    }
}
