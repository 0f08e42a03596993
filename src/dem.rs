//! 3D terrain from an elevation raster: the surface z(x, y) (bilinear between cell
//! centres), its slope, the wall particles fitted to it and the fluid of a release
//! above it. Map coordinates are the DEM's projected CRS (x east, y north, z up, m).
//! Reading the files is `gis`'s; this module is the geometry.

use crate::gis::{Grid, Polygon};

/// The terrain surface of a DEM.
#[derive(Debug, Clone)]
pub struct Dem {
    pub grid: Grid,
    /// Elevation gradient at each cell centre (central differences, one-sided at the
    /// edges), interpolated like the elevation: smooth normals for the wall layers.
    gx: Vec<f64>,
    gy: Vec<f64>,
}

/// A wall site fitted to the DEM: its position, the surface point above it and the unit
/// normal there, pointing up into the fluid.
pub type WallSite3 = ([f64; 3], [f64; 3], [f64; 3]);

impl Dem {
    pub fn new(grid: Grid) -> Dem {
        let (w, h) = (grid.width, grid.height);
        let z = |c: usize, r: usize| grid.values[r * w + c];
        let (sx, sy) = (grid.transform[1], grid.transform[5]);
        let mut gx = vec![0.0; w * h];
        let mut gy = vec![0.0; w * h];
        for r in 0..h {
            for c in 0..w {
                let (a, b) = (c.saturating_sub(1), (c + 1).min(w - 1));
                gx[r * w + c] = (z(b, r) - z(a, r)) / ((b - a) as f64 * sx);
                let (a, b) = (r.saturating_sub(1), (r + 1).min(h - 1));
                gy[r * w + c] = (z(c, b) - z(c, a)) / ((b - a) as f64 * sy);
            }
        }
        Dem { grid, gx, gy }
    }

    /// The rectangle of cell centres, [xmin, ymin, xmax, ymax]: where the surface is
    /// defined.
    pub fn extent(&self) -> [f64; 4] {
        let (x0, y0) = self.grid.centre(0, 0);
        let (x1, y1) = self.grid.centre(self.grid.width - 1, self.grid.height - 1);
        [x0.min(x1), y0.min(y1), x0.max(x1), y0.max(y1)]
    }

    /// Bilinear interpolation of a per-cell field at (x, y); None off the extent.
    fn interpolate(&self, field: &[f64], x: f64, y: f64) -> Option<f64> {
        let t = &self.grid.transform;
        let (w, h) = (self.grid.width, self.grid.height);
        let fc = (x - t[0]) / t[1] - 0.5;
        let fr = (y - t[3]) / t[5] - 0.5;
        let eps = 1e-9;
        if !(fc >= -eps && fc <= (w - 1) as f64 + eps && fr >= -eps && fr <= (h - 1) as f64 + eps) {
            return None;
        }
        let (fc, fr) = (fc.clamp(0.0, (w - 1) as f64), fr.clamp(0.0, (h - 1) as f64));
        let (c, r) = ((fc.floor() as usize).min(w - 2), (fr.floor() as usize).min(h - 2));
        let (a, b) = (fc - c as f64, fr - r as f64);
        let v = |c: usize, r: usize| field[r * w + c];
        Some((1.0 - a) * (1.0 - b) * v(c, r) + a * (1.0 - b) * v(c + 1, r) + (1.0 - a) * b * v(c, r + 1) + a * b * v(c + 1, r + 1))
    }

    /// Terrain elevation at (x, y); None off the DEM.
    pub fn elevation(&self, x: f64, y: f64) -> Option<f64> {
        self.interpolate(&self.grid.values, x, y)
    }

    /// Elevation gradient (dz/dx, dz/dy) at (x, y).
    pub fn gradient(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        Some((self.interpolate(&self.gx, x, y)?, self.interpolate(&self.gy, x, y)?))
    }

    /// Unit normal of the surface at (x, y), pointing up.
    pub fn normal(&self, x: f64, y: f64) -> Option<[f64; 3]> {
        let (gx, gy) = self.gradient(x, y)?;
        let l = (1.0 + gx * gx + gy * gy).sqrt();
        Some([-gx / l, -gy / l, 1.0 / l])
    }

