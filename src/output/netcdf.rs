//! Output frames in NetCDF (CF-1.8).
//!
//! Layout: an unlimited `time` coordinate (s since the start); per-particle variables on
//! (`time`, `particle`); per-frame diagnostics on (`time`); gridded products for GIS on
//! (`time`, `distance`) and (`distance`), with `easting`/`northing` and a `crs` grid
//! mapping when the scene has a georeference; the terrain and pre-failure profiles on
//! their own point dimensions. Global attributes carry the scene text, the PETSc options
//! in effect, the command line and the runout version and git revision.
//!
//! Crash safety: while the run goes the file is classic CDF-5 and every frame is synced,
//! so a run killed at any moment (SIGKILL) leaves a file that opens with every synced
//! frame (classic files only grow, and the record count in the header moves at a sync).
//! HDF5-based NetCDF-4 gives no such promise. At a normal end `close` rewrites the file
//! as NetCDF-4 with the frame variables chunked one frame per chunk and compressed
//! (deflate 4 + shuffle), then renames it over the classic one.
//!
//! All netcdf calls happen on the calling (main) thread.

use crate::output::products::ProfileProducts;
use crate::rheology::YIELD_SHEAR_RATE;
use crate::scene::GridMappingValue;
use crate::simulation::{SavedState, Simulation};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// runout's version and the git revision it was built from.
pub fn source() -> String {
    format!("runout {} (git {})", env!("CARGO_PKG_VERSION"), env!("RUNOUT_GIT_REV"))
}

/// What the output records about how the run was made.
pub struct OutputMeta<'a> {
    pub scene_text: &'a str,
    pub command: &'a str,
    /// PETSc's options database: what the command line and PETSC_OPTIONS gave.
    pub petsc_options: &'a str,
}

/// Per-frame diagnostics, accumulated over the steps since the previous frame.
#[derive(Debug, Clone, Default)]
pub struct FrameDiagnostics {
    pub steps: u64,
    pub ppe_iterations_mean: f64,
    pub ppe_residual_max: f64,
    pub viscous_iterations_mean: f64,
    pub viscous_residual_max: f64,
    pub step_wall_time_s: f64,
    pub dt_s: f64,
}

/// Per-particle variables: (name, long_name, units, standard_name).
const PARTICLE_FIELDS: [(&str, &str, &str, Option<&str>); 6] = [
    ("x", "horizontal position (distance along the profile)", "m", None),
    ("z", "vertical position (elevation)", "m", Some("altitude")),
    ("u", "horizontal velocity", "m s-1", None),
    ("w", "vertical velocity", "m s-1", None),
    ("pressure", "pressure (gauge, zero at the free surface)", "Pa", None),
    ("density", "normalised summation density", "kg m-3", None),
];

/// Rheology variables, written when the scene tracks eta'.
const RHEOLOGY_FIELDS: [(&str, &str, &str); 3] = [
    ("viscosity_eff", "equivalent viscosity eta'", "Pa s"),
    ("shear_rate", "shear rate sqrt(gammadot_ab gammadot_ab / 2)", "s-1"),
    ("yielded", "1 where the shear rate exceeds the yield threshold, else 0", "1"),
];

/// Diagnostics on (time): (name, long_name, units).
const DIAGNOSTICS: [(&str, &str, &str); 13] = [
    ("front", "largest x of any fluid particle in the domain", "m"),
    ("deposit_toe", "largest x where the fluid is at least 2 dx thick", "m"),
    ("kinetic_energy", "kinetic energy of the fluid per metre of depth", "J m-1"),
    ("kinetic_energy_bulk", "kinetic energy of all but the fastest 1 % of the fluid particles (the rest criterion)", "J m-1"),
    ("steps", "time steps taken since the start", "1"),
    ("ppe_iterations", "pressure solve iterations per step since the previous frame (mean)", "1"),
    ("ppe_residual", "largest true relative residual of the pressure solves since the previous frame", "1"),
    ("viscous_iterations", "implicit viscous solve iterations per step since the previous frame (mean)", "1"),
    ("viscous_residual", "largest final residual norm of the implicit viscous solves since the previous frame (as PETSc reports it)", "m s-1"),
    ("step_wall_time", "wall time per step since the previous frame (mean)", "s"),
    ("dt", "time step of the last step before the frame", "s"),
    ("max_acceleration", "largest particle acceleration of the last step (the next step's force limit)", "m s-2"),
    ("lost_particles", "fluid particles that have left the domain the walls span", "1"),
];

