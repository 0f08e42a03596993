//! Saved PPE systems for offline solver studies: one PETSc binary file per step with the
//! matrix, the right-hand side and the warm-start guess (in that order, so PETSc's
//! `MatLoad`/`VecLoad` or petsc4py read them back), and a JSON sidecar saying what the
//! system is (scene, step, time, size, and whether constants are in its null space).

use crate::petsc::{BinaryFile, Mat, Vector};
use crate::sph::pressure::shao_lo::ppe::PpeSystem;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// What the sidecar `*.json` of a saved system records.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PpeFileInfo {
    pub scene: String,
    pub step: u64,
    pub time_s: f64,
    pub unknowns: usize,
    pub nonzeros: usize,
    /// Constants span the null space (closed domain): the solve projects the rhs.
    pub singular: bool,
    /// The absolute tolerance on the true residual the run's solve stopped at
    /// (`solver.compression`), for the record: `runout solvers --load` compares every
    /// option set at its rtol. Absent: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
}

/// A saved system read back.
pub struct SavedPpe {
    pub info: PpeFileInfo,
    pub matrix: Mat,
    pub rhs: Vec<f64>,
    pub guess: Vec<f64>,
}

/// Which steps of a run write their PPE system, and where.
#[derive(Debug, Clone)]
pub struct PpeDump {
    pub dir: PathBuf,
    pub steps: BTreeSet<u64>,
    /// The files written so far.
    pub written: Vec<PathBuf>,
}

impl PpeDump {
    pub fn new(dir: PathBuf, steps: BTreeSet<u64>) -> std::io::Result<PpeDump> {
        std::fs::create_dir_all(&dir)?;
        Ok(PpeDump { dir, steps, written: Vec::new() })
    }

    /// Writes `DIR/ppe_step{step:06}.petsc` and its `.json` sidecar. Under mpirun every
    /// rank passes its rows (global columns): PETSc writes one file in global row order
    /// through rank 0, which alone renames it into place and writes the sidecar.
    pub fn write(&mut self, sys: &PpeSystem, guess: &[f64], atol: Option<f64>, step: u64, time: f64, scene: &str) -> Result<(), String> {
        use crate::petsc::mpi;
        let path = self.dir.join(format!("ppe_step{step:06}.petsc"));
        let fail = |e: &dyn std::fmt::Display| format!("cannot save the PPE system of step {step} to {}: {e}", path.display());
        let mat = Mat::from_local_csr(sys.n(), &sys.row_ptr, &sys.cols, &sys.vals).map_err(|e| fail(&e))?;
        // Written under a temporary name (PETSc adds `NAME.info` beside it) and renamed
        // into place: a reader never meets half a system. Under mpirun every rank must
        // name the same file (the folder is claimed by rank 0, so no other run writes there).
        let tmp = if mpi::distributed() {
            self.dir.join(format!(".ppe_step{step:06}.petsc.partial-mpi.petsc"))
        } else {
            crate::output::files::temp_beside(&path, "partial")
        };
        let info_of = |p: &Path| PathBuf::from(format!("{}.info", p.display()));
        let root = mpi::rank() == 0;
        let written = (|| -> Result<(), String> {
            {
                let mut file = BinaryFile::create(&tmp).map_err(|e| fail(&e))?;
                file.write_mat(&mat).map_err(|e| fail(&e))?;
                file.write_vec(&Vector::from_slice(&sys.rhs).map_err(|e| fail(&e))?).map_err(|e| fail(&e))?;
                file.write_vec(&Vector::from_slice(guess).map_err(|e| fail(&e))?).map_err(|e| fail(&e))?;
            }
            if !root {
                return Ok(());
            }
            if info_of(&tmp).exists() {
                std::fs::rename(info_of(&tmp), info_of(&path)).map_err(|e| fail(&e))?;
            }
            std::fs::rename(&tmp, &path).map_err(|e| fail(&e))
        })();
        let failed = mpi::any(written.is_err());
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            let _ = std::fs::remove_file(info_of(&tmp));
            return Err(e);
        }
        if failed {
            return Err(fail(&"rank 0 could not move it into place"));
        }
        let info = PpeFileInfo {
            scene: scene.to_string(),
            step,
            time_s: time,
            unknowns: mpi::sum_count(sys.n() as u64) as usize,
            nonzeros: mpi::sum_count(sys.vals.len() as u64) as usize,
            singular: sys.singular,
            atol,
        };
        if root {
            let json = serde_json::to_string_pretty(&info).map_err(|e| fail(&e))?;
            crate::output::files::write_atomic(&path.with_extension("json"), (json + "\n").as_bytes()).map_err(|e| fail(&e))?;
        }
        self.written.push(path);
        Ok(())
    }
}

impl SavedPpe {
    /// Reads a system written by [`PpeDump::write`] (its `.json` sidecar beside it).
    pub fn load(path: &Path) -> Result<SavedPpe, String> {
        let fail = |e: &dyn std::fmt::Display| format!("cannot read the PPE system {}: {e}", path.display());
        let side = path.with_extension("json");
        let text = crate::output::files::read_input(&side, "saved-system sidecar", crate::output::files::MAX_INPUT_BYTES)
            .map_err(|e| format!("{e} (the JSON beside a saved PPE system)"))?;
        let info: PpeFileInfo = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", side.display()))?;
        if !path.is_file() {
            return Err(fail(&"not a file"));
        }
        let mut file = BinaryFile::read(path).map_err(|e| fail(&e))?;
        let matrix = file.read_mat().map_err(|e| fail(&e))?;
        let rhs = file.read_vec().and_then(|v| v.to_vec()).map_err(|e| fail(&e))?;
        let guess = file.read_vec().and_then(|v| v.to_vec()).map_err(|e| fail(&e))?;
        // Under mpirun each rank holds its share of the vectors: the sizes are the sums.
        let (rhs_n, guess_n) =
            (crate::petsc::mpi::sum_count(rhs.len() as u64) as usize, crate::petsc::mpi::sum_count(guess.len() as u64) as usize);
        if matrix.size() != info.unknowns || rhs_n != info.unknowns || guess_n != info.unknowns {
            return Err(fail(&format!(
                "sizes {} / {rhs_n} / {guess_n} do not match the sidecar's {} unknowns",
                matrix.size(),
                info.unknowns
            )));
        }
        Ok(SavedPpe { info, matrix, rhs, guess })
    }
}
