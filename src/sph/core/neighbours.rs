//! Cell-linked neighbour search: particles are binned into square cells of the support
//! radius, and each particle scans the 3 x 3 block of cells around its own. Built in
//! parallel with rayon in two passes (count, then fill) into one CSR list, so a step
//! allocates two arrays rather than one vector per particle.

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

    /// Builds the list for positions (x, z).
    pub fn build(x: &[f64], z: &[f64], radius: f64) -> NeighbourList {
        Self::build_periodic(x, z, radius, None)
    }

    /// Builds the list with x periodic over `period` = (x0, length) when given: pairs
    /// are found through the periodic faces at their nearest image.
    pub fn build_periodic(x: &[f64], z: &[f64], radius: f64, period: Option<(f64, f64)>) -> NeighbourList {
        let n = x.len();
        assert_eq!(n, z.len());
        if n == 0 {
            return NeighbourList { offsets: vec![0], indices: Vec::new() };
        }
        let grid = CellGrid::new(x, z, radius, period);
        let r2 = radius * radius;

        let visit = |i: usize, f: &mut dyn FnMut(u32)| {
            let (cx, cz) = grid.cell_of(x[i], z[i]);
            // Columns to scan: the 3 neighbours of cx, wrapped and de-duplicated when periodic.
            let mut cols = [usize::MAX; 3];
            if period.is_some() {
                let nx = grid.nx;
                for (k, d) in [nx - 1, 0, 1].iter().enumerate() {
                    let c = (cx + d) % nx;
                    if !cols[..k].contains(&c) {
                        cols[k] = c;
                    }
                }
            } else {
                for (k, c) in (cx.saturating_sub(1)..=(cx + 1).min(grid.nx - 1)).enumerate() {
                    cols[k] = c;
                }
            }
            for gz in cz.saturating_sub(1)..=(cz + 1).min(grid.nz - 1) {
                for &gx in cols.iter().filter(|&&c| c != usize::MAX) {
                    let c = gz * grid.nx + gx;
                    for &j in &grid.sorted[grid.starts[c]..grid.starts[c + 1]] {
                        let j = j as usize;
                        if j != i {
                            let mut dx = x[i] - x[j];
                            if let Some((_, l)) = period {
                                dx -= l * (dx / l).round();
                            }
                            let dz = z[i] - z[j];
                            if dx * dx + dz * dz < r2 {
                                f(j as u32);
                            }
                        }
                    }
                }
            }
        };

        let counts: Vec<usize> = (0..n)
            .into_par_iter()
            .map(|i| {
                let mut c = 0;
                visit(i, &mut |_| c += 1);
                c
            })
            .collect();
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        let mut acc = 0;
        for c in &counts {
            acc += c;
            offsets.push(acc);
        }
        let mut indices = vec![0u32; acc];
        let mut rows: Vec<&mut [u32]> = Vec::with_capacity(n);
        let mut rest = indices.as_mut_slice();
        for c in &counts {
            let (row, tail) = rest.split_at_mut(*c);
            rows.push(row);
            rest = tail;
        }
        rows.into_par_iter().enumerate().for_each(|(i, row)| {
            let mut k = 0;
            visit(i, &mut |j| {
                row[k] = j;
                k += 1;
            });
            row.sort_unstable();
        });
        NeighbourList { offsets, indices }
    }
}

/// Particles binned by cell with a counting sort.
struct CellGrid {
    x0: f64,
    z0: f64,
    inv_cell: f64,
    inv_cell_x: f64,
    nx: usize,
    nz: usize,
    starts: Vec<usize>,
    sorted: Vec<u32>,
}