/// Gridded per-frame variables on (time, distance).
const GRID_FRAME: [(&str, &str); 2] = [("flow_depth", "flow depth above the bed"), ("surface_elevation", "elevation of the flow surface (NaN without fluid)")];

/// Gridded envelopes on (distance), rewritten at every frame: (name, long_name, units).
const GRID_ENVELOPES: [(&str, &str, &str); 4] = [
    ("max_flow_depth", "largest flow depth over the run so far", "m"),
    ("max_speed", "largest fluid speed over the run so far", "m s-1"),
    ("max_pressure", "largest fluid pressure over the run so far (the load on the bed)", "Pa"),
    ("deposit_thickness", "deposit thickness at the latest frame", "m"),
];

pub struct FrameWriter {
    file: netcdf::FileMut,
    path: PathBuf,
    frames: usize,
    n: usize,
    /// The file is classic CDF-5 (a live run) and is rewritten as NetCDF-4 at close.
    classic: bool,
    /// Opened to append to (a restart).
    appended: bool,
}

fn put_text(v: &mut netcdf::VariableMut, name: &str, value: &str) -> Result<()> {
    v.put_attribute(name, value).with_context(|| format!("attribute {name}"))?;
    Ok(())
}

impl FrameWriter {
    /// Creates the output as classic CDF-5 with every variable defined.
    pub fn create(path: &Path, sim: &Simulation, products: &ProfileProducts, meta: &OutputMeta) -> Result<FrameWriter> {
        let n = sim.particles.len();
        let mut file = netcdf::create_with(path, netcdf::Options::_64BIT_DATA).with_context(|| format!("cannot create {}", path.display()))?;
        file.add_attribute("Conventions", "CF-1.8")?;
        file.add_attribute("title", format!("runout ISPH simulation: {}", sim.scene.name).as_str())?;
        file.add_attribute("institution", "runout")?;
        file.add_attribute("source", source().as_str())?;
        file.add_attribute("history", format!("created by: {}", meta.command).as_str())?;
        file.add_attribute(
            "references",
            "ISPH after Shao & Lo (2003); SPH debris-flow method of the seed paper (Bingham with Mohr-Coulomb yield; Bayi and Wenjia gullies, post-Wenchuan); see the runout README",
        )?;
        file.add_attribute("comment", "2D plane flow: masses, momenta and energies are per metre of depth")?;
        file.add_attribute("scene", meta.scene_text)?;
        file.add_attribute("scene_name", sim.scene.name.as_str())?;
        file.add_attribute("petsc_options", meta.petsc_options)?;
        file.add_attribute("petsc_pressure_solver", sim.pressure_solver_settings().as_str())?;
        file.add_attribute("petsc_ksp_type", sim.ksp_type().as_str())?;
        file.add_attribute("petsc_pc_type", sim.pc_type().as_str())?;
        file.add_attribute("effects", sim.effects().join("; ").as_str())?;
        file.add_attribute("dx_m", sim.scene.resolution.dx)?;
        file.add_attribute("h_over_dx", sim.scene.resolution.h_factor)?;
        file.add_attribute("particle_mass_kg_per_m", sim.particles.mass)?;
        file.add_attribute("output_interval_s", sim.scene.output.interval)?;
        file.add_unlimited_dimension("time")?;
        file.add_dimension("particle", n)?;
        {
            let mut t = file.add_variable::<f64>("time", &["time"])?;
            put_text(&mut t, "units", "s")?;
            put_text(&mut t, "standard_name", "time")?;
            put_text(&mut t, "long_name", "simulated time since the start")?;
            put_text(&mut t, "axis", "T")?;
        }
        {
            let mut k = file.add_variable::<u8>("kind", &["particle"])?;
            put_text(&mut k, "long_name", "particle kind")?;
            k.put_attribute("flag_values", vec![0u8, 1u8])?;
            put_text(&mut k, "flag_meanings", "fluid wall")?;
            put_text(&mut k, "units", "1")?;
        }
        for (name, long, units, std) in PARTICLE_FIELDS {
            let mut v = file.add_variable::<f64>(name, &["time", "particle"])?;
            put_text(&mut v, "long_name", long)?;
            put_text(&mut v, "units", units)?;
            if let Some(s) = std {
                put_text(&mut v, "standard_name", s)?;
            }
        }
        if sim.rheology_fields().is_some() {
            file.add_attribute("rheology", sim.rheology_name())?;
            for (name, long, units) in RHEOLOGY_FIELDS {
                let mut v = file.add_variable::<f64>(name, &["time", "particle"])?;
                put_text(&mut v, "long_name", long)?;
                put_text(&mut v, "units", units)?;
                v.put_attribute("_FillValue", f64::NAN)?;
                put_text(&mut v, "comment", "lagged from the start of the step that produced the frame; NaN on wall particles")?;
            }
        }
        for (name, long, units) in DIAGNOSTICS {
            let mut v = file.add_variable::<f64>(name, &["time"])?;
            put_text(&mut v, "long_name", long)?;
            put_text(&mut v, "units", units)?;
        }
        // Gridded products along the profile; values that do not change go in once
        // the definitions are done.
        let along = products.current();
        let mut statics: Vec<(String, Vec<f64>)> = Vec::new();
        file.add_dimension("distance", along.x.len())?;
        let georef = sim.scene.georeference;
        let coords = if georef.is_some() { Some("easting northing") } else { None };
        {
            let mut d = file.add_variable::<f64>("distance", &["distance"])?;
            put_text(&mut d, "long_name", "horizontal distance along the profile (bin centres)")?;
            put_text(&mut d, "units", "m")?;
            put_text(&mut d, "axis", "X")?;
            statics.push(("distance".to_string(), along.x.clone()));
        }
        if let Some(geo) = georef {
            let (e, nn): (Vec<f64>, Vec<f64>) = along.x.iter().map(|&x| geo.map(x)).unzip();
            for (name, std, data) in [("easting", "projection_x_coordinate", e), ("northing", "projection_y_coordinate", nn)] {
                let mut v = file.add_variable::<f64>(name, &["distance"])?;
                put_text(&mut v, "standard_name", std)?;
                put_text(&mut v, "long_name", &format!("{name} of the profile point (EPSG:{})", geo.epsg))?;
                put_text(&mut v, "units", "m")?;
                statics.push((name.to_string(), data));
            }
            let mut crs = file.add_variable::<i32>("crs", &[])?;
            for (k, val) in geo.grid_mapping().map_err(anyhow::Error::msg)? {
                match val {
                    GridMappingValue::Number(x) => crs.put_attribute(k, x)?,
                    GridMappingValue::Text(t) => crs.put_attribute(k, t.as_str())?,
                };
            }
        }
        let annotate = |v: &mut netcdf::VariableMut| -> Result<()> {
            if let Some(c) = coords {
                put_text(v, "coordinates", c)?;
                put_text(v, "grid_mapping", "crs")?;
            }
            Ok(())
        };
        {
            let mut b = file.add_variable::<f64>("bed_elevation", &["distance"])?;
            put_text(&mut b, "standard_name", "surface_altitude")?;
            put_text(&mut b, "long_name", "terrain (bed) elevation")?;
            put_text(&mut b, "units", "m")?;
            annotate(&mut b)?;
            statics.push(("bed_elevation".to_string(), along.bed_z.clone()));
        }
        for (name, long) in GRID_FRAME {
            let mut v = file.add_variable::<f64>(name, &["time", "distance"])?;
            put_text(&mut v, "long_name", long)?;
            put_text(&mut v, "units", "m")?;
            annotate(&mut v)?;
        }
        for (name, long, units) in GRID_ENVELOPES {
            let mut v = file.add_variable::<f64>(name, &["distance"])?;
            put_text(&mut v, "long_name", long)?;
            put_text(&mut v, "units", units)?;
            annotate(&mut v)?;
        }
        // The terrain and any pre-failure surface, so plots and GIS users need no scene.
        let mut profiles = Vec::new();
        if let Some(t) = &sim.scene.profile {
            profiles.push(("terrain", "terrain (post-failure) surface", t));
        }
        if let Some(pre) = sim.scene.releases.iter().find_map(|r| r.pre_failure_profile.as_ref()) {
            profiles.push(("pre_failure", "pre-failure surface (terrain plus the failing mass)", pre));
        }
        for (name, long, prof) in profiles {
            let dim = format!("{name}_point");
            file.add_dimension(&dim, prof.x.len())?;
            for (axis, data, what) in [("x", &prof.x, "horizontal distance"), ("z", &prof.z, "elevation")] {
                let mut v = file.add_variable::<f64>(&format!("{name}_{axis}"), &[dim.as_str()])?;
                put_text(&mut v, "long_name", &format!("{long}: {what}"))?;
                put_text(&mut v, "units", "m")?;
                statics.push((format!("{name}_{axis}"), data.clone()));
            }
        }
        // Classic files take values only once the definitions are done.
        file.enddef()?;
        let kinds: Vec<u8> = (0..n).map(|i| sim.particles.kind(i) as u8).collect();
        file.variable_mut("kind").expect("defined above").put_values(&kinds, ..)?;
        if georef.is_some() {
            file.variable_mut("crs").expect("defined above").put_value(0i32, ())?;
        }
        for (name, data) in statics {
            file.variable_mut(&name).expect("defined above").put_values(&data, ..)?;
        }
        file.sync()?;
        Ok(FrameWriter { file, path: path.to_path_buf(), frames: 0, n, classic: true, appended: false })
    }

