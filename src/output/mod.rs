pub mod files;
pub mod maps;
pub mod netcdf;
pub mod products;
pub mod summary;
pub mod variables;

use crate::params::{p, Param, Range::Positive};

/// The scene keys this module reads, declared once (`schema` gathers every module's).
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("output.interval", "number", "0.05", Some(Positive), "s", "simulated time between output frames (the first is t = 0)"),
    p("output.grid_spacing", "number", "-", Some(Positive), "m", "spacing of the gridded products along x; absent: dx"),
    p("georeference.origin", "[easting, northing]", "-", None, "m", "map position of x = 0 of a straight profile, with azimuth_deg (the table is optional)"),
    p("georeference.azimuth_deg", "number", "-", None, "degree", "direction of +x, clockwise from grid north"),
    p("georeference.path", "[[easting, northing], ...]", "-", None, "m", "or the map polyline the profile follows (x: distance along it; `runout profile` writes it)"),
    p("georeference.epsg", "integer", "", None, "", "EPSG code of the map's CRS: any projected CRS in metres but a Mercator one (e.g. 32648, WGS 84 / UTM 48N; 25832, ETRS89 / UTM 32N)"),
];
