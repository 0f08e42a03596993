pub mod netcdf;
pub mod summary;
