//! Sensitivity sweeps: the base scene and one-at-a-time variants that scale named
//! parameters by factors (`--vary cohesion,friction=x0.5,x2`), run as separate
//! processes (PETSc is one per process) up to `jobs` at a time, compared by run-out
//! like the seed paper's Table 3.

use crate::children::Ended;
use crate::run::{child_run, read_summary};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// One `--vary` argument: parameters scaled together by each factor in turn.
#[derive(Debug, Clone, PartialEq)]
pub struct Variation {
    pub names: Vec<String>,
    pub factors: Vec<f64>,
}

impl Variation {
    /// Parses "viscosity=x0.2,x5" or "cohesion,friction=x0.5,x2".
    pub fn parse(spec: &str) -> Result<Variation> {
        let (names, factors) =
            spec.split_once('=').with_context(|| format!("--vary {spec:?}: expected NAMES=xF,xF (e.g. viscosity=x0.2,x5)"))?;
        let names: Vec<String> = names.split(',').map(|n| n.trim().to_string()).filter(|n| !n.is_empty()).collect();
        if names.is_empty() {
            bail!("--vary {spec:?}: no parameter named before '='");
        }
        for (k, n) in names.iter().enumerate() {
            if names[..k].contains(n) {
                bail!("--vary {spec:?}: {n} is named twice; each parameter once per variant (the factors would multiply)");
            }
            if !PARAMETERS.iter().any(|(p, _)| p == n) {
                bail!(
                    "--vary {spec:?}: unknown parameter {n:?}; known: {}",
                    PARAMETERS.iter().map(|(p, _)| *p).collect::<Vec<_>>().join(", ")
                );
            }
        }
        let factors = factors
            .split(',')
            .map(|f| {
                let f = f.trim();
                let v = f.strip_prefix('x').unwrap_or(f).parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0);
                v.with_context(|| format!("--vary {spec:?}: factor {f:?} is not a positive number like x0.5"))
            })
            .collect::<Result<Vec<f64>>>()?;
        if factors.is_empty() {
            bail!("--vary {spec:?}: no factor after '='");
        }
        Ok(Variation { names, factors })
    }
}

/// Sweepable parameters and where they live in a scene (first path that exists).
const PARAMETERS: [(&str, &[&str]); 5] = [
    ("viscosity", &["fluid.rheology.viscosity", "fluid.viscosity"]),
    ("cohesion", &["fluid.rheology.cohesion"]),
    ("friction", &["fluid.rheology.friction_deg"]),
    ("yield_stress", &["fluid.rheology.yield_stress"]),
    ("density", &["fluid.density"]),
];

fn scale(doc: &mut toml::Value, name: &str, factor: f64) -> Result<()> {
    let paths = PARAMETERS.iter().find(|(p, _)| *p == name).unwrap().1;
    for path in paths {
        let keys: Vec<&str> = path.split('.').collect();
        if keys.iter().try_fold(&*doc, |n, k| n.get(k)).is_none() {
            continue;
        }
        let node = keys.iter().fold(&mut *doc, |n, k| n.get_mut(k).expect("checked above"));
        let v = node.as_float().or_else(|| node.as_integer().map(|i| i as f64)).with_context(|| format!("{path} is not a number"))?;
        *node = toml::Value::Float(v * factor);
        return Ok(());
    }
    bail!("the scene has no {name} to vary (looked for {})", paths.join(", "))
}

/// One run of the sweep and its outcome.
#[derive(Debug, Clone)]
pub struct SweepRow {
    pub label: String,
    pub runout_m: Option<f64>,
    /// How far the toe moved (the summary's toe_travel_m): the run-out distance the
    /// change is measured on.
    pub travel_m: Option<f64>,
    pub wall_s: f64,
    pub error: Option<String>,
    /// The figures are a DEM run's: the farthest reach and the mass centre's travel.
    pub over_dem: bool,
}

