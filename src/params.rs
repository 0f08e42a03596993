//! Every scalar scene key declared once: its type, default, allowed range, unit and a
//! one-line description. The scene's serde defaults read their values from here,
//! `Scene::validate` checks every range declared here (through the key path, on the
//! scene as parsed), and docs/SCENE.md is generated from this table (a test fails when
//! the committed file differs). Geometry (blocks, boxes, walls, releases, terrain) and
//! the rheology models' keys (`rheology.rs`) are checked where they are built.

/// The values a key may take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Range {
    /// A finite number > 0.
    Positive,
    /// A finite number >= 0.
    NonNegative,
    /// An integer >= n.
    AtLeast(i64),
    /// A number in an interval, each end open or closed.
    Interval { lo: f64, lo_closed: bool, hi: f64, hi_closed: bool },
}

impl Range {
    const fn closed(lo: f64, hi: f64) -> Range {
        Range::Interval { lo, lo_closed: true, hi, hi_closed: true }
    }
    /// (lo, hi]
    const fn left_open(lo: f64, hi: f64) -> Range {
        Range::Interval { lo, lo_closed: false, hi, hi_closed: true }
    }
    const fn open(lo: f64, hi: f64) -> Range {
        Range::Interval { lo, lo_closed: false, hi, hi_closed: false }
    }

    /// None when `v` is allowed, else what the key must be.
    pub fn check(&self, v: f64) -> Option<String> {
        let ok = match *self {
            Range::Positive => v.is_finite() && v > 0.0,
            Range::NonNegative => v.is_finite() && v >= 0.0,
            Range::AtLeast(n) => v >= n as f64,
            Range::Interval { lo, lo_closed, hi, hi_closed } => {
                v.is_finite() && (if lo_closed { v >= lo } else { v > lo }) && (if hi_closed { v <= hi } else { v < hi })
            }
        };
        (!ok).then(|| match self {
            Range::Positive => format!("must be a positive finite number, got {v}"),
            Range::NonNegative => format!("must be >= 0, got {v}"),
            Range::AtLeast(n) => format!("must be at least {n}, got {v}"),
            Range::Interval { .. } => format!("must lie in {}, got {v}", self.text()),
        })
    }

    /// The range as docs/SCENE.md writes it.
    pub fn text(&self) -> String {
        match *self {
            Range::Positive => "> 0".into(),
            Range::NonNegative => ">= 0".into(),
            Range::AtLeast(n) => format!(">= {n}"),
            Range::Interval { lo, lo_closed, hi, hi_closed } => {
                format!("{}{lo}, {hi}{}", if lo_closed { "[" } else { "(" }, if hi_closed { "]" } else { ")" })
            }
        }
    }
}

/// One scene key.
#[derive(Debug, Clone, Copy)]
pub struct Param {
    /// Dotted key path; `[]` marks an array of tables (`release[].polygon`).
    pub key: &'static str,
    /// The TOML type, or the words it takes.
    pub kind: &'static str,
    /// The default as TOML (empty: required; "-": absent means off or derived, see doc).
    pub default: &'static str,
    pub range: Option<Range>,
    pub unit: &'static str,
    pub doc: &'static str,
}

const fn p(
    key: &'static str,
    kind: &'static str,
    default: &'static str,
    range: Option<Range>,
    unit: &'static str,
    doc: &'static str,
) -> Param {
    Param { key, kind, default, range, unit, doc }
}

use Range::*;

