//! Particle frames in NetCDF-4 (CF-1.8): an unlimited `time` dimension, a `particle`
//! dimension, units on every variable, the scene and solver options as global
//! attributes. Every frame is synced when written, so an interrupted run keeps the
//! frames before it. All netcdf calls happen on the calling (main) thread.

use crate::rheology::YIELD_SHEAR_RATE;
use crate::simulation::Simulation;
use std::path::Path;

pub struct FrameWriter {
    file: netcdf::FileMut,
    frames: usize,
    n: usize,
}

/// Rheology variables, written when the scene tracks eta': (name, long_name, units).
const RHEOLOGY_FIELDS: [(&str, &str, &str); 3] = [
    ("viscosity_eff", "equivalent viscosity eta'", "Pa s"),
    ("shear_rate", "shear rate sqrt(gammadot_ab gammadot_ab / 2)", "s-1"),
    ("yielded", "1 where the shear rate exceeds the yield threshold, else 0", "1"),
];

/// Per-particle variables: (name, long_name, units, standard_name).
const FIELDS: [(&str, &str, &str, Option<&str>); 6] = [
    ("x", "horizontal position", "m", None),
    ("z", "vertical position", "m", Some("height")),
    ("u", "horizontal velocity", "m s-1", None),
    ("w", "vertical velocity", "m s-1", Some("upward_air_velocity")),
    ("pressure", "pressure (gauge, zero at the free surface)", "Pa", None),
    ("density", "normalised summation density", "kg m-3", None),
];

impl FrameWriter {
    pub fn create(path: &Path, sim: &Simulation, scene_text: &str, command: &str) -> Result<FrameWriter, netcdf::Error> {
        let n = sim.particles.len();
        let mut file = netcdf::create(path)?;
        file.add_attribute("Conventions", "CF-1.8")?;
        file.add_attribute("title", format!("runout ISPH simulation: {}", sim.scene.name).as_str())?;
        file.add_attribute("institution", "runout")?;
        file.add_attribute("source", format!("runout {}", env!("CARGO_PKG_VERSION")).as_str())?;
        file.add_attribute("history", command)?;
        file.add_attribute(
            "references",
            "ISPH after Shao & Lo (2003); SPH debris-flow method of the seed paper (Bayi and Wenjia gullies, post-Wenchuan)",
        )?;
        file.add_attribute("featureType", "point")?;
        file.add_attribute("scene", scene_text)?;
        file.add_attribute("petsc_ksp_type", sim.ksp_type().as_str())?;
        file.add_attribute("petsc_pc_type", sim.pc_type().as_str())?;
        file.add_attribute("dx_m", sim.scene.resolution.dx)?;
        file.add_attribute("h_over_dx", sim.scene.resolution.h_factor)?;
        file.add_attribute("particle_mass_kg_per_m", sim.particles.mass)?;
        file.add_unlimited_dimension("time")?;
        file.add_dimension("particle", n)?;
        {
            let mut t = file.add_variable::<f64>("time", &["time"])?;
            t.put_attribute("units", "s")?;
            t.put_attribute("standard_name", "time")?;
            t.put_attribute("long_name", "simulated time since start")?;
            t.put_attribute("axis", "T")?;
        }
        {
            let mut k = file.add_variable::<u8>("kind", &["particle"])?;
            k.put_attribute("long_name", "particle kind")?;
            k.put_attribute("flag_values", vec![0u8, 1u8])?;
            k.put_attribute("flag_meanings", "fluid wall")?;
            k.put_attribute("units", "1")?;
            let kinds: Vec<u8> = (0..n).map(|i| sim.particles.kind(i) as u8).collect();
            k.put_values(&kinds, ..)?;
        }
        for (name, long, units, std) in FIELDS {
            let mut v = file.add_variable::<f64>(name, &["time", "particle"])?;
            v.set_chunking(&[1, n.max(1)])?;
            v.set_compression(4, true)?;
            v.put_attribute("long_name", long)?;
            v.put_attribute("units", units)?;
            if let Some(s) = std {
                v.put_attribute("standard_name", s)?;
            }
        }
        if sim.rheology_fields().is_some() {
            file.add_attribute("rheology", sim.rheology_name())?;
            for (name, long, units) in RHEOLOGY_FIELDS {
                let mut v = file.add_variable::<f64>(name, &["time", "particle"])?;
                v.set_chunking(&[1, n.max(1)])?;
                v.set_compression(4, true)?;
                v.put_attribute("long_name", long)?;
                v.put_attribute("units", units)?;
                v.put_attribute("_FillValue", f64::NAN)?;
                v.put_attribute("comment", "lagged from the start of the step that produced the frame; NaN on wall particles")?;
            }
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
                v.put_attribute("long_name", format!("{long}: {what}").as_str())?;
                v.put_attribute("units", "m")?;
                v.put_values(data.as_slice(), ..)?;
            }
        }
        {
            let mut f = file.add_variable::<f64>("front", &["time"])?;
            f.put_attribute("long_name", "largest x of any fluid particle")?;
            f.put_attribute("units", "m")?;
        }
        file.sync()?;
        Ok(FrameWriter { file, frames: 0, n })
    }

    pub fn write_frame(&mut self, sim: &Simulation) -> Result<(), netcdf::Error> {
        let t = self.frames;
        let p = &sim.particles;
        assert_eq!(p.len(), self.n);
        self.file.variable_mut("time").unwrap().put_value(sim.time, [t])?;
        self.file.variable_mut("front").unwrap().put_value(sim.front(), [t])?;
        for (name, data) in [("x", &p.x), ("z", &p.z), ("u", &p.u), ("w", &p.w), ("pressure", &p.pressure), ("density", &p.density)] {
            self.file.variable_mut(name).unwrap().put_values(data.as_slice(), (t, ..))?;
        }
        if let Some((eta, shear)) = sim.rheology_fields() {
            let pad = |v: Vec<f64>| -> Vec<f64> { v.into_iter().chain(std::iter::repeat(f64::NAN)).take(self.n).collect() };
            let yielded: Vec<f64> = shear.iter().map(|&g| if g > YIELD_SHEAR_RATE { 1.0 } else { 0.0 }).collect();
            for (name, data) in [("viscosity_eff", pad(eta.to_vec())), ("shear_rate", pad(shear.to_vec())), ("yielded", pad(yielded))] {
                self.file.variable_mut(name).unwrap().put_values(data.as_slice(), (t, ..))?;
            }
        }
        self.file.sync()?;
        self.frames += 1;
        Ok(())
    }

    pub fn frames(&self) -> usize {
        self.frames
    }

    pub fn close(self) -> Result<(), netcdf::Error> {
        self.file.close()
    }
}