/// Runs the base scene and every variant; returns the base first.
/// `dx`, when given, replaces the scene's resolution in every run (a coarse sweep).
pub fn run(scene: &Path, variations: &[Variation], jobs: usize, dx: Option<f64>, petsc: &[String]) -> Result<Vec<SweepRow>> {
    let text = std::fs::read_to_string(scene).with_context(|| format!("cannot read {}", scene.display()))?;
    let mut doc: toml::Value = toml::from_str(&text).with_context(|| format!("{} is not valid TOML", scene.display()))?;
    // Variant files live elsewhere: every file the scene names becomes an absolute path
    // (a bare scene name's folder is the current one).
    let folder = scene.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let base_dir = folder.canonicalize().with_context(|| format!("cannot resolve the folder of {}", scene.display()))?;
    crate::scene::absolute_paths(&mut doc, &base_dir);
    if let Some(dx) = dx {
        if !(dx.is_finite() && dx > 0.0) {
            bail!("--dx must be a positive length in m, got {dx}");
        }
        match doc.get_mut("resolution").and_then(|r| r.as_table_mut()) {
            Some(r) => {
                r.insert("dx".into(), toml::Value::Float(dx));
            }
            None => bail!("the scene has no [resolution] table"),
        }
    }
    let mut variants = vec![("base".to_string(), doc.clone())];
    for v in variations {
        for &f in &v.factors {
            let mut d = doc.clone();
            for n in &v.names {
                scale(&mut d, n, f)?;
            }
            variants.push((format!("{} x{f}", v.names.join("+")), d));
        }
    }
    let dir = std::env::temp_dir().join(format!("runout-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut rows: Vec<Option<SweepRow>> = vec![None; variants.len()];
    crate::children::run(
        (0..variants.len()).collect(),
        jobs,
        |k| {
            let scene_path = dir.join(format!("variant{k}.toml"));
            std::fs::write(&scene_path, toml::to_string(&variants[k].1)?)?;
            let mut c = child_run(&scene_path, &dir.join(format!("variant{k}.json")), &[], petsc)?;
            c.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped());
            Ok(c)
        },
        |k, ended| {
            let label = variants[k].0.clone();
            let Ended { status, wall_s, mut child } = match ended {
                Ok(e) => e,
                Err(e) => {
                    let error = Some(format!("cannot start a sweep run: {e:#}"));
                    rows[k] = Some(SweepRow { label, runout_m: None, travel_m: None, wall_s: 0.0, error, over_dem: false });
                    return Ok(());
                }
            };
            let summary = read_summary(&dir.join(format!("variant{k}.json")));
            let mut error = summary.as_ref().and_then(|s| s["error"].as_str().map(String::from));
            if !status.success() && error.is_none() {
                let mut msg = String::new();
                if let Some(mut e) = child.stderr.take() {
                    use std::io::Read;
                    let _ = e.read_to_string(&mut msg);
                }
                error = Some(msg.trim().lines().last().unwrap_or("failed").to_string());
            }
            // Over a DEM: the farthest reach and the mass centre's travel.
            let figure = |flat: &str, map: &str| summary.as_ref().and_then(|s| s[flat].as_f64().or_else(|| s["map"][map].as_f64()));
            let runout_m = figure("runout_m", "farthest_reach_m");
            let travel_m = figure("toe_travel_m", "mass_centre_travel_m");
            let over_dem = summary.as_ref().is_some_and(|s| s.get("map").is_some());
            rows[k] = Some(SweepRow { label, runout_m, travel_m, wall_s, error, over_dem });
            Ok(())
        },
        || false,
    )?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(rows.into_iter().map(|r| r.unwrap()).collect())
}

/// The table: variant, run-out, change against the base, wall time.
/// The sweep as a table: the front (leading particle) at the end, the run-out (how far
/// the toe of the mass moved, stray particles aside), and its change against the base.
pub fn table(rows: &[SweepRow]) -> String {
    let base = rows.first().and_then(|r| r.travel_m);
    let mut out = format!("{:<28} {:>10} {:>12} {:>10} {:>9}\n", "variant", "front (m)", "run-out (m)", "change", "wall (s)");
    for r in rows {
        let change = match (r.travel_m, base) {
            (Some(v), Some(b)) if r.label != "base" && b != 0.0 => format!("{:+.1} %", 100.0 * (v - b) / b),
            _ => "".into(),
        };
        // A run that finished without a value has none to give (no deposit 2 dx thick),
        // which is not a failure.
        let missing = if r.error.is_some() { "failed" } else { "none" };
        let show = |v: Option<f64>| v.map(|v| format!("{v:.3}")).unwrap_or_else(|| missing.into());
        out.push_str(&format!("{:<28} {:>10} {:>12} {:>10} {:>9.1}", r.label, show(r.runout_m), show(r.travel_m), change, r.wall_s));
        if let Some(e) = &r.error {
            out.push_str(&format!("  ({e})"));
        } else if r.travel_m.is_none() {
            out.push_str("  (ran to the end; no deposit toe: nowhere is the fluid at least 2 dx thick)");
        }
        out.push('\n');
    }
    if rows.iter().any(|r| r.over_dem) {
        out.push_str(
            "over a DEM: front is the farthest reached cell from the release's centre of mass, run-out the centre of mass's travel\n",
        );
    }
    out
}

/// `runout sweep`'s command line.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// NAMES=xF,xF: scale the named parameters (viscosity, cohesion, friction,
    /// yield_stress, density) together by each factor; repeat for more variations.
    #[arg(long = "vary", value_name = "NAMES=xF,...", required = true)]
    pub vary: Vec<String>,
    /// Runs at a time (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Particle spacing (m) for every run instead of the scene's: a coarse sweep.
    #[arg(long)]
    pub dx: Option<f64>,
    /// PETSc options for every run, after `--`.
    #[arg(last = true, value_name = "PETSC_OPTIONS")]
    pub petsc: Vec<String>,
}

