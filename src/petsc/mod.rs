//! The safe layer over PETSc: the only module in the crate that contains `unsafe`.
//!
//! Facts this layer relies on (DESIGN.md section 3): PetscInt is i32 and PetscScalar f64
//! in Debian's build; PETSc is not thread-safe, so every type here holds a raw pointer
//! and is therefore neither `Send` nor `Sync`; PetscInitialize runs once per process
//! and its argv must outlive PetscFinalize; errors are returned (not printed) because
//! we push PetscReturnErrorHandler, and every error code becomes a [`PetscError`]
//! carrying PETSc's own message.
#![allow(unsafe_code)]

mod ffi;
pub mod mpi;

use std::ffi::{c_char, c_int, CStr, CString};
use std::ptr;
use std::sync::Mutex;

/// A PETSc call that failed, with PETSc's own message.
#[derive(Debug, Clone, thiserror::Error)]
#[error("PETSc error {code} in {call}: {message}")]
pub struct PetscError {
    pub code: i32,
    pub call: &'static str,
    pub message: String,
}

pub type Result<T> = std::result::Result<T, PetscError>;

fn check(code: ffi::PetscErrorCode, call: &'static str) -> Result<()> {
    if code == 0 {
        return Ok(());
    }
    let mut text: *const c_char = ptr::null();
    let mut specific: *mut c_char = ptr::null_mut();
    // SAFETY: PetscErrorMessage only writes the two out-pointers, which point to static strings.
    unsafe { ffi::PetscErrorMessage(code, &mut text, &mut specific) };
    let mut message = String::new();
    for p in [specific as *const c_char, text] {
        if !p.is_null() {
            // SAFETY: PETSc returns NUL-terminated static buffers.
            let s = unsafe { CStr::from_ptr(p) }.to_string_lossy().trim().to_string();
            if !s.is_empty() && !message.contains(&s) {
                if !message.is_empty() {
                    message.push_str(": ");
                }
                message.push_str(&s);
            }
        }
    }
    Err(PetscError { code, call, message })
}

fn comm_self() -> ffi::MPI_Comm {
    // PETSC_COMM_SELF is a macro for &ompi_mpi_comm_self, which bindgen cannot see.
    // Taking the address of an extern static never reads it.
    ptr::addr_of_mut!(ffi::ompi_mpi_comm_self) as ffi::MPI_Comm
}

/// Process-wide PETSc state: the argv PETSc keeps pointers into.
struct Runtime {
    _args: Vec<CString>,
    _argv: Vec<*mut c_char>,
    finalized: bool,
}
// SAFETY: the runtime only holds the argv storage; it is touched under the mutex.
unsafe impl Send for Runtime {}

static RUNTIME: Mutex<Option<Runtime>> = Mutex::new(None);

/// Initialises PETSc once per process with the given PETSc options (e.g. the words after
/// `--` on runout's command line). PETSC_OPTIONS and ~/.petscrc are read by PETSc itself.
/// Later calls are no-ops, so tests in one binary share one initialisation; their options
/// are ignored, which is why tests set options on objects rather than globally.
pub fn initialize(options: &[String]) -> Result<()> {
    let mut rt = RUNTIME.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(r) = rt.as_ref() {
        if r.finalized {
            return Err(PetscError {
                code: -1,
                call: "PetscInitialize",
                message: "PETSc cannot be initialised again after PetscFinalize".into(),
            });
        }
        return Ok(());
    }
    check_options(options, "the command line after --").map_err(|message| PetscError { code: -1, call: "PetscInitialize", message })?;
    if let Ok(env) = std::env::var("PETSC_OPTIONS") {
        let words: Vec<String> = env.split_whitespace().map(str::to_string).collect();
        check_options(&words, "PETSC_OPTIONS").map_err(|message| PetscError { code: -1, call: "PetscInitialize", message })?;
    }
    let mut args: Vec<CString> = vec![CString::new("runout").unwrap()];
    for o in options {
        args.push(CString::new(o.as_str()).map_err(|_| PetscError {
            code: -1,
            call: "PetscInitialize",
            message: format!("option {o:?} contains a NUL byte"),
        })?);
    }
    let mut argv: Vec<*mut c_char> = args.iter().map(|a| a.as_ptr() as *mut c_char).collect();
    argv.push(ptr::null_mut());
    let mut argc: c_int = args.len() as c_int;
    let mut argv_ptr = argv.as_mut_ptr();
    // SAFETY: argc/argv are valid and stay alive in RUNTIME until process exit.
    unsafe {
        check(ffi::PetscInitialize(&mut argc, &mut argv_ptr, ptr::null(), ptr::null()), "PetscInitialize")?;
        check(ffi::PetscPushErrorHandler(Some(ffi::PetscReturnErrorHandler), ptr::null_mut()), "PetscPushErrorHandler")?;
    }
    // PETSc's signal handler turns SIGPIPE (a closed `| head`) into MPI_Abort; a closed
    // terminal must not stop a simulation, so the signal goes back to being ignored and
    // writes to a closed pipe fail quietly instead.
    ignore_sigpipe();
    mpi::init();
    *rt = Some(Runtime { _args: args, _argv: argv, finalized: false });
    Ok(())
}

