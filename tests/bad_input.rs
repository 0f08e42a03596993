//! Bad input: every class exits non-zero with one clear message (naming the file, line
//! and key where there is one), never a panic or a backtrace, and writes nothing over
//! existing output.
use std::path::PathBuf;
use std::process::{Command, Output};

fn runout() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_runout"));
    c.env_remove("RUST_BACKTRACE");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("runout-bad-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn case(name: &str) -> String {
    format!("{}/cases/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn dam_break_with(from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(case("dam_break.toml")).unwrap();
    assert!(text.contains(from), "{from:?} not in the dam break scene");
    let p = tmp(&format!("scene-{:x}.toml", fxhash(from, to)));
    std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    p
}

fn fxhash(a: &str, b: &str) -> u64 {
    a.bytes().chain(b.bytes()).fold(0xcbf29ce484222325u64, |h, c| (h ^ c as u64).wrapping_mul(0x100000001b3))
}

/// Runs and checks: non-zero exit, one `error:` line containing every `needle`, no
/// panic, and the existing output files untouched.
fn refuses(args: &[&str], needles: &[&str]) -> String {
    static CALL: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let k = CALL.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let (nc, json) = (tmp(&format!("untouched{k}.nc")), tmp(&format!("untouched{k}.json")));
    std::fs::write(&nc, b"keep me").unwrap();
    std::fs::write(&json, b"keep me too").unwrap();
    let out: Output = runout().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "{args:?} succeeded: {err}");
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE") && !err.contains("stack backtrace"), "{args:?} panicked: {err}");
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{args:?}: one error line, got {err}");
    for n in needles {
        assert!(errors[0].contains(n), "{args:?}: error lacks {n:?}: {err}");
    }
    assert_eq!(std::fs::read(&nc).unwrap(), b"keep me");
    assert_eq!(std::fs::read(&json).unwrap(), b"keep me too");
    err
}

fn run_scene(p: &PathBuf) -> Vec<String> {
    vec!["run".into(), p.to_str().unwrap().into(), "-q".into()]
}

fn refuses_scene(p: PathBuf, needles: &[&str]) {
    let args = run_scene(&p);
    let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    refuses(&args, needles);
}

#[test]
fn malformed_toml_names_the_line() {
    refuses_scene(dam_break_with("[fluid]\n", "[fluid\n"), &["line", "[fluid"]);
    refuses_scene(dam_break_with("density = 1000.0", "density = = 1"), &["line"]);
}

#[test]
fn unknown_missing_and_wrongly_typed_keys() {
    refuses_scene(dam_break_with("[fluid]\n", "[fluid]\nviscosty = 1.0\n"), &["viscosty", "line"]);
    refuses_scene(dam_break_with("density = 1000.0\n", ""), &["density"]);
    refuses_scene(dam_break_with("dx = 0.005", "dx = \"three\""), &["dx", "line"]);
    refuses_scene(dam_break_with("[time]\nend = 0.31", "[time]\nend = [0.31]"), &["end"]);
}

#[test]
fn non_positive_density_dx_viscosity_and_bad_friction() {
    refuses_scene(dam_break_with("density = 1000.0", "density = 0.0"), &["fluid.density", "positive"]);
    refuses_scene(dam_break_with("density = 1000.0", "density = -5.0"), &["fluid.density"]);
    refuses_scene(dam_break_with("dx = 0.005", "dx = 0.0"), &["resolution.dx"]);
    refuses_scene(dam_break_with("dx = 0.005", "dx = -0.005"), &["resolution.dx"]);
    refuses_scene(dam_break_with("viscosity = 1.0e-3", "viscosity = -1.0"), &["fluid.viscosity"]);
    let bingham = |phi: &str| dam_break_with("viscosity = 1.0e-3", &format!("\n[fluid.rheology]\nmodel = \"bingham\"\nviscosity = 1.0\ncohesion = 10.0\nfriction_deg = {phi}"));
    refuses_scene(bingham("90.0"), &["friction_deg"]);
    refuses_scene(bingham("-1.0"), &["friction_deg"]);
    refuses_scene(bingham("nan"), &["friction_deg"]);
}

#[test]
fn bad_terrain_profiles_name_file_and_line() {
    let scene = |csv: &str| {
        let path = tmp(&format!("profile-{:x}.csv", fxhash(csv, "")));
        std::fs::write(&path, csv).unwrap();
        let text = std::fs::read_to_string(case("slope_release.toml")).unwrap().replace("points = [[-0.1, 1.26], [2.0, 0.0], [5.0, 0.0]]", &format!("profile = {:?}", path.to_str().unwrap()));
        let p = tmp(&format!("terrain-{:x}.toml", fxhash(csv, "t")));
        std::fs::write(&p, text).unwrap();
        p
    };
    refuses_scene(scene("x,z\n-0.1,1.26\n2.0,abc\n5,0\n"), &["line 3", "non-numeric"]);
    refuses_scene(scene("-0.1,1.26\n2.0,0\n1.0,0\n"), &["increase strictly"]);
    refuses_scene(scene("-0.1,1.26\n2.0,0\n2.0,0\n"), &["increase strictly"]);
    refuses_scene(scene("-0.1,1.26\n"), &["at least two"]);
    refuses_scene(scene("-0.1,1.26\n2.0,NaN\n5,0\n"), &["not finite"]);
    refuses_scene(scene(""), &["at least two"]);
}

