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
//! A frame is complete once its `time` is written: every other value of the frame is
//! written and synced first, then `time`, then a second sync. A SIGKILL between the two
//! leaves a last frame whose `time` is the fill value; [`complete_frames`] counts the
//! frames before it, and every reader (restart, plot, the xarray recipe in
//! docs/OUTPUT.md) stops there. The file appears under its name only once its header is
//! written (created under a temporary name, then renamed), so a reader never meets a
//! half-defined file.
//!
//! All netcdf calls happen on the calling (main) thread.

use crate::gis::GridMappingValue;
use crate::output::maps::Maps;
use crate::output::products::ProfileProducts;
use crate::output::variables::{of_shape, written, FrameDiagnostics, FrameSource, OutputVar, Shape, Values};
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

pub struct FrameWriter {
    file: netcdf::FileMut,
    path: PathBuf,
    frames: usize,
    n: usize,
    /// The file is classic CDF-5 (a live run) and is rewritten as NetCDF-4 at close.
    classic: bool,
    /// Opened to append to (a restart).
    appended: bool,
    /// Lines added to the `history` attribute when the file is closed (restarts).
    history: Vec<String>,
    /// This writer has written the maps over the run so far whole once: from then on
    /// only the cells the flow has touched change (a 3,000 x 3,000 DEM's seven such maps
    /// were 504 MB rewritten at every frame).
    maps_whole: bool,
    /// A lock on the live file's inode while frames go in (see `files::hold`).
    _held: Option<std::fs::File>,
}

fn put_text(v: &mut netcdf::VariableMut, name: &str, value: &str) -> Result<()> {
    v.put_attribute(name, value).with_context(|| format!("attribute {name}"))?;
    Ok(())
}