/// Every declared key, table by table.
pub const PARAMS: &[Param] = &[
    p("name", "string", "", None, "", "short name, used in output metadata and default file names; no control characters"),
    p("description", "string", "\"\"", None, "", "free text recorded in the output"),
    p("gravity", "[gx, gz]", "[0.0, -9.81]", None, "m s-2", "gravity vector"),
    p("fluid.density", "number", "", Some(Positive), "kg m-3", "reference density rho0"),
    p("fluid.viscosity", "number", "0.0", Some(NonNegative), "Pa s", "Newtonian viscosity; 0 is inviscid (no viscous pass at all); give it inside [fluid.rheology] when a model is set"),
    p("fluid.rheology.model", "newtonian | bingham | papanastasiou | herschel_bulkley", "-", None, "", "constitutive model (its keys: README, Rheology); absent: Newtonian with fluid.viscosity"),
    p("viscous.scheme", "implicit | explicit", "-", None, "", "viscous step: implicit (backward Euler on PETSc, options prefix -visc_) or explicit; absent: explicit for Newtonian fluids, implicit for yield-stress models"),
    p("viscous.rtol", "number", "1e-8", Some(Positive), "1", "relative tolerance of the implicit viscous solve (overridden by -visc_ksp_rtol)"),
    p("resolution.dx", "number", "", Some(Positive), "m", "initial particle spacing"),
    p("resolution.h_factor", "number", "2.0", Some(Range::closed(1.0, 3.0)), "1", "smoothing length over spacing h/dx (the paper: 2; support 2h)"),
    p("time.end", "number", "", Some(Positive), "s", "simulated end time"),
    p("time.dt", "number", "-", Some(Positive), "s", "fixed time step; absent: adaptive (CFL and force limits)"),
    p("time.cfl", "number", "0.1", Some(Range::left_open(0.0, 1.0)), "1", "CFL number of the adaptive step, dt <= cfl h / u_max"),
    p("time.force", "number", "0.25", Some(Range::left_open(0.0, 1.0)), "1", "force number of the adaptive step, dt <= force sqrt(h / a_max)"),
    p("time.dt_max", "number", "-", Some(Positive), "s", "largest adaptive step; absent: output.interval"),
    p("time.stop_at_rest", "bool", "false", None, "", "end the run at the first frame after the kinetic-energy peak where the bulk KE is below 1e-3 of it"),
    p("solver.ksp_type", "string", "\"cg\"", None, "", "PETSc KSP of the pressure solve (overridden by -ksp_type)"),
    p("solver.pc_type", "string", "\"hypre\"", None, "", "PETSc PC (overridden by -pc_type)"),
    p("solver.hypre_type", "string", "\"boomeramg\"", None, "", "hypre sub-type when pc_type = \"hypre\" (overridden by -pc_hypre_type)"),
    p("solver.rtol", "number", "1e-8", Some(Positive), "1", "relative tolerance (overridden by -ksp_rtol)"),
    p("solver.atol", "number", "1e-50", Some(NonNegative), "1", "absolute tolerance (overridden by -ksp_atol)"),
    p("solver.max_it", "integer", "1000", Some(AtLeast(1)), "1", "iteration limit (overridden by -ksp_max_it)"),
    p("solver.rebuild_preconditioner_every", "integer", "1", Some(AtLeast(1)), "steps", "build the preconditioner every N steps and keep it in between while the unknown count holds"),
    p("pressure.scheme", "shao_lo", "\"shao_lo\"", None, "", "pressure scheme: the Shao & Lo (2003) projection"),
    p("pressure.source", "density_invariant | divergence_free | mixed", "\"mixed\"", None, "", "PPE source term (the paper: density_invariant)"),
    p("pressure.relaxation", "number", "0.05", Some(Range::left_open(0.0, 1.0)), "1", "weight alpha of the density-invariant term in the mixed source"),
    p("pressure.gradient", "corrected | symmetric", "\"corrected\"", None, "", "corrector gradient: Bonet & Lok corrected, or the paper's symmetric form"),
    p("free_surface.threshold", "number", "0.99", Some(Range::open(0.0, 1.0)), "1", "a particle is on the surface when its raw summation density is below threshold rho0"),
    p("free_surface.condition", "robin | dirichlet", "\"robin\"", None, "", "P = 0 at the surface's estimated position (robin) or on every surface particle (dirichlet, the paper)"),
    p("output.interval", "number", "0.05", Some(Positive), "s", "simulated time between output frames (the first is t = 0)"),
    p("output.grid_spacing", "number", "-", Some(Positive), "m", "spacing of the gridded products along x; absent: dx"),
    p("walls.repulsion", "bool", "true", None, "", "the Lennard-Jones wall repulsion effect"),
    p("georeference.origin", "[easting, northing]", "", None, "m", "map position of x = 0 (the table is optional)"),
    p("georeference.azimuth_deg", "number", "", None, "degree", "direction of +x, clockwise from grid north"),
    p("georeference.epsg", "integer", "", None, "", "WGS 84 / UTM EPSG code, 32601-32660 or 32701-32760"),
    p("shifting.model", "skillen | lind", "\"skillen\"", None, "", "particle shifting (off when [shifting] is absent): D = A h |u| dt (skillen) or D = A h^2 (lind)"),
    p("shifting.coefficient", "number", "-", Some(Range::left_open(0.0, 10.0)), "1", "A in D; absent: 2 (skillen) or 0.5 (lind)"),
    p("reference.kind", "martin_moyce_front | poiseuille_startup | bingham_poiseuille", "", None, "", "what runout study measures the error against (the table is optional)"),
    p("reference.data", "string", "-", None, "", "reference CSV relative to the scene file (martin_moyce_front needs it)"),
    p("periodic.x", "[x0, x1]", "", None, "m", "periodic in x over [x0, x1): a whole number of dx, at least 4h (the table is optional)"),
    p("terrain.profile", "string", "-", None, "", "terrain polyline CSV (x, z), relative to the scene file; or terrain.points"),
    p("terrain.points", "[[x, z], ...]", "-", None, "m", "the terrain polyline inline, x strictly increasing"),
    p("release[].polygon", "[[x, z], ...]", "-", None, "m", "release zone: at least three vertices in order, not crossing; filled with fluid above the terrain"),
    p("release[].pre_failure", "string", "-", None, "", "pre-failure surface CSV: the fluid is the mass between it and the terrain"),
    p("release[].pre_failure_points", "[[x, z], ...]", "-", None, "m", "the pre-failure surface inline"),
    p("fluid_block[].min", "[x, z]", "", None, "m", "lower-left corner of a rectangle of fluid"),
    p("fluid_block[].max", "[x, z]", "", None, "m", "upper-right corner (at least dx beyond min)"),
    p("box[].min", "[x, z]", "", None, "m", "interior lower-left corner of a container"),
    p("box[].max", "[x, z]", "", None, "m", "interior upper-right corner"),
    p("box[].sides", "[left, right, bottom, top]", "[\"left\", \"right\", \"bottom\"]", None, "", "sides that carry ceil(2h/dx) wall layers"),
    p("box[].velocity", "[u, w]", "[0.0, 0.0]", None, "m s-1", "velocity of the wall surface (a conveyor, a Couette plate)"),
    p("wall[].min", "[x, z]", "", None, "m", "lower-left corner of a filled wall rectangle"),
    p("wall[].max", "[x, z]", "", None, "m", "upper-right corner"),
];

