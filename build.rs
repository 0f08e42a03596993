//! Generates our own PETSc bindings with bindgen over Debian's PETSc 3.18 headers.
//! See DESIGN.md section 3: no crates.io PETSc crate supports 3.18.
use std::env;
use std::path::PathBuf;

const INSTALL_HINT: &str = "runout needs PETSc 3.18 and netCDF: run `bash ci/setup.sh` \
(apt-get install libpetsc-real3.18-dev libnetcdf-dev libclang-dev pkg-config)";

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    git_revision();
    println!("cargo:rerun-if-changed=src/petsc/wrapper.h");
    let petsc = match pkg_config::Config::new().atleast_version("3.18").probe("PETSc") {
        Ok(lib) => lib,
        Err(e) => {
            eprintln!("error: PETSc not found by pkg-config ({e}). {INSTALL_HINT}");
            std::process::exit(1);
        }
    };
    let mpi = match pkg_config::Config::new().probe("ompi-c") {
        Ok(lib) => lib,
        Err(e) => {
            eprintln!("error: MPI headers (ompi-c) not found by pkg-config ({e}). {INSTALL_HINT}");
            std::process::exit(1);
        }
    };
    let mut builder = bindgen::Builder::default()
        .header("src/petsc/wrapper.h")
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()))
        .allowlist_function(
            "Petsc(Initialize|Finalize|Initialized|PushErrorHandler|ReturnErrorHandler|ErrorMessage|OptionsSetValue|OptionsClearValue|OptionsUsed|OptionsHasName|OptionsLeft|OptionsAllUsed|OptionsLeftGet|OptionsLeftRestore|OptionsGetAll|OptionsInsertString|Free|ViewerBinaryOpen|ViewerDestroy)",
        )
        .allowlist_function(
            "Mat(Create|SetType|Load|DiagonalSet|CreateSeqAIJ|CreateMPIAIJWithArrays|GetLocalSize|CreateSeqAIJWithArrays|Duplicate|SeqAIJSetPreallocationCSR|Destroy|SetNullSpace|NullSpaceCreate|NullSpaceDestroy|NullSpaceRemove|Mult|View|GetSize|IsSymmetric|SetOption)",
        )
        .allowlist_function(
            "Vec(Create|Load|CreateSeq|CreateMPI|GetLocalSize|Destroy|GetArray|RestoreArray|GetArrayRead|RestoreArrayRead|Norm|GetSize|Duplicate|AXPY|View|Set)",
        )
        .allowlist_function(
            "KSP(Create|Destroy|SetOperators|SetType|GetType|GetPC|SetTolerances|GetTolerances|SetInitialGuessNonzero|SetFromOptions|SetOptionsPrefix|Solve|GetIterationNumber|GetConvergedReason|GetConvergedReasonString|GetResidualNorm|SetReusePreconditioner|SetUp|SetNormType|GetNormType)",
        )
        .allowlist_function("PC(SetType|GetType|HYPRESetType|HYPREGetType|FactorSetMatSolverType)")
        .allowlist_function("MPI_(Comm_rank|Comm_size|Allreduce|Alltoall|Alltoallv|Gatherv|Allgather|Barrier)")
        .allowlist_var("ompi_mpi_comm_self|PETSC_COMM_WORLD|PetscTrFree")
        .allowlist_var("ompi_mpi_(double|int|long_long_int|op_sum|op_max|op_min)")
        .allowlist_var("PETSC_DECIDE|PETSC_DEFAULT")
        .allowlist_type("NormType|KSPNormType|KSPConvergedReason|MatOption|PetscFileMode|PetscBool|InsertMode|MatDuplicateOption")
        .rustified_enum("NormType|KSPNormType|KSPConvergedReason|MatOption|PetscFileMode|PetscBool|InsertMode|MatDuplicateOption")
        .derive_default(true)
        .layout_tests(false)
        .generate_comments(false);
    for p in petsc.include_paths.iter().chain(mpi.include_paths.iter()) {
        builder = builder.clang_arg(format!("-I{}", p.display()));
    }
    let bindings = match builder.generate() {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: bindgen failed on the PETSc headers ({e}). {INSTALL_HINT}");
            std::process::exit(1);
        }
    };
    let out = PathBuf::from(env::var("OUT_DIR").unwrap()).join("petsc_bindings.rs");
    bindings.write_to_file(out).expect("write PETSc bindings");
}

/// The git revision the build comes from ("-dirty" with uncommitted changes; "unknown"
/// outside a checkout), for the output's `source` attribute.
fn git_revision() {
    let git = |args: &[&str]| std::process::Command::new("git").args(args).output().ok().filter(|o| o.status.success());
    let rev = match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(o) => {
            let mut r = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if git(&["diff", "--quiet", "HEAD", "--", "src", "build.rs", "Cargo.toml"]).is_none() {
                r.push_str("-dirty");
            }
            r
        }
        None => "unknown".to_string(),
    };
    println!("cargo:rustc-env=RUNOUT_GIT_REV={rev}");
    for f in [".git/HEAD", ".git/index"] {
        if std::path::Path::new(f).exists() {
            println!("cargo:rerun-if-changed={f}");
        }
    }
}