fn ignore_sigpipe() {
    // SAFETY: signal() with SIG_IGN installs no handler code.
    unsafe {
        signal(SIGPIPE, SIG_IGN);
    }
}

const SIGPIPE: c_int = 13;
const SIG_IGN: usize = 1;

extern "C" {
    fn signal(signum: c_int, handler: usize) -> usize;
}

/// Checks a list of PETSc options before PETSc sees it (`source` names it in messages:
/// "the command line after --", "PETSC_OPTIONS"): every word is an option (`-name`) or
/// the value right after one, and an `-options_file` names a readable file. PETSc itself
/// drops stray words silently and prints a traceback for a missing options file.
pub fn check_options(words: &[String], source: &str) -> std::result::Result<(), String> {
    let is_option = |w: &str| w.starts_with('-') && w.len() > 1 && !w[1..].starts_with(|c: char| c.is_ascii_digit() || c == '.');
    let mut after_option = false;
    for (k, w) in words.iter().enumerate() {
        if is_option(w) {
            if w == "-options_file" || w == "-options_file_yaml" {
                let Some(file) = words.get(k + 1).filter(|f| !is_option(f)) else {
                    return Err(format!("PETSc option {w} in {source} needs a file name"));
                };
                if !std::path::Path::new(file).is_file() || std::fs::File::open(file).is_err() {
                    return Err(format!("PETSc option {w} in {source}: cannot read options file {file}"));
                }
            }
            after_option = true;
        } else if after_option {
            after_option = false;
        } else {
            return Err(format!("PETSc options in {source}: `{w}` is neither an option (-name) nor the value of one"));
        }
    }
    Ok(())
}

/// Finalises PETSc (prints -log_view and the like). Call once, at the end of `main`.
pub fn finalize() -> Result<()> {
    let mut rt = RUNTIME.lock().unwrap_or_else(|e| e.into_inner());
    match rt.as_mut() {
        Some(r) if !r.finalized => {
            r.finalized = true;
            // SAFETY: PETSc was initialised and all objects are expected to be dropped.
            let done = check(unsafe { ffi::PetscFinalize() }, "PetscFinalize");
            // PetscFinalize puts every signal back to its default, SIGPIPE's being death.
            ignore_sigpipe();
            done
        }
        _ => Ok(()),
    }
}

/// Options given to PETSc that no object read (typos such as `-ksp_tpye`).
pub fn unused_options() -> Vec<String> {
    let mut n: ffi::PetscInt = 0;
    let mut names: *mut *mut c_char = ptr::null_mut();
    let mut values: *mut *mut c_char = ptr::null_mut();
    // SAFETY: PetscOptionsLeftGet allocates the arrays; PetscOptionsLeftRestore frees them.
    unsafe {
        if ffi::PetscOptionsLeftGet(ptr::null_mut(), &mut n, &mut names, &mut values) != 0 {
            return Vec::new();
        }
        let mut out = Vec::new();
        for k in 0..n as usize {
            let name = *names.add(k);
            if !name.is_null() {
                out.push(format!("-{}", CStr::from_ptr(name).to_string_lossy()));
            }
        }
        ffi::PetscOptionsLeftRestore(ptr::null_mut(), &mut n, &mut names, &mut values);
        out
    }
}

/// Every option in PETSc's database (command line, PETSC_OPTIONS and what runout set),
/// as PETSc prints them: "-ksp_type cg -pc_type hypre ...".
pub fn all_options() -> String {
    let mut text: *mut c_char = ptr::null_mut();
    // SAFETY: PetscOptionsGetAll allocates the string with PetscMalloc; we copy it and
    // give it back with PetscFree.
    unsafe {
        if ffi::PetscOptionsGetAll(ptr::null_mut(), &mut text) != 0 || text.is_null() {
            return String::new();
        }
        let out = CStr::from_ptr(text).to_string_lossy().trim().to_string();
        // PetscFree is a C macro over the PetscTrFree function pointer.
        if let Some(free) = ffi::PetscTrFree {
            free(text as *mut std::ffi::c_void, line!() as c_int, c"all_options".as_ptr(), c"runout".as_ptr());
        }
        out
    }
}

