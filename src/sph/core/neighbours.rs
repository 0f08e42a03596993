//! Cell-linked neighbour search: particles are binned into square (cubic) cells of the
//! support radius, and each particle scans the 3^D block of cells around its own. Built
//! in parallel with rayon in two passes (count, then fill) into one CSR list, so a step
//! allocates two arrays rather than one vector per particle.

use super::space::{lattice, separation, Periods, Vector};
use rayon::prelude::*;

/// Neighbours of every particle within `radius` (itself excluded), in CSR form; each
/// particle's neighbours are sorted by index, so PPE rows come out with sorted columns.
#[derive(Debug, Default, Clone)]
pub struct NeighbourList {
    offsets: Vec<usize>,
    indices: Vec<u32>,
}

impl NeighbourList {
    pub fn of(&self, i: usize) -> &[u32] {
        &self.indices[self.offsets[i]..self.offsets[i + 1]]
    }

    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn total_pairs(&self) -> usize {
        self.indices.len()
    }

    /// Builds the list for positions `x` without periodic axes.
    pub fn build<const D: usize>(x: &[Vector<D>], radius: f64) -> NeighbourList {
        Self::build_periodic(x, radius, &[None; D])
    }

    /// Builds the list with the periodic axes of `periods`: pairs are found through the
    /// periodic faces at their nearest image.
    pub fn build_periodic<const D: usize>(x: &[Vector<D>], radius: f64, periods: &Periods<D>) -> NeighbourList {
        Self::build_with_walls(x, x.len(), radius, periods)
    }

    /// As `build_periodic`, for particles of which the first `n_fluid` are fluid and the
    /// rest walls: a wall particle's list holds only its fluid neighbours, all any stage
    /// reads of a wall (its mirrored pressure). Wall-wall pairs are most of the pairs in
    /// a 3D tank, and never used.
    pub fn build_with_walls<const D: usize>(x: &[Vector<D>], n_fluid: usize, radius: f64, periods: &Periods<D>) -> NeighbourList {
        let n = x.len();
        if n == 0 {
            return NeighbourList { offsets: vec![0], indices: Vec::new() };
        }
        let grid = CellGrid::new(x, n_fluid, radius, periods);
        let r2 = radius * radius;
        // The rows of the stencil: offsets along axes 1..D (axis 0 is scanned as a run
        // of up to three cells, contiguous in the cell order where x is not periodic).
        let rows: Vec<[i64; D]> = lattice::<D>(1).filter(|d| d[0] == 0).collect();
        // A periodic axis of fewer than three cells wraps the stencil onto itself.
        let may_repeat = (1..D).any(|a| periods[a].is_some() && grid.n[a] < 3);
        let n0 = grid.n[0];

        // Appends the neighbours of particle i to `out`, sorted.
        let visit = |i: usize, out: &mut Vec<u32>| {
            let start = out.len();
            let xi = x[i];
            let home = grid.cell_of(&xi);
            let wall = i >= n_fluid;
            let mut scan = |slice: &[u32]| {
                for &j in slice {
                    if j as usize != i && separation(&xi, &x[j as usize], periods).norm_squared() < r2 {
                        out.push(j);
                    }
                }
            };
            let mut seen = [usize::MAX; 9];
            let mut n_seen = 0;
            'rows: for d in &rows {
                // The linear index of the row's cell at x = 0.
                let mut base = 0usize;
                for a in (1..D).rev() {
                    let m = grid.n[a] as i64;
                    let mut k = home[a] as i64 + d[a];
                    if periods[a].is_some() {
                        k = k.rem_euclid(m);
                    } else if k < 0 || k >= m {
                        continue 'rows;
                    }
                    base = base * grid.n[a] + k as usize;
                }
                let base = base * n0;
                if may_repeat {
                    if seen[..n_seen].contains(&base) {
                        continue;
                    }
                    seen[n_seen] = base;
                    n_seen += 1;
                }
                // The (up to three) cells of the row around home, each once.
                let mut cols = [usize::MAX; 3];
                let mut n_cols = 0;
                if periods[0].is_some() {
                    for dc in [n0 - 1, 0, 1] {
                        let c = (home[0] + dc) % n0;
                        if !cols[..n_cols].contains(&c) {
                            cols[n_cols] = c;
                            n_cols += 1;
                        }
                    }
                } else {
                    for c in home[0].saturating_sub(1)..=(home[0] + 1).min(n0 - 1) {
                        cols[n_cols] = c;
                        n_cols += 1;
                    }
                }
                if wall {
                    // Only the fluid part of each cell (fluid comes first in a cell).
                    for &c in &cols[..n_cols] {
                        scan(&grid.sorted[grid.starts[base + c]..grid.fluid_end[base + c]]);
                    }
                } else if periods[0].is_none() {
                    // Consecutive cells: one contiguous run.
                    scan(&grid.sorted[grid.starts[base + cols[0]]..grid.starts[base + cols[n_cols - 1] + 1]]);
                } else {
                    for &c in &cols[..n_cols] {
                        scan(&grid.sorted[grid.starts[base + c]..grid.starts[base + c + 1]]);
                    }
                }
            }
            out[start..].sort_unstable();
        };

