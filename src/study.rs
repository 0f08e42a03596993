//! `runout study SCENE --dx A,B,C [--rtol ...] [--compression ...] [--h-factor ...]
//! [--cfl ...] [--source ...] [--vary KEY=A,B ...]`: what accuracy costs in time. Runs
//! the scene at every combination of the settings (in this process, one after another,
//! so the wall times compare), measures the error against the reference the scene names
//! in `[reference]` (see `reference`), and writes a table (`study.csv`) and a log-log
//! plot of error against wall time (`study.png`). The settings on the Pareto front (no
//! faster run is more accurate) are marked: they give the best accuracy per second.
//!
//! A PPE solve stops at rtol or at the compression target (solver.compression),
//! whichever it meets first, and the default target ends most solves before any rtol
//! matters. So an rtol axis without a compression axis turns the compression stop off,
//! and every row says what stopped its solves (PETSc's converged reasons, counted; a
//! "warm start" is a solve the previous pressures already satisfied).

use crate::reference::{self, Measured};
use crate::scene::Scene;
use crate::simulation::Simulation;
use anyhow::{bail, Context, Result};
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Clone, Serialize)]
pub struct StudyRow {
    pub dx: f64,
    pub h_factor: f64,
    pub rtol: f64,
    /// solver.compression (0: off, rtol alone stops the solve).
    pub compression: f64,
    /// What ended the run's PPE solves: "rtol 100%", "compression 97% rtol 3%", ...
    pub stopped_by: String,
    /// The values of the `--vary` keys, in their order.
    pub varied: Vec<String>,
    /// time.cfl of the adaptive step.
    pub cfl: f64,
    /// pressure.source of the PPE (the paper's: density_invariant).
    pub source: String,
    pub fluid: usize,
    pub steps: u64,
    pub ppe_iterations_mean: f64,
    /// Layout, solver setup and every step, s.
    pub wall_s: f64,
    pub error: f64,
    /// On the Pareto front of error against wall time.
    pub best: bool,
}

pub struct Study {
    pub scene: String,
    pub measure: String,
    /// The `--vary` keys (the columns after the fixed ones).
    pub varied_keys: Vec<String>,
    /// The note on what stops the solves (printed above the table).
    pub stop_note: String,
    pub rows: Vec<StudyRow>,
}

/// The settings a study varies; an empty list means the scene's value.
#[derive(Debug, Clone, Default)]
pub struct Axes {
    pub dx: Vec<f64>,
    pub rtol: Vec<f64>,
    pub compression: Vec<f64>,
    pub h_factor: Vec<f64>,
    pub cfl: Vec<f64>,
    pub source: Vec<String>,
    /// Any scene keys, each with its values as `--set` takes them.
    pub vary: Vec<(String, Vec<String>)>,
}

/// `KEY=A,B,C` of `--vary`.
pub fn parse_vary(text: &str) -> Result<(String, Vec<String>), String> {
    let (key, values) = text.split_once('=').ok_or_else(|| format!("--vary {text:?}: expected KEY=VALUE,VALUE,..."))?;
    let values: Vec<String> = values.split(',').map(|v| v.trim().to_string()).filter(|v| !v.is_empty()).collect();
    if key.trim().is_empty() || values.is_empty() {
        return Err(format!("--vary {text:?}: expected KEY=VALUE,VALUE,..."));
    }
    Ok((key.trim().to_string(), values))
}

