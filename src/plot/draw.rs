//! What the pictures of `runout plot` and `runout study` share: the font, the colour
//! bar, contours, and the ROC curves an ensemble output holds.

use anyhow::{bail, Result};
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use std::path::{Path, PathBuf};

/// Where to find a TrueType font for the labels (plotters draws text with ab_glyph and
/// needs the font's bytes). `RUNOUT_FONT` overrides the list.
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers the labels' font with plotters (once a process).
pub fn register_font() -> Result<()> {
    let candidates: Vec<PathBuf> = match std::env::var_os("RUNOUT_FONT") {
        Some(p) => vec![PathBuf::from(p)],
        None => FONT_PATHS.iter().map(PathBuf::from).collect(),
    };
    for path in &candidates {
        if let Ok(bytes) = std::fs::read(path) {
            // plotters keeps the font for the life of the process.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return Ok(());
            }
        }
    }
    bail!("no TrueType font found for plot labels (tried {:?}); install fonts-dejavu-core or set RUNOUT_FONT", candidates)
}

/// A vertical viridis colour bar over [0, vmax] with its label.
pub fn colour_bar(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    vmax: f64,
    label: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut cb = ChartBuilder::on(area)
        .margin_top(30)
        .margin_bottom(30)
        .margin_right(50)
        .y_label_area_size(0)
        .right_y_label_area_size(40)
        .build_cartesian_2d(0.0..1.0, 0.0..vmax)?;
    cb.configure_mesh().disable_x_mesh().disable_x_axis().disable_y_mesh().y_desc(label).label_style(("sans-serif", 12)).draw()?;
    let steps = 100;
    cb.draw_series((0..steps).map(|k| {
        let (a, b) = (vmax * k as f64 / steps as f64, vmax * (k + 1) as f64 / steps as f64);
        Rectangle::new([(0.0, a), (1.0, b)], ViridisRGB::get_color_normalized(0.5 * (a + b), 0.0, vmax).filled())
    }))?;
    Ok(())
}

/// Hillshade 0..1 of a north-up grid (rows along `dy`, negative for a north-up
/// raster): the cosine between the surface normal and a sun at azimuth 315 degrees
/// (the north-west), 45 degrees up, stretched over the grid's range for contrast.
pub fn hillshade(z: &[f64], w: usize, h: usize, dx: f64, dy: f64) -> Vec<f64> {
    let (az, alt) = (315f64.to_radians(), 45f64.to_radians());
    let sun = [az.sin() * alt.cos(), az.cos() * alt.cos(), alt.sin()];
    let at = |c: usize, r: usize| z[r * w + c];
    let mut out = vec![0.0; w * h];
    for r in 0..h {
        for c in 0..w {
            let (a, b) = (c.saturating_sub(1), (c + 1).min(w - 1));
            let gx = (at(b, r) - at(a, r)) / ((b - a).max(1) as f64 * dx);
            // Northward gradient: dy < 0 turns the row difference round.
            let (a, b) = (r.saturating_sub(1), (r + 1).min(h - 1));
            let gy = (at(c, b) - at(c, a)) / ((b - a).max(1) as f64 * dy);
            let l = (1.0 + gx * gx + gy * gy).sqrt();
            out[r * w + c] = ((-gx * sun[0] - gy * sun[1] + sun[2]) / l).max(0.0);
        }
    }
    let (lo, hi) = out.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if hi > lo {
        out.iter_mut().for_each(|v| *v = (*v - lo) / (hi - lo));
    }
    out
}