/// An AIJ (CSR) matrix, its arrays PETSc's own: sequential on one rank, MPIAIJ with
/// each rank's rows on that rank under mpirun.
pub struct Mat {
    raw: ffi::Mat,
    /// Rows of the whole matrix.
    n: usize,
    /// Rows this rank owns (n on one rank).
    n_local: usize,
}

impl Mat {
    /// An n x n matrix with the CSR arrays given (rows sorted, each row's columns sorted,
    /// every row holding its diagonal), copied into PETSc's own arrays in one pass:
    /// wrapped in place (MatCreateSeqAIJWithArrays), then duplicated, which copies the
    /// three arrays whole. PETSc keeps references to an operator that outlive any Rust
    /// owner (a kept GAMG hierarchy's smoothers hold the matrix it was built for), so it
    /// must own what it reads. MatSeqAIJSetPreallocationCSR, which inserts row by row,
    /// took 13 ms a step for a 20,000-unknown PPE, as long as its AMG setup with a kept
    /// hierarchy; this takes 1-2 ms.
    pub fn from_csr(n: usize, row_ptr: &[i32], cols: &[i32], vals: &[f64]) -> Result<Mat> {
        assert_eq!(row_ptr.len(), n + 1, "CSR row pointer length");
        assert_eq!(cols.len(), vals.len(), "CSR columns and values");
        assert_eq!(*row_ptr.last().unwrap() as usize, cols.len(), "CSR row pointer end");
        let mut view: ffi::Mat = ptr::null_mut();
        let mut raw: ffi::Mat = ptr::null_mut();
        // SAFETY: the arrays have the lengths asserted above and outlive `view`, which is
        // destroyed before returning and handed to nothing but MatDuplicate; PETSc only
        // reads them (the pointers are *mut in its signature alone).
        unsafe {
            check(
                ffi::MatCreateSeqAIJWithArrays(
                    comm_self(),
                    n as i32,
                    n as i32,
                    row_ptr.as_ptr() as *mut i32,
                    cols.as_ptr() as *mut i32,
                    vals.as_ptr() as *mut f64,
                    &mut view,
                ),
                "MatCreateSeqAIJWithArrays",
            )?;
            let copied = check(ffi::MatDuplicate(view, ffi::MatDuplicateOption::MAT_COPY_VALUES, &mut raw), "MatDuplicate");
            ffi::MatDestroy(&mut view);
            copied?;
        }
        Ok(Mat { raw, n, n_local: n })
    }

    /// This rank's rows of a matrix distributed by rows (`n_local` consecutive rows,
    /// in rank order): CSR arrays with global column indices. On one rank, `from_csr`;
    /// under mpirun an MPIAIJ matrix (MatCreateMPIAIJWithArrays copies the arrays, and
    /// takes a row's columns in any order). The column layout is the row layout.
    pub fn from_local_csr(n_local: usize, row_ptr: &[i32], cols: &[i32], vals: &[f64]) -> Result<Mat> {
        if !mpi::distributed() {
            return Mat::from_csr(n_local, row_ptr, cols, vals);
        }
        assert_eq!(row_ptr.len(), n_local + 1, "CSR row pointer length");
        assert_eq!(cols.len(), vals.len(), "CSR columns and values");
        assert_eq!(*row_ptr.last().unwrap() as usize, cols.len(), "CSR row pointer end");
        let mut raw: ffi::Mat = ptr::null_mut();
        // SAFETY: the arrays have the lengths asserted above; PETSc copies them before
        // returning. Collective over PETSC_COMM_WORLD.
        unsafe {
            check(
                ffi::MatCreateMPIAIJWithArrays(
                    mpi::comm(),
                    n_local as i32,
                    n_local as i32,
                    ffi::PETSC_DECIDE as ffi::PetscInt,
                    ffi::PETSC_DECIDE as ffi::PetscInt,
                    row_ptr.as_ptr(),
                    cols.as_ptr(),
                    vals.as_ptr(),
                    &mut raw,
                ),
                "MatCreateMPIAIJWithArrays",
            )?;
        }
        let mut m = Mat { raw, n: 0, n_local };
        let (mut rows, mut columns): (ffi::PetscInt, ffi::PetscInt) = (0, 0);
        // SAFETY: valid matrix; plain out-parameters.
        check(unsafe { ffi::MatGetSize(m.raw, &mut rows, &mut columns) }, "MatGetSize")?;
        m.n = rows as usize;
        Ok(m)
    }

    /// Rows of the whole matrix (over every rank).
    pub fn size(&self) -> usize {
        self.n
    }

    /// Rows this rank owns.
    pub fn local_size(&self) -> usize {
        self.n_local
    }