/// "rtol 97% compression 3%" from PETSc's converged reasons counted over a run ("warm
/// start": the previous step's pressures met the target, so no iteration ran).
fn stops_text(stops: &std::collections::BTreeMap<String, u64>, compression: f64) -> String {
    let total: u64 = stops.values().sum();
    if total == 0 {
        return "no solves".into();
    }
    let mut named: Vec<(String, u64)> = Vec::new();
    for (reason, &n) in stops {
        let name = if reason.contains("warm start") {
            // runout's own check: the previous pressures already met the target.
            "warm start".to_string()
        } else if reason.starts_with("CONVERGED_RTOL") {
            "rtol".to_string()
        } else if reason.starts_with("CONVERGED_ATOL") {
            // The compression target is the solve's atol when it is set.
            if compression > 0.0 { "compression" } else { "atol" }.to_string()
        } else {
            reason.to_lowercase()
        };
        match named.iter_mut().find(|(k, _)| *k == name) {
            Some((_, m)) => *m += n,
            None => named.push((name, n)),
        }
    }
    named.sort_by_key(|(_, n)| std::cmp::Reverse(*n));
    named.iter().map(|(k, n)| format!("{k} {:.0}%", 100.0 * *n as f64 / total as f64)).collect::<Vec<_>>().join(" ")
}

/// Refuses a scene without a `[reference]`: there is nothing to measure the error against.
pub fn require_reference(path: &Path, scene: &Scene) -> Result<crate::scene::ReferenceSpec> {
    match &scene.reference {
        Some(spec) => Ok(spec.clone()),
        None => bail!("{} names no [reference] (kind = \"martin_moyce_front\", \"poiseuille_startup\" or \"bingham_poiseuille\"), so there is nothing to measure the error against", path.display()),
    }
}

/// Runs every combination of `axes`.
pub fn run(path: &Path, axes: &Axes, progress: bool) -> Result<Study> {
    let base = Scene::from_file(path)?;
    let spec = require_reference(path, &base)?;
    let data = match &spec.data_path {
        Some(p) => Some(reference::read_xy_csv(p).map_err(anyhow::Error::msg).context("reference.data")?),
        None => None,
    };
    let fmt = |v: &[f64]| v.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>();
    let sources: Vec<String> = axes.source.iter().map(|s| format!("{s:?}")).collect();
    // The axes as `--set` keys, outermost first; dx innermost, so each line of the
    // plot runs through its resolutions.
    let mut keyed: Vec<(String, Vec<String>)> = vec![
        ("pressure.source".into(), sources),
        ("time.cfl".into(), fmt(&axes.cfl)),
        ("resolution.h_factor".into(), fmt(&axes.h_factor)),
        ("solver.compression".into(), fmt(&axes.compression)),
        ("solver.rtol".into(), fmt(&axes.rtol)),
    ];
    keyed.extend(axes.vary.iter().cloned());
    keyed.push(("resolution.dx".into(), fmt(&axes.dx)));
    let rtol_alone = !axes.rtol.is_empty() && axes.compression.is_empty();
    let stop_note = if rtol_alone {
        "the compression stop is off (solver.compression = 0), so rtol stops each solve".to_string()
    } else if axes.compression.is_empty() {
        format!("solves stop at rtol or at the scene's compression target ({:e}), whichever comes first", base.solver.compression)
    } else {
        "solves stop at rtol or at the compression target, whichever comes first".to_string()
    };
    let mut combinations: Vec<Vec<String>> = vec![Vec::new()];
    for (key, values) in keyed.iter().filter(|(_, v)| !v.is_empty()) {
        combinations =
            combinations.into_iter().flat_map(|c| values.iter().map(move |v| [c.clone(), vec![format!("{key}={v}")]].concat())).collect();
    }
    if rtol_alone {
        combinations.iter_mut().for_each(|sets| sets.push("solver.compression=0".into()));
    }
    // Every combination is read before the first run: a bad value is refused at once.
    let scenes = combinations.into_iter().map(|sets| Ok((Scene::from_file_with(path, &sets)?.0, sets))).collect::<Result<Vec<_>>>()?;
    let mut rows = Vec::new();
    let mut what = String::new();
    for (scene, sets) in scenes {
        let label = if sets.is_empty() { "the scene as it is".to_string() } else { sets.join(", ") };
        if progress {
            crate::errln!("study: {label}");
        }
        let varied = axes
            .vary
            .iter()
            .map(|(key, _)| sets.iter().rev().find_map(|s| s.strip_prefix(&format!("{key}="))).unwrap_or_default().to_string())
            .collect();
        let (dx, h, rtol, compression, cfl) =
            (scene.resolution.dx, scene.resolution.h_factor, scene.solver.rtol, scene.solver.compression, scene.cfl());
        let source = serde_json::to_value(scene.pressure.source)?.as_str().unwrap_or_default().to_string();
        let started = Instant::now();
        let mut sim = Simulation::<2>::new(scene)?;
        let Measured { error, what: w, .. } =
            reference::measure(&mut sim, spec.kind, data.as_deref()).with_context(|| format!("the run at {label}"))?;
        let wall_s = started.elapsed().as_secs_f64();
        what = w;
        let its = sim.ppe_iterations_total as f64 / sim.step.max(1) as f64;
        rows.push(StudyRow {
            dx,
            h_factor: h,
            rtol,
            compression,
            stopped_by: stops_text(&sim.ppe_stops, compression),
            varied,
            cfl,
            source,
            fluid: sim.particles.n_fluid,
            steps: sim.step,
            ppe_iterations_mean: its,
            wall_s,
            error,
            best: false,
        });
    }
    mark_pareto(&mut rows);
    Ok(Study { scene: base.name, measure: what, varied_keys: axes.vary.iter().map(|(k, _)| k.clone()).collect(), stop_note, rows })
}