        // One pass in chunks of particles, each chunk its own CSR piece, joined after.
        const CHUNK: usize = 512;
        let pieces: Vec<(Vec<usize>, Vec<u32>)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let range = c * CHUNK..((c + 1) * CHUNK).min(n);
                let mut lens = Vec::with_capacity(range.len());
                let mut idx = Vec::new();
                for i in range {
                    let before = idx.len();
                    visit(i, &mut idx);
                    lens.push(idx.len() - before);
                }
                (lens, idx)
            })
            .collect();
        let total: usize = pieces.iter().map(|p| p.1.len()).sum();
        let mut offsets = Vec::with_capacity(n + 1);
        let mut indices = Vec::with_capacity(total);
        offsets.push(0);
        for (lens, idx) in pieces {
            for l in lens {
                offsets.push(offsets.last().unwrap() + l);
            }
            indices.extend_from_slice(&idx);
        }
        NeighbourList { offsets, indices }
    }
}

/// Particles binned by cell with a counting sort; cell (c_0, ..., c_{D-1}) has the
/// linear index c_0 + n_0 (c_1 + n_1 (...)).
struct CellGrid<const D: usize> {
    origin: [f64; D],
    /// Cells per metre along each axis.
    inv_cell: [f64; D],
    n: [usize; D],
    starts: Vec<usize>,
    /// Where each cell's fluid particles end (they come first in the cell).
    fluid_end: Vec<usize>,
    sorted: Vec<u32>,
}