#[test]
fn release_zones_under_or_outside_the_terrain() {
    let base = std::fs::read_to_string(case("slope_release.toml")).unwrap();
    for (poly, needle) in [("[[2.5, -0.5], [3.5, -0.5], [3.0, -0.1]]", "under the terrain"), ("[[-1.0, 1.17], [0.5, 0.9], [0.5, 1.1]]", "outside the terrain profile")] {
        let p = tmp(&format!("release-{:x}.toml", fxhash(poly, "")));
        std::fs::write(&p, base.replace("polygon = [[0.05, 1.17], [0.5, 0.9], [0.5, 1.1], [0.05, 1.37]]", &format!("polygon = {poly}"))).unwrap();
        refuses_scene(p, &["release[0].polygon", needle]);
    }
}

#[test]
fn outputs_that_cannot_be_written() {
    let scene = case("dam_break.toml");
    refuses(&["run", &scene, "-q", "--set", "time.end=0.01", "--out", "/nonexistent/dir/out.nc"], &["/nonexistent/dir/out.nc"]);
    refuses(&["run", &scene, "-q", "--set", "time.end=0.01", "--summary", "/nonexistent/dir/s.json"], &["/nonexistent/dir/s.json"]);
    // A full disk: /dev/full fails every write with ENOSPC. (--out refuses device files
    // outright: netcdf-c unlinks a file it fails to create.)
    refuses(&["run", &scene, "-q", "--force", "--set", "time.end=0.01", "--summary", "/dev/full"], &["No space left"]);
    refuses(&["run", &scene, "-q", "--force", "--set", "time.end=0.01", "--out", "/dev/full"], &["not a regular file"]);
    assert!(!std::path::Path::new("/dev/full").is_file(), "/dev/full is still a device");
    // An existing output is never overwritten without --force.
    let existing = tmp("existing.nc");
    std::fs::write(&existing, b"an earlier run").unwrap();
    refuses(&["run", &scene, "-q", "--out", existing.to_str().unwrap()], &["exists", "--force"]);
    assert_eq!(std::fs::read(&existing).unwrap(), b"an earlier run");
}

#[test]
fn a_disk_that_fills_up_mid_run_keeps_the_frames_before() {
    // A 400 kB tmpfs fills after a few frames of the dam break. Mounting needs root:
    // where it is refused the test says so and checks nothing.
    let dir = tmp("small");
    std::fs::create_dir_all(&dir).unwrap();
    let mounted = Command::new("mount").args(["-t", "tmpfs", "-o", "size=400k", "tmpfs", dir.to_str().unwrap()]).status().map(|s| s.success()).unwrap_or(false);
    if !mounted {
        println!("skipped: cannot mount a small tmpfs here (not root)");
        return;
    }
    let nc = dir.join("out.nc");
    let out = runout().args(["run", &case("dam_break.toml"), "-q", "--out", nc.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    let frames = netcdf::open(&nc).ok().and_then(|f| f.dimension("time").map(|d| d.len()));
    let _ = Command::new("umount").arg(&dir).status();
    assert!(!out.status.success(), "the run must fail when the disk is full");
    assert!(!err.contains("panicked") && err.contains("error") && (err.contains("space") || err.contains("HDF")), "{err}");
    let frames = frames.expect("the partial output still opens");
    println!("disk full: the output opens with {frames} frames; error: {}", err.lines().last().unwrap_or(""));
    assert!(frames >= 1);
}

#[test]
fn petsc_trouble_and_foreign_restart_files() {
    let scene = case("dam_break.toml");
    refuses(&["run", &scene, "-q", "--set", "time.end=0.01", "--", "-ksp_max_it", "1"], &["DIVERGED_ITS"]);
    // An option PETSc does not know is reported, and the run goes on.
    let out = runout().args(["run", &scene, "-q", "--set", "time.end=0.005", "--", "-ksp_tpye", "gmres"]).output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("-ksp_tpye was given but not used"));
    // A restart from another scene's output.
    let other = tmp("other.nc");
    let _ = std::fs::remove_file(&other);
    let out = runout().args(["run", &case("hydrostatic.toml"), "-q", "--set", "time.end=0.004", "--set", "output.interval=0.002", "--out", other.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let before = std::fs::read(&other).unwrap();
    refuses(&["run", &scene, "-q", "--restart", other.to_str().unwrap()], &["hydrostatic", "dam_break", "cannot restart"]);
    assert_eq!(std::fs::read(&other).unwrap(), before, "the foreign file is left as it was");
    refuses(&["run", &scene, "-q", "--restart", "/nonexistent.nc"], &["/nonexistent.nc"]);
}
