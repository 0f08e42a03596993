//! The Shao & Lo (2003) projection: the PPE (`ppe`: assembly, PETSc solve, pressure
//! gradients), its source terms (`source`), the free-surface condition
//! (`free_surface`) and the wall pressures (`walls`).
pub mod free_surface;
pub mod ppe;
pub mod source;
pub mod walls;