impl<const D: usize> CellGrid<D> {
    fn new(x: &[Vector<D>], n_fluid: usize, cell: f64, periods: &Periods<D>) -> CellGrid<D> {
        let (mut lo, mut hi) = ([f64::MAX; D], [f64::MIN; D]);
        for p in x {
            for a in 0..D {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        assert!(lo.iter().chain(hi.iter()).all(|v| v.is_finite()), "non-finite particle position");
        // A particle flung far away must not blow the grid up: past ~4 cells per
        // particle, cells grow (any cell >= the radius keeps the 3^D scan exact).
        let volume: f64 = (0..D).map(|a| (hi[a] - lo[a]).max(cell)).product();
        let cell = cell.max((volume / (4.0 * x.len().max(16) as f64)).powf(1.0 / D as f64));
        let inv = 1.0 / cell;
        let (mut origin, mut inv_cell, mut n) = (lo, [inv; D], [1usize; D]);
        for a in 0..D {
            match periods[a] {
                // Periodic: whole cells across the period, each at least the radius wide.
                Some((p0, l)) => {
                    n[a] = ((l * inv) as usize).max(1);
                    origin[a] = p0;
                    inv_cell[a] = n[a] as f64 / l;
                }
                None => n[a] = ((hi[a] - lo[a]) * inv) as usize + 1,
            }
        }
        let total: usize = n.iter().product();
        let mut grid = CellGrid { origin, inv_cell, n, starts: vec![0; total + 1], fluid_end: Vec::new(), sorted: vec![0; x.len()] };
        let cells: Vec<usize> = x.par_iter().map(|p| grid.index(&grid.cell_of(p))).collect();
        for &c in &cells {
            grid.starts[c + 1] += 1;
        }
        for c in 0..total {
            grid.starts[c + 1] += grid.starts[c];
        }
        // In index order, so each cell lists its fluid particles first.
        let mut fill = grid.starts.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.sorted[fill[c]] = i as u32;
            fill[c] += 1;
            if i + 1 == n_fluid {
                grid.fluid_end = fill.clone();
            }
        }
        if n_fluid >= x.len() {
            grid.fluid_end = fill;
        } else if n_fluid == 0 {
            grid.fluid_end = grid.starts.clone();
        }
        grid
    }

    #[inline]
    fn cell_of(&self, p: &Vector<D>) -> [usize; D] {
        std::array::from_fn(|a| ((((p[a] - self.origin[a]) * self.inv_cell[a]).max(0.0)) as usize).min(self.n[a] - 1))
    }

    #[inline]
    fn index(&self, c: &[usize; D]) -> usize {
        (0..D).rev().fold(0, |acc, a| acc * self.n[a] + c[a])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    fn brute<const D: usize>(x: &[Vector<D>], r: f64, periods: &Periods<D>, i: usize) -> Vec<u32> {
        (0..x.len()).filter(|&j| j != i && separation(&x[i], &x[j], periods).norm_squared() < r * r).map(|j| j as u32).collect()
    }

    #[test]
    fn matches_brute_force() {
        let mut seed = 42;
        let n = 2000;
        let x: Vec<Vector<2>> = (0..n).map(|_| Vector::<2>::new(lcg(&mut seed) * 3.0 - 1.0, lcg(&mut seed) * 0.5)).collect();
        let r = 0.07;
        let nl = NeighbourList::build(&x, r);
        let mut pairs = 0;
        for i in 0..n {
            let b = brute(&x, r, &[None; 2], i);
            assert_eq!(nl.of(i), b.as_slice(), "particle {i}");
            pairs += b.len();
        }
        assert!(pairs > 1000, "test too sparse: {pairs} pairs");
        assert_eq!(nl.total_pairs(), pairs);
    }

    #[test]
    fn periodic_matches_brute_force_nearest_image() {
        let mut seed = 9;
        let n = 800;
        let (x0, l) = (-0.1, 0.3);
        let x: Vec<Vector<2>> = (0..n).map(|_| Vector::<2>::new(x0 + lcg(&mut seed) * l, lcg(&mut seed) * 0.4)).collect();
        let r = 0.05;
        let periods = [Some((x0, l)), None];
        let nl = NeighbourList::build_periodic(&x, r, &periods);
        let mut across = 0;
        for i in 0..n {
            let b = brute(&x, r, &periods, i);
            across += b.iter().filter(|&&j| (x[i][0] - x[j as usize][0]).abs() > r).count();
            assert_eq!(nl.of(i), b.as_slice(), "particle {i}");
        }
        assert!(across > 20, "pairs through the periodic face: {across}");
    }

    #[test]
    fn matches_brute_force_in_3d_with_a_periodic_axis() {
        // A slab periodic in y, one of period 2.5 radii (fewer than three cells: the
        // stencil wraps onto itself and must visit each cell once), and a free one.
        for (ly, n) in [(0.3, 1500), (0.125, 600)] {
            let mut seed = 5;
            let x: Vec<Vector<3>> =
                (0..n).map(|_| Vector::<3>::new(lcg(&mut seed) * 0.6, lcg(&mut seed) * ly, lcg(&mut seed) * 0.3)).collect();
            let r = 0.05;
            for periods in [[None, Some((0.0, ly)), None], [None; 3]] {
                let nl = NeighbourList::build_periodic(&x, r, &periods);
                let (mut pairs, mut across) = (0, 0);
                for i in 0..n {
                    let b = brute(&x, r, &periods, i);
                    assert_eq!(nl.of(i), b.as_slice(), "particle {i}, period {ly}, {periods:?}");
                    across += b.iter().filter(|&&j| (x[i][1] - x[j as usize][1]).abs() > r).count();
                    pairs += b.len();
                }
                assert!(pairs > 2000, "test too sparse: {pairs} pairs");
                assert_eq!(across > 0, periods[1].is_some(), "pairs through the periodic face: {across}");
            }
        }
    }

    #[test]
    fn walls_list_only_their_fluid_neighbours() {
        let mut seed = 3;
        let n = 1200;
        let x: Vec<Vector<3>> =
            (0..n).map(|_| Vector::<3>::new(lcg(&mut seed) * 0.5, lcg(&mut seed) * 0.2, lcg(&mut seed) * 0.3)).collect();
        let (r, nf) = (0.05, 500);
        for periods in [[None; 3], [Some((0.0, 0.5)), Some((0.0, 0.2)), None]] {
            let nl = NeighbourList::build_with_walls(&x, nf, r, &periods);
            for i in 0..n {
                let mut b = brute(&x, r, &periods, i);
                if i >= nf {
                    b.retain(|&j| (j as usize) < nf);
                }
                assert_eq!(nl.of(i), b.as_slice(), "particle {i} ({})", if i < nf { "fluid" } else { "wall" });
            }
        }
    }

    #[test]
    fn lattice_neighbour_count() {
        // h = 2 dx, support 4 dx: a particle deep in a square lattice has 44 neighbours
        // within r < 4 dx (the paper's "about 50"); in a cubic lattice, 250.
        let dx = 0.01;
        let x: Vec<Vector<2>> = lattice::<2>(10).map(|p| Vector::<2>::new(p[0] as f64 * dx, p[1] as f64 * dx)).collect();
        let nl = NeighbourList::build(&x, 4.0 * dx * (1.0 - 1e-9));
        assert_eq!(nl.of(x.len() / 2).len(), 44);
        let x: Vec<Vector<3>> = lattice::<3>(5).map(|p| Vector::<3>::new(p[0] as f64 * dx, p[1] as f64 * dx, p[2] as f64 * dx)).collect();
        let nl = NeighbourList::build(&x, 4.0 * dx * (1.0 - 1e-9));
        assert_eq!(nl.of(x.len() / 2).len(), 250);
    }
}
