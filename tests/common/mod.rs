//! Shared helpers for the validation tests: one PETSc initialisation per test binary.
#![allow(dead_code)]

use runout::scene::Scene;
use runout::simulation::Simulation;
use std::path::PathBuf;
use std::sync::Mutex;

/// PETSc is not thread-safe and the test harness runs tests on threads: every test that
/// touches PETSc holds this lock.
pub static PETSC: Mutex<()> = Mutex::new(());

pub fn init() -> std::sync::MutexGuard<'static, ()> {
    let guard = PETSC.lock().unwrap_or_else(|e| e.into_inner());
    runout::petsc::initialize(&[]).expect("PETSc initialises");
    guard
}

/// The runout binary under test.
pub fn runout() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_runout"))
}

/// A path `name` in this test binary's own temporary folder (runout-TAG-PID), with no
/// file left at it.
pub fn tmp(tag: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("runout-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

pub fn case(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("cases").join(name)
}

/// Reference data shipped with the repository (data/reference/).
pub fn reference(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/reference").join(name);
    assert!(p.exists(), "reference data {} missing from the repository", p.display());
    p
}

pub fn load(name: &str) -> Scene {
    Scene::from_file(&case(name)).expect("case parses")
}

/// Runs to time t (no output), returning the simulation.
pub fn run_to<const D: usize>(sim: &mut Simulation<D>, t: f64) {
    while sim.time < t - 1e-12 {
        sim.advance(t).expect("step succeeds");
    }
}

/// A GeoTIFF of `values` (w x h, row 0 first) with the transform and EPSG code given,
/// -9999 declared as nodata.
pub fn geotiff(path: &std::path::Path, w: usize, h: usize, transform: [f64; 6], epsg: u32, values: Vec<f32>) {
    let driver = gdal::DriverManager::get_driver_by_name("GTiff").unwrap();
    let mut ds = driver.create_with_band_type::<f32, _>(path, w, h, 1).unwrap();
    ds.set_geo_transform(&transform).unwrap();
    ds.set_spatial_ref(&gdal::spatial_ref::SpatialRef::from_epsg(epsg).unwrap()).unwrap();
    let mut band = ds.rasterband(1).unwrap();
    band.set_no_data_value(Some(-9999.0)).unwrap();
    band.write((0, 0), (w, h), &mut gdal::raster::Buffer::new((w, h), values)).unwrap();
}

/// Prints one measured number for docs/VALIDATION.md, whose summary table
/// `bench/validation.py` rewrites from these lines (the suite run with `--nocapture`):
/// the case, what is measured at which resolution, the value, the reference value, and
/// the bound the test holds it to. Called before the test's assertion, so a failing run
/// still reports what it measured.
pub fn record(case: &str, quantity: &str, measured: String, reference: &str, held: &str) {
    println!("runout-validation\t{case}\t{quantity}\t{measured}\t{reference}\t{held}");
}