/// A slower run is on the front only when its error is below every faster one's by
/// more than this share: runs whose solves differ only in their last digits (rtol 1e-2
/// against 1e-8 on a steady flow: 2.4900 % against 2.4899 %) are the same answer.
const PARETO_MARGIN: f64 = 0.01;

/// Marks the rows no faster row beats on error (within `PARETO_MARGIN`).
fn mark_pareto(rows: &mut [StudyRow]) {
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by(|&a, &b| rows[a].wall_s.total_cmp(&rows[b].wall_s));
    let mut best = f64::INFINITY;
    for k in order {
        if rows[k].error < best * (1.0 - PARETO_MARGIN) {
            best = rows[k].error;
            rows[k].best = true;
        }
    }
}

pub fn table(study: &Study) -> String {
    let mut out = format!("{}: error = {}; * = Pareto front (no faster run is as accurate, to 1 %)\n", study.scene, study.measure);
    out.push_str(&format!("PPE: {}; \"stopped by\" counts what ended the solves\n", study.stop_note));
    let width = |k: &String| k.len().max(8);
    let varied_head: String = study.varied_keys.iter().map(|k| format!(" {:>w$}", k, w = width(k))).collect();
    out.push_str(&format!(
        "{:>10} {:>5} {:>8} {:>8} {:>5} {:>17}{} {:>7} {:>6} {:>7} {:>33} {:>9} {:>9}\n",
        "dx (m)", "h/dx", "rtol", "compr.", "cfl", "source", varied_head, "fluid", "steps", "PPE it", "stopped by", "wall (s)", "error"
    ));
    for r in &study.rows {
        let varied: String = study.varied_keys.iter().zip(&r.varied).map(|(k, v)| format!(" {:>w$}", v, w = width(k))).collect();
        let compression = if r.compression > 0.0 { format!("{:.0e}", r.compression) } else { "off".into() };
        out.push_str(&format!(
            "{:>10} {:>5} {:>8.0e} {:>8} {:>5} {:>17}{} {:>7} {:>6} {:>7.1} {:>33} {:>9.2} {:>8.2}%{}\n",
            r.dx,
            r.h_factor,
            r.rtol,
            compression,
            r.cfl,
            r.source,
            varied,
            r.fluid,
            r.steps,
            r.ppe_iterations_mean,
            r.stopped_by,
            r.wall_s,
            100.0 * r.error,
            if r.best { " *" } else { "" }
        ));
    }
    out
}

/// Writes study.csv and study.png into `dir`; returns their paths.
/// The files `write` puts in its folder.
pub const FILES: [&str; 2] = ["study.csv", "study.png"];

