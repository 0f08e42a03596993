//! `runout plot` for a run over a DEM: plan views on the map, from the NetCDF output
//! alone. Each panel draws a hillshade of the DEM (sun from the north-west, 45 degrees
//! up), a map in colour where the flow has been, and the release outline.
//!
//! - `snapshots.png`: the flow depth at several frames;
//! - `deposit.png`: the maximum flow depth over the run and the final deposit.

use super::draw::{colour_bar, contour, hillshade, members_finished, plot_roc, CONTOURS};
use anyhow::{Context, Result};
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use std::path::{Path, PathBuf};

/// Depths below this (m) are drawn as no flow.
const SHOWN_DEPTH: f64 = 0.01;

struct MapRun {
    title: String,
    /// Cell-centre axes.
    easting: Vec<f64>,
    northing: Vec<f64>,
    /// Grey level 0..1 per cell, row-major (northing, easting).
    shade: Vec<f64>,
    outline: Vec<(f64, f64)>,
    times: Vec<f64>,
    crs: String,
    file: netcdf::File,
}

/// Whether the output holds maps (a run over a DEM).
pub fn has_maps(nc: &Path) -> bool {
    netcdf::open(nc).ok().is_some_and(|f| f.dimension("easting").is_some() && f.variable("bed_elevation").is_some())
}

impl MapRun {
    fn open(nc: &Path) -> Result<MapRun> {
        let file = netcdf::open(nc).with_context(|| format!("cannot open {}", nc.display()))?;
        let read = |name: &str| -> Result<Vec<f64>> {
            Ok(file.variable(name).with_context(|| format!("{} has no `{name}`", nc.display()))?.get_values::<f64, _>(..)?)
        };
        let (easting, northing, bed) = (read("easting")?, read("northing")?, read("bed_elevation")?);
        // An ensemble output has no frames: its maps are over the members.
        let mut times = if file.variable("time").is_some() { read("time")? } else { Vec::new() };
        times.truncate(crate::output::netcdf::complete_frames(&file));
        let outline = match (file.variable("release_outline_easting"), file.variable("release_outline_northing")) {
            (Some(e), Some(n)) => e.get_values::<f64, _>(..)?.into_iter().zip(n.get_values::<f64, _>(..)?).collect(),
            _ => Vec::new(),
        };
        use crate::output::netcdf::{text_attribute, variable_text_attribute};
        let title =
            text_attribute(&file, "title").map(|s| s.trim_start_matches("runout ISPH simulation: ").to_string()).unwrap_or_default();
        let crs = file.variable("crs").and_then(|v| variable_text_attribute(&v, "long_name")).unwrap_or_default();
        let shade = hillshade(&bed, easting.len(), northing.len(), easting[1] - easting[0], northing[1] - northing[0]);
        Ok(MapRun { title, easting, northing, shade, outline, times, crs, file })
    }

    fn cell(&self) -> (f64, f64) {
        ((self.easting[1] - self.easting[0]).abs(), (self.northing[1] - self.northing[0]).abs())
    }

    fn extent(&self) -> (f64, f64, f64, f64) {
        let (cx, cy) = self.cell();
        let (x0, x1) = (self.easting[0].min(*self.easting.last().unwrap()), self.easting[0].max(*self.easting.last().unwrap()));
        let (y0, y1) = (self.northing[0].min(*self.northing.last().unwrap()), self.northing[0].max(*self.northing.last().unwrap()));
        (x0 - 0.5 * cx, x1 + 0.5 * cx, y0 - 0.5 * cy, y1 + 0.5 * cy)
    }
}

const WIDTH: u32 = 1400;

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>;