    /// The horizontal dx lattice over the extent: the centres of the cells of a dx grid
    /// anchored at x = 0, y = 0 (the fluid's lattice) that lie on the DEM.
    fn columns(&self, dx: f64) -> impl Iterator<Item = (f64, f64)> + '_ {
        let [x0, y0, x1, y1] = self.extent();
        let (i0, i1) = ((x0 / dx - 0.5).ceil() as i64, (x1 / dx - 0.5).floor() as i64);
        let (j0, j1) = ((y0 / dx - 0.5).ceil() as i64, (y1 / dx - 0.5).floor() as i64);
        (j0..=j1).flat_map(move |j| (i0..=i1).map(move |i| ((i as f64 + 0.5) * dx, (j as f64 + 0.5) * dx)))
    }

    /// Wall sites: a station on every column of the dx lattice, each with `layers` sites
    /// at (l + 1/2) dx below the surface along its normal. (The stations are dx apart
    /// across the map, so dx / cos(slope) apart along the surface: 1.15 dx at 30
    /// degrees.)
    pub fn wall_sites(&self, dx: f64, layers: usize) -> Vec<WallSite3> {
        let mut out = Vec::new();
        for (x, y) in self.columns(dx) {
            let (Some(z), Some(n)) = (self.elevation(x, y), self.normal(x, y)) else { continue };
            for l in 0..layers {
                let d = (l as f64 + 0.5) * dx;
                out.push(([x - d * n[0], y - d * n[1], z - d * n[2]], [x, y, z], n));
            }
        }
        out
    }

    /// Fluid sites on the dx lattice (cell centres, anchored at 0) of the columns whose
    /// centre lies inside `polygon`, from dx/2 above the terrain (along the normal) up
    /// to the top `top(x, y, z_terrain, cos_slope)` gives (None: no fluid there).
    pub fn release_sites(&self, polygon: &Polygon, dx: f64, top: impl Fn(f64, f64, f64, f64) -> Option<f64>) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for (x, y) in self.columns(dx) {
            if !polygon.contains(x, y) {
                continue;
            }
            let (Some(zt), Some(n)) = (self.elevation(x, y), self.normal(x, y)) else { continue };
            let cos = n[2];
            let Some(zmax) = top(x, y, zt, cos) else { continue };
            let bottom = zt + 0.5 * dx / cos;
            let k0 = (bottom / dx - 0.5).ceil() as i64;
            let mut k = k0;
            loop {
                let z = (k as f64 + 0.5) * dx;
                if z >= zmax {
                    break;
                }
                out.push([x, y, z]);
                k += 1;
            }
        }
        out
    }

    /// Elevations along a polyline (map coordinates) every `spacing` of horizontal
    /// distance, ends included: (distance, x, y, z). Errors name the first point off the
    /// DEM.
    pub fn sample_line(&self, line: &[[f64; 2]], spacing: f64) -> Result<Vec<(f64, f64, f64, f64)>, String> {
        let total: f64 = line.windows(2).map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt()).sum();
        if total <= 0.0 {
            return Err("the line has zero length".into());
        }
        let n = ((total / spacing).round() as usize).max(1);
        let ds = total / n as f64;
        let mut out = Vec::with_capacity(n + 1);
        for m in 0..=n {
            let s = m as f64 * ds;
            let (x, y) = crate::terrain::point_along(line, s);
            let z = self.elevation(x, y).ok_or_else(|| {
                let [a, b, c, d] = self.extent();
                format!("the line leaves the DEM at distance {s:.2} m (x {x:.2}, y {y:.2}); the DEM's cell centres span x {a} to {c}, y {b} to {d}")
            })?;
            out.push((s, x, y, z));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plane z = 100 + 0.3 x - 0.1 y on 2 m cells, 20 x 10.
    fn plane() -> Dem {
        let (w, h) = (20, 10);
        let transform = [500_000.0, 2.0, 0.0, 3_400_020.0, 0.0, -2.0];
        let mut values = Vec::new();
        for r in 0..h {
            for c in 0..w {
                let (x, y) = (transform[0] + (c as f64 + 0.5) * 2.0, transform[3] - (r as f64 + 0.5) * 2.0);
                values.push(100.0 + 0.3 * (x - 500_000.0) - 0.1 * (y - 3_400_000.0));
            }
        }
        Dem::new(Grid { width: w, height: h, transform, values })
    }

    #[test]
    fn a_plane_is_interpolated_exactly_with_its_slope_and_normal() {
        let d = plane();
        let (x, y) = (500_013.3, 3_400_007.1);
        let z = d.elevation(x, y).unwrap();
        assert!((z - (100.0 + 0.3 * 13.3 - 0.1 * 7.1)).abs() < 1e-9, "{z}");
        let (gx, gy) = d.gradient(x, y).unwrap();
        assert!((gx - 0.3).abs() < 1e-12 && (gy + 0.1).abs() < 1e-12, "{gx} {gy}");
        let n = d.normal(x, y).unwrap();
        let l = (1.0f64 + 0.09 + 0.01).sqrt();
        assert!((n[0] + 0.3 / l).abs() < 1e-12 && (n[2] - 1.0 / l).abs() < 1e-12);
        assert_eq!(d.extent(), [500_001.0, 3_400_001.0, 500_039.0, 3_400_019.0]);
        assert!(d.elevation(500_000.5, 3_400_010.0).is_none(), "outside the cell centres");
    }

    #[test]
    fn wall_layers_lie_under_the_surface_along_its_normal() {
        let d = plane();
        let dx = 1.0;
        let sites = d.wall_sites(dx, 3);
        // Columns of the 1 m lattice inside [500001, 500039] x [3400001, 3400019].
        assert_eq!(sites.len(), 38 * 18 * 3);
        for (x, p, n) in &sites {
            let depth = ((p[0] - x[0]) * n[0] + (p[1] - x[1]) * n[1] + (p[2] - x[2]) * n[2]) / dx - 0.5;
            assert!((depth - depth.round()).abs() < 1e-9 && depth.round() < 3.0, "depth {depth}");
            assert!(x[2] < d.elevation(p[0], p[1]).unwrap());
        }
    }

    #[test]
    fn a_uniform_release_has_its_depth_vertically_or_normal_to_the_slope() {
        let d = plane();
        let dx = 0.5;
        let square = Polygon {
            outer: vec![[500_010.0, 3_400_004.0], [500_020.0, 3_400_004.0], [500_020.0, 3_400_014.0], [500_010.0, 3_400_004.0 + 10.0]],
            holes: vec![],
        };
        let area = square.area();
        assert!((area - 100.0).abs() < 1e-9);
        let depth = 2.0;
        let vertical = d.release_sites(&square, dx, |_, _, zt, _| Some(zt + depth));
        let normal = d.release_sites(&square, dx, |_, _, zt, cos| Some(zt + depth / cos));
        // The lattice holds the volume between zt + dx/(2 cos) and the top.
        let cos = 1.0 / (1.0f64 + 0.09 + 0.01).sqrt();
        let expect_v = area * (depth - 0.5 * dx / cos);
        let expect_n = area * (depth - 0.5 * dx) / cos;
        let got = |s: &Vec<[f64; 3]>| s.len() as f64 * dx.powi(3);
        assert!((got(&vertical) / expect_v - 1.0).abs() < 0.03, "{} against {expect_v}", got(&vertical));
        assert!((got(&normal) / expect_n - 1.0).abs() < 0.03, "{} against {expect_n}", got(&normal));
        for p in &vertical {
            let zt = d.elevation(p[0], p[1]).unwrap();
            assert!((p[2] - zt) * cos >= 0.5 * dx - 1e-9 && p[2] < zt + depth);
        }
    }

    #[test]
    fn a_line_is_sampled_at_its_spacing_and_refused_off_the_dem() {
        let d = plane();
        let pts = d.sample_line(&[[500_002.0, 3_400_010.0], [500_012.0, 3_400_010.0], [500_012.0, 3_400_016.0]], 1.0).unwrap();
        assert_eq!(pts.len(), 17);
        assert!((pts[16].0 - 16.0).abs() < 1e-9 && (pts[16].2 - 3_400_016.0).abs() < 1e-9);
        for (_, x, y, z) in &pts {
            assert!((z - (100.0 + 0.3 * (x - 500_000.0) - 0.1 * (y - 3_400_000.0))).abs() < 1e-9);
        }
        let e = d.sample_line(&[[500_002.0, 3_400_010.0], [500_090.0, 3_400_010.0]], 1.0).unwrap_err();
        assert!(e.contains("leaves the DEM at distance 38"), "{e}");
    }
}