/// The segments where `values` (cell centres `xs` x `ys`, row-major) crosses `level`:
/// marching squares, linear along each edge.
pub fn contour(values: &[f64], xs: &[f64], ys: &[f64], level: f64) -> Vec<[(f64, f64); 2]> {
    let w = xs.len();
    let mut segments = Vec::new();
    for r in 0..ys.len().saturating_sub(1) {
        for c in 0..w.saturating_sub(1) {
            // Corners in order round the square: (r,c) (r,c+1) (r+1,c+1) (r+1,c).
            let corners = [(r, c), (r, c + 1), (r + 1, c + 1), (r + 1, c)];
            let v: Vec<f64> = corners.iter().map(|&(r, c)| values[r * w + c]).collect();
            let mut crossings = Vec::new();
            for k in 0..4 {
                let (a, b) = (v[k], v[(k + 1) % 4]);
                if (a >= level) != (b >= level) {
                    let t = (level - a) / (b - a);
                    let ((ra, ca), (rb, cb)) = (corners[k], corners[(k + 1) % 4]);
                    crossings.push((xs[ca] + t * (xs[cb] - xs[ca]), ys[ra] + t * (ys[rb] - ys[ra])));
                }
            }
            for pair in crossings.chunks_exact(2) {
                segments.push([pair[0], pair[1]]);
            }
        }
    }
    segments
}

/// The probability levels `plot` draws contours at.
pub const CONTOURS: [f64; 3] = [0.05, 0.5, 0.95];

/// An ensemble output's `members_finished`, as text for a title.
pub fn members_finished(file: &netcdf::File) -> Option<String> {
    file.attribute("members_finished").and_then(|a| a.value().ok()).map(|v| match v {
        netcdf::AttributeValue::Longlong(n) => n.to_string(),
        netcdf::AttributeValue::Int(n) => n.to_string(),
        _ => "?".into(),
    })
}

/// `roc.png` in `out_dir`, when the ensemble output holds a scored footprint.
pub fn plot_roc(file: &netcdf::File, out_dir: &Path) -> Result<Option<PathBuf>> {
    let curves = roc_curves(file)?;
    if curves.is_empty() {
        return Ok(None);
    }
    let roc = out_dir.join("roc.png");
    crate::output::files::produce(&roc, |tmp| draw_roc(tmp, &curves))?;
    Ok(Some(roc))
}

/// A scored footprint's ROC: what it scores ("P(field > t) against the observed ..."),
/// its false- and true-positive rates, its AUROC.
pub struct RocCurve {
    pub of: String,
    pub fpr: Vec<f64>,
    pub tpr: Vec<f64>,
    pub auroc: f64,
}

/// The ROC curves an ensemble output holds: the impact area's, the deposit's.
pub fn roc_curves(file: &netcdf::File) -> Result<Vec<RocCurve>> {
    let mut curves = Vec::new();
    for (prefix, what) in [("", "impact area"), ("deposit_", "deposit")] {
        let (Some(f), Some(t)) =
            (file.variable(&format!("{prefix}roc_false_positive_rate")), file.variable(&format!("{prefix}roc_true_positive_rate")))
        else {
            continue;
        };
        let auroc: f64 =
            file.attribute(&format!("{prefix}auroc")).and_then(|a| a.value().ok()).and_then(|v| v.try_into().ok()).unwrap_or(f64::NAN);
        let of = crate::output::netcdf::text_attribute(file, &format!("{prefix}auroc_of")).unwrap_or_default();
        curves.push(RocCurve { of: format!("{of} against the observed {what}"), fpr: f.get_values(..)?, tpr: t.get_values(..)?, auroc });
    }
    Ok(curves)
}

pub fn draw_roc(path: &Path, curves: &[RocCurve]) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, (760, 760)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("ROC against the observed footprints", ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
    chart.configure_mesh().x_desc("false-positive rate").y_desc("true-positive rate").label_style(("sans-serif", 13)).draw()?;
    chart.draw_series(LineSeries::new([(0.0, 0.0), (1.0, 1.0)], BLACK.mix(0.4).stroke_width(1)))?;
    for (k, c) in curves.iter().enumerate() {
        let colour = [BLUE, RGBColor(214, 39, 40)][k % 2];
        chart
            .draw_series(LineSeries::new(c.fpr.iter().copied().zip(c.tpr.iter().copied()), colour.stroke_width(2)))?
            .label(format!("{}: AUROC {:.3}", c.of, c.auroc))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        chart.draw_series(c.fpr.iter().zip(&c.tpr).map(|(&x, &y)| Circle::new((x, y), 3, colour.filled())))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()?;
    root.present()?;
    Ok(())
}