/// Draws one panel: hillshade, `values` in colour where above `SHOWN_DEPTH` (or finite,
/// for times), the outline.
fn panel(run: &MapRun, chart: &mut Chart, values: &[f64], vmax: f64, is_depth: bool) -> Result<(), Box<dyn std::error::Error>> {
    let (cx, cy) = run.cell();
    let w = run.easting.len();
    let mut cells = Vec::with_capacity(values.len());
    for (k, (&s, &v)) in run.shade.iter().zip(values).enumerate() {
        let (x, y) = (run.easting[k % w], run.northing[k / w]);
        let grey = (60.0 + 180.0 * s) as u8;
        let shown = if is_depth { v > SHOWN_DEPTH } else { v.is_finite() };
        let colour = if shown {
            let c = ViridisRGB::get_color_normalized(v.min(vmax), 0.0, vmax);
            let mix = |a: u8, b: u8| (0.25 * a as f64 + 0.75 * b as f64) as u8;
            RGBColor(mix(grey, c.0), mix(grey, c.1), mix(grey, c.2))
        } else {
            RGBColor(grey, grey, grey)
        };
        cells.push(Rectangle::new([(x - 0.5 * cx, y - 0.5 * cy), (x + 0.5 * cx, y + 0.5 * cy)], colour.filled()));
    }
    chart.draw_series(cells)?;
    let red = RGBColor(220, 30, 30);
    for ring in run.outline.split(|p| p.0.is_nan()) {
        if ring.len() > 1 {
            chart.draw_series(std::iter::once(PathElement::new(ring.to_vec(), red.stroke_width(2))))?;
        }
    }
    Ok(())
}

/// What a probability panel draws over its map: contours, and the edges of the
/// observed impact area (white) and deposit (cyan), each a 0/1 grid.
struct Overlay<'a> {
    contours: &'a [f64],
    observed: [Option<&'a [f64]>; 2],
}

/// Panels of maps stacked vertically with one colour bar each (with `overlay`: zero is
/// no colour, and its lines go on top).
fn draw(
    run: &MapRun,
    path: &Path,
    title: &str,
    maps: &[(String, Vec<f64>, f64, &str, bool)],
    overlay: Option<&Overlay>,
) -> Result<(), Box<dyn std::error::Error>> {
    let (x0, x1, y0, y1) = run.extent();
    let bar = 120u32;
    let plot_w = (WIDTH - bar - 100) as f64;
    let ph = ((plot_w * (y1 - y0) / (x1 - x0)) as u32 + 80).clamp(220, 900);
    let root = BitMapBackend::new(path, (WIDTH, ph * maps.len() as u32 + 40)).into_drawing_area();
    root.fill(&WHITE)?;
    let (head, body) = root.split_vertically(40);
    head.titled(title, ("sans-serif", 22))?;
    for ((caption, values, vmax, unit, is_depth), area) in maps.iter().zip(body.split_evenly((maps.len(), 1))) {
        let (left, right) = area.split_horizontally(WIDTH - bar);
        let mut chart = ChartBuilder::on(&left)
            .caption(caption, ("sans-serif", 16))
            .margin(6)
            .x_label_area_size(30)
            .y_label_area_size(90)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(format!("easting (m, {})", run.crs))
            .y_desc("northing (m)")
            .label_style(("sans-serif", 12))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .disable_mesh()
            .draw()?;
        match overlay {
            None => panel(run, &mut chart, values, *vmax, *is_depth)?,
            Some(o) => {
                let shown: Vec<f64> = values.iter().map(|&p| if p > 0.0 { p } else { f64::NAN }).collect();
                panel(run, &mut chart, &shown, *vmax, false)?;
                for (level, width) in o.contours.iter().zip([1, 2, 1].into_iter().cycle()) {
                    let segments = contour(values, &run.easting, &run.northing, *level);
                    chart.draw_series(segments.into_iter().map(|s| PathElement::new(s.to_vec(), BLACK.stroke_width(width))))?;
                }
                for (edge, colour) in o.observed.iter().zip([WHITE, CYAN]) {
                    let Some(edge) = edge else { continue };
                    let segments = contour(edge, &run.easting, &run.northing, 0.5);
                    chart.draw_series(segments.into_iter().map(|s| PathElement::new(s.to_vec(), colour.stroke_width(2))))?;
                }
            }
        }
        colour_bar(&right, *vmax, unit)?;
    }
    root.present()?;
    Ok(())
}