/// `runout sweep`: runs the command; the exit code says whether it succeeded.
pub fn command(args: SweepArgs) -> anyhow::Result<std::process::ExitCode> {
    use std::process::ExitCode;
    let SweepArgs { scene, vary, jobs, dx, petsc } = args;
    crate::scene::Scene::from_file(&scene)?;
    crate::petsc::check_options(&petsc, "the command line after --").map_err(anyhow::Error::msg)?;
    let variations = vary.iter().map(|v| Variation::parse(v)).collect::<Result<Vec<_>>>()?;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let rows = run(&scene, &variations, jobs, dx, &petsc)?;
    crate::out!("{}", table(&rows));
    if rows.iter().any(|r| r.error.is_some()) {
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_variations() {
        assert_eq!(Variation::parse("viscosity=x0.2,x5").unwrap(), Variation { names: vec!["viscosity".into()], factors: vec![0.2, 5.0] });
        let v = Variation::parse("cohesion,friction=x0.5,x2").unwrap();
        assert_eq!(v.names, ["cohesion", "friction"]);
        assert!(Variation::parse("colour=x2").unwrap_err().to_string().contains("unknown parameter"));
        assert!(Variation::parse("viscosity=x-1").unwrap_err().to_string().contains("positive"));
        assert!(Variation::parse("viscosity").is_err());
        assert!(Variation::parse("viscosity,viscosity=x2").unwrap_err().to_string().contains("named twice"));
    }

    #[test]
    fn a_finished_run_without_a_toe_is_not_a_failure() {
        let rows = [
            SweepRow { label: "base".into(), runout_m: Some(1.0), travel_m: Some(0.5), wall_s: 1.0, error: None, over_dem: false },
            SweepRow { label: "viscosity x2".into(), runout_m: Some(1.2), travel_m: None, wall_s: 1.0, error: None, over_dem: false },
            SweepRow {
                label: "viscosity x5".into(),
                runout_m: None,
                travel_m: None,
                wall_s: 1.0,
                error: Some("blew up".into()),
                over_dem: false,
            },
        ];
        let t = table(&rows);
        let lines: Vec<&str> = t.lines().collect();
        assert!(lines[2].contains("none") && lines[2].contains("no deposit toe") && !lines[2].contains("failed"), "{t}");
        assert!(lines[3].contains("failed") && lines[3].contains("blew up"), "{t}");
    }

    #[test]
    fn scales_the_parameter_where_it_lives() {
        let mut d: toml::Value =
            toml::from_str("[fluid]\ndensity = 1000.0\n[fluid.rheology]\nmodel = \"bingham\"\nviscosity = 20\ncohesion = 100.0\n").unwrap();
        scale(&mut d, "viscosity", 5.0).unwrap();
        scale(&mut d, "cohesion", 0.5).unwrap();
        assert_eq!(d["fluid"]["rheology"]["viscosity"].as_float(), Some(100.0));
        assert_eq!(d["fluid"]["rheology"]["cohesion"].as_float(), Some(50.0));
        assert!(scale(&mut d, "friction", 2.0).unwrap_err().to_string().contains("no friction"));
    }
}