impl FrameWriter {
    /// Creates the output as classic CDF-5 with every variable defined.
    pub fn create<const D: usize>(
        path: &Path,
        sim: &Simulation<D>,
        products: &ProfileProducts,
        maps: Option<&Maps>,
        meta: &OutputMeta,
    ) -> Result<FrameWriter> {
        let n = sim.particles.len();
        let tmp = crate::output::files::temp_beside(path, "new");
        let made = Self::define(&tmp, sim, products, maps, meta, n);
        let file = match made {
            Ok(f) => f,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
        };
        // The open file follows the rename: frames go on into `path`.
        let held = crate::output::files::hold(&tmp).with_context(|| format!("cannot lock {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("cannot move {} into place", path.display()))?;
        Ok(FrameWriter {
            file,
            path: path.to_path_buf(),
            frames: 0,
            n,
            classic: true,
            appended: false,
            history: Vec::new(),
            maps_whole: false,
            _held: held,
        })
    }

    fn define<const D: usize>(
        path: &Path,
        sim: &Simulation<D>,
        products: &ProfileProducts,
        maps: Option<&Maps>,
        meta: &OutputMeta,
        n: usize,
    ) -> Result<netcdf::FileMut> {
        let mut file =
            netcdf::create_with(path, netcdf::Options::_64BIT_DATA).with_context(|| format!("cannot create {}", path.display()))?;
        file.add_attribute("Conventions", "CF-1.8")?;
        file.add_attribute("title", format!("runout ISPH simulation: {}", sim.scene.name).as_str())?;
        file.add_attribute("institution", "runout")?;
        file.add_attribute("source", source().as_str())?;
        file.add_attribute("history", format!("created by: {}", meta.command).as_str())?;
        file.add_attribute(
            "references",
            "ISPH after Shao & Lo (2003); SPH debris-flow method of the seed paper (Bingham with Mohr-Coulomb yield; Bayi and Wenjia gullies, post-Wenchuan); see the runout README",
        )?;
        if D == 2 {
            file.add_attribute("comment", "2D plane flow: masses, momenta and energies are per metre of depth")?;
        } else {
            file.add_attribute("comment", "3D flow: x, y horizontal, z up")?;
        }
        file.add_attribute("scene", meta.scene_text)?;
        file.add_attribute("scene_name", sim.scene.name.as_str())?;
        file.add_attribute("petsc_options", meta.petsc_options)?;
        file.add_attribute("petsc_pressure_solver", sim.pressure_solver_settings().as_str())?;
        file.add_attribute("petsc_ksp_type", sim.ksp_type().as_str())?;
        file.add_attribute("petsc_pc_type", sim.pc_type().as_str())?;
        file.add_attribute("effects", sim.effects().join("; ").as_str())?;
        file.add_attribute("dx_m", sim.scene.resolution.dx)?;
        file.add_attribute("h_over_dx", sim.scene.resolution.h_factor)?;
        file.add_attribute(if D == 2 { "particle_mass_kg_per_m" } else { "particle_mass_kg" }, sim.particles.mass)?;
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
        let rheology = sim.rheology_fields().is_some();
        if rheology {
            file.add_attribute("rheology", sim.rheology_name())?;
        }
        for var in of_shape::<D>(Shape::Particle).chain(of_shape::<D>(Shape::Frame)).filter(|v| rheology || !v.rheology) {
            define(&mut file, var, None)?;
        }
        // Values that do not change go in once the definitions are done.
        let mut statics: Vec<(String, Vec<f64>)> = Vec::new();
        match maps {
            Some(m) => define_maps(&mut file, sim, m, &mut statics)?,
            None => define_products(&mut file, sim, products, &mut statics)?,
        }
        // Classic files take values only once the definitions are done.
        file.enddef()?;
        let kinds: Vec<u8> = (0..n).map(|i| sim.particles.kind(i) as u8).collect();
        file.variable_mut("kind").expect("defined above").put_values(&kinds, ..)?;
        if let Some(mut crs) = file.variable_mut("crs") {
            crs.put_value(0i32, ())?;
        }
        for (name, data) in statics {
            file.variable_mut(&name).expect("defined above").put_values(&data, ..)?;
        }
        file.sync()?;
        Ok(file)
    }
}

/// The gridded products along x (runs without a DEM), with easting/northing and a
/// `crs` when the scene has a georeference.
fn define_products<const D: usize>(
    file: &mut netcdf::FileMut,
    sim: &Simulation<D>,
    products: &ProfileProducts,
    statics: &mut Vec<(String, Vec<f64>)>,
) -> Result<()> {
    let along = products.current();
    file.add_dimension("distance", along.x.len())?;
    let georef = sim.scene.georeference.as_ref();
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
        let map_crs = geo.crs().map_err(anyhow::Error::msg)?;
        put_crs(&mut crs, &map_crs)?;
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
    for var in of_shape::<D>(Shape::GridFrame).chain(of_shape::<D>(Shape::Grid)) {
        define(file, var, coords)?;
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
    Ok(())
}

/// The maps of a DEM run on the DEM's grid: `easting` and `northing` coordinates of
/// the cell centres, the `crs` grid mapping (the DEM's WKT as GDAL writes it, and CF's
/// transverse Mercator attributes for a UTM zone), the terrain, the release outline.
fn define_maps<const D: usize>(
    file: &mut netcdf::FileMut,
    sim: &Simulation<D>,
    maps: &Maps,
    statics: &mut Vec<(String, Vec<f64>)>,
) -> Result<()> {
    let dem = sim.scene.dem.as_ref().expect("maps come from a DEM scene");
    let (xs, ys) = maps.grid.axes();
    file.add_dimension("northing", ys.len())?;
    file.add_dimension("easting", xs.len())?;
    for (name, std, axis, data) in [("easting", "projection_x_coordinate", "X", xs), ("northing", "projection_y_coordinate", "Y", ys)] {
        let mut v = file.add_variable::<f64>(name, &[name])?;
        put_text(&mut v, "standard_name", std)?;
        put_text(&mut v, "long_name", &format!("{name} of the cell centre ({})", dem.crs.name))?;
        put_text(&mut v, "units", "m")?;
        put_text(&mut v, "axis", axis)?;
        statics.push((name.to_string(), data));
    }
    {
        let mut crs = file.add_variable::<i32>("crs", &[])?;
        put_crs(&mut crs, &dem.crs)?;
        // GDAL's own names: its netCDF driver and rioxarray read these.
        put_text(&mut crs, "spatial_ref", &dem.crs.wkt)?;
        let t = maps.grid.transform;
        put_text(&mut crs, "GeoTransform", &t.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(" "))?;
    }
    {
        let mut b = file.add_variable::<f64>("bed_elevation", &["northing", "easting"])?;
        put_text(&mut b, "standard_name", "surface_altitude")?;
        put_text(&mut b, "long_name", &format!("terrain elevation (the DEM {})", dem.file))?;
        put_text(&mut b, "units", "m")?;
        put_text(&mut b, "grid_mapping", "crs")?;
        statics.push(("bed_elevation".to_string(), maps.grid.values.clone()));
    }
    for var in of_shape::<D>(Shape::MapFrame).chain(of_shape::<D>(Shape::Map)) {
        define(file, var, None)?;
    }
    file.add_attribute("arrival_depth_m", maps.arrival_depth)?;
    file.add_attribute("dem", dem.file.as_str())?;
    // The release outlines, rings one after another, NaN between them.
    let (mut ex, mut ny) = (Vec::new(), Vec::new());
    for poly in sim.scene.releases.iter().flat_map(|r| &r.polygons) {
        if !ex.is_empty() {
            ex.push(f64::NAN);
            ny.push(f64::NAN);
        }
        ex.extend(poly.outer.iter().map(|v| v[0]));
        ny.extend(poly.outer.iter().map(|v| v[1]));
    }
    if !ex.is_empty() {
        file.add_dimension("release_outline_point", ex.len())?;
        for (name, data) in [("release_outline_easting", ex), ("release_outline_northing", ny)] {
            let mut v = file.add_variable::<f64>(name, &["release_outline_point"])?;
            put_text(&mut v, "long_name", "release polygon outer rings, one after another, NaN between them")?;
            put_text(&mut v, "units", "m")?;
            statics.push((name.to_string(), data));
        }
    }
    Ok(())
}

impl FrameWriter {
    /// Opens an existing output to append frames after its last complete one (a
    /// restart); `history` is added to the file's history attribute at close.
    pub fn append<const D: usize>(path: &Path, sim: &Simulation<D>, history: Vec<String>) -> Result<FrameWriter> {
        let held = crate::output::files::hold(path).with_context(|| format!("cannot lock {}", path.display()))?;
        let file = netcdf::append(path).with_context(|| format!("cannot open {} to append", path.display()))?;
        let frames = complete_frames(&file);
        let n = file.dimension("particle").map(|d| d.len()).unwrap_or(0);
        if n != sim.particles.len() {
            bail!("{} holds {n} particles but the scene lays out {}", path.display(), sim.particles.len());
        }
        // Only NetCDF-4 files have a root group.
        let classic = file.root().is_none();
        Ok(FrameWriter { file, path: path.to_path_buf(), frames, n, classic, appended: true, history, maps_whole: false, _held: held })
    }

    pub fn write_frame<const D: usize>(
        &mut self,
        sim: &Simulation<D>,
        products: &ProfileProducts,
        maps: Option<&Maps>,
        diag: &FrameDiagnostics,
    ) -> Result<()> {
        let t = self.frames;
        assert_eq!(sim.particles.len(), self.n);
        let source = FrameSource { sim, along: products.current(), maps, diag, mass_centre: sim.mass_centre() };
        let rheology = sim.rheology_fields().is_some();
        for var in written::<D>(maps.is_some()).filter(|v| rheology || !v.rheology) {
            let Some(mut v) = self.file.variable_mut(var.name) else {
                // A restart appending to an output written before this variable existed.
                if self.appended {
                    continue;
                }
                bail!("no variable {}", var.name);
            };
            let window = maps.map(|m| m.touched()).filter(|_| self.maps_whole);
            let written = match ((var.value)(&source), var.shape, window) {
                (_, Shape::Map, Some(w)) if w.is_empty() => Ok(()),
                (Values::Array(data), Shape::Map, Some(w)) => {
                    v.put_values(&w.cut(maps.map_or(0, |m| m.grid.width), &data), (w.rows.0..w.rows.1, w.cols.0..w.cols.1))
                }
                (Values::Array(data), Shape::Grid | Shape::Map, _) => v.put_values(&data, ..),
                (Values::Array(data), Shape::MapFrame, _) => v.put_values(&data, (t, .., ..)),
                (Values::Array(data), _, _) => v.put_values(&data, (t, ..)),
                (Values::Scalar(x), _, _) => v.put_value(x, [t]),
            };
            written.with_context(|| format!("writing {}", var.name))?;
        }
        self.maps_whole = maps.is_some();
        // The frame's time goes in last, after the rest is synced: it marks the frame complete.
        self.file.sync()?;
        self.file.variable_mut("time").context("no variable time")?.put_value(sim.time, [t])?;
        self.file.sync()?;
        self.frames += 1;
        Ok(())
    }

    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Closes the file; a classic (live) file is rewritten as compressed NetCDF-4.
    pub fn close(self) -> Result<()> {
        let FrameWriter { mut file, path, classic, frames, history, .. } = self;
        if classic {
            file.close()?;
            let tmp = crate::output::files::temp_beside(&path, "nc4-partial");
            rewrite(&path, &tmp, Format::Compressed, frames, &history).inspect_err(|_| {
                let _ = std::fs::remove_file(&tmp);
            })?;
            std::fs::rename(&tmp, &path).with_context(|| format!("cannot move {} over {}", tmp.display(), path.display()))?;
        } else {
            if !history.is_empty() {
                file.add_attribute("history", extended_history(&file, &history).as_str())?;
            }
            file.close()?;
        }
        Ok(())
    }
}

/// Defines a frame variable from its table entry (`coords`: the grid's coordinates and
/// grid mapping, when georeferenced).
fn define<const D: usize>(file: &mut netcdf::FileMut, var: &OutputVar<D>, coords: Option<&str>) -> Result<()> {
    let mut v = file.add_variable::<f64>(var.name, var.shape.dims())?;
    put_text(&mut v, "long_name", var.long_name)?;
    put_text(&mut v, "units", var.units)?;
    if let Some(s) = var.standard_name {
        put_text(&mut v, "standard_name", s)?;
    }
    if var.rheology {
        v.put_attribute("_FillValue", f64::NAN)?;
        put_text(&mut v, "comment", "lagged from the start of the step that produced the frame; NaN on wall particles")?;
    }
    if let Some(comment) = var.missing {
        v.put_attribute("_FillValue", f64::NAN)?;
        put_text(&mut v, "comment", comment)?;
    }
    if matches!(var.shape, Shape::Map | Shape::MapFrame) {
        put_text(&mut v, "grid_mapping", "crs")?;
    }
    if let (Some(c), Shape::GridFrame | Shape::Grid) = (coords, var.shape) {
        put_text(&mut v, "coordinates", c)?;
        put_text(&mut v, "grid_mapping", "crs")?;
    }
    Ok(())
}

/// How [`rewrite`] lays out its copy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Classic CDF-5, the live format (a restart continues in it).
    Classic,
    /// NetCDF-4, frame variables chunked one frame per chunk and compressed (deflate
    /// level 4, shuffle): the format of a finished run.
    Compressed,
}

/// Copies the first `frames` frames of `src` into a new file `dst` in `format`, with
/// `history` lines added to the history attribute.
pub fn rewrite(src: &Path, dst: &Path, format: Format, frames: usize, history: &[String]) -> Result<()> {
    let src_file = netcdf::open(src).with_context(|| format!("cannot reopen {}", src.display()))?;
    let mut out = match format {
        Format::Classic => netcdf::create_with(dst, netcdf::Options::_64BIT_DATA),
        Format::Compressed => netcdf::create(dst),
    }
    .with_context(|| format!("cannot create {}", dst.display()))?;
    for a in src_file.attributes() {
        if a.name() == "history" && !history.is_empty() {
            out.add_attribute("history", extended_history(&src_file, history).as_str())?;
        } else {
            out.add_attribute(a.name(), a.value()?)?;
        }
    }
    for d in src_file.dimensions() {
        if d.is_unlimited() {
            out.add_unlimited_dimension(&d.name())?;
        } else {
            out.add_dimension(&d.name(), d.len())?;
        }
    }
    // Definitions first (classic files take values only after them), then the values.
    let mut plan = Vec::new();
    for v in src_file.variables() {
        let name = v.name();
        let dims: Vec<String> = v.dimensions().iter().map(|d| d.name()).collect();
        let dim_refs: Vec<&str> = dims.iter().map(|s| s.as_str()).collect();
        let len: Vec<usize> = v.dimensions().iter().map(|d| d.len()).collect();
        let kind = match v.vartype() {
            netcdf::types::NcVariableType::Int(netcdf::types::IntType::U8) => 0,
            netcdf::types::NcVariableType::Int(netcdf::types::IntType::I32) => 1,
            _ => 2,
        };
        let mut o = match kind {
            0 => out.add_variable::<u8>(&name, &dim_refs)?,
            1 => out.add_variable::<i32>(&name, &dim_refs)?,
            _ => out.add_variable::<f64>(&name, &dim_refs)?,
        };
        // Frames chunked one at a time; the static maps (northing, easting) whole. Both
        // deflated: a DEM run's maps are mostly zeros outside the flow's path (a 3,000 x
        // 3,000 DEM's six static maps were 433 MB uncompressed).
        if format == Format::Compressed && dims.len() >= 2 {
            let timed = dims[0] == "time";
            let chunk: Vec<usize> = len.iter().enumerate().map(|(k, &l)| if timed && k == 0 { 1 } else { l.max(1) }).collect();
            o.set_chunking(&chunk)?;
            o.set_compression(4, true)?;
        }
        for a in v.attributes() {
            o.put_attribute(a.name(), a.value()?)?;
        }
        plan.push((name, dims, len, kind));
    }
    if format == Format::Classic {
        out.enddef()?;
    }
    for (name, dims, len, kind) in plan {
        let v = src_file.variable(&name).expect("listed above");
        let mut o = out.variable_mut(&name).expect("defined above");
        let timed = dims.first().is_some_and(|d| d == "time");
        match kind {
            0 => o.put_values(&v.get_values::<u8, _>(..)?, ..)?,
            1 if dims.is_empty() => o.put_value(v.get_value::<i32, _>(())?, ())?,
            1 => o.put_values(&v.get_values::<i32, _>(..)?, ..)?,
            _ if dims.is_empty() => o.put_value(v.get_value::<f64, _>(())?, ())?,
            _ if timed && dims.len() == 2 => {
                // Frame by frame: the whole array need not fit in memory.
                for t in 0..frames.min(len[0]) {
                    o.put_values(&v.get_values::<f64, _>((t, ..))?, (t, ..))?;
                }
            }
            _ if timed && dims.len() == 3 => {
                for t in 0..frames.min(len[0]) {
                    o.put_values(&v.get_values::<f64, _>((t, .., ..))?, (t, .., ..))?;
                }
            }
            _ if timed => {
                let all = v.get_values::<f64, _>(..)?;
                if frames > 0 {
                    o.put_values(&all[..frames.min(all.len())], ..)?;
                }
            }
            _ => o.put_values(&v.get_values::<f64, _>(..)?, ..)?,
        }
    }
    out.close()?;
    Ok(())
}

/// The file's history attribute with `lines` added, one per line.
fn extended_history(file: &netcdf::File, lines: &[String]) -> String {
    format!("{}\n{}", text_attribute(file, "history").unwrap_or_default(), lines.join("\n"))
}

/// A global text attribute.
pub fn text_attribute(file: &netcdf::File, name: &str) -> Option<String> {
    match file.attribute(name).map(|a| a.value()) {
        Some(Ok(netcdf::AttributeValue::Str(s))) => Some(s),
        _ => None,
    }
}

/// A text attribute of a variable.
pub fn variable_text_attribute(var: &netcdf::Variable, name: &str) -> Option<String> {
    match var.attribute(name).map(|a| a.value()) {
        Some(Ok(netcdf::AttributeValue::Str(s))) => Some(s),
        _ => None,
    }
}

/// Writes grid-mapping attributes onto the `crs` variable.
/// The `crs` variable's attributes: CF's grid mapping where CF defines the projection
/// (else the EPSG code and name alone), and the WKT, which defines it in every case.
fn put_crs(var: &mut netcdf::VariableMut, crs: &crate::gis::Crs) -> Result<()> {
    let attrs = crate::gis::cf_grid_mapping(crs).unwrap_or_else(|_| {
        let mut a = vec![("long_name", GridMappingValue::Text(crs.name.clone()))];
        if let Some(e) = crs.epsg {
            a.push(("epsg_code", GridMappingValue::Text(format!("EPSG:{e}"))));
        }
        a
    });
    for (k, val) in attrs {
        match val {
            GridMappingValue::Number(x) => var.put_attribute(k, x)?,
            GridMappingValue::Numbers(x) => var.put_attribute(k, x)?,
            GridMappingValue::Text(t) => var.put_attribute(k, t.as_str())?,
        };
    }
    put_text(var, "crs_wkt", &crs.wkt)?;
    Ok(())
}

/// The number of complete frames: those before the first whose `time` is missing (the
/// fill value, or not after the frame before: a frame cut short by a kill).
pub fn complete_frames(file: &netcdf::File) -> usize {
    let Some(v) = file.variable("time") else { return 0 };
    let Ok(time) = v.get_values::<f64, _>(..) else { return 0 };
    let steps = file.variable("steps").and_then(|s| s.get_values::<f64, _>(..).ok()).unwrap_or_default();
    let valid = |x: f64| x.is_finite() && x.abs() < 1e30;
    let mut n = 0;
    for (k, &t) in time.iter().enumerate() {
        let step_ok = steps.get(k).is_none_or(|&s| valid(s));
        if !valid(t) || !step_ok || (k > 0 && t <= time[k - 1]) {
            break;
        }
        n = k + 1;
    }
    n
}

/// What a restart takes from an output: the state at its last frame and the history
/// the summary needs.
pub struct Restart<const D: usize> {
    pub state: SavedState<D>,
    pub frames: usize,
    pub front: Vec<[f64; 2]>,
    pub energy: Vec<[f64; 2]>,
    /// The bulk's largest speed at each frame (the rest criterion's history).
    pub bulk_speed: Vec<[f64; 2]>,
    /// [t, x, y, z] of the fluid's centre of mass at each frame (from the last frame
    /// only, for files written before it was recorded).
    pub mass_centre: Vec<[f64; 4]>,
    pub max_flow_depth: Vec<f64>,
    pub max_speed: Vec<f64>,
    pub max_pressure: Vec<f64>,
    /// DEM runs: the arrival-time map (empty otherwise).
    pub arrival_time: Vec<f64>,
    pub initial_toe_x: f64,
    /// What the scene changed since the file was written (physics keys), one per line.
    pub warnings: Vec<String>,
    /// Set when the last complete frames were damaged: which frame the restart takes.
    pub skipped: Option<String>,
}

/// Reads the state at the last complete frame of `path` for a restart of the scene `sim`
/// (laid out from `scene_text`, with products on `grid`). Refuses, naming what differs,
/// an output of another layout: scene name, particle counts, wall positions, dx, h/dx,
/// the geometry keys, or the products' grid. Changed physics (fluid, gravity, solver...)
/// is accepted with a warning per key, returned in `warnings`.
pub fn read_restart<const D: usize>(
    path: &Path,
    sim: &Simulation<D>,
    scene_text: &str,
    scene_dir: &Path,
    grid: &[f64],
) -> Result<Restart<D>> {
    let scene_name = sim.scene.name.as_str();
    let n_fluid = sim.particles.n_fluid;
    if !path.is_file() {
        bail!("cannot restart from {}: not a file", path.display());
    }
    let f = netcdf::open(path).with_context(|| format!("cannot open {} to restart from", path.display()))?;
    match f.attribute("scene_name").map(|a| a.value()) {
        Some(Ok(netcdf::AttributeValue::Str(name))) if name == scene_name => {}
        Some(Ok(netcdf::AttributeValue::Str(name))) => {
            bail!("{} is an output of scene `{name}`, not `{scene_name}`: cannot restart from it", path.display())
        }
        _ => bail!("{} has no scene_name attribute: not a runout output to restart from", path.display()),
    }
    let refuse = |what: String| -> anyhow::Error {
        anyhow::anyhow!(
            "cannot restart from {}: {what}; the run it holds cannot be continued with this scene (start a new run instead)",
            path.display()
        )
    };
    let warnings = match text_attribute(&f, "scene") {
        Some(recorded) => compare_scenes(&recorded, scene_text, scene_dir).map_err(refuse)?,
        None => bail!("{} does not record its scene: not a runout output to restart from", path.display()),
    };
    let n_file = f.dimension("particle").map(|d| d.len()).unwrap_or(0);
    let kinds: Vec<u8> = f.variable("kind").and_then(|k| k.get_values::<u8, _>(..).ok()).unwrap_or_default();
    let n_fluid_file = kinds.iter().filter(|&&k| k == 0).count();
    if n_fluid_file != n_fluid || n_file != sim.particles.len() {
        return Err(refuse(format!(
            "it holds {n_fluid_file} fluid and {} wall particles, the scene lays out {n_fluid} and {}",
            n_file - n_fluid_file,
            sim.particles.n_wall()
        )));
    }
    let get = |name: &str| -> Result<Vec<f64>> {
        Ok(f.variable(name)
            .with_context(|| format!("{} has no `{name}`: not a runout output", path.display()))?
            .get_values::<f64, _>(..)?)
    };
    let complete = complete_frames(&f);
    let Some(last) = complete.checked_sub(1) else { bail!("{} holds no complete frame to restart from", path.display()) };
    // The last frame whose every particle field a restart reads is whole: a copy cut
    // short, or a disk that filled, can leave fill values under a written time.
    let restart_fields: Vec<&str> = of_shape::<D>(Shape::Particle).filter(|v| v.restart).map(|v| v.name).collect();
    // A classic file cut short (a copy, a full disk) reads zeros past its end: a frame
    // whose time survived the cut can hold zeros after it. No frame has a fluid density
    // of 0 or every particle at the origin, and a field that is not all zeros in the
    // first frame is all zeros in a later one only by such a cut, or where it can be at
    // rest or unyielded (velocities, pressure, flags), which this does not ask of them.
    let fluid = |name: &str, k: usize| -> Option<Vec<f64>> {
        f.variable(name).and_then(|v| v.get_values::<f64, _>((k, ..)).ok()).filter(|v| v.len() >= n_fluid).map(|mut v| {
            v.truncate(n_fluid);
            v
        })
    };
    let all_zero = |v: &[f64]| v.iter().all(|&x| x == 0.0);
    let never_all_zero = ["x", "y", "z", "density", "viscosity_eff"];
    // Whether each restart field is nonzero somewhere in the first frame (asked only of
    // the fields that are never all zero).
    let nonzero_at_first: Vec<bool> =
        restart_fields.iter().map(|name| never_all_zero.contains(name) && fluid(name, 0).is_some_and(|v| !all_zero(&v))).collect();
    let whole = |k: usize| {
        restart_fields.iter().zip(&nonzero_at_first).all(|(name, &nonzero_at_first)| {
            fluid(name, k).is_some_and(|v| {
                v.iter().all(|x| x.is_finite() && x.abs() < 1e30)
                    && !(nonzero_at_first && all_zero(&v))
                    && (*name != "density" || v.iter().all(|&x| x > 0.0))
            })
        })
    };
    let Some(k) = (0..=last).rev().find(|&k| whole(k)) else {
        bail!("{}: no frame of its {complete} holds a whole particle state (every one has missing, non-finite or cut-short values): the file is damaged beyond a restart", path.display())
    };
    let frames = k + 1;
    let skipped = (k < last).then(|| {
        let t: Vec<f64> = f.variable("time").and_then(|v| v.get_values::<f64, _>(..).ok()).unwrap_or_default();
        let dropped = if k + 1 == last { format!("frame {last} is") } else { format!("frames {} to {last} are", k + 1) };
        format!(
            "{}: restarting from frame {k} (t = {} s), the last whole one: {dropped} damaged (missing, non-finite or cut-short values) and dropped",
            path.display(),
            t.get(k).copied().unwrap_or(f64::NAN)
        )
    });
    // Walls never move: the file's wall particles must be the scene's.
    let axes = crate::sph::core::space::axis_names(D);
    let first: Vec<Vec<f64>> = axes
        .iter()
        .map(|a| Ok(f.variable(a).with_context(|| format!("no `{a}`"))?.get_values::<f64, _>((0, ..))?))
        .collect::<Result<_>>()?;
    let p = &sim.particles;
    let tol = 1e-9 * sim.scene.resolution.dx.max(1e-300) * 1e3;
    if let Some(i) = (n_fluid..p.len()).find(|&i| (0..D).any(|a| (first[a][i] - p.x[i][a]).abs() > tol)) {
        let file_at: Vec<String> = (0..D).map(|a| first[a][i].to_string()).collect();
        let scene_at: Vec<String> = (0..D).map(|a| p.x[i][a].to_string()).collect();
        return Err(refuse(format!(
            "wall particle {i} lies at ({}) in the file and at ({}) in the scene: the walls or the terrain moved",
            file_at.join(", "),
            scene_at.join(", ")
        )));
    }
    if let Some(dem) = &sim.scene.dem {
        let (xs, ys) = dem.surface.grid.axes();
        let (fx, fy) = (get("easting")?, get("northing")?);
        let same = |a: &[f64], b: &[f64]| a.len() == b.len() && a.iter().zip(b).all(|(p, q)| (p - q).abs() <= 1e-6 * q.abs().max(1.0));
        if !(same(&fx, &xs) && same(&fy, &ys)) {
            return Err(refuse(format!(
                "its maps are {} x {} cells from ({:?}, {:?}), the scene's DEM grid {} x {} from ({:?}, {:?})",
                fx.len(),
                fy.len(),
                fx.first(),
                fy.first(),
                xs.len(),
                ys.len(),
                xs.first(),
                ys.first()
            )));
        }
    } else {
        let distance = get("distance")?;
        if distance.len() != grid.len() || distance.iter().zip(grid).any(|(a, b)| (a - b).abs() > tol) {
            return Err(refuse(format!(
                "its products' grid has {} bins from {:?} to {:?} m, the scene's {} from {:?} to {:?} m",
                distance.len(),
                distance.first(),
                distance.last(),
                grid.len(),
                grid.first(),
                grid.last()
            )));
        }
    }
    let time = get("time")?;
    let frame = |name: &str| -> Result<Vec<f64>> {
        let v: Vec<f64> = f.variable(name).with_context(|| format!("no `{name}`"))?.get_values::<f64, _>((k, ..))?;
        Ok(v[..n_fluid.min(v.len())].to_vec())
    };
    let (front, energy, steps, a_max, toe) =
        (get("front")?, get("kinetic_energy")?, get("steps")?, get("max_acceleration")?, get("deposit_toe")?);
    // Outputs written before the bulk speed was recorded count as moving until then.
    let bulk_speed = if f.variable("bulk_speed").is_some() { get("bulk_speed")? } else { vec![f64::INFINITY; time.len()] };
    let mass_centre: Vec<[f64; 4]> = if f.variable("mass_centre_x").is_some() {
        let (x, z) = (get("mass_centre_x")?, get("mass_centre_z")?);
        let y = if D == 3 { get("mass_centre_y")? } else { vec![0.0; x.len()] };
        (0..=k).map(|j| [time[j], x[j], y[j], z[j]]).collect()
    } else {
        Vec::new()
    };
    // The particle state is what the variable table marks for a restart.
    let mut particle: std::collections::HashMap<&str, Vec<f64>> =
        of_shape::<D>(Shape::Particle).filter(|v| v.restart).map(|v| Ok((v.name, frame(v.name)?))).collect::<Result<_>>()?;
    let mut take = |name: &str| particle.remove(name).with_context(|| format!("the variable table marks no restart field {name}"));
    let position: Vec<Vec<f64>> = axes.iter().map(|a| take(a)).collect::<Result<_>>()?;
    let velocity: Vec<Vec<f64>> = crate::sph::core::space::velocity_names(D).iter().map(|a| take(a)).collect::<Result<_>>()?;
    if let Some(bad) = position.iter().chain(&velocity).find_map(|v| v.iter().position(|x| !x.is_finite() || x.abs() > 1e30)) {
        bail!("{}: frame {k} (t = {} s) has no valid value for fluid particle {bad}: the file is damaged", path.display(), time[k]);
    }
    let vectors = |c: &[Vec<f64>]| -> Vec<crate::sph::core::space::Vector<D>> {
        (0..c[0].len()).map(|i| crate::sph::core::space::Vector::<D>::from_fn(|a, _| c[a][i])).collect()
    };
    let state = SavedState {
        time: time[k],
        step: steps[k] as u64,
        a_max: a_max[k],
        dt: if f.variable("dt").is_some() { get("dt")?[k] } else { 0.0 },
        x: vectors(&position),
        v: vectors(&velocity),
        pressure: take("pressure")?,
        density: take("density")?,
    };
    let series = |v: &[f64]| time[..frames].iter().zip(v).map(|(&t, &x)| [t, x]).collect::<Vec<_>>();
    Ok(Restart {
        state,
        frames,
        front: series(&front),
        energy: series(&energy),
        bulk_speed: series(&bulk_speed),
        mass_centre,
        max_flow_depth: get("max_flow_depth")?,
        max_speed: get("max_speed")?,
        max_pressure: get("max_pressure")?,
        arrival_time: if sim.scene.dem.is_some() { get("arrival_time")? } else { Vec::new() },
        initial_toe_x: toe[0],
        warnings,
        skipped,
    })
}

/// Scene keys a restart may change without a word: when to stop and how often to write.
const RESTART_FREE: [&str; 6] = ["name", "description", "time.end", "time.stop_at_rest", "output.interval", "reference"];

/// Scene keys that fix the layout: a restart that changes one is refused.
const RESTART_LAYOUT: [&str; 9] =
    ["resolution", "fluid_block", "box", "wall", "release", "terrain", "periodic", "georeference", "output.grid_spacing"];

/// The differences between the scene a file records and the one given for its restart:
/// an error naming the first layout key that differs, else a warning per changed key.
pub fn compare_scenes(recorded: &str, given: &str, scene_dir: &Path) -> std::result::Result<Vec<String>, String> {
    let parse = |t: &str| -> std::result::Result<toml::Table, String> {
        toml::from_str(t).map_err(|e| format!("the recorded scene does not parse: {}", e.message()))
    };
    let (a, b) = (parse(recorded)?, parse(given)?);
    let (mut fa, mut fb) = (Vec::new(), Vec::new());
    flatten("", &toml::Value::Table(a), &mut fa);
    flatten("", &toml::Value::Table(b), &mut fb);
    let get = |v: &[(String, String)], k: &str| v.iter().find(|(key, _)| key == k).map(|(_, x)| x.clone());
    let mut keys: Vec<String> = fa.iter().chain(&fb).map(|(k, _)| k.clone()).collect();
    keys.sort();
    keys.dedup();
    let starts = |k: &str, p: &str| k == p || k.starts_with(&format!("{p}.")) || k.starts_with(&format!("{p}["));
    let mut warnings = Vec::new();
    for k in keys {
        let (x, y) = (get(&fa, &k), get(&fb, &k));
        if x == y || RESTART_FREE.iter().any(|p| starts(&k, p)) || same_path_key(&k, &x, &y, scene_dir) {
            continue;
        }
        let show = |v: &Option<String>| v.clone().unwrap_or_else(|| "(absent)".into());
        if RESTART_LAYOUT.iter().any(|p| starts(&k, p)) {
            return Err(format!("the scene's `{k}` is {} in the file and {} now", show(&x), show(&y)));
        }
        warnings.push(format!("`{k}` changed from {} to {}", show(&x), show(&y)));
    }
    Ok(warnings)
}

/// Whether `key` names a file (`release[0].polygon_file`...) and both values name the
/// same one: an ensemble member records its paths absolute, the scene it came from
/// relative to its folder.
fn same_path_key(key: &str, a: &Option<String>, b: &Option<String>, scene_dir: &Path) -> bool {
    let general: String = {
        // release[3].polygon_file -> release[].polygon_file
        let mut out = String::new();
        let mut skipping = false;
        for c in key.chars() {
            match c {
                '[' => {
                    skipping = true;
                    out.push('[');
                }
                ']' => {
                    skipping = false;
                    out.push(']');
                }
                _ if skipping => {}
                _ => out.push(c),
            }
        }
        out
    };
    if !crate::scene::PATH_KEYS.contains(&general.as_str()) {
        return false;
    }
    let resolve = |v: &Option<String>| -> Option<PathBuf> {
        let text: String = toml::from_str::<toml::Table>(&format!("v = {}", v.as_ref()?)).ok()?.get("v")?.as_str()?.to_string();
        let p = Path::new(&text);
        let p = if p.is_absolute() { p.to_path_buf() } else { scene_dir.join(p) };
        Some(p.canonicalize().unwrap_or(p))
    };
    matches!((resolve(a), resolve(b)), (Some(x), Some(y)) if x == y)
}

/// Leaf values of a TOML tree as (dotted key, value text); arrays of tables indexed.
fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, x, out);
            }
        }
        toml::Value::Array(items) if items.iter().all(|i| i.is_table()) && !items.is_empty() => {
            for (i, x) in items.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
        }
        // Numbers compare by value: 1000 and 1000.0 are one density.
        toml::Value::Integer(i) => out.push((prefix.to_string(), format!("{}", *i as f64))),
        toml::Value::Float(x) => out.push((prefix.to_string(), format!("{x}"))),
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