/// Writes study.csv and study.png into `dir` (claimed by the caller), each whole.
pub fn write(study: &Study, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let csv = dir.join("study.csv");
    let mut text = format!(
        "# runout study of {}: error = {}\n# PPE: {}\ndx_m,h_factor,rtol,fluid,steps,ppe_iterations_mean,wall_s,error,pareto,cfl,source,compression,stopped_by{}\n",
        study.scene,
        study.measure,
        study.stop_note,
        study.varied_keys.iter().map(|k| format!(",{k}")).collect::<String>()
    );
    for r in &study.rows {
        text.push_str(&format!(
            "{},{},{:e},{},{},{:.2},{:.3},{:.5},{},{},{},{:e},{}{}\n",
            r.dx,
            r.h_factor,
            r.rtol,
            r.fluid,
            r.steps,
            r.ppe_iterations_mean,
            r.wall_s,
            r.error,
            r.best,
            r.cfl,
            r.source,
            r.compression,
            r.stopped_by,
            r.varied.iter().map(|v| format!(",{v}")).collect::<String>()
        ));
    }
    crate::output::files::write_atomic(&csv, text.as_bytes()).with_context(|| format!("cannot write {}", csv.display()))?;
    let png = dir.join("study.png");
    crate::plot::draw::register_font()?;
    crate::output::files::produce(&png, |tmp| draw(study, tmp))?;
    Ok(vec![csv, png])
}

fn draw(study: &Study, path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let rows = &study.rows;
    let (t0, t1) = rows.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(r.wall_s), b.max(r.wall_s)));
    let (e0, e1) = rows.iter().filter(|r| r.error > 0.0).fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(r.error), b.max(r.error)));
    let root = BitMapBackend::new(path, (900, 620)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{}: error against wall time", study.scene), ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((t0 / 1.5..t1 * 1.5).log_scale(), (e0 / 1.5..e1 * 1.5).log_scale())?;
    // Log-axis ticks are products like 0.1 * 3 = 0.30000000000000004: print them short.
    let tick = |v: &f64| format!("{}", (v * 1e6).round() / 1e6);
    chart
        .configure_mesh()
        .x_desc("wall time (s)")
        .y_desc(study.measure.as_str())
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .draw()?;
    // One line per setting other than dx, through its dx values, in the order run.
    let key = |r: &StudyRow| {
        let mut k = format!("h/dx = {}, rtol = {:.0e}", r.h_factor, r.rtol);
        if r.compression > 0.0 {
            k.push_str(&format!(", compr. {:.0e}", r.compression));
        }
        k.push_str(&format!(", cfl = {}, {}", r.cfl, r.source));
        for (name, v) in study.varied_keys.iter().zip(&r.varied) {
            k.push_str(&format!(", {name} = {v}"));
        }
        k
    };
    let mut series: Vec<String> = Vec::new();
    for r in rows {
        if !series.contains(&key(r)) {
            series.push(key(r));
        }
    }
    for (k, s) in series.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let mut pts: Vec<&StudyRow> = rows.iter().filter(|r| key(r) == *s && r.error > 0.0).collect();
        pts.sort_by(|a, b| b.dx.total_cmp(&a.dx));
        chart
            .draw_series(LineSeries::new(pts.iter().map(|r| (r.wall_s, r.error)), colour.stroke_width(2)))?
            .label(s.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        chart.draw_series(pts.iter().map(|r| {
            let style = if r.best { colour.filled() } else { colour.stroke_width(2) };
            EmptyElement::at((r.wall_s, r.error))
                + Circle::new((0, 0), 6, style)
                + Text::new(format!("dx {}", r.dx), (8, -12), ("sans-serif", 12))
        }))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 13))
        .draw()?;
    root.present()?;
    Ok(())
}

