//! The scene keys `layout` reads, declared once. They sit in a file of their own so that
//! `schema` gathers them without importing `layout`, which imports the scene: the
//! declarations stand below the scene, whose defaults and ranges are read through them.

use crate::params::{p, Param};

/// The keys, each with its type, default, range, unit and meaning.
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("periodic.x", "[x0, x1]", "-", None, "m", "periodic in x over [x0, x1): a whole number of dx, at least 4h (the table is optional; it names x, y or both)"),
    p("periodic.y", "[y0, y1]", "-", None, "m", "3D: periodic in y over [y0, y1), as periodic.x"),
    p("fluid_block[].min", "[x, z] or [x, y, z]", "", None, "m", "lower corner of a rectangle (3D: a cuboid) of fluid"),
    p("fluid_block[].max", "[x, z] or [x, y, z]", "", None, "m", "upper corner (at least dx beyond min along every axis)"),
    p("fluid_block[].shape", "cuboid | cylinder", "\"cuboid\"", None, "", "3D: cylinder fills only the vertical cylinder inscribed in the block (elliptic where the block is not square in x, y): an axisymmetric column"),
    p("box[].min", "[x, z] or [x, y, z]", "", None, "m", "interior lower corner of a container"),
    p("box[].max", "[x, z] or [x, y, z]", "", None, "m", "interior upper corner"),
    p("box[].sides", "[left, right, bottom, top, front, back]", "[\"left\", \"right\", \"bottom\"]", None, "", "sides that carry ceil(2h/dx) wall layers (front and back close y in 3D, where the default adds them)"),
    p("box[].velocity", "[u, w] or [u, v, w]", "[0.0, 0.0]", None, "m s-1", "velocity of the wall surface (a conveyor, a Couette plate)"),
    p("wall[].min", "[x, z] or [x, y, z]", "", None, "m", "lower corner of a filled wall rectangle (3D: cuboid)"),
    p("wall[].max", "[x, z] or [x, y, z]", "", None, "m", "upper corner"),
];
