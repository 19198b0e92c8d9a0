//! Regular packings of identical automata, their Voronoi cell data, the nearest-neighbour
//! bond list, periodic images and the ghost mirror automata of symmetry planes.
//!
//! Automata live on an integer grid with a layer spacing `h_a` per axis: simple cubic and
//! square use every node, FCC and hexagonal the nodes with an even index sum. Symmetry
//! planes pass between layers for simple cubic and square, and through a layer for FCC and
//! hexagonal (the only placements for which the mirror is a lattice symmetry); the ghosts are
//! the mirror images of real automata within one layer.
//!
//! Two-dimensional packings (square, hexagonal) lie in the plane z = 0 with a single layer
//! along z and in-plane bonds only; cell data are per unit thickness (docs/theory.md §1.3).
//! Hexagonal packing: rows along x with spacing d, alternate rows offset by d/2, row spacing
//! (√3/2)d, i.e. the grid (i·d/2, j·(√3/2)d) with i + j even. A mirror x = const maps the
//! lattice onto itself only through a grid column (i → 2i₀ − i keeps the parity of i + j);
//! every such plane passes through the automata of alternate rows, and a plane between grid
//! columns (x = (i₀ + ½)·d/2) would flip the parity. Likewise a mirror y = const must pass
//! through a row: between two rows it maps a row onto the offset positions of its neighbour.

use glam::DVec3;
use std::collections::HashMap;

/// A regular packing of identical automata.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packing {
    /// 3D simple cubic: 6 neighbours.
    Cubic,
    /// 3D face-centred cubic: 12 neighbours.
    Fcc,
    /// 2D square packing (per unit thickness): 4 neighbours.
    Square,
    /// 2D close-packed hexagonal (per unit thickness): 6 neighbours, rows along x.
    Hexagonal,
}

impl Packing {
    pub fn name(self) -> &'static str {
        match self {
            Packing::Cubic => "cubic",
            Packing::Fcc => "fcc",
            Packing::Square => "square",
            Packing::Hexagonal => "hexagonal",
        }
    }
    pub fn coordination(self) -> usize {
        match self {
            Packing::Cubic => 6,
            Packing::Fcc => 12,
            Packing::Square => 4,
            Packing::Hexagonal => 6,
        }
    }
    /// Dimension of the model: 3, or 2 for the in-plane packings (per unit thickness).
    pub fn dimension(self) -> usize {
        if self.is_2d() { 2 } else { 3 }
    }
    /// Whether this is a two-dimensional packing (plane z = 0, in-plane bonds only).
    pub fn is_2d(self) -> bool {
        matches!(self, Packing::Square | Packing::Hexagonal)
    }
    /// Layer spacing along axis x for nearest-neighbour distance d (3D packings: along every
    /// cube axis). Use `layer_spacing_along` for the 2D packings.
    pub fn layer_spacing(self, d: f64) -> f64 {
        self.layer_spacing_along(0, d)
    }
    /// Layer (grid) spacing along an axis. Hexagonal: d/2 along x (grid columns, each holding
    /// the automata of alternate rows), (√3/2)d along y (rows). The 2D packings have a single
    /// layer along z; its spacing d only sets the nominal box.
    pub fn layer_spacing_along(self, axis: usize, d: f64) -> f64 {
        match (self, axis) {
            (Packing::Cubic | Packing::Square, _) => d,
            (Packing::Fcc, _) => d / std::f64::consts::SQRT_2,
            (Packing::Hexagonal, 0) => 0.5 * d,
            (Packing::Hexagonal, 1) => 0.5 * 3f64.sqrt() * d,
            (Packing::Hexagonal, _) => d,
        }
    }
    /// Voronoi cell volume (docs/theory.md §1.3); the cell area (m², per unit thickness) in 2D.
    pub fn cell_volume(self, d: f64) -> f64 {
        match self {
            Packing::Cubic => d * d * d,
            Packing::Fcc => d * d * d / std::f64::consts::SQRT_2,
            Packing::Square => d * d,
            Packing::Hexagonal => 0.5 * 3f64.sqrt() * d * d,
        }
    }
    /// Voronoi contact (face) area (docs/theory.md §1.3); the contact length (m, per unit
    /// thickness) in 2D: the cell side d (square) or d/√3 (hexagon side).
    pub fn contact_area(self, d: f64) -> f64 {
        match self {
            Packing::Cubic => d * d,
            Packing::Fcc => d * d / (2.0 * std::f64::consts::SQRT_2),
            Packing::Square => d,
            Packing::Hexagonal => d / 3f64.sqrt(),
        }
    }
    /// Area of a free (100) face per surface automaton; in 2D the face length per surface
    /// automaton of a y face (a row of spacing d).
    pub fn face_area_per_automaton(self, d: f64) -> f64 {
        if self.is_2d() { d } else { d * d }
    }
    /// Whether a symmetry plane passes through a layer of automata (else between layers).
    fn mirror_through_layer(self) -> bool {
        matches!(self, Packing::Fcc | Packing::Hexagonal)
    }
    /// Whether only the nodes with an even index sum are occupied (FCC, hexagonal): a
    /// periodic axis then needs an even number of layers.
    pub fn alternating(self) -> bool {
        matches!(self, Packing::Fcc | Packing::Hexagonal)
    }
    fn neighbour_offsets(self) -> &'static [[i32; 3]] {
        const SC: [[i32; 3]; 6] = [
            [1, 0, 0],
            [-1, 0, 0],
            [0, 1, 0],
            [0, -1, 0],
            [0, 0, 1],
            [0, 0, -1],
        ];
        const FCC: [[i32; 3]; 12] = [
            [1, 1, 0],
            [1, -1, 0],
            [-1, 1, 0],
            [-1, -1, 0],
            [1, 0, 1],
            [1, 0, -1],
            [-1, 0, 1],
            [-1, 0, -1],
            [0, 1, 1],
            [0, 1, -1],
            [0, -1, 1],
            [0, -1, -1],
        ];
        const SQUARE: [[i32; 3]; 4] = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]];
        // Grid (d/2, (√3/2)d): in-row neighbours two columns away, the others in the rows
        // above and below.
        const HEX: [[i32; 3]; 6] = [
            [2, 0, 0],
            [-2, 0, 0],
            [1, 1, 0],
            [-1, 1, 0],
            [1, -1, 0],
            [-1, -1, 0],
        ];
        match self {
            Packing::Cubic => &SC,
            Packing::Fcc => &FCC,
            Packing::Square => &SQUARE,
            Packing::Hexagonal => &HEX,
        }
    }
    fn occupied(self, c: [i64; 3]) -> bool {
        match self {
            Packing::Cubic | Packing::Square => true,
            Packing::Fcc | Packing::Hexagonal => (c[0] + c[1] + c[2]).rem_euclid(2) == 0,
        }
    }
}

