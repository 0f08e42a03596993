//! The scene keys `reference` reads, declared once. They sit in a file of their own so that
//! `schema` gathers them without importing `reference`, which imports the scene: the
//! declarations stand below the scene, whose defaults and ranges are read through them.

use crate::params::{p, Param};

/// The keys, each with its type, default, range, unit and meaning.
#[rustfmt::skip]
pub const PARAMS: &[Param] = &[
    p("reference.kind", "martin_moyce_front | poiseuille_startup | bingham_poiseuille", "", None, "", "what runout study measures the error against (the table is optional)"),
    p("reference.data", "string", "-", None, "", "reference CSV relative to the scene file (martin_moyce_front needs it)"),
];