/// The maps' grid and CRS of a DEM run's output.
pub fn open_maps(output: &Path) -> Result<(crate::gis::Grid, crate::gis::Crs, netcdf::File)> {
    if !output.is_file() {
        bail!("cannot open {}: not a file; give the NetCDF output of `runout run --out`", output.display());
    }
    let file = netcdf::open(output).with_context(|| format!("cannot open {} as NetCDF", output.display()))?;
    let (Some(xs), Some(ys)) = (file.variable("easting"), file.variable("northing")) else {
        bail!("{} holds no maps: only a run over a DEM (terrain.dem) writes them", output.display());
    };
    if xs.dimensions().len() != 1 || xs.dimensions()[0].name() != "easting" {
        bail!(
            "{} holds no maps: its `easting` is not the map axis (a 2D georeferenced profile?); only a run over a DEM writes maps",
            output.display()
        );
    }
    let (xs, ys): (Vec<f64>, Vec<f64>) = (xs.get_values(..)?, ys.get_values(..)?);
    let transform =
        crate::gis::Grid::transform_of(&xs, &ys).with_context(|| format!("{}: the map axes are not evenly spaced", output.display()))?;
    let text = |name: &str| file.variable("crs").and_then(|v| variable_text_attribute(&v, name));
    let wkt = text("crs_wkt").with_context(|| format!("{}: its `crs` has no crs_wkt attribute", output.display()))?;
    let name = text("long_name").unwrap_or_default();
    let grid = crate::gis::Grid { width: xs.len(), height: ys.len(), transform, values: Vec::new() };
    Ok((grid, crate::gis::Crs { wkt, epsg: None, name }, file))
}

#[cfg(test)]
mod tests {
    use super::compare_scenes;

    #[test]
    fn restart_scene_comparison() {
        let a = "name = \"s\"\n[time]\nend = 1.0\n[fluid]\ndensity = 1000\n[resolution]\ndx = 0.01\n";
        assert_eq!(compare_scenes(a, &a.replace("end = 1.0", "end = 2.0"), std::path::Path::new(".")).unwrap(), Vec::<String>::new());
        assert_eq!(compare_scenes(a, &a.replace("1000", "1000.0"), std::path::Path::new(".")).unwrap(), Vec::<String>::new());
        let w = compare_scenes(a, &a.replace("density = 1000", "density = 1200"), std::path::Path::new(".")).unwrap();
        assert!(w.len() == 1 && w[0].contains("fluid.density"), "{w:?}");
        let e = compare_scenes(a, &a.replace("dx = 0.01", "dx = 0.02"), std::path::Path::new(".")).unwrap_err();
        assert!(e.contains("resolution.dx") && e.contains("0.01") && e.contains("0.02"), "{e}");
    }
}
