//! The scene keys `scene` reads, declared once. They sit in a file of their own so that
//! `schema` gathers them without importing `scene`, which imports the scene: the
//! declarations stand below the scene, whose defaults and ranges are read through them.

use crate::params::{p, Param, Range, Range::Positive};

/// The keys, each with its type, default, range, unit and meaning.
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("name", "string", "", None, "", "short name, used in output metadata and default file names; no control characters"),
    p("description", "string", "\"\"", None, "", "free text recorded in the output"),
    p("form", "rest | paper", "\"rest\"", None, "", "how a material with a yield stress or a friction angle is treated where the scene does not say: rest (the form that lets a deposit come to rest: the friction reads the overburden, fluid.rheology.yield_pressure = overburden; the implicit viscous step carries the pressure, viscous.splitting = pressure_increment; and where the material has a friction angle and the scene no [basal], the bed is a Coulomb law at the material's own friction, basal.mu = tan(friction_deg), or mu_s under mu_i; measured in docs/BASAL.md and docs/VALIDATION.md) or paper (the seed paper's: yield_pressure = solved, splitting = plain, the bed through the rheology's no-slip wall coupling). A key the scene gives wins over either; a Newtonian fluid is the same under both"),
    p("dim", "2 | 3", "2", None, "", "2: a vertical section, vectors [x, z]; 3: a volume, vectors [x, y, z] (z up); every vector of the scene has dim numbers"),
    p("gravity", "[gx, gz] or [gx, gy, gz]", "[0.0, -9.81]", None, "m s-2", "gravity vector; the default points down (in 3D [0.0, 0.0, -9.81])"),
    p("fluid.density", "number", "", Some(Positive), "kg m-3", "reference density rho0"),
    p("resolution.dx", "number", "", Some(Positive), "m", "initial particle spacing"),
    p("observed.impact_area", "string", "-", None, "", "the observed impact area `runout ensemble` scores P(max_flow_depth > t) against (ROC, AUROC), relative to the scene file: polygons (any OGR format, with a CRS) or a raster of observed flow depth in m (nodata: not surveyed); needs a DEM or a [georeference]; --observed overrides it"),
    p("observed.deposit", "string", "-", None, "", "the observed deposit `runout ensemble` scores P(deposit_thickness > t) against: polygons, or a raster of surveyed deposit thickness in m (a cell is observed deposit above t; nodata: not surveyed); --observed-deposit overrides it"),
    p("resolution.h_factor", "number", "2.0", Some(Range::closed(1.0, 3.0)), "1", "smoothing length over spacing h/dx (the paper: 2; support 2h)"),
];
