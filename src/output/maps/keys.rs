//! The scene keys `output::maps` reads, declared once. They sit in a file of their own so that
//! `schema` gathers them without importing `output::maps`, which imports the scene: the
//! declarations stand below the scene, whose defaults and ranges are read through them.

use crate::params::{p, Param, Range::Positive};

/// The keys, each with its type, default, range, unit and meaning.
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("output.arrival_depth", "number", "dx / 2", Some(Positive), "m", "DEM runs: flow depth at which a cell counts as reached (arrival_time)"),
    p("output.map_smoothing", "number", "h", Some(Positive), "m", "DEM runs: smoothing length of the plan-view kernel that spreads each particle's volume over the map (at least one cell)"),
];