    /// Declares that constants lie in the null space (a closed domain's pure-Neumann PPE).
    pub fn set_constant_null_space(&mut self) -> Result<()> {
        let mut nsp: ffi::MatNullSpace = ptr::null_mut();
        // SAFETY: valid matrix; the null space is reference-counted by PETSc.
        unsafe {
            check(ffi::MatNullSpaceCreate(mpi::comm(), ffi::PetscBool::PETSC_TRUE, 0, ptr::null(), &mut nsp), "MatNullSpaceCreate")?;
            let r = check(ffi::MatSetNullSpace(self.raw, nsp), "MatSetNullSpace");
            ffi::MatNullSpaceDestroy(&mut nsp);
            r
        }
    }

    /// A_ii += d_i: a new diagonal on the same nonzero pattern (the matrix's state
    /// changes, so a KSP using it rebuilds its preconditioner at the next solve).
    pub fn add_to_diagonal(&mut self, d: &[f64]) -> Result<()> {
        let v = Vector::from_slice(d)?;
        // SAFETY: valid matrix and vector of matching size (checked by PETSc).
        check(unsafe { ffi::MatDiagonalSet(self.raw, v.raw, ffi::InsertMode::ADD_VALUES) }, "MatDiagonalSet")
    }

    /// y = A x.
    pub fn mult(&self, x: &Vector, y: &mut Vector) -> Result<()> {
        // SAFETY: valid objects of matching size (checked by PETSc).
        check(unsafe { ffi::MatMult(self.raw, x.raw, y.raw) }, "MatMult")
    }
}

impl Drop for Mat {
    fn drop(&mut self) {
        // SAFETY: raw was created by MatDuplicate or MatLoad and is destroyed once.
        unsafe { ffi::MatDestroy(&mut self.raw) };
    }
}

/// A PETSc binary file (`-viewer_binary`'s format, which PETSc's `MatLoad`, petsc4py and
/// scipy-free readers understand) holding matrices and vectors in the order written.
pub struct BinaryFile {
    raw: ffi::PetscViewer,
}

impl BinaryFile {
    fn open(path: &std::path::Path, mode: ffi::PetscFileMode) -> Result<BinaryFile> {
        let cpath = cstring(&path.to_string_lossy(), "PetscViewerBinaryOpen")?;
        let mut raw: ffi::PetscViewer = ptr::null_mut();
        // SAFETY: valid path string; the viewer is owned by the returned value.
        // Under mpirun the viewer is collective: MatLoad and VecLoad share the rows out.
        check(unsafe { ffi::PetscViewerBinaryOpen(mpi::comm(), cpath.as_ptr(), mode, &mut raw) }, "PetscViewerBinaryOpen")?;
        Ok(BinaryFile { raw })
    }

    pub fn create(path: &std::path::Path) -> Result<BinaryFile> {
        BinaryFile::open(path, ffi::PetscFileMode::FILE_MODE_WRITE)
    }

    pub fn read(path: &std::path::Path) -> Result<BinaryFile> {
        BinaryFile::open(path, ffi::PetscFileMode::FILE_MODE_READ)
    }

    pub fn write_mat(&mut self, m: &Mat) -> Result<()> {
        // SAFETY: valid matrix and viewer.
        check(unsafe { ffi::MatView(m.raw, self.raw) }, "MatView")
    }

    pub fn write_vec(&mut self, v: &Vector) -> Result<()> {
        // SAFETY: valid vector and viewer.
        check(unsafe { ffi::VecView(v.raw, self.raw) }, "VecView")
    }

    /// The next matrix in the file: sequential AIJ on one rank; under mpirun MPIAIJ,
    /// its rows shared out by PETSc (as `read_vec` shares a vector's entries).
    pub fn read_mat(&mut self) -> Result<Mat> {
        let mut raw: ffi::Mat = ptr::null_mut();
        // SAFETY: the new matrix is owned by `m` from creation on, so it is destroyed on
        // every path; MatLoad sizes it from the file.
        unsafe {
            check(ffi::MatCreate(mpi::comm(), &mut raw), "MatCreate")?;
            let mut m = Mat { raw, n: 0, n_local: 0 };
            let kind = if mpi::distributed() { c"mpiaij" } else { c"seqaij" };
            check(ffi::MatSetType(m.raw, kind.as_ptr()), "MatSetType")?;
            check(ffi::MatLoad(m.raw, self.raw), "MatLoad")?;
            let (mut rows, mut cols): (ffi::PetscInt, ffi::PetscInt) = (0, 0);
            check(ffi::MatGetSize(m.raw, &mut rows, &mut cols), "MatGetSize")?;
            if rows != cols {
                return Err(PetscError { code: -1, call: "MatLoad", message: format!("the matrix is {rows} x {cols}, not square") });
            }
            m.n = rows as usize;
            let (mut local_rows, mut local_cols): (ffi::PetscInt, ffi::PetscInt) = (0, 0);
            check(ffi::MatGetLocalSize(m.raw, &mut local_rows, &mut local_cols), "MatGetLocalSize")?;
            m.n_local = local_rows as usize;
            Ok(m)
        }
    }

