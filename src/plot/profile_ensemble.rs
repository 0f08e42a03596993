//! `runout plot` of a 2D ensemble output (`runout ensemble` on a profile): its
//! exceedance probabilities along the profile, under the bed they lie on.
//!
//! - `probability.png`: the bed elevation, then every P(field > threshold) against the
//!   distance along the profile, with the 5, 50 and 95 % levels and the observed
//!   impact area and deposit (when the ensemble was scored) shaded;
//! - `roc.png` when it was scored (`draw::plot_roc`).

use super::draw::{members_finished, plot_roc, CONTOURS};
use crate::output::netcdf::{text_attribute, variable_text_attribute};
use anyhow::{Context, Result};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Whether `nc` is a 2D ensemble output: exceedance probabilities along `distance`.
pub fn is_profile_ensemble(nc: &Path) -> bool {
    netcdf::open(nc).ok().is_some_and(|f| {
        f.dimension("distance").is_some()
            && crate::ensemble::FIELDS.iter().any(|(field, _)| f.variable(&format!("{field}_exceedance_probability")).is_some())
    })
}

/// One probability curve: its label and its values along the profile.
type Curve = (String, Vec<f64>);

pub fn plot(nc: &Path, out_dir: &Path) -> Result<Vec<PathBuf>> {
    let file = netcdf::open(nc).with_context(|| format!("cannot open {}", nc.display()))?;
    let get = |name: &str| -> Result<Vec<f64>> {
        file.variable(name).with_context(|| format!("{} has no `{name}`", nc.display()))?.get_values(..).map_err(Into::into)
    };
    let distance = get("distance")?;
    let bed = get("bed_elevation")?;
    let mut curves: Vec<Curve> = Vec::new();
    for (field, _) in crate::ensemble::FIELDS {
        let (Some(p), Some(t)) = (file.variable(&format!("{field}_exceedance_probability")), file.variable(&format!("threshold_{field}")))
        else {
            continue;
        };
        let units = variable_text_attribute(&t, "units").unwrap_or_default();
        for (k, th) in t.get_values::<f64, _>(..)?.iter().enumerate() {
            curves.push((format!("P({field} > {th} {units})"), p.get_values((k, ..))?));
        }
    }
    let band = |name: &str| -> Result<Option<Vec<bool>>> {
        Ok(file.variable(name).map(|v| v.get_values::<i32, _>(..)).transpose()?.map(|v| v.iter().map(|&o| o == 1).collect()))
    };
    let observed = [("observed impact area", band("observed_footprint")?), ("observed deposit", band("observed_deposit")?)];
    let members = members_finished(&file);
    let title = format!(
        "{}: exceedance probability along the profile over {} members",
        text_attribute(&file, "title").unwrap_or_default().trim_start_matches("runout ensemble: "),
        members.unwrap_or_default()
    );
    let path = out_dir.join("probability.png");
    crate::output::files::produce(&path, |tmp| draw(tmp, &title, &distance, &bed, &curves, &observed))?;
    let mut written = vec![path];
    written.extend(plot_roc(&file, out_dir)?);
    Ok(written)
}

/// The stretches of adjacent bins where `inside` holds, as [from, to] in distance.
fn stretches(distance: &[f64], inside: &[bool]) -> Vec<(f64, f64)> {
    let half = if distance.len() > 1 { 0.5 * (distance[1] - distance[0]) } else { 0.5 };
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<f64> = None;
    for (k, (&x, &i)) in distance.iter().zip(inside).enumerate() {
        match (open, i) {
            (None, true) => open = Some(x - half),
            (Some(a), false) => {
                out.push((a, distance[k - 1] + half));
                open = None;
            }
            _ => {}
        }
    }
    if let (Some(a), Some(&x)) = (open, distance.last()) {
        out.push((a, x + half));
    }
    out
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn draw(
    path: &Path,
    title: &str,
    distance: &[f64],
    bed: &[f64],
    curves: &[Curve],
    observed: &[(&str, Option<Vec<bool>>)],
) -> Result<(), Box<dyn std::error::Error>> {
    let (width, height) = (1400u32, 900u32);
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (head, body) = root.split_vertically(40);
    head.titled(title, ("sans-serif", 20))?;
    let (top, bottom) = body.split_vertically(300);
    let (x0, x1) = (distance.first().copied().unwrap_or(0.0), distance.last().copied().unwrap_or(1.0));
    let finite = bed.iter().copied().filter(|z| z.is_finite());
    let (z0, z1) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| (a.min(z), b.max(z)));
    let (z0, z1) = if z0 < z1 { (z0 - 0.05 * (z1 - z0), z1 + 0.05 * (z1 - z0)) } else { (0.0, 1.0) };
    let shades = [RGBColor(150, 150, 150).mix(0.25), RGBColor(230, 150, 40).mix(0.3)];
    let mut chart = ChartBuilder::on(&top).margin(10).x_label_area_size(30).y_label_area_size(70).build_cartesian_2d(x0..x1, z0..z1)?;
    chart.configure_mesh().y_desc("bed elevation (m)").label_style(("sans-serif", 13)).draw()?;
    for ((_, inside), shade) in observed.iter().zip(shades) {
        for (a, b) in inside.as_deref().map(|i| stretches(distance, i)).unwrap_or_default() {
            chart.draw_series(std::iter::once(Rectangle::new([(a, z0), (b, z1)], shade.filled())))?;
        }
    }
    let line = distance.iter().copied().zip(bed.iter().copied()).filter(|(_, z)| z.is_finite());
    chart.draw_series(LineSeries::new(line, BLACK.stroke_width(2)))?;
    let mut chart =
        ChartBuilder::on(&bottom).margin(10).x_label_area_size(40).y_label_area_size(70).build_cartesian_2d(x0..x1, 0.0..1.02)?;
    chart
        .configure_mesh()
        .x_desc("distance along the profile (m)")
        .y_desc("exceedance probability")
        .label_style(("sans-serif", 13))
        .draw()?;
    for ((name, inside), shade) in observed.iter().zip(shades) {
        let Some(inside) = inside else { continue };
        for (k, (a, b)) in stretches(distance, inside).into_iter().enumerate() {
            let s = chart.draw_series(std::iter::once(Rectangle::new([(a, 0.0), (b, 1.02)], shade.filled())))?;
            if k == 0 {
                s.label(*name).legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], shade.filled()));
            }
        }
    }
    for level in CONTOURS {
        chart.draw_series(LineSeries::new([(x0, level), (x1, level)], BLACK.mix(0.35).stroke_width(1)))?;
    }
    for (k, (label, p)) in curves.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        // Segment by segment: a 2 px polyline's mitred joins spike at the sharp turns of
        // a noisy curve.
        let points: Vec<(f64, f64)> = distance.iter().copied().zip(p.iter().copied()).collect();
        chart
            .draw_series(points.windows(2).map(|w| PathElement::new(vec![w[0], w[1]], colour.stroke_width(2))))?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    // Upstream every member flows (P = 1) and none deposits (P = 0): the middle is free.
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::MiddleLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stretches_of_adjacent_bins() {
        let d = [5.0, 15.0, 25.0, 35.0, 45.0];
        assert_eq!(stretches(&d, &[false, true, true, false, true]), vec![(10.0, 30.0), (40.0, 50.0)]);
        assert_eq!(stretches(&d, &[false; 5]), vec![]);
    }
}
