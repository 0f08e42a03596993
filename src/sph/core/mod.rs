//! The SPH infrastructure every scheme and effect uses.
pub mod csr;
pub mod density;
pub mod gradient;
pub mod kernel;
pub mod neighbours;
pub mod particles;
pub mod timestep;
