//! docs/GUIDE.md cannot go stale: every command in it runs here, in order, in a fresh
//! folder that sees the repository's `cases/` as the guide's reader does.
//!
//! Fenced blocks are read by their info string:
//! - `sh`: run with bash (`set -euo pipefail`), the runout under test first on PATH, and
//!   an `sbatch` that runs a job array's tasks one after another, as SLURM would;
//! - `python`: run with the repository's `.venv` (made by `ci/setup.sh`);
//! - `LANG PATH` (`toml myflow/flow.toml`): written to PATH before the next command;
//! - `text`: sample output, shown only; `text output`: lines the command before must print,
//!   each of them verbatim.
//!
//! Any other block is an error, so the guide cannot hold a command that is not run.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

struct Block {
    info: String,
    body: String,
    line: usize,
}

fn blocks(text: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut open: Option<Block> = None;
    for (n, line) in text.lines().enumerate() {
        if let Some(rest) = line.strip_prefix("```") {
            match open.take() {
                Some(b) => out.push(b),
                None => open = Some(Block { info: rest.trim().to_string(), body: String::new(), line: n + 1 }),
            }
        } else if let Some(b) = open.as_mut() {
            b.body.push_str(line);
            b.body.push('\n');
        }
    }
    assert!(open.is_none(), "docs/GUIDE.md: a fenced block is never closed");
    out
}

/// A stand-in for SLURM's sbatch: runs every task of the script's `#SBATCH --array=A-B`
/// in turn with SLURM_ARRAY_TASK_ID set, and fails if any task fails.
const SBATCH: &str = r#"#!/bin/bash
set -euo pipefail
range=$(sed -n 's/^#SBATCH --array=\([0-9]*\)-\([0-9]*\).*/\1 \2/p' "$1")
[ -n "$range" ] || { echo "sbatch: no --array in $1" >&2; exit 1; }
read -r first last <<< "$range"
for k in $(seq "$first" "$last"); do SLURM_ARRAY_TASK_ID=$k bash "$1"; done
echo "Submitted batch job 1"
"#;

fn run(what: &str, block: &Block, command: &mut Command) -> String {
    let out = command.output().unwrap_or_else(|e| panic!("docs/GUIDE.md line {}: cannot start {what}: {e}", block.line));
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success(),
        "docs/GUIDE.md line {}: the {what} block failed ({}):\n{}\n--- stdout\n{stdout}\n--- stderr\n{stderr}",
        block.line,
        out.status,
        block.body
    );
    format!("{stdout}{stderr}")
}

#[test]
fn every_command_in_the_guide_runs() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let guide = std::fs::read_to_string(repo.join("docs/GUIDE.md")).expect("docs/GUIDE.md");
    let work = common::tmp("guide", "work");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(work.join("bin")).unwrap();
    std::os::unix::fs::symlink(repo.join("cases"), work.join("cases")).unwrap();
    let sbatch = work.join("bin/sbatch");
    std::fs::write(&sbatch, SBATCH).unwrap();
    std::fs::set_permissions(&sbatch, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let bin = Path::new(env!("CARGO_BIN_EXE_runout")).parent().unwrap().to_path_buf();
    let path = format!("{}:{}:{}", bin.display(), work.join("bin").display(), std::env::var("PATH").unwrap_or_default());
    let python = repo.join(".venv/bin/python");
    let mut last = String::new();
    let mut ran = 0;
    for block in blocks(&guide) {
        let mut words = block.info.split_whitespace();
        match (words.next(), words.next()) {
            (Some("sh"), None) => {
                let script = format!("set -euo pipefail\n{}", block.body);
                last = run("sh", &block, Command::new("bash").arg("-c").arg(script).current_dir(&work).env("PATH", &path));
                println!("--- docs/GUIDE.md line {}\n{last}", block.line);
                ran += 1;
            }
            (Some("python"), None) => {
                assert!(python.exists(), "{} is missing: `source ci/setup.sh` makes it (xarray, netCDF4)", python.display());
                last = run("python", &block, Command::new(&python).arg("-c").arg(&block.body).current_dir(&work));
                println!("--- docs/GUIDE.md line {}\n{last}", block.line);
                ran += 1;
            }
            (Some("text"), None) => {}
            (Some("text"), Some("output")) => {
                for line in block.body.lines() {
                    assert!(
                        last.contains(line),
                        "docs/GUIDE.md line {}: the command before does not print\n{line}\nIt printed:\n{last}",
                        block.line
                    );
                }
            }
            (Some(_), Some(file)) => {
                let target = work.join(file);
                std::fs::create_dir_all(target.parent().unwrap()).unwrap();
                std::fs::write(&target, &block.body).unwrap();
            }
            _ => panic!("docs/GUIDE.md line {}: a block of kind `{}`, which this test does not run", block.line, block.info),
        }
    }
    assert!(ran >= 10, "only {ran} blocks of docs/GUIDE.md ran");
    // What the guide's steps leave behind, as the guide says.
    for file in [
        "out/flow.nc",
        "out/flow_maps/max_flow_depth.tif",
        "out/flow_plot",
        "out/calibrate/ensemble.nc",
        "out/ensemble_maps/max_flow_depth_probability_gt_0.1.tif",
        "out/cluster/ensemble.nc",
    ] {
        assert!(work.join(file).exists(), "the guide's commands left no {file}");
    }
    let _ = std::fs::remove_dir_all(&work);
}
