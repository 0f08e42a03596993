//! The same scene gives bit-identical output with 1 and 2 threads: every parallel loop
//! is a per-particle map, with no order-dependent parallel sums.
use std::process::Command;

#[test]
fn one_and_two_threads_give_bit_identical_frames() {
    let dir = std::env::temp_dir().join(format!("runout-threads-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = format!("{}/cases/slope_release.toml", env!("CARGO_MANIFEST_DIR"));
    let mut frames = Vec::new();
    for threads in ["1", "2"] {
        let nc = dir.join(format!("threads{threads}.nc"));
        let _ = std::fs::remove_file(&nc);
        let out = Command::new(env!("CARGO_BIN_EXE_runout"))
            .env("RAYON_NUM_THREADS", threads)
            .args(["run", &scene, "-q", "--set", "time.end=0.5", "--out", nc.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let f = netcdf::open(&nc).unwrap();
        let mut all = Vec::new();
        for name in ["x", "z", "u", "w", "pressure", "density", "viscosity_eff", "flow_depth"] {
            let v: Vec<f64> = f.variable(name).unwrap().get_values::<f64, _>(..).unwrap();
            all.push((name, v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>()));
        }
        frames.push(all);
    }
    for ((name, a), (_, b)) in frames[0].iter().zip(&frames[1]) {
        assert!(a == b, "{name} differs between 1 and 2 threads");
    }
}
