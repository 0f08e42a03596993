//! `runout profile`: a 2D terrain profile from a DEM along a polyline (the thalweg),
//! as the CSV the 2D scenes read, with the `[georeference]` that puts the 2D run's
//! products back on the map.

use anyhow::{bail, Result};
use std::path::PathBuf;

/// `runout profile`'s command line.
#[derive(Debug, clap::Args)]
pub struct ProfileArgs {
    /// Elevation raster (any GDAL format) in a projected CRS in metres.
    #[arg(long)]
    pub dem: PathBuf,
    /// The polyline to follow: the first line string of a vector file OGR reads
    /// (GeoJSON, Shapefile, GeoPackage), reprojected onto the DEM's CRS.
    #[arg(long)]
    pub line: PathBuf,
    /// The profile CSV to write (x, z: distance along the line and elevation, m).
    #[arg(long, value_name = "OUT.csv")]
    pub out: PathBuf,
    /// Horizontal spacing of the profile points, m (default: the DEM's cell size).
    #[arg(long)]
    pub spacing: Option<f64>,
    /// Overwrite an existing OUT.csv.
    #[arg(long)]
    pub force: bool,
}

/// `runout profile`: runs the command.
pub fn command(args: ProfileArgs) -> Result<std::process::ExitCode> {
    let ProfileArgs { dem, line, out, spacing, force } = args;
    let claim = crate::output::files::OutputFile::claim(&out, "--out", force, false)?;
    let (grid, crs) = crate::gis::read_dem(&dem, None).map_err(anyhow::Error::msg)?;
    let spacing = spacing.unwrap_or(grid.transform[1].abs());
    if !(spacing.is_finite() && spacing > 0.0) {
        bail!("--spacing must be a positive distance in m, got {spacing}");
    }
    let path = crate::gis::read_line(&line, &crs).map_err(anyhow::Error::msg)?;
    // Bounded before any point is sampled: 1e-5 m along a 200 m line was 361 MB of CSV
    // that no scene reads (inputs are capped at 64 MB).
    let length: f64 = path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    let count = length / spacing;
    if count > MAX_PROFILE_POINTS as f64 {
        bail!(
            "--spacing {spacing} m gives {count:.0} points over the line's {length:.1} m, more than the {MAX_PROFILE_POINTS} a profile holds (a scene reads at most {} MB of it); the DEM's cells are {} m, and a spacing finer than them adds nothing the bilinear surface holds: leave --spacing out (one point a cell), or give at least {:.3e} m",
            crate::output::files::MAX_INPUT_BYTES >> 20,
            grid.transform[1].abs(),
            length / MAX_PROFILE_POINTS as f64
        );
    }
    let surface = crate::dem::Dem::new(grid);
    let points = surface.sample_line(&path, spacing).map_err(|e| anyhow::anyhow!("{}: {e}", line.display()))?;
    let text = csv(&points, &path, &crs, &dem.display().to_string(), &line.display().to_string(), spacing);
    claim.write_all(text.as_bytes())?;
    crate::outln!(
        "wrote {}: {} points over {:.1} m, z {:.1} to {:.1} m",
        out.display(),
        points.len(),
        points.last().map_or(0.0, |p| p.0),
        points.iter().map(|p| p.3).fold(f64::INFINITY, f64::min),
        points.iter().map(|p| p.3).fold(f64::NEG_INFINITY, f64::max)
    );
    crate::outln!("the scene's [georeference] (also at the top of the CSV):\n{}", georeference(&path, &crs));
    Ok(std::process::ExitCode::SUCCESS)
}

/// The most points `runout profile` writes: about 22 MB of CSV, a third of what a scene
/// reads.
pub const MAX_PROFILE_POINTS: usize = 1_000_000;

/// The `[georeference]` table of a profile along `path`.
fn georeference(path: &[[f64; 2]], crs: &crate::gis::Crs) -> String {
    let pts: Vec<String> = path.iter().map(|p| format!("[{:.3}, {:.3}]", p[0], p[1])).collect();
    let epsg = match crs.epsg {
        Some(e) => format!("epsg = {e}"),
        None => format!("# epsg = ?  (the DEM's CRS, {}, has no EPSG code)", crs.name),
    };
    format!("[georeference]\npath = [{}]\n{epsg}", pts.join(", "))
}

/// The CSV text: provenance and the georeference as comments, then x, z.
fn csv(points: &[(f64, f64, f64, f64)], path: &[[f64; 2]], crs: &crate::gis::Crs, dem: &str, line: &str, spacing: f64) -> String {
    let mut s = format!(
        "# terrain profile sampled by `runout profile` ({})\n# DEM {dem} ({}), along {line}, every {spacing} m of horizontal distance\n# x: distance along the line from its first vertex, m; z: DEM elevation (bilinear), m\n# A 2D scene puts its products on the map with:\n",
        crate::output::netcdf::source(),
        crs.name
    );
    for l in georeference(path, crs).lines() {
        s.push_str(&format!("#   {l}\n"));
    }
    s.push_str("x,z\n");
    for (d, _, _, z) in points {
        s.push_str(&format!("{d:.4},{z:.4}\n"));
    }
    s
}