    /// Opens an existing output to append frames after its last one (a restart).
    pub fn append(path: &Path, sim: &Simulation) -> Result<FrameWriter> {
        let file = netcdf::append(path).with_context(|| format!("cannot open {} to append", path.display()))?;
        let frames = file.dimension("time").map(|d| d.len()).unwrap_or(0);
        let n = file.dimension("particle").map(|d| d.len()).unwrap_or(0);
        if n != sim.particles.len() {
            bail!("{} holds {n} particles but the scene lays out {}", path.display(), sim.particles.len());
        }
        // Only NetCDF-4 files have a root group.
        let classic = file.root().is_none();
        Ok(FrameWriter { file, path: path.to_path_buf(), frames, n, classic, appended: true })
    }

    pub fn write_frame(&mut self, sim: &Simulation, products: &ProfileProducts, diag: &FrameDiagnostics) -> Result<()> {
        let t = self.frames;
        let p = &sim.particles;
        assert_eq!(p.len(), self.n);
        let along = products.current();
        let mut put = |name: &str, data: &[f64]| -> Result<()> {
            self.file.variable_mut(name).with_context(|| format!("no variable {name}"))?.put_values(data, (t, ..)).with_context(|| format!("writing {name}"))?;
            Ok(())
        };
        for (name, data) in [("x", &p.x), ("z", &p.z), ("u", &p.u), ("w", &p.w), ("pressure", &p.pressure), ("density", &p.density)] {
            put(name, data)?;
        }
        if let Some((eta, shear)) = sim.rheology_fields() {
            let pad = |v: Vec<f64>| -> Vec<f64> { v.into_iter().chain(std::iter::repeat(f64::NAN)).take(self.n).collect() };
            let yielded: Vec<f64> = shear.iter().map(|&g| if g > YIELD_SHEAR_RATE { 1.0 } else { 0.0 }).collect();
            put("viscosity_eff", &pad(eta.to_vec()))?;
            put("shear_rate", &pad(shear.to_vec()))?;
            put("yielded", &pad(yielded))?;
        }
        // The latest frame's depth and surface are the deposit so far.
        put("flow_depth", &along.deposit_thickness)?;
        put("surface_elevation", &along.final_surface_z)?;
        let scalars = [
            ("time", sim.time),
            ("front", sim.front()),
            ("deposit_toe", along.deposit_toe_x),
            ("kinetic_energy", sim.kinetic_energy()),
            ("kinetic_energy_bulk", sim.kinetic_energy_bulk()),
            ("steps", sim.step as f64),
            ("ppe_iterations", diag.ppe_iterations_mean),
            ("ppe_residual", diag.ppe_residual_max),
            ("viscous_iterations", diag.viscous_iterations_mean),
            ("viscous_residual", diag.viscous_residual_max),
            ("step_wall_time", diag.step_wall_time_s),
            ("dt", diag.dt_s),
            ("max_acceleration", sim.a_max()),
            ("lost_particles", sim.lost_particles() as f64),
        ];
        for (name, value) in scalars {
            match self.file.variable_mut(name) {
                Some(mut v) => v.put_value(value, [t])?,
                // A restart appending to an output written before this diagnostic existed.
                None if self.appended => {}
                None => bail!("no variable {name}"),
            }
        }
        for (name, data) in [("max_flow_depth", &along.max_flow_depth), ("max_speed", &along.max_speed), ("max_pressure", &along.max_pressure), ("deposit_thickness", &along.deposit_thickness)] {
            self.file.variable_mut(name).with_context(|| format!("no variable {name}"))?.put_values(data.as_slice(), ..)?;
        }
        self.file.sync()?;
        self.frames += 1;
        Ok(())
    }

    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Closes the file; a classic (live) file is rewritten as compressed NetCDF-4.
    pub fn close(self) -> Result<()> {
        let FrameWriter { file, path, classic, .. } = self;
        file.close()?;
        if classic {
            compress(&path)?;
        }
        Ok(())
    }
}