    /// The next vector in the file (under mpirun, this rank's entries of it).
    pub fn read_vec(&mut self) -> Result<Vector> {
        let mut raw: ffi::Vec = ptr::null_mut();
        // SAFETY: as in read_mat: owned from creation on, sized by VecLoad.
        unsafe {
            check(ffi::VecCreate(mpi::comm(), &mut raw), "VecCreate")?;
            let mut v = Vector { raw, n: 0 };
            check(ffi::VecLoad(v.raw, self.raw), "VecLoad")?;
            let mut n: ffi::PetscInt = 0;
            check(ffi::VecGetLocalSize(v.raw, &mut n), "VecGetLocalSize")?;
            v.n = n as usize;
            Ok(v)
        }
    }
}

impl Drop for BinaryFile {
    fn drop(&mut self) {
        // SAFETY: raw was created by PetscViewerBinaryOpen and is destroyed once.
        unsafe { ffi::PetscViewerDestroy(&mut self.raw) };
    }
}

/// Adds options to PETSc's database, as if given on the command line ("-a_ksp_type cg ...").
pub fn insert_options(text: &str) -> Result<()> {
    let t = cstring(text, "PetscOptionsInsertString")?;
    // SAFETY: NUL-terminated string; PETSc copies what it parses.
    check(unsafe { ffi::PetscOptionsInsertString(ptr::null_mut(), t.as_ptr()) }, "PetscOptionsInsertString")
}

/// A PETSc vector: sequential on one rank; under mpirun distributed like the
/// matrices, this rank holding `n` consecutive entries.
pub struct Vector {
    raw: ffi::Vec,
    /// Entries held here (all of them on one rank).
    n: usize,
}

impl Vector {
    /// A vector of which this rank holds `n` entries.
    pub fn new(n: usize) -> Result<Vector> {
        let mut raw: ffi::Vec = ptr::null_mut();
        // SAFETY: creates a new vector owned by the returned value (collective under mpirun).
        if mpi::distributed() {
            check(unsafe { ffi::VecCreateMPI(mpi::comm(), n as i32, ffi::PETSC_DECIDE as ffi::PetscInt, &mut raw) }, "VecCreateMPI")?;
        } else {
            check(unsafe { ffi::VecCreateSeq(comm_self(), n as i32, &mut raw) }, "VecCreateSeq")?;
        }
        Ok(Vector { raw, n })
    }

    pub fn from_slice(values: &[f64]) -> Result<Vector> {
        let mut v = Vector::new(values.len())?;
        v.copy_from(values)?;
        Ok(v)
    }

    /// Entries held on this rank.
    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    pub fn copy_from(&mut self, values: &[f64]) -> Result<()> {
        assert_eq!(values.len(), self.n, "vector length");
        let mut a: *mut f64 = ptr::null_mut();
        // SAFETY: VecGetArray gives n contiguous scalars until VecRestoreArray.
        unsafe {
            check(ffi::VecGetArray(self.raw, &mut a), "VecGetArray")?;
            if self.n > 0 {
                std::slice::from_raw_parts_mut(a, self.n).copy_from_slice(values);
            }
            check(ffi::VecRestoreArray(self.raw, &mut a), "VecRestoreArray")
        }
    }

    pub fn copy_to(&self, out: &mut [f64]) -> Result<()> {
        assert_eq!(out.len(), self.n, "vector length");
        let mut a: *const f64 = ptr::null();
        // SAFETY: VecGetArrayRead gives n contiguous scalars until VecRestoreArrayRead.
        unsafe {
            check(ffi::VecGetArrayRead(self.raw, &mut a), "VecGetArrayRead")?;
            if self.n > 0 {
                out.copy_from_slice(std::slice::from_raw_parts(a, self.n));
            }
            check(ffi::VecRestoreArrayRead(self.raw, &mut a), "VecRestoreArrayRead")
        }
    }

    pub fn to_vec(&self) -> Result<Vec<f64>> {
        let mut out = vec![0.0; self.n];
        self.copy_to(&mut out)?;
        Ok(out)
    }

    pub fn norm2(&self) -> Result<f64> {
        let mut r = 0.0;
        // SAFETY: valid vector.
        check(unsafe { ffi::VecNorm(self.raw, ffi::NormType::NORM_2, &mut r) }, "VecNorm")?;
        Ok(r)
    }
}

