//! Pressure schemes. One today: the Shao & Lo (2003) projection with its pressure
//! Poisson equation (`shao_lo`); `ppe_file` saves its systems for offline solver studies.
pub mod ppe_file;
pub mod shao_lo;
