//! The SPH infrastructure every scheme and effect uses, written once for D = 2 and 3
//! (`space`: the vector and matrix types).
pub mod csr;
pub mod density;
pub mod gradient;
pub mod halo;
pub mod kept_preconditioner;
pub mod kernel;
pub mod neighbours;
pub mod particles;
pub mod space;
pub mod timestep;
