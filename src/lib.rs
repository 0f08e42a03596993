//! runout: incompressible SPH (ISPH) for debris flows and other free-surface,
//! yield-stress flows, with the pressure Poisson equation solved by PETSc.
#![deny(unsafe_code)]

/// `println!` that never panics: a closed stdout (`runout check ... | head -1`) must not
/// stop a simulation, so a failed write to the terminal is dropped.
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `print!` that never panics (see [`outln!`]).
#[macro_export]
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let mut o = std::io::stdout();
        let _ = write!(o, $($t)*);
        let _ = o.flush();
    }};
}

/// `eprintln!` that never panics (see [`outln!`]).
#[macro_export]
macro_rules! errln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

pub mod bench;
pub mod check;
pub mod children;
pub mod dem;
pub mod ensemble;
pub mod export;
pub mod gis;
pub mod layout;
pub mod output;
pub mod params;
pub mod petsc;
pub mod plot;
pub mod profile;
pub mod reference;
pub mod rheology;
pub mod run;
pub mod scene;
pub mod schema;
pub mod simulation;
pub mod solvers;
pub mod sph;
pub mod study;
pub mod sweep;
pub mod terrain;