impl Drop for Vector {
    fn drop(&mut self) {
        // SAFETY: raw was created by VecCreateSeq and is destroyed once.
        unsafe { ffi::VecDestroy(&mut self.raw) };
    }
}

/// Whether the options database names `-{prefix}{name}`.
fn has_option(prefix: &str, name: &str) -> Result<bool> {
    let full = cstring(&format!("-{name}"), "PetscOptionsHasName")?;
    let p = cstring(prefix, "PetscOptionsHasName")?;
    let mut given = ffi::PetscBool::PETSC_FALSE;
    // SAFETY: NUL-terminated strings that outlive the call; plain out-parameter.
    check(unsafe { ffi::PetscOptionsHasName(ptr::null_mut(), p.as_ptr(), full.as_ptr(), &mut given) }, "PetscOptionsHasName")?;
    Ok(given == ffi::PetscBool::PETSC_TRUE)
}

/// Defaults a solver starts from; PETSc options (command line, PETSC_OPTIONS) override them.
#[derive(Debug, Clone)]
pub struct KspDefaults {
    pub ksp_type: String,
    pub pc_type: String,
    /// Sub-type for `-pc_type hypre` (boomeramg, ...).
    pub hypre_type: Option<String>,
    pub rtol: f64,
    pub atol: f64,
    /// Divergence tolerance (||r|| > dtol ||b|| stops the solve); None: PETSc's 1e5.
    pub dtol: Option<f64>,
    pub max_it: i32,
    /// PETSc options (name without the prefix and dash, value) this solver sets unless
    /// given, e.g. a BoomerAMG tuning; cleared again when its preconditioner does not
    /// read them, so that a user's -pc_type gamg draws no "unused option" warning.
    pub options: Vec<(String, String)>,
    /// Measure convergence on the true residual ||b - A x|| (CG's unpreconditioned
    /// norm) unless the options name -ksp_norm_type: what an absolute tolerance in the
    /// system's own units needs. Only Krylov types that support it take it.
    pub unpreconditioned_norm: bool,
}

/// The outcome of one linear solve.
#[derive(Debug, Clone)]
pub struct SolveStats {
    pub iterations: u32,
    pub residual_norm: f64,
    pub reason: i32,
    pub reason_text: String,
}

impl SolveStats {
    pub fn converged(&self) -> bool {
        self.reason > 0
    }
}

/// A Krylov solver with its preconditioner.
pub struct Ksp {
    raw: ffi::KSP,
    /// (rows, rows on this rank) of the operator.
    size: Option<(usize, usize)>,
    prefix: String,
    defaults: KspDefaults,
    /// The options give -ksp_atol: `set_atol` leaves it alone.
    atol_given: bool,
    /// The residual norm is the true (unpreconditioned) one.
    true_norm: bool,
}

fn cstring(s: &str, call: &'static str) -> Result<CString> {
    CString::new(s).map_err(|_| PetscError { code: -1, call, message: format!("{s:?} contains a NUL byte") })
}