/// What a face means for the lattice topology. Fixed and prescribed-velocity faces are
/// `Open` here; the boundary module constrains their layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaceTopology {
    Open,
    Symmetry,
    Periodic,
}

/// Input to the lattice builder.
#[derive(Clone, Debug)]
pub struct LatticeSpec {
    pub packing: Packing,
    /// Nearest-neighbour distance (automaton size) d.
    pub size: f64,
    /// Minimum corner of the specimen box.
    pub origin: DVec3,
    /// Number of layers along each axis.
    pub layers: [usize; 3],
    /// Topology of the (min, max) faces of each axis.
    pub faces: [[FaceTopology; 2]; 3],
}

/// Most lattice nodes (layer product) a lattice may have: automaton and bond indices are
/// 31-bit in the kernels (`system::SECOND_END`), and the dense node index is built in full.
pub const MAX_NODES: u64 = (u32::MAX / 2) as u64;

/// Sizes of a lattice computed from its spec without building it (checked arithmetic).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Counts {
    /// Grid nodes (the product of the layer counts).
    pub nodes: u64,
    /// Real automata.
    pub automata: u64,
    /// Bonds between real automata.
    pub real_bonds: u64,
    /// Bonds to mirror ghosts across symmetry planes.
    pub ghost_bonds: u64,
    /// Ghost automata, an upper bound (exact for cubic and square: one bond per ghost).
    pub ghosts: u64,
    /// Bonds of an automaton with all its neighbours.
    pub coordination: u64,
}

impl Counts {
    pub fn bonds(&self) -> u64 {
        self.real_bonds + self.ghost_bonds
    }

    /// Bytes `Lattice::build` holds for a lattice of these counts (positions, grid, the dense
    /// node index, the bond list at its reserved capacity, the ghosts and their map), plus
    /// the sorted copy of the bonds that `System::from_lattice` makes while it is alive.
    pub fn lattice_bytes(&self, packing: Packing) -> u64 {
        let (n, g) = (self.automata, self.ghosts);
        let bond = std::mem::size_of::<BondEnds>() as u64;
        let reserved = (n * packing.coordination() as u64 / 2 + n / 8).max(self.bonds());
        let ghost = std::mem::size_of::<Ghost>() as u64;
        // A hash map entry (key, value) of 12 bytes at a load of at most 7/8, power-of-two
        // buckets plus a control byte: about 32 bytes per ghost.
        24 * (n + g) + 12 * n + 4 * self.nodes + bond * (reserved + self.bonds()) + (ghost + 32) * g
    }
}

/// Coordinates g in 0..n of one axis whose neighbour g + o exists, by parity of g:
/// `[plain even, plain odd, mirrored even, mirrored odd]` (plain: inside or periodic wrap;
/// mirrored: across a symmetry plane). The same rules as the bond loop of `Lattice::build`.
fn axis_neighbours(n: u64, o: i64, faces: [FaceTopology; 2], through: bool) -> [u64; 4] {
    let mut c = [n.div_ceil(2), n / 2, 0, 0];
    if o == 0 {
        return c;
    }
    let n_i = n as i64;
    // Only the |o| ≤ 2 coordinates next to a face can leave the range.
    let edge: Vec<i64> = if o < 0 {
        (0..(-o).min(n_i)).collect()
    } else {
        ((n_i - o).max(0)..n_i).collect()
    };
    for g in edge {
        let parity = (g % 2) as usize;
        c[parity] -= 1;
        let ca = g + o;
        let side = usize::from(ca >= n_i);
        match faces[side] {
            FaceTopology::Open => {}
            FaceTopology::Periodic => c[parity] += 1,
            FaceTopology::Symmetry => {
                let m = match (side, through) {
                    (0, false) => -1 - ca,
                    (0, true) => -ca,
                    (_, false) => 2 * n_i - 1 - ca,
                    (_, true) => 2 * (n_i - 1) - ca,
                };
                if (0..n_i).contains(&m) {
                    c[2 + parity] += 1;
                }
            }
        }
    }
    c
}