/// Writes snapshots.png (flow depth at `panels` frames) and deposit.png (maximum flow
/// depth and final deposit) into `out_dir`.
pub fn plot(nc: &Path, out_dir: &Path, panels: usize) -> Result<Vec<PathBuf>> {
    let run = MapRun::open(nc)?;
    if run.file.variable("member_status").is_some() {
        return plot_ensemble(&run, out_dir);
    }
    let n = run.times.len();
    anyhow::ensure!(n > 0, "{} holds no complete frame", nc.display());
    let panels = panels.clamp(1, n);
    let picks: Vec<usize> = if panels == 1 { vec![n - 1] } else { (0..panels).map(|k| k * (n - 1) / (panels - 1)).collect() };
    let depth = run.file.variable("flow_depth").context("no `flow_depth`")?;
    let frames: Vec<Vec<f64>> = picks.iter().map(|&k| depth.get_values::<f64, _>((k, .., ..))).collect::<Result<_, _>>()?;
    let max_depth: Vec<f64> = run.file.variable("max_flow_depth").context("no `max_flow_depth`")?.get_values(..)?;
    let deposit: Vec<f64> = run.file.variable("deposit_thickness").context("no `deposit_thickness`")?.get_values(..)?;
    let vmax = max_depth.iter().cloned().fold(SHOWN_DEPTH, f64::max);
    let snapshots = out_dir.join("snapshots.png");
    let maps: Vec<_> = picks
        .iter()
        .zip(frames)
        .map(|(&k, f)| (format!("flow depth, t = {:.1} s", run.times[k]), f, vmax, "flow depth (m)", true))
        .collect();
    let title = format!("{}: flow depth over the DEM (hillshade), release outline in red", run.title);
    crate::output::files::produce(&snapshots, |tmp| draw(&run, tmp, &title, &maps, None))?;
    let out = out_dir.join("deposit.png");
    let t_end = run.times[n - 1];
    let maps = vec![
        ("largest flow depth over the run".to_string(), max_depth, vmax, "max flow depth (m)", true),
        (
            format!("deposit (flow depth at t = {t_end:.1} s)"),
            deposit.clone(),
            deposit.iter().cloned().fold(SHOWN_DEPTH, f64::max),
            "deposit (m)",
            true,
        ),
    ];
    let title = format!("{}: maximum flow depth and deposit, release outline in red", run.title);
    crate::output::files::produce(&out, |tmp| draw(&run, tmp, &title, &maps, None))?;
    Ok(vec![snapshots, out])
}

/// An ensemble output (`runout ensemble`): probability.png, every exceedance
/// probability over the hillshade with contours at 5, 50 and 95 %, the release outline
/// in red and the observed impact area's edge in white, the deposit's in cyan; and roc.png when the ensemble
/// was scored against an observed footprint.
fn plot_ensemble(run: &MapRun, out_dir: &Path) -> Result<Vec<PathBuf>> {
    let (w, h) = (run.easting.len(), run.northing.len());
    let grid = crate::gis::Grid {
        width: w,
        height: h,
        transform: crate::gis::Grid::transform_of(&run.easting, &run.northing).context("the map axes are not evenly spaced")?,
        values: Vec::new(),
    };
    let maps = crate::export::probability_maps(&run.file, &grid)?;
    // Cells not surveyed (-1) are drawn as outside.
    let edge = |name: &str| -> Result<Option<Vec<f64>>> {
        let v = run.file.variable(name).map(|v| v.get_values::<f64, _>(..)).transpose()?;
        Ok(v.map(|o| o.into_iter().map(|v| v.max(0.0)).collect()))
    };
    let (observed, deposit) = (edge("observed_footprint")?, edge("observed_deposit")?);
    let members = members_finished(&run.file);
    let path = out_dir.join("probability.png");
    let title = format!(
        "{}: exceedance probability over {} members, contours at 5 / 50 / 95 %, release in red{}",
        run.title.trim_start_matches("runout ensemble: "),
        members.unwrap_or_default(),
        match (&observed, &deposit) {
            (Some(_), Some(_)) => ", observed impact area in white, deposit in cyan",
            (Some(_), None) => ", observed impact area in white",
            (None, Some(_)) => ", observed deposit in cyan",
            (None, None) => "",
        }
    );
    let panels: Vec<(String, Vec<f64>, f64, &str, bool)> = maps
        .iter()
        .map(|(stem, description, values)| (format!("{stem}: {description}"), values.clone(), 1.0, "probability", false))
        .collect();
    let overlay = Overlay { contours: &CONTOURS, observed: [observed.as_deref(), deposit.as_deref()] };
    crate::output::files::produce(&path, |tmp| draw(run, tmp, &title, &panels, Some(&overlay)))?;
    let mut written = vec![path];
    written.extend(plot_roc(&run.file, out_dir)?);
    Ok(written)
}