/// The declaration of `key`.
pub fn param(key: &str) -> &'static Param {
    PARAMS.iter().find(|p| p.key == key).unwrap_or_else(|| panic!("scene key {key} is not declared in params.rs"))
}

/// A number key's declared default.
pub fn number(key: &str) -> f64 {
    let p = param(key);
    p.default.parse().unwrap_or_else(|_| panic!("{key}: default {:?} is not a number", p.default))
}

/// A string key's declared default.
pub fn text(key: &str) -> String {
    param(key).default.trim_matches('"').to_string()
}

/// docs/SCENE.md, generated from the table.
pub fn markdown() -> String {
    let mut out = String::from(
        "# Scene keys\n\nGenerated from `src/params.rs` (a test fails when this file is stale; `RUNOUT_BLESS=1 cargo test --release --lib scene_md` rewrites it). \
         Default: empty means required (within its table, where the table itself is optional), `-` means absent (off, or derived as the description says). \
         Unknown keys and values outside the range are errors naming the file, line and key.\n\n\
         | key | type | default | range | unit | meaning |\n|---|---|---|---|---|---|\n",
    );
    for p in PARAMS {
        let range = p.range.map(|r| r.text()).unwrap_or_default();
        let cell = |s: &str| s.replace('|', "\\|");
        out.push_str(&format!("| `{}` | {} | {} | {} | {} | {} |\n", p.key, cell(p.kind), cell(p.default), range, p.unit, cell(p.doc)));
    }
    out.push_str("\nRheology models and their keys (`[fluid.rheology]`): see the README's Rheology section and `src/rheology.rs`.\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_md_is_generated_from_the_table() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/SCENE.md");
        let text = markdown();
        if std::env::var_os("RUNOUT_BLESS").is_some() {
            std::fs::write(&path, &text).unwrap();
            return;
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert_eq!(committed, text, "docs/SCENE.md is stale: run `RUNOUT_BLESS=1 cargo test --release --lib scene_md`");
    }

    #[test]
    fn keys_are_unique_and_defaults_in_range() {
        for (i, p) in PARAMS.iter().enumerate() {
            assert!(PARAMS[..i].iter().all(|q| q.key != p.key), "{} declared twice", p.key);
            if let (Some(r), Ok(v)) = (p.range, p.default.parse::<f64>()) {
                assert!(r.check(v).is_none(), "{}: default {v} outside {}", p.key, r.text());
            }
        }
    }

    /// Every key the shipped scenes use is declared (the rheology models' own keys are
    /// declared in rheology.rs).
    #[test]
    fn every_key_the_cases_use_is_declared() {
        fn keys(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
            match v {
                toml::Value::Table(t) => {
                    for (k, x) in t {
                        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                        if matches!(x, toml::Value::Table(_)) && !key.starts_with("fluid.rheology") {
                            keys(&key, x, out);
                        } else if let toml::Value::Array(items) = x {
                            if items.iter().all(|i| i.is_table()) && !items.is_empty() {
                                items.iter().for_each(|i| keys(&format!("{key}[]"), i, out));
                            } else {
                                out.push(key);
                            }
                        } else {
                            out.push(key);
                        }
                    }
                }
                _ => out.push(prefix.to_string()),
            }
        }
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
        let mut seen = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let tree: toml::Value = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
                let mut found = Vec::new();
                keys("", &tree, &mut found);
                for k in found.iter().filter(|k| !k.starts_with("fluid.rheology")) {
                    assert!(PARAMS.iter().any(|p| p.key == k), "{}: key {k} is not declared in params.rs", path.display());
                    seen += 1;
                }
            }
        }
        assert!(seen > 50, "only {seen} keys seen in cases/");
    }

    #[test]
    fn ranges_say_what_they_allow() {
        assert!(Range::closed(1.0, 3.0).check(3.0).is_none() && Range::closed(1.0, 3.0).check(3.1).unwrap().contains("[1, 3]"));
        assert!(Range::left_open(0.0, 1.0).check(0.0).unwrap().contains("(0, 1]"));
        assert!(Range::Positive.check(f64::NAN).unwrap().contains("positive"));
        assert!(Range::AtLeast(1).check(0.0).unwrap().contains("at least 1"));
    }
}
