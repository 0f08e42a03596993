pub mod netcdf;
pub mod products;
pub mod summary;
