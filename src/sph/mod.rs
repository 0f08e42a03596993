//! SPH building blocks: kernel, neighbours, particles and the physical effects.
pub mod csr;
pub mod density;
pub mod forces;
pub mod free_surface;
pub mod gradient;
pub mod kernel;
pub mod neighbours;
pub mod outflow;
pub mod particles;
pub mod ppe_file;
pub mod ppe_source;
pub mod pressure;
pub mod shifting;
pub mod timestep;
pub mod viscous;
pub mod walls;