impl CellGrid {
    fn new(x: &[f64], z: &[f64], cell: f64, period: Option<(f64, f64)>) -> CellGrid {
        let (mut xmin, mut xmax, mut zmin, mut zmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (&a, &b) in x.iter().zip(z) {
            xmin = xmin.min(a);
            xmax = xmax.max(a);
            zmin = zmin.min(b);
            zmax = zmax.max(b);
        }
        assert!(xmin.is_finite() && zmin.is_finite() && xmax.is_finite() && zmax.is_finite(), "non-finite particle position");
        // A particle flung far away must not blow the grid up: past ~4 cells per
        // particle, cells grow (any cell >= the radius keeps the 3 x 3 scan exact).
        let area = (xmax - xmin).max(cell) * (zmax - zmin).max(cell);
        let cell = cell.max((area / (4.0 * x.len().max(16) as f64)).sqrt());
        let inv_cell = 1.0 / cell;
        let nz = ((zmax - zmin) * inv_cell) as usize + 1;
        // Periodic x: whole cells across the period, each at least the radius wide.
        let (x0, nx, inv_cell_x) = match period {
            Some((p0, l)) => {
                let nx = ((l * inv_cell) as usize).max(1);
                (p0, nx, nx as f64 / l)
            }
            None => (xmin, ((xmax - xmin) * inv_cell) as usize + 1, inv_cell),
        };
        let mut grid = CellGrid { x0, z0: zmin, inv_cell, inv_cell_x, nx, nz, starts: vec![0; nx * nz + 1], sorted: vec![0; x.len()] };
        let cells: Vec<usize> = x
            .par_iter()
            .zip(z.par_iter())
            .map(|(&a, &b)| {
                let (cx, cz) = grid.cell_of(a, b);
                cz * nx + cx
            })
            .collect();
        for &c in &cells {
            grid.starts[c + 1] += 1;
        }
        for c in 0..nx * nz {
            grid.starts[c + 1] += grid.starts[c];
        }
        let mut fill = grid.starts.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.sorted[fill[c]] = i as u32;
            fill[c] += 1;
        }
        grid
    }

    #[inline]
    fn cell_of(&self, x: f64, z: f64) -> (usize, usize) {
        let cx = ((((x - self.x0) * self.inv_cell_x).max(0.0)) as usize).min(self.nx - 1);
        let cz = (((z - self.z0) * self.inv_cell) as usize).min(self.nz - 1);
        (cx, cz)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn matches_brute_force() {
        let mut seed = 42;
        let n = 2000;
        let x: Vec<f64> = (0..n).map(|_| lcg(&mut seed) * 3.0 - 1.0).collect();
        let z: Vec<f64> = (0..n).map(|_| lcg(&mut seed) * 0.5).collect();
        let r = 0.07;
        let nl = NeighbourList::build(&x, &z, r);
        let mut pairs = 0;
        for i in 0..n {
            let brute: Vec<u32> =
                (0..n).filter(|&j| j != i && (x[i] - x[j]).powi(2) + (z[i] - z[j]).powi(2) < r * r).map(|j| j as u32).collect();
            assert_eq!(nl.of(i), brute.as_slice(), "particle {i}");
            pairs += brute.len();
        }
        assert!(pairs > 1000, "test too sparse: {pairs} pairs");
        assert_eq!(nl.total_pairs(), pairs);
    }

    #[test]
    fn periodic_matches_brute_force_nearest_image() {
        let mut seed = 9;
        let n = 800;
        let (x0, l) = (-0.1, 0.3);
        let x: Vec<f64> = (0..n).map(|_| x0 + lcg(&mut seed) * l).collect();
        let z: Vec<f64> = (0..n).map(|_| lcg(&mut seed) * 0.4).collect();
        let r = 0.05;
        let nl = NeighbourList::build_periodic(&x, &z, r, Some((x0, l)));
        let mut across = 0;
        for i in 0..n {
            let brute: Vec<u32> = (0..n)
                .filter(|&j| {
                    let mut dx = x[i] - x[j];
                    dx -= l * (dx / l).round();
                    j != i && dx * dx + (z[i] - z[j]).powi(2) < r * r
                })
                .map(|j| j as u32)
                .collect();
            across += brute.iter().filter(|&&j| (x[i] - x[j as usize]).abs() > r).count();
            assert_eq!(nl.of(i), brute.as_slice(), "particle {i}");
        }
        assert!(across > 20, "pairs through the periodic face: {across}");
    }

    #[test]
    fn lattice_neighbour_count() {
        // h = 2 dx, support 4 dx: a particle deep in a square lattice has 44 neighbours
        // within r < 4 dx (the paper's "about 50").
        let dx = 0.01;
        let mut x = Vec::new();
        let mut z = Vec::new();
        for i in 0..21 {
            for j in 0..21 {
                x.push(i as f64 * dx);
                z.push(j as f64 * dx);
            }
        }
        let nl = NeighbourList::build(&x, &z, 4.0 * dx * (1.0 - 1e-9));
        assert_eq!(nl.of(10 * 21 + 10).len(), 44);
    }
}