impl Ksp {
    /// Creates a solver with the given defaults, then lets PETSc options with `prefix`
    /// (e.g. "" for `-ksp_type`, "visc_" for `-visc_ksp_type`) override them.
    pub fn new(prefix: &str, defaults: &KspDefaults) -> Result<Ksp> {
        let mut raw: ffi::KSP = ptr::null_mut();
        // SAFETY: creates a KSP owned by the returned value; strings outlive the calls.
        unsafe {
            check(ffi::KSPCreate(mpi::comm(), &mut raw), "KSPCreate")?;
            let mut ksp =
                Ksp { raw, size: None, prefix: prefix.to_string(), defaults: defaults.clone(), atol_given: false, true_norm: false };
            if !prefix.is_empty() {
                let p = cstring(prefix, "KSPSetOptionsPrefix")?;
                check(ffi::KSPSetOptionsPrefix(ksp.raw, p.as_ptr()), "KSPSetOptionsPrefix")?;
            }
            let t = cstring(&defaults.ksp_type, "KSPSetType")?;
            check(ffi::KSPSetType(ksp.raw, t.as_ptr()), "KSPSetType")?;
            let mut pc: ffi::PC = ptr::null_mut();
            check(ffi::KSPGetPC(ksp.raw, &mut pc), "KSPGetPC")?;
            let pt = cstring(&defaults.pc_type, "PCSetType")?;
            check(ffi::PCSetType(pc, pt.as_ptr()), "PCSetType")?;
            // PCHYPRESetType installs the sub-type's own option reader, after which
            // -pc_hypre_type is never read: leave the choice to the options when given.
            let hypre_type_given = has_option(prefix, "pc_hypre_type")?;
            if let Some(h) = defaults.hypre_type.as_ref().filter(|_| !hypre_type_given) {
                let ht = cstring(h, "PCHYPRESetType")?;
                check(ffi::PCHYPRESetType(pc, ht.as_ptr()), "PCHYPRESetType")?;
            }
            check(
                ffi::KSPSetTolerances(
                    ksp.raw,
                    defaults.rtol,
                    defaults.atol,
                    defaults.dtol.unwrap_or(ffi::PETSC_DEFAULT as f64),
                    defaults.max_it,
                ),
                "KSPSetTolerances",
            )?;
            check(ffi::KSPSetInitialGuessNonzero(ksp.raw, ffi::PetscBool::PETSC_TRUE), "KSPSetInitialGuessNonzero")?;
            let mut set_here = Vec::new();
            for (name, value) in &defaults.options {
                let full = cstring(&format!("-{prefix}{name}"), "PetscOptionsSetValue")?;
                if !has_option(prefix, name)? {
                    let v = cstring(value, "PetscOptionsSetValue")?;
                    check(ffi::PetscOptionsSetValue(ptr::null_mut(), full.as_ptr(), v.as_ptr()), "PetscOptionsSetValue")?;
                    set_here.push(full);
                }
            }
            check(ffi::KSPSetFromOptions(ksp.raw), "KSPSetFromOptions")?;
            ksp.atol_given = has_option(prefix, "ksp_atol")?;
            let norm_given = has_option(prefix, "ksp_norm_type")?;
            // CG computes the true residual's norm at no extra cost; GMRES with a left
            // preconditioner cannot, so other types keep their own norm.
            let cg = matches!(ksp.ksp_type()?.as_str(), "cg" | "pipecg" | "fcg" | "cr");
            if defaults.unpreconditioned_norm && !norm_given && cg {
                check(ffi::KSPSetNormType(ksp.raw, ffi::KSPNormType::KSP_NORM_UNPRECONDITIONED), "KSPSetNormType")?;
            }
            let mut norm = ffi::KSPNormType::KSP_NORM_DEFAULT;
            check(ffi::KSPGetNormType(ksp.raw, &mut norm), "KSPGetNormType")?;
            ksp.true_norm = norm == ffi::KSPNormType::KSP_NORM_UNPRECONDITIONED;
            for full in &set_here {
                let mut used = ffi::PetscBool::PETSC_FALSE;
                // PetscOptionsUsed takes the name without its dash.
                let bare = cstring(&full.to_string_lossy()[1..], "PetscOptionsUsed")?;
                check(ffi::PetscOptionsUsed(ptr::null_mut(), bare.as_ptr(), &mut used), "PetscOptionsUsed")?;
                if used == ffi::PetscBool::PETSC_FALSE {
                    check(ffi::PetscOptionsClearValue(ptr::null_mut(), full.as_ptr()), "PetscOptionsClearValue")?;
                }
            }
            Ok(ksp)
        }
    }

    /// Sets the operator (and preconditioning matrix). PETSc refuses a new size on a KSP
    /// that has been used, and KSPReset does not clear every preconditioner's state
    /// (GAMG keeps its sizes), so a size change builds a fresh KSP from the same
    /// defaults and options.
    /// Under mpirun the KSP is renewed when any rank's share changes (KSPCreate is
    /// collective, so every rank must agree).
    pub fn set_operator(&mut self, a: &Mat) -> Result<()> {
        let changed = self.size.is_some_and(|n| n != (a.n, a.n_local));
        if mpi::any(changed) {
            self.renew()?;
        }
        self.size = Some((a.n, a.n_local));
        // SAFETY: the KSP takes its own reference to the matrix.
        check(unsafe { ffi::KSPSetOperators(self.raw, a.raw, a.raw) }, "KSPSetOperators")
    }

    /// Replaces this KSP by a fresh one from the same defaults and options, dropping the
    /// operator and the preconditioner's data (the AMG hierarchy): memory freed between
    /// solves that share nothing. KSPReset would be lighter, but GAMG keeps state
    /// through it and diverges on the next operator.
    pub fn renew(&mut self) -> Result<()> {
        *self = Ksp::new(&self.prefix, &self.defaults)?;
        Ok(())
    }

    /// Sets the absolute tolerance of the next solves on the true residual, unless the
    /// options give -ksp_atol or the solver's norm is not the true residual's.
    pub fn set_atol(&mut self, atol: f64) -> Result<()> {
        if !self.stops_on_true_residual() {
            return Ok(());
        }
        let (rtol, _, dtol, max_it) = self.tolerances()?;
        // SAFETY: valid KSP; plain values.
        check(unsafe { ffi::KSPSetTolerances(self.raw, rtol, atol, dtol, max_it as ffi::PetscInt) }, "KSPSetTolerances")
    }

