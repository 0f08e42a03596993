//! `runout export`: the maps of a DEM run as GeoTIFFs, one file per map, on the DEM's
//! grid with its CRS, read from the NetCDF output alone.

use crate::gis::{Crs, Grid};
use crate::output::netcdf::{open_maps, variable_text_attribute};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The maps `runout export` writes, in order (each NAME.tif).
pub const MAPS: [&str; 8] = [
    "bed_elevation",
    "max_flow_depth",
    "max_flow_depth_normal",
    "max_speed",
    "max_pressure",
    "arrival_time",
    "deposit_thickness",
    "deposit_thickness_normal",
];

/// `runout export`'s command line.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// NetCDF output of a run over a DEM (`runout run --out`).
    pub output: PathBuf,
    /// Folder for the GeoTIFFs: NAME.tif for each map (bed_elevation, max_flow_depth,
    /// max_flow_depth_normal, max_speed, max_pressure, arrival_time, deposit_thickness,
    /// deposit_thickness_normal; the _normal ones normal to the slope).
    #[arg(long, value_name = "DIR")]
    pub geotiff: PathBuf,
    /// Also write the flow depth of every frame, flow_depth_NNNN.tif (NNNN the frame).
    #[arg(long)]
    pub frames: bool,
    /// Overwrite GeoTIFFs the folder already holds.
    #[arg(long)]
    pub force: bool,
}

/// `runout export`: runs the command.
pub fn command(args: ExportArgs) -> Result<std::process::ExitCode> {
    let ExportArgs { output, geotiff, frames, force } = args;
    let (grid, crs, file) = open_maps(&output)?;
    if file.variable("member_status").is_some() {
        // An ensemble output (`runout ensemble`): its probability maps.
        let maps = probability_maps(&file, &grid)?;
        let names: Vec<String> = maps.iter().map(|(stem, ..)| format!("{stem}.tif")).collect();
        let name_refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let dir = crate::output::files::OutputDir::claim(&geotiff, "GeoTIFF folder", &name_refs, &[], force)?;
        for (stem, description, values) in maps {
            crate::outln!("wrote {}", write_map(&dir.path, &grid, &crs, &stem, &description, values)?.display());
        }
        return Ok(std::process::ExitCode::SUCCESS);
    }
    let names: Vec<String> = MAPS.iter().copied().map(|m| format!("{m}.tif")).collect();
    let name_refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let prefixes: &[&str] = if frames { &["flow_depth_"] } else { &[] };
    let dir = crate::output::files::OutputDir::claim(&geotiff, "GeoTIFF folder", &name_refs, prefixes, force)?;
    for path in export(&file, &grid, &crs, &dir.path, frames)? {
        crate::outln!("wrote {}", path.display());
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// Writes `values` on `grid` as `dir/STEM.tif`, whole or not at all.
fn write_map(dir: &Path, grid: &Grid, crs: &Crs, stem: &str, description: &str, values: Vec<f64>) -> Result<PathBuf> {
    let path = dir.join(format!("{stem}.tif"));
    let g = Grid { values, ..grid.clone() };
    crate::output::files::produce(&path, |tmp| crate::gis::write_geotiff(tmp, &g, crs, description))?;
    Ok(path)
}

/// Writes the maps (and with `frames` every frame's flow depth) into `dir`.
pub fn export(file: &netcdf::File, grid: &Grid, crs: &Crs, dir: &Path, frames: bool) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let mut put = |name: &str, description: &str, values: Vec<f64>| -> Result<()> {
        written.push(write_map(dir, grid, crs, name, description, values)?);
        Ok(())
    };
    for name in MAPS {
        let v = file.variable(name).with_context(|| format!("the output has no map `{name}`"))?;
        let values: Vec<f64> = v.get_values(..)?;
        if values.len() != grid.width * grid.height {
            bail!("map `{name}` holds {} values, not {} x {}", values.len(), grid.width, grid.height);
        }
        put(name, &variable_text_attribute(&v, "long_name").unwrap_or_default(), values)?;
    }
    if frames {
        let v = file.variable("flow_depth").context("the output has no `flow_depth`")?;
        let time: Vec<f64> = file.variable("time").context("no `time`")?.get_values(..)?;
        for (k, t) in time.iter().enumerate().take(crate::output::netcdf::complete_frames(file)) {
            let values: Vec<f64> = v.get_values((k, .., ..))?;
            put(&format!("flow_depth_{k:04}"), &format!("flow depth at t = {t} s"), values)?;
        }
    }
    Ok(written)
}

/// An ensemble output's exceedance-probability maps, one per field and threshold:
/// (file stem `FIELD_probability_gt_THRESHOLD`, description, values).
pub fn probability_maps(file: &netcdf::File, grid: &Grid) -> Result<Vec<(String, String, Vec<f64>)>> {
    let mut maps = Vec::new();
    for (field, _) in crate::ensemble::FIELDS {
        let (Some(p), Some(t)) = (file.variable(&format!("{field}_exceedance_probability")), file.variable(&format!("threshold_{field}")))
        else {
            continue;
        };
        let thresholds: Vec<f64> = t.get_values(..)?;
        let units = variable_text_attribute(&t, "units").unwrap_or_default();
        for (k, th) in thresholds.iter().enumerate() {
            let values: Vec<f64> = p.get_values((k, .., ..))?;
            if values.len() != grid.width * grid.height {
                bail!("{field}_exceedance_probability holds {} values a threshold, not {} x {}", values.len(), grid.width, grid.height);
            }
            maps.push((
                format!("{field}_probability_gt_{th}"),
                format!("fraction of the ensemble's members whose {field} exceeds {th} {units}"),
                values,
            ));
        }
    }
    if maps.is_empty() {
        bail!("the ensemble output holds no exceedance-probability map");
    }
    Ok(maps)
}
