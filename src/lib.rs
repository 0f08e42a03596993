//! runout: incompressible SPH (ISPH) for debris flows and other free-surface,
//! yield-stress flows, with the pressure Poisson equation solved by PETSc.
#![deny(unsafe_code)]

pub mod bench;
pub mod output;
pub mod reference;
pub mod rheology;
pub mod petsc;
pub mod run;
pub mod scene;
pub mod simulation;
pub mod solvers;
pub mod study;
pub mod sweep;
pub mod terrain;
pub mod sph;
