pub mod files;
pub mod netcdf;
pub mod plot;
pub mod products;
pub mod summary;
pub mod variables;