/// Rewrites a classic file as NetCDF-4: frame variables chunked one frame per chunk and
/// compressed (deflate level 4, shuffle); renamed over the original only when complete.
pub fn compress(path: &Path) -> Result<()> {
    let tmp = path.with_extension("nc4-partial");
    {
        let src = netcdf::open(path).with_context(|| format!("cannot reopen {}", path.display()))?;
        let mut dst = netcdf::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        for a in src.attributes() {
            dst.add_attribute(a.name(), a.value()?)?;
        }
        for d in src.dimensions() {
            if d.is_unlimited() {
                dst.add_unlimited_dimension(&d.name())?;
            } else {
                dst.add_dimension(&d.name(), d.len())?;
            }
        }
        for v in src.variables() {
            let name = v.name();
            let dims: Vec<String> = v.dimensions().iter().map(|d| d.name()).collect();
            let dim_refs: Vec<&str> = dims.iter().map(|s| s.as_str()).collect();
            let len: Vec<usize> = v.dimensions().iter().map(|d| d.len()).collect();
            let is_u8 = matches!(v.vartype(), netcdf::types::NcVariableType::Int(netcdf::types::IntType::U8));
            let is_i32 = matches!(v.vartype(), netcdf::types::NcVariableType::Int(netcdf::types::IntType::I32));
            let mut out = if is_u8 {
                dst.add_variable::<u8>(&name, &dim_refs)?
            } else if is_i32 {
                dst.add_variable::<i32>(&name, &dim_refs)?
            } else {
                dst.add_variable::<f64>(&name, &dim_refs)?
            };
            if dims.len() == 2 && dims[0] == "time" {
                out.set_chunking(&[1, len[1].max(1)])?;
                out.set_compression(4, true)?;
            }
            for a in v.attributes() {
                out.put_attribute(a.name(), a.value()?)?;
            }
            if is_u8 {
                out.put_values(&v.get_values::<u8, _>(..)?, ..)?;
            } else if is_i32 {
                out.put_values(&v.get_values::<i32, _>(..)?, ..)?;
            } else if dims.is_empty() {
                out.put_value(v.get_value::<f64, _>(())?, ())?;
            } else if dims[0] == "time" && dims.len() == 2 {
                // Frame by frame: the whole array need not fit in memory.
                for t in 0..len[0] {
                    out.put_values(&v.get_values::<f64, _>((t, ..))?, (t, ..))?;
                }
            } else {
                out.put_values(&v.get_values::<f64, _>(..)?, ..)?;
            }
        }
        dst.close()?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("cannot move {} over {}", tmp.display(), path.display()))?;
    Ok(())
}