/// `runout study`'s command line.
#[derive(Debug, clap::Args)]
pub struct StudyArgs {
    /// Scene file (TOML) with a [reference].
    pub scene: PathBuf,
    /// Particle spacings (m).
    #[arg(long, value_delimiter = ',')]
    pub dx: Vec<f64>,
    /// PPE relative tolerances (solver.rtol). Without --compression the compression stop
    /// is turned off, so that rtol is what stops each solve.
    #[arg(long, value_delimiter = ',')]
    pub rtol: Vec<f64>,
    /// PPE compression targets (solver.compression: the rms density change a solve may
    /// leave per step; 0 turns the stop off).
    #[arg(long, value_delimiter = ',')]
    pub compression: Vec<f64>,
    /// Smoothing lengths h/dx.
    #[arg(long = "h-factor", value_delimiter = ',')]
    pub h_factor: Vec<f64>,
    /// CFL numbers of the adaptive step (time.cfl).
    #[arg(long, value_delimiter = ',')]
    pub cfl: Vec<f64>,
    /// PPE source terms (pressure.source): density_invariant (the paper's),
    /// divergence_free, mixed.
    #[arg(long, value_delimiter = ',')]
    pub source: Vec<String>,
    /// Any other scene key as an axis, KEY=A,B,C with values as --set takes them
    /// (repeatable), e.g. --vary walls.repulsion=true,false or
    /// --vary free_surface.condition=robin,dirichlet.
    #[arg(long, value_name = "KEY=A,B", value_parser = parse_vary)]
    pub vary: Vec<(String, Vec<String>)>,
    /// Folder for study.csv and study.png (default: study_<scene name>, made a safe
    /// file name).
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Overwrite study.csv and study.png when the folder holds them.
    #[arg(long)]
    pub force: bool,
    /// PETSc options for every run, after `--`.
    #[arg(last = true, value_name = "PETSC_OPTIONS")]
    pub petsc: Vec<String>,
}

/// `runout study`: runs the command; the exit code says whether it succeeded.
pub fn command(args: StudyArgs) -> anyhow::Result<std::process::ExitCode> {
    use std::process::ExitCode;
    let StudyArgs { scene, dx, rtol, compression, h_factor, cfl, source, vary, dir, force, petsc } = args;
    // The folder is claimed before any run: a name from the scene is made safe.
    let base = Scene::from_file(&scene)?;
    require_reference(&scene, &base)?;
    let dir = dir.unwrap_or_else(|| PathBuf::from(format!("study_{}", crate::output::files::safe_file_name(&base.name))));
    let claim = crate::output::files::OutputDir::claim(&dir, "study folder", &FILES, &[], force)?;
    crate::petsc::initialize(&petsc)?;
    let study = run(&scene, &Axes { dx, rtol, compression, h_factor, cfl, source, vary }, true);
    crate::petsc::finalize()?;
    let study = study?;
    crate::out!("{}", table(&study));
    for path in write(&study, &claim.path)? {
        crate::outln!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(wall_s: f64, error: f64) -> StudyRow {
        StudyRow {
            dx: 0.01,
            h_factor: 2.0,
            rtol: 1e-8,
            compression: 0.0,
            stopped_by: String::new(),
            varied: Vec::new(),
            cfl: 0.1,
            source: "mixed".into(),
            fluid: 1,
            steps: 1,
            ppe_iterations_mean: 0.0,
            wall_s,
            error,
            best: false,
        }
    }

    #[test]
    fn the_front_skips_slower_runs_that_are_the_same_answer() {
        let mut rows = vec![row(3.0, 0.05), row(1.0, 0.1), row(2.0, 0.0999), row(4.0, 0.06)];
        mark_pareto(&mut rows);
        let marked: Vec<bool> = rows.iter().map(|r| r.best).collect();
        assert_eq!(marked, [true, true, false, false]);
    }

    #[test]
    fn stops_name_the_criterion() {
        let stops =
            [("CONVERGED_ATOL".to_string(), 3u64), ("CONVERGED_RTOL".to_string(), 1), ("CONVERGED_ATOL (warm start)".to_string(), 4)];
        let stops: std::collections::BTreeMap<String, u64> = stops.into_iter().collect();
        assert_eq!(stops_text(&stops, 1e-6), "warm start 50% compression 38% rtol 12%");
        assert_eq!(stops_text(&stops, 0.0), "warm start 50% atol 38% rtol 12%");
    }
}