    /// Whether `set_atol` governs this solver's stopping test (no -ksp_atol given, and
    /// the norm is the true residual's).
    pub fn stops_on_true_residual(&self) -> bool {
        !self.atol_given && self.true_norm
    }

    /// Keep the preconditioner of the previous operator (skips the AMG setup).
    pub fn set_reuse_preconditioner(&mut self, reuse: bool) -> Result<()> {
        let flag = if reuse { ffi::PetscBool::PETSC_TRUE } else { ffi::PetscBool::PETSC_FALSE };
        // SAFETY: valid KSP.
        check(unsafe { ffi::KSPSetReusePreconditioner(self.raw, flag) }, "KSPSetReusePreconditioner")
    }

    /// Builds the preconditioner now (AMG setup, factorisation), so that it can be timed
    /// apart from the iterations; KSPSolve then skips it.
    pub fn set_up(&mut self) -> Result<()> {
        // SAFETY: valid KSP with operators set.
        check(unsafe { ffi::KSPSetUp(self.raw) }, "KSPSetUp")
    }

    /// Solves A x = b, starting from the x given (warm start). A solve that PETSc reports
    /// as diverged is returned in the stats (reason < 0); the caller decides it is an error.
    pub fn solve(&mut self, b: &Vector, x: &mut Vector) -> Result<SolveStats> {
        let mut its: ffi::PetscInt = 0;
        let mut rnorm = 0.0;
        let mut reason = ffi::KSPConvergedReason::KSP_CONVERGED_ITERATING;
        let mut text: *const c_char = ptr::null();
        // SAFETY: valid objects; the reason string is static inside PETSc.
        unsafe {
            check(ffi::KSPSolve(self.raw, b.raw, x.raw), "KSPSolve")?;
            check(ffi::KSPGetIterationNumber(self.raw, &mut its), "KSPGetIterationNumber")?;
            check(ffi::KSPGetResidualNorm(self.raw, &mut rnorm), "KSPGetResidualNorm")?;
            check(ffi::KSPGetConvergedReason(self.raw, &mut reason), "KSPGetConvergedReason")?;
            check(ffi::KSPGetConvergedReasonString(self.raw, &mut text), "KSPGetConvergedReasonString")?;
            let reason_text = if text.is_null() { String::new() } else { CStr::from_ptr(text).to_string_lossy().into_owned() };
            Ok(SolveStats { iterations: its.max(0) as u32, residual_norm: rnorm, reason: reason as i32, reason_text })
        }
    }

    /// The KSP type actually in use (after options), e.g. "cg".
    pub fn ksp_type(&self) -> Result<String> {
        let mut t: *const c_char = ptr::null();
        // SAFETY: KSPGetType returns a static string.
        unsafe {
            check(ffi::KSPGetType(self.raw, &mut t), "KSPGetType")?;
            Ok(if t.is_null() { String::new() } else { CStr::from_ptr(t).to_string_lossy().into_owned() })
        }
    }

    /// (rtol, atol, dtol, max_it) in use (after options).
    pub fn tolerances(&self) -> Result<(f64, f64, f64, i64)> {
        let (mut rtol, mut atol, mut dtol, mut max_it): (f64, f64, f64, ffi::PetscInt) = (0.0, 0.0, 0.0, 0);
        // SAFETY: valid KSP; plain out-parameters.
        unsafe { check(ffi::KSPGetTolerances(self.raw, &mut rtol, &mut atol, &mut dtol, &mut max_it), "KSPGetTolerances")? };
        Ok((rtol, atol, dtol, max_it as i64))
    }

    /// The PC type actually in use, with hypre's sub-type, e.g. "hypre/boomeramg".
    pub fn pc_type(&self) -> Result<String> {
        let mut pc: ffi::PC = ptr::null_mut();
        let mut t: *const c_char = ptr::null();
        // SAFETY: valid KSP; the type strings are static.
        unsafe {
            check(ffi::KSPGetPC(self.raw, &mut pc), "KSPGetPC")?;
            check(ffi::PCGetType(pc, &mut t), "PCGetType")?;
            let mut s = if t.is_null() { String::new() } else { CStr::from_ptr(t).to_string_lossy().into_owned() };
            if s == "hypre" {
                let mut h: *const c_char = ptr::null();
                if ffi::PCHYPREGetType(pc, &mut h) == 0 && !h.is_null() {
                    s = format!("hypre/{}", CStr::from_ptr(h).to_string_lossy());
                }
            }
            Ok(s)
        }
    }
}

impl Drop for Ksp {
    fn drop(&mut self) {
        // SAFETY: raw was created by KSPCreate and is destroyed once.
        unsafe { ffi::KSPDestroy(&mut self.raw) };
    }
}