/// What a restart takes from an output: the state at its last frame and the history
/// the summary needs.
pub struct Restart {
    pub state: SavedState,
    pub frames: usize,
    pub front: Vec<[f64; 2]>,
    pub energy: Vec<[f64; 2]>,
    pub energy_bulk: Vec<[f64; 2]>,
    pub max_flow_depth: Vec<f64>,
    pub max_speed: Vec<f64>,
    pub max_pressure: Vec<f64>,
    pub initial_toe_x: f64,
}

pub fn read_restart(path: &Path, scene_name: &str, n_fluid: usize) -> Result<Restart> {
    let f = netcdf::open(path).with_context(|| format!("cannot open {} to restart from", path.display()))?;
    match f.attribute("scene_name").map(|a| a.value()) {
        Some(Ok(netcdf::AttributeValue::Str(name))) if name == scene_name => {}
        Some(Ok(netcdf::AttributeValue::Str(name))) => bail!("{} is an output of scene `{name}`, not `{scene_name}`: cannot restart from it", path.display()),
        _ => bail!("{} has no scene_name attribute: not a runout output to restart from", path.display()),
    }
    let n_file = f.dimension("particle").map(|d| d.len()).unwrap_or(0);
    let n_fluid_file = f.variable("kind").map(|k| k.get_values::<u8, _>(..).map(|v| v.iter().filter(|&&k| k == 0).count()).unwrap_or(0)).unwrap_or(0);
    if n_fluid_file != n_fluid {
        bail!("{} holds {n_fluid_file} fluid particles ({n_file} in all) but the scene lays out {n_fluid}: it comes from another version of the scene", path.display());
    }
    let get = |name: &str| -> Result<Vec<f64>> { Ok(f.variable(name).with_context(|| format!("{} has no `{name}`: not a runout output", path.display()))?.get_values::<f64, _>(..)?) };
    let time = get("time")?;
    let Some(k) = time.len().checked_sub(1) else { bail!("{} holds no frame to restart from", path.display()) };
    let frame = |name: &str| -> Result<Vec<f64>> {
        let v: Vec<f64> = f.variable(name).with_context(|| format!("no `{name}`"))?.get_values::<f64, _>((k, ..))?;
        Ok(v[..n_fluid.min(v.len())].to_vec())
    };
    let (front, energy, steps, a_max, toe) = (get("front")?, get("kinetic_energy")?, get("steps")?, get("max_acceleration")?, get("deposit_toe")?);
    // Outputs written before the bulk kinetic energy was recorded fall back to the total.
    let bulk = if f.variable("kinetic_energy_bulk").is_some() { get("kinetic_energy_bulk")? } else { energy.clone() };
    let state = SavedState {
        time: time[k],
        step: steps[k] as u64,
        a_max: a_max[k],
        x: frame("x")?,
        z: frame("z")?,
        u: frame("u")?,
        w: frame("w")?,
        pressure: frame("pressure")?,
        density: frame("density")?,
    };
    Ok(Restart {
        state,
        frames: time.len(),
        front: time.iter().zip(&front).map(|(&t, &x)| [t, x]).collect(),
        energy: time.iter().zip(&energy).map(|(&t, &e)| [t, e]).collect(),
        energy_bulk: time.iter().zip(&bulk).map(|(&t, &e)| [t, e]).collect(),
        max_flow_depth: get("max_flow_depth")?,
        max_speed: get("max_speed")?,
        max_pressure: get("max_pressure")?,
        initial_toe_x: toe[0],
    })
}
