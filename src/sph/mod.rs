//! SPH numerics, grouped by what they are:
//! - `core`: kernel, neighbour lists, particles, kernel-gradient correction, density,
//!   CSR arrays, time-step limits;
//! - `pressure`: the pressure schemes (Shao & Lo's projection in `pressure::shao_lo`)
//!   and saved PPE systems;
//! - `effects`: everything else a scene may switch on: forces (gravity, Newtonian
//!   viscosity, wall repulsion), the rheology's viscous step, particle shifting, outflow;
//! - `decomposition`: the particles split in slabs across MPI ranks, with ghosts.
pub mod core;
pub mod decomposition;
pub mod effects;
pub mod error;
pub mod pressure;
