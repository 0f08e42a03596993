//! The scene's schema, gathered at the top: every module's `PARAMS` (declared with
//! `params::p` where the module reads them) in the order docs/SCENE.md shows them. The
//! scene's serde defaults read their values through it, `Scene::validate` checks every
//! declared range (through the key path, on the scene as parsed), `--vary` finds a key's
//! range in it, and docs/SCENE.md is generated from it (a test fails when the committed
//! file differs).

use crate::params::Param;

/// Every declared key, owner by owner: each module declares the keys it reads (its
/// `PARAMS`), and this list gathers them in the order docs/SCENE.md shows them.
pub const GROUPS: &[&[Param]] = &[
    crate::scene::keys::PARAMS,
    crate::output::maps::keys::PARAMS,
    crate::rheology::PARAMS,
    crate::sph::effects::viscous::PARAMS,
    crate::sph::effects::basal::PARAMS,
    crate::sph::core::timestep::PARAMS,
    crate::sph::pressure::shao_lo::ppe::PARAMS,
    crate::sph::pressure::PARAMS,
    crate::sph::pressure::shao_lo::PARAMS,
    crate::sph::pressure::shao_lo::free_surface::PARAMS,
    crate::output::PARAMS,
    crate::sph::effects::wall_repulsion::PARAMS,
    crate::sph::effects::shifting::PARAMS,
    crate::reference::keys::PARAMS,
    crate::layout::keys::PARAMS,
    crate::terrain::PARAMS,
];

/// Every declared key.
pub fn all() -> impl Iterator<Item = &'static Param> {
    GROUPS.iter().flat_map(|g| g.iter())
}

/// The declaration of `key`.
pub fn param(key: &str) -> &'static Param {
    all()
        .find(|p| p.key == key)
        .unwrap_or_else(|| panic!("scene key {key} is not declared in any module's PARAMS (schema.rs gathers them)"))
}

/// A number key's declared default.
pub fn number(key: &str) -> f64 {
    let p = param(key);
    p.default.parse().unwrap_or_else(|_| panic!("{key}: default {:?} is not a number", p.default))
}

/// A string key's declared default.
pub fn text(key: &str) -> String {
    param(key).default.trim_matches('"').to_string()
}

/// docs/SCENE.md, generated from the table.
pub fn markdown() -> String {
    let mut out = String::from(
        "# Scene keys\n\nGenerated from every module's `PARAMS`, gathered in `src/schema.rs` (a test fails when this file is stale; `RUNOUT_BLESS=1 cargo test --release --lib scene_md` rewrites it). \
         Default: empty means required (within its table, where the table itself is optional), `-` means absent (off, or derived as the description says). \
         Unknown keys and values outside the range are errors naming the file, line and key.\n\n\
         | key | type | default | range | unit | meaning |\n|---|---|---|---|---|---|\n",
    );
    for p in all() {
        let range = p.range.map(|r| r.text()).unwrap_or_default();
        let cell = |s: &str| s.replace('|', "\\|");
        out.push_str(&format!("| `{}` | {} | {} | {} | {} | {} |\n", p.key, cell(p.kind), cell(p.default), range, p.unit, cell(p.doc)));
    }
    out.push_str("\nRheology models and their keys (`[fluid.rheology]`): see docs/METHOD.md, Rheology, and `src/rheology.rs`.\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_md_is_generated_from_the_table() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/SCENE.md");
        let text = markdown();
        if std::env::var_os("RUNOUT_BLESS").is_some() {
            std::fs::write(&path, &text).unwrap();
            return;
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert_eq!(committed, text, "docs/SCENE.md is stale: run `RUNOUT_BLESS=1 cargo test --release --lib scene_md`");
    }

    #[test]
    fn keys_are_unique_and_defaults_in_range() {
        let every: Vec<&Param> = all().collect();
        for (i, p) in every.iter().enumerate() {
            assert!(every[..i].iter().all(|q| q.key != p.key), "{} declared twice", p.key);
            if let (Some(r), Ok(v)) = (p.range, p.default.parse::<f64>()) {
                assert!(r.check(v).is_none(), "{}: default {v} outside {}", p.key, r.text());
            }
        }
    }

    /// Every key the shipped scenes use is declared (the rheology models' own keys are
    /// declared in rheology.rs).
    #[test]
    fn every_key_the_cases_use_is_declared() {
        fn keys(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
            match v {
                toml::Value::Table(t) => {
                    for (k, x) in t {
                        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                        if matches!(x, toml::Value::Table(_)) && !key.starts_with("fluid.rheology") {
                            keys(&key, x, out);
                        } else if let toml::Value::Array(items) = x {
                            if items.iter().all(|i| i.is_table()) && !items.is_empty() {
                                items.iter().for_each(|i| keys(&format!("{key}[]"), i, out));
                            } else {
                                out.push(key);
                            }
                        } else {
                            out.push(key);
                        }
                    }
                }
                _ => out.push(prefix.to_string()),
            }
        }
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases");
        let mut seen = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let tree: toml::Value = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
                let mut found = Vec::new();
                keys("", &tree, &mut found);
                for k in found.iter().filter(|k| !k.starts_with("fluid.rheology")) {
                    assert!(all().any(|p| p.key == k), "{}: key {k} is not declared in any module's PARAMS", path.display());
                    seen += 1;
                }
            }
        }
        assert!(seen > 50, "only {seen} keys seen in cases/");
    }
}