impl LatticeSpec {
    /// The counts of the lattice this spec builds, without building it. Fails when the
    /// layer product overflows or exceeds `MAX_NODES`.
    pub fn counts(&self) -> Result<Counts, LatticeError> {
        let [nx, ny, nz] = self.layers.map(|n| n as u64);
        let nodes = nx
            .checked_mul(ny)
            .and_then(|v| v.checked_mul(nz))
            .filter(|&v| v <= MAX_NODES)
            .ok_or_else(|| {
                LatticeError(format!(
                    "{nx} x {ny} x {nz} layers exceed the {MAX_NODES} lattice nodes this build supports"
                ))
            })?;
        let p = self.packing;
        let automata = if p.alternating() {
            nodes.div_ceil(2)
        } else {
            nodes
        };
        let mut directed_plain = 0u64;
        let mut ghost_bonds = 0u64;
        if nodes > 0 {
            for o in p.neighbour_offsets() {
                let axes: Vec<[u64; 4]> = (0..3)
                    .map(|a| {
                        axis_neighbours(
                            self.layers[a] as u64,
                            o[a] as i64,
                            self.faces[a],
                            p.mirror_through_layer(),
                        )
                    })
                    .collect();
                // Tuples (one coordinate per axis) of occupied nodes: all of them, or those
                // with an even index sum on the alternating packings.
                let tuples = |sets: &dyn Fn(&[u64; 4]) -> [u64; 2]| -> u64 {
                    let mut acc = [1u64, 0u64];
                    for c in &axes {
                        let [e, od] = sets(c);
                        acc = [acc[0] * e + acc[1] * od, acc[0] * od + acc[1] * e];
                    }
                    if p.alternating() {
                        acc[0]
                    } else {
                        acc[0] + acc[1]
                    }
                };
                let all = tuples(&|c| [c[0] + c[2], c[1] + c[3]]);
                let plain = tuples(&|c| [c[0], c[1]]);
                directed_plain += plain;
                ghost_bonds += all - plain;
            }
        }
        Ok(Counts {
            nodes,
            automata,
            // Each real pair is seen from both ends.
            real_bonds: directed_plain / 2,
            ghost_bonds,
            ghosts: ghost_bonds,
            coordination: self.packing.coordination() as u64,
        })
    }
}

/// A ghost automaton: the mirror image of a real one across one or more symmetry planes.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct Ghost {
    pub source: u32,
    /// Component signs of the reflection (−1 on mirrored axes).
    pub signs: DVec3,
    /// Translation of the reflection: ghost position = signs ∘ source + shift.
    pub shift: DVec3,
}

impl Ghost {
    pub fn position(&self, source_position: DVec3) -> DVec3 {
        self.signs * source_position + self.shift
    }
    /// Reflection of a polar vector (velocity).
    pub fn polar(&self, v: DVec3) -> DVec3 {
        self.signs * v
    }
    /// Reflection of an axial vector (angular velocity): det(M)·M·ω.
    pub fn axial(&self, w: DVec3) -> DVec3 {
        self.signs * w * (self.signs.x * self.signs.y * self.signs.z)
    }
}

/// One bond: automata `i` < `j` (or `j` a ghost), and the periodic image of `j`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BondEnds {
    pub i: u32,
    pub j: u32,
    /// Index into `Lattice::image_shifts`: r_ij = R_j + shift − R_i.
    pub image: u8,
    /// Direction: the index of the neighbour offset from i to j (`Packing::neighbour_offsets`).
    pub class: u8,
}

/// The built lattice: real automata first, then ghosts.
#[derive(Clone, Debug)]
pub struct Lattice {
    pub packing: Packing,
    pub size: f64,
    pub n_real: usize,
    /// Positions of real automata followed by ghosts.
    pub positions: Vec<DVec3>,
    /// Integer layer coordinates of the real automata.
    pub grid: Vec<[u32; 3]>,
    pub layers: [usize; 3],
    pub ghosts: Vec<Ghost>,
    pub bonds: Vec<BondEnds>,
    /// The 27 periodic image shifts (index 13 is zero).
    pub image_shifts: [DVec3; 27],
    /// Real automata lying on a symmetry plane, with the bit mask of the plane normals.
    pub on_plane: Vec<(u32, u8)>,
    /// Domain box (symmetry planes, periodic period, or the outer cell faces).
    pub box_lo: DVec3,
    pub box_hi: DVec3,
    pub faces: [[FaceTopology; 2]; 3],
    /// Mirror-plane coordinate of each (axis, side) that is a symmetry face.
    pub mirror_planes: [[Option<f64>; 2]; 3],
}

/// Why a lattice cannot be built.
#[derive(Debug, Clone, PartialEq)]
pub struct LatticeError(pub String);

impl std::fmt::Display for LatticeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for LatticeError {}

const AXES: [&str; 3] = ["x", "y", "z"];

pub const NO_IMAGE: u8 = 13;

fn image_index(s: [i32; 3]) -> u8 {
    ((s[0] + 1) * 9 + (s[1] + 1) * 3 + (s[2] + 1)) as u8
}

impl Lattice {
    /// Number of automata that the spec would hold (before building), saturating at
    /// `usize::MAX` when the layer product overflows; `LatticeSpec::counts` checks it.
    pub fn count(spec: &LatticeSpec) -> usize {
        spec.counts().map_or(usize::MAX, |c| {
            usize::try_from(c.automata).unwrap_or(usize::MAX)
        })
    }

    pub fn build(spec: &LatticeSpec) -> Result<Lattice, LatticeError> {
        let p = spec.packing;
        let hs = [0, 1, 2].map(|a| p.layer_spacing_along(a, spec.size));
        if !(spec.size.is_finite() && spec.size > 0.0) {
            return Err(LatticeError(format!(
                "automaton size must be positive, got {}",
                spec.size
            )));
        }
        let two_d = p.is_2d();
        if two_d && (spec.layers[2] != 1 || spec.faces[2] != [FaceTopology::Open; 2]) {
            return Err(LatticeError(format!(
                "a 2D {} packing has a single layer along z with open z faces, got {} layers",
                p.name(),
                spec.layers[2]
            )));
        }
        for a in 0..3 {
            if two_d && a == 2 {
                continue;
            }
            let n = spec.layers[a];
            let [lo, hi] = spec.faces[a];
            if (lo == FaceTopology::Periodic) != (hi == FaceTopology::Periodic) {
                return Err(LatticeError(format!(
                    "axis {}: periodic must be set on both faces",
                    AXES[a]
                )));
            }
            let min_layers = if lo == FaceTopology::Periodic { 3 } else { 1 };
            if n < min_layers.max(2) {
                return Err(LatticeError(format!(
                    "axis {}: needs at least {} layers, got {n}",
                    AXES[a],
                    min_layers.max(2)
                )));
            }
            if lo == FaceTopology::Periodic && p.alternating() && !n.is_multiple_of(2) {
                return Err(LatticeError(format!(
                    "axis {}: an {} lattice is periodic only with an even number of layers, got {n}",
                    AXES[a],
                    if p == Packing::Fcc {
                        "FCC"
                    } else {
                        "hexagonal"
                    }
                )));
            }
        }

        // Layer coordinates along each axis.
        let through = p.mirror_through_layer();
        let mut offset = [0.0; 3];
        let mut mirror_planes = [[None; 2]; 3];
        let mut box_lo = spec.origin;
        let mut box_hi = spec.origin;
        for a in 0..3 {
            let h = hs[a];
            let n = spec.layers[a] as f64;
            if two_d && a == 2 {
                // The plane z = origin.z, in the middle of a nominal layer of thickness d.
                box_lo[a] = spec.origin[a] - 0.5 * h;
                box_hi[a] = spec.origin[a] + 0.5 * h;
                continue;
            }
            let sym_lo = spec.faces[a][0] == FaceTopology::Symmetry;
            let sym_hi = spec.faces[a][1] == FaceTopology::Symmetry;
            offset[a] = if sym_lo && through { 0.0 } else { 0.5 * h };
            let first = spec.origin[a] + offset[a];
            let last = first + (n - 1.0) * h;
            if sym_lo {
                mirror_planes[a][0] = Some(if through { first } else { first - 0.5 * h });
            }
            if sym_hi {
                mirror_planes[a][1] = Some(if through { last } else { last + 0.5 * h });
            }
            box_hi[a] = if sym_hi && through {
                last
            } else {
                last + 0.5 * h
            };
            box_lo[a] = spec.origin[a];
        }
        let coord = |a: usize, i: i64| spec.origin[a] + offset[a] + i as f64 * hs[a];

        let [nx, ny, nz] = spec.layers;
        // Checked: the product of the layer counts must not wrap (it sizes the index below).
        let n_nodes = spec.counts()?.nodes as usize;
        // Dense grid → automaton index.
        let mut index = vec![u32::MAX; n_nodes];
        let node = |c: [usize; 3]| (c[2] * ny + c[1]) * nx + c[0];
        let mut positions = Vec::with_capacity(Self::count(spec));
        let mut grid = Vec::with_capacity(Self::count(spec));
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if p.occupied([i as i64, j as i64, k as i64]) {
                        index[node([i, j, k])] = positions.len() as u32;
                        positions.push(DVec3::new(
                            coord(0, i as i64),
                            coord(1, j as i64),
                            coord(2, k as i64),
                        ));
                        grid.push([i as u32, j as u32, k as u32]);
                    }
                }
            }
        }
        let n_real = positions.len();

        let period = DVec3::new(nx as f64 * hs[0], ny as f64 * hs[1], nz as f64 * hs[2]);
        let mut image_shifts = [DVec3::ZERO; 27];
        for sx in -1..=1 {
            for sy in -1..=1 {
                for sz in -1..=1 {
                    let mut s = DVec3::ZERO;
                    for (a, &sa) in [sx, sy, sz].iter().enumerate() {
                        if spec.faces[a][0] == FaceTopology::Periodic {
                            s[a] = sa as f64 * period[a];
                        }
                    }
                    image_shifts[image_index([sx, sy, sz]) as usize] = s;
                }
            }
        }

        let mut on_plane = Vec::new();
        for (idx, g) in grid.iter().enumerate() {
            let mut mask = 0u8;
            for a in 0..3 {
                let n = spec.layers[a] as u32;
                if through
                    && ((spec.faces[a][0] == FaceTopology::Symmetry && g[a] == 0)
                        || (spec.faces[a][1] == FaceTopology::Symmetry && g[a] == n - 1))
                {
                    mask |= 1 << a;
                }
            }
            if mask != 0 {
                on_plane.push((idx as u32, mask));
            }
        }

        // Bonds and ghosts.
        let mut ghosts: Vec<Ghost> = Vec::new();
        let mut ghost_ids: HashMap<(u32, [i8; 3]), u32> = HashMap::new();
        let mut bonds = Vec::with_capacity(n_real * p.coordination() / 2 + n_real / 8);
        for (i, g) in grid.iter().enumerate() {
            'offsets: for (class, o) in p.neighbour_offsets().iter().enumerate() {
                let mut c = [0i64; 3];
                let mut image = [0i32; 3];
                // mirror[a]: 0 none, −1 across the min plane, +1 across the max plane.
                let mut mirror = [0i8; 3];
                for a in 0..3 {
                    let n = spec.layers[a] as i64;
                    let mut ca = g[a] as i64 + o[a] as i64;
                    let side = if ca < 0 {
                        0
                    } else if ca >= n {
                        1
                    } else {
                        c[a] = ca;
                        continue;
                    };
                    match spec.faces[a][side] {
                        FaceTopology::Open => continue 'offsets,
                        FaceTopology::Periodic => {
                            image[a] = if side == 0 { -1 } else { 1 };
                            ca = ca.rem_euclid(n);
                        }
                        FaceTopology::Symmetry => {
                            mirror[a] = if side == 0 { -1 } else { 1 };
                            ca = match (side, through) {
                                (0, false) => -1 - ca,
                                (0, true) => -ca,
                                (_, false) => 2 * n - 1 - ca,
                                (_, true) => 2 * (n - 1) - ca,
                            };
                            if !(0..n).contains(&ca) {
                                continue 'offsets;
                            }
                        }
                    }
                    c[a] = ca;
                }
                let j = index[node([c[0] as usize, c[1] as usize, c[2] as usize])];
                if j == u32::MAX {
                    continue;
                }
                let img = image_index(image);
                if mirror == [0, 0, 0] {
                    if (j as usize) > i {
                        bonds.push(BondEnds {
                            i: i as u32,
                            j,
                            image: img,
                            class: class as u8,
                        });
                    }
                    continue;
                }
                // A neighbour across a symmetry plane is the ghost of real automaton j.
                let gid = *ghost_ids.entry((j, mirror)).or_insert_with(|| {
                    let mut signs = DVec3::ONE;
                    let mut shift = DVec3::ZERO;
                    for a in 0..3 {
                        if mirror[a] != 0 {
                            let side = if mirror[a] < 0 { 0 } else { 1 };
                            let plane = mirror_planes[a][side].expect("symmetry plane");
                            signs[a] = -1.0;
                            shift[a] = 2.0 * plane;
                        }
                    }
                    ghosts.push(Ghost {
                        source: j,
                        signs,
                        shift,
                    });
                    (n_real + ghosts.len() - 1) as u32
                });
                bonds.push(BondEnds {
                    i: i as u32,
                    j: gid,
                    image: img,
                    class: class as u8,
                });
            }
        }
        for gh in &ghosts {
            let pos = gh.position(positions[gh.source as usize]);
            positions.push(pos);
        }
        if n_real + ghosts.len() > u32::MAX as usize / 2 {
            return Err(LatticeError("too many automata for u32 indices".into()));
        }

        Ok(Lattice {
            packing: p,
            size: spec.size,
            n_real,
            positions,
            grid,
            layers: spec.layers,
            ghosts,
            bonds,
            image_shifts,
            on_plane,
            box_lo,
            box_hi,
            faces: spec.faces,
            mirror_planes,
        })
    }

    /// Pair vector r_ij of a bond in the initial configuration.
    pub fn bond_vector(&self, b: &BondEnds) -> DVec3 {
        self.positions[b.j as usize] + self.image_shifts[b.image as usize]
            - self.positions[b.i as usize]
    }

    /// Real automata in the outer layer of a face (axis 0..3, side 0 = min, 1 = max).
    pub fn face_layer(&self, axis: usize, side: usize) -> Vec<u32> {
        // An FCC (100) layer is a full square net of spacing d, like a cubic layer. A grid
        // column of the hexagonal packing holds only alternate rows, so its x faces take the
        // outermost automaton of every row: the two outer grid columns.
        let width = if self.packing == Packing::Hexagonal && axis == 0 {
            2
        } else {
            1
        };
        let n = self.layers[axis] as u32;
        self.grid
            .iter()
            .enumerate()
            .filter(|(_, g)| {
                if side == 0 {
                    g[axis] < width
                } else {
                    g[axis] + width >= n
                }
            })
            .map(|(i, _)| i as u32)
            .collect()
    }

    /// Index of the real automaton at grid node `g`, or `None` if the node is outside or
    /// empty. O(1): automata are numbered in grid order (x fastest, then y, then z), and on
    /// the alternating packings a row holds the nodes of one parity.
    pub fn index_of(&self, g: [u64; 3]) -> Option<u32> {
        let [nx, ny, nz] = self.layers.map(|n| n as u64);
        let [i, j, k] = g;
        if i >= nx || j >= ny || k >= nz {
            return None;
        }
        let row = k * ny + j;
        let index = if self.packing.alternating() {
            if (i + j + k) % 2 != 0 {
                return None;
            }
            // Rows before this one that start on an occupied node (j + k even) hold
            // ceil(nx/2) automata, the others floor(nx/2).
            let even_rows = k.div_ceil(2) * ny.div_ceil(2)
                + (k / 2) * (ny / 2)
                + if k % 2 == 0 { j.div_ceil(2) } else { j / 2 };
            even_rows * nx.div_ceil(2) + (row - even_rows) * (nx / 2) + i / 2
        } else {
            row * nx + i
        };
        Some(index as u32)
    }

    /// Index of the real automaton nearest to a point (ties broken by the lower index), the
    /// same as `nearest_brute` in O(1): per axis, the nearest automaton lies within one grid
    /// spacing of the point's grid coordinate clamped into the box (on the alternating
    /// packings a site farther off moves by two spacings towards it, keeping its parity, and
    /// gets closer), so only a 4 x 4 x 4 window of nodes is searched.
    pub fn nearest(&self, point: DVec3) -> u32 {
        // Node (0, 0, 0) is always occupied: automaton 0.
        let first = self.positions[0];
        let mut window = [(0u64, 0u64); 3];
        for (a, w) in window.iter_mut().enumerate() {
            let top = self.layers[a].saturating_sub(1) as f64;
            let h = self.packing.layer_spacing_along(a, self.size);
            let u = ((point[a] - first[a]) / h).clamp(0.0, top);
            // NaN saturates to 0 here; the search below then finds nothing (NaN distances)
            // and falls back to the reference search.
            let f = u.floor() as u64;
            *w = (f.saturating_sub(1), (f + 2).min(top as u64));
        }
        let mut best = (f64::INFINITY, u32::MAX);
        for k in window[2].0..=window[2].1 {
            for j in window[1].0..=window[1].1 {
                for i in window[0].0..=window[0].1 {
                    if let Some(idx) = self.index_of([i, j, k]) {
                        let d2 = (self.positions[idx as usize] - point).length_squared();
                        if d2 < best.0 || (d2 == best.0 && idx < best.1) {
                            best = (d2, idx);
                        }
                    }
                }
            }
        }
        if best.1 == u32::MAX {
            return self.nearest_brute(point);
        }
        best.1
    }

    /// The reference search of `nearest`: every real automaton (O(n)).
    pub fn nearest_brute(&self, point: DVec3) -> u32 {
        let mut best = (f64::INFINITY, 0u32);
        for (i, x) in self.positions[..self.n_real].iter().enumerate() {
            let d2 = (*x - point).length_squared();
            if d2 < best.0 {
                best = (d2, i as u32);
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use FaceTopology::*;

    fn spec(p: Packing, n: usize, faces: [[FaceTopology; 2]; 3]) -> LatticeSpec {
        LatticeSpec {
            packing: p,
            size: 1.0,
            origin: DVec3::ZERO,
            layers: [n; 3],
            faces,
        }
    }

    fn coordination_counts(l: &Lattice) -> Vec<usize> {
        let mut c = vec![0; l.positions.len()];
        for b in &l.bonds {
            c[b.i as usize] += 1;
            c[b.j as usize] += 1;
        }
        c.truncate(l.n_real);
        c
    }

    #[test]
    fn periodic_lattices_are_complete_and_unit_length() {
        for p in [Packing::Cubic, Packing::Fcc] {
            let l = Lattice::build(&spec(p, 4, [[Periodic; 2]; 3])).unwrap();
            assert!(l.ghosts.is_empty());
            assert!(
                coordination_counts(&l)
                    .iter()
                    .all(|&c| c == p.coordination())
            );
            for b in &l.bonds {
                assert!((l.bond_vector(b).length() - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn voronoi_identity_holds_in_every_full_shell() {
        // (1/V) Σ q S n⊗n = 𝟙 (docs/theory.md §1.3) for automata with a full shell.
        for p in [Packing::Cubic, Packing::Fcc] {
            let l = Lattice::build(&spec(p, 6, [[Symmetry, Open]; 3])).unwrap();
            let (v, s) = (p.cell_volume(1.0), p.contact_area(1.0));
            let mut t = vec![[[0.0; 3]; 3]; l.n_real];
            let mut cnt = coordination_counts(&l);
            for b in &l.bonds {
                let n = l.bond_vector(b).normalize();
                for e in [b.i as usize, b.j as usize] {
                    if e < l.n_real {
                        for a in 0..3 {
                            for c in 0..3 {
                                t[e][a][c] += 0.5 * s * n[a] * n[c] / v;
                            }
                        }
                    }
                }
            }
            let mut full = 0;
            for (i, ti) in t.iter().enumerate() {
                if cnt[i] == p.coordination() {
                    full += 1;
                    for a in 0..3 {
                        for c in 0..3 {
                            let want = if a == c { 1.0 } else { 0.0 };
                            assert!((ti[a][c] - want).abs() < 1e-12, "{p:?} {i}");
                        }
                    }
                }
            }
            assert!(full > 0);
            cnt.clear();
        }
    }

    #[test]
    fn symmetry_ghosts_complete_the_shell() {
        // With symmetry at every min face, the corner automaton has a full shell.
        for p in [Packing::Cubic, Packing::Fcc] {
            let l = Lattice::build(&spec(p, 4, [[Symmetry, Open]; 3])).unwrap();
            let c = coordination_counts(&l);
            assert_eq!(c[0], p.coordination(), "{p:?}");
            // Ghosts sit at their mirror positions at distance d from a real neighbour.
            for b in &l.bonds {
                assert!((l.bond_vector(b).length() - 1.0).abs() < 1e-12);
            }
            if p == Packing::Fcc {
                assert!(l.on_plane.iter().any(|&(i, m)| i == 0 && m == 0b111));
            } else {
                assert!(l.on_plane.is_empty());
            }
        }
    }

    fn spec_2d(p: Packing, n: [usize; 2], faces: [[FaceTopology; 2]; 2]) -> LatticeSpec {
        LatticeSpec {
            packing: p,
            size: 1.0,
            origin: DVec3::ZERO,
            layers: [n[0], n[1], 1],
            faces: [faces[0], faces[1], [Open; 2]],
        }
    }

    #[test]
    fn planar_lattices_lie_in_z_0_with_unit_in_plane_bonds() {
        for p in [Packing::Square, Packing::Hexagonal] {
            let l = Lattice::build(&spec_2d(p, [6, 6], [[Periodic; 2]; 2])).unwrap();
            assert!(l.ghosts.is_empty());
            assert!(l.positions.iter().all(|x| x.z == 0.0));
            assert!(
                coordination_counts(&l)
                    .iter()
                    .all(|&c| c == p.coordination()),
                "{p:?}"
            );
            for b in &l.bonds {
                let r = l.bond_vector(b);
                assert!((r.length() - 1.0).abs() < 1e-12, "{p:?} {r}");
                assert_eq!(r.z, 0.0);
            }
            assert_eq!(
                l.n_real,
                Lattice::count(&spec_2d(p, [6, 6], [[Open; 2]; 2]))
            );
        }
        // Hexagonal rows: spacing d along x, offset d/2, rows (√3/2)d apart.
        let l = Lattice::build(&spec_2d(Packing::Hexagonal, [6, 4], [[Open; 2]; 2])).unwrap();
        let row = |j: u32| {
            l.grid
                .iter()
                .zip(&l.positions)
                .filter(|(g, _)| g[1] == j)
                .map(|(_, x)| *x)
                .collect::<Vec<_>>()
        };
        let (r0, r1) = (row(0), row(1));
        assert!((r0[1].x - r0[0].x - 1.0).abs() < 1e-12);
        assert!((r1[0].x - r0[0].x - 0.5).abs() < 1e-12);
        assert!((r1[0].y - r0[0].y - 0.75f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn voronoi_identity_holds_for_interior_planar_automata() {
        // (1/V) Σ q S n⊗n = 𝟙₂ in the plane (docs/theory.md §1.3), nothing along z.
        for p in [Packing::Square, Packing::Hexagonal] {
            let l = Lattice::build(&spec_2d(p, [8, 8], [[Open; 2]; 2])).unwrap();
            let (v, s) = (p.cell_volume(1.0), p.contact_area(1.0));
            let mut t = vec![[[0.0; 3]; 3]; l.n_real];
            for b in &l.bonds {
                let n = l.bond_vector(b).normalize();
                for e in [b.i as usize, b.j as usize] {
                    for a in 0..3 {
                        for c in 0..3 {
                            t[e][a][c] += 0.5 * s * n[a] * n[c] / v;
                        }
                    }
                }
            }
            let cnt = coordination_counts(&l);
            let mut full = 0;
            for (i, ti) in t.iter().enumerate() {
                if cnt[i] == p.coordination() {
                    full += 1;
                    for a in 0..3 {
                        for c in 0..3 {
                            let want = if a == c && a < 2 { 1.0 } else { 0.0 };
                            assert!((ti[a][c] - want).abs() < 1e-12, "{p:?} {i} {a}{c}");
                        }
                    }
                } else {
                    // A surface automaton misses part of its shell: the identity fails.
                    assert!(ti[0][0] < 1.0 - 1e-3 || ti[1][1] < 1.0 - 1e-3, "{p:?} {i}");
                }
            }
            assert!(full >= 12, "{p:?}: {full}");
        }
    }

    #[test]
    fn hexagonal_mirrors_map_the_lattice_onto_itself() {
        // Symmetry at x_min and y_min: every ghost sits on a site of the infinite lattice
        // (grid units (d/2, (√3/2)d), even index sum), the corner automaton sits on both
        // planes with a full shell, and the planes pass through automata.
        let l =
            Lattice::build(&spec_2d(Packing::Hexagonal, [8, 6], [[Symmetry, Open]; 2])).unwrap();
        let (hx, hy) = (0.5, 0.75f64.sqrt());
        assert_eq!(l.mirror_planes[0][0], Some(0.0));
        assert_eq!(l.mirror_planes[1][0], Some(0.0));
        assert!(!l.ghosts.is_empty());
        for x in &l.positions {
            let (i, j) = (x.x / hx, x.y / hy);
            assert!(
                (i - i.round()).abs() < 1e-9 && (j - j.round()).abs() < 1e-9,
                "{x}"
            );
            assert_eq!(
                (i.round() as i64 + j.round() as i64).rem_euclid(2),
                0,
                "{x}"
            );
        }
        let c = coordination_counts(&l);
        assert_eq!(c[0], 6);
        assert!(l.on_plane.iter().any(|&(i, m)| i == 0 && m == 0b11));
        // Automata on x = 0 are those of the even rows only.
        let on_x: Vec<u32> = l
            .on_plane
            .iter()
            .filter(|(_, m)| m & 1 != 0)
            .map(|(i, _)| *i)
            .collect();
        assert_eq!(on_x.len(), 3);
        assert!(
            on_x.iter()
                .all(|&i| l.grid[i as usize][1].is_multiple_of(2))
        );
        for b in &l.bonds {
            assert!((l.bond_vector(b).length() - 1.0).abs() < 1e-12);
        }
        // Square: planes half a spacing outside the first layer, no automaton on them.
        let q = Lattice::build(&spec_2d(Packing::Square, [4, 4], [[Symmetry, Open]; 2])).unwrap();
        assert_eq!(coordination_counts(&q)[0], 4);
        assert!(q.on_plane.is_empty());
        assert_eq!(q.mirror_planes[0][0], Some(0.0));
        assert!((q.positions[0] - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-12);
    }

    #[test]
    fn hexagonal_x_faces_take_the_outermost_automaton_of_every_row() {
        let l = Lattice::build(&spec_2d(Packing::Hexagonal, [7, 5], [[Open; 2]; 2])).unwrap();
        for side in 0..2 {
            let f = l.face_layer(0, side);
            assert_eq!(f.len(), 5, "one per row");
            let mut rows: Vec<u32> = f.iter().map(|&i| l.grid[i as usize][1]).collect();
            rows.sort();
            assert_eq!(rows, vec![0, 1, 2, 3, 4]);
        }
        assert_eq!(l.face_layer(1, 0).len(), 4);
    }

    #[test]
    fn rejects_bad_planar_specs() {
        assert!(Lattice::build(&spec_2d(Packing::Hexagonal, [5, 4], [[Periodic; 2]; 2])).is_err());
        assert!(Lattice::build(&spec_2d(Packing::Hexagonal, [4, 5], [[Periodic; 2]; 2])).is_err());
        assert!(Lattice::build(&spec_2d(Packing::Square, [5, 5], [[Periodic; 2]; 2])).is_ok());
        let mut s = spec_2d(Packing::Square, [4, 4], [[Open; 2]; 2]);
        s.layers[2] = 2;
        assert!(Lattice::build(&s).is_err());
        let mut s = spec_2d(Packing::Square, [4, 4], [[Open; 2]; 2]);
        s.faces[2] = [Symmetry, Open];
        assert!(Lattice::build(&s).is_err());
    }

    #[test]
    fn ghost_reflections_of_vectors() {
        let g = Ghost {
            source: 0,
            signs: DVec3::new(-1.0, 1.0, 1.0),
            shift: DVec3::ZERO,
        };
        let w = DVec3::new(1.0, 2.0, 3.0);
        assert_eq!(g.polar(w), DVec3::new(-1.0, 2.0, 3.0));
        // Mirror x: ω_x kept, ω_y and ω_z flipped (docs/theory.md §5.5).
        assert_eq!(g.axial(w), DVec3::new(1.0, -2.0, -3.0));
    }

    /// A small deterministic generator (no extra dependency).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    fn variants() -> Vec<LatticeSpec> {
        let mut v = Vec::new();
        for p in [Packing::Cubic, Packing::Fcc] {
            for faces in [
                [[Open; 2]; 3],
                [[Symmetry, Open]; 3],
                [[Periodic; 2], [Symmetry, Symmetry], [Open, Symmetry]],
            ] {
                for layers in [[4, 6, 8], [5, 2, 7], [2, 2, 2]] {
                    let periodic_ok = (0..3)
                        .all(|a| faces[a][0] != Periodic || (layers[a] >= 3 && layers[a] % 2 == 0));
                    if periodic_ok {
                        v.push(LatticeSpec {
                            packing: p,
                            size: 2.5e-3,
                            origin: DVec3::new(-0.01, 0.003, 1.0),
                            layers,
                            faces,
                        });
                    }
                }
            }
        }
        for p in [Packing::Square, Packing::Hexagonal] {
            for faces in [
                [[Open; 2]; 2],
                [[Symmetry, Open]; 2],
                [[Periodic; 2], [Symmetry, Symmetry]],
            ] {
                for n in [[8, 6], [5, 7], [2, 3]] {
                    let periodic_ok =
                        (0..2).all(|a| faces[a][0] != Periodic || (n[a] >= 3 && n[a] % 2 == 0));
                    if periodic_ok {
                        let mut s = spec_2d(p, n, faces);
                        s.size = 2.5e-3;
                        s.origin = DVec3::new(0.02, -0.004, 0.0);
                        v.push(s);
                    }
                }
            }
        }
        v
    }

    #[test]
    fn counts_match_the_built_lattice() {
        for s in variants() {
            let l = Lattice::build(&s).unwrap();
            let c = s.counts().unwrap();
            let n = l.n_real as u64;
            let ghost_bonds = l.bonds.iter().filter(|b| b.j as usize >= l.n_real).count() as u64;
            assert_eq!(c.automata, n, "{s:?}");
            assert_eq!(c.ghost_bonds, ghost_bonds, "{s:?}");
            assert_eq!(c.real_bonds, l.bonds.len() as u64 - ghost_bonds, "{s:?}");
            assert!(c.ghosts >= l.ghosts.len() as u64, "{s:?}");
            if !s.packing.alternating() {
                assert_eq!(c.ghosts, l.ghosts.len() as u64, "{s:?}");
            }
        }
    }

    #[test]
    fn counts_refuse_overflowing_layer_products() {
        let mut s = spec(Packing::Cubic, 4, [[Open; 2]; 3]);
        for layers in [
            [1 << 32, 1 << 32, 2],
            [2097152, 2097152, 4194304],
            [usize::MAX, 8, 8],
            [40_000, 40_000, 40_000],
        ] {
            s.layers = layers;
            assert!(s.counts().is_err(), "{layers:?}");
            assert!(Lattice::build(&s).is_err(), "{layers:?}");
            assert_eq!(Lattice::count(&s), usize::MAX);
        }
    }

    #[test]
    fn index_of_inverts_the_grid() {
        for s in variants() {
            let l = Lattice::build(&s).unwrap();
            for (i, g) in l.grid.iter().enumerate() {
                let g = g.map(u64::from);
                assert_eq!(l.index_of(g), Some(i as u32), "{s:?} {g:?}");
            }
            let empty = (0..l.layers[0] as u64)
                .flat_map(|i| (0..l.layers[1] as u64).map(move |j| [i, j, 0]))
                .filter(|g| l.index_of(*g).is_none())
                .count();
            let expected = if s.packing.alternating() {
                (l.layers[0] * l.layers[1]) / 2
            } else {
                0
            };
            assert_eq!(empty, expected, "{s:?}");
            assert_eq!(l.index_of([l.layers[0] as u64, 0, 0]), None);
        }
    }

    #[test]
    fn fast_nearest_equals_the_brute_force_search() {
        let mut state = 7u64;
        for s in variants() {
            let l = Lattice::build(&s).unwrap();
            let (lo, hi) = (
                l.box_lo - DVec3::splat(l.size),
                l.box_hi + DVec3::splat(l.size),
            );
            for k in 0..400 {
                let mut p = DVec3::new(
                    lo.x + (hi.x - lo.x) * lcg(&mut state),
                    lo.y + (hi.y - lo.y) * lcg(&mut state),
                    lo.z + (hi.z - lo.z) * lcg(&mut state),
                );
                if s.packing.is_2d() {
                    p.z = s.origin.z;
                }
                // Exact automaton centres and midpoints between neighbours (ties).
                if k % 4 == 1 {
                    p = l.positions[k % l.n_real];
                } else if k % 4 == 2 && !l.bonds.is_empty() {
                    let b = l.bonds[k % l.bonds.len()];
                    if (b.j as usize) < l.n_real && b.image == NO_IMAGE {
                        p = 0.5 * (l.positions[b.i as usize] + l.positions[b.j as usize]);
                    }
                }
                assert_eq!(l.nearest(p), l.nearest_brute(p), "{s:?} at {p}");
            }
            let nan = DVec3::new(f64::NAN, 0.0, 0.0);
            assert_eq!(l.nearest(nan), l.nearest_brute(nan));
        }
    }

    #[test]
    fn rejects_bad_specs() {
        assert!(Lattice::build(&spec(Packing::Fcc, 5, [[Periodic; 2]; 3])).is_err());
        assert!(Lattice::build(&spec(Packing::Cubic, 1, [[Open; 2]; 3])).is_err());
        let mut s = spec(Packing::Cubic, 4, [[Open; 2]; 3]);
        s.faces[0] = [Periodic, Open];
        assert!(Lattice::build(&s).is_err());
    }
}
