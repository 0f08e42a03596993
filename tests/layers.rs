//! docs/ARCHITECTURE.md's layers hold in the code: every module of `src/` is in its
//! table, none imports a module of a higher layer (but the upward imports the document
//! lists, each still needed), and no modules of one layer import each other round a
//! circle. Imports are read from the source: every `crate::PATH` and `super::PATH`
//! outside `#[cfg(test)]` modules.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn between<'a>(text: &'a str, begin: &str, end: &str) -> &'a str {
    let start = text.find(begin).unwrap_or_else(|| panic!("docs/ARCHITECTURE.md has no {begin}")) + begin.len();
    let stop = text[start..].find(end).unwrap_or_else(|| panic!("docs/ARCHITECTURE.md has no {end}")) + start;
    &text[start..stop]
}

/// The words between backticks in `text`.
fn ticked(text: &str) -> Vec<String> {
    text.split('`').skip(1).step_by(2).map(str::to_string).collect()
}

/// module path -> layer, from the table.
fn layers(doc: &str) -> BTreeMap<String, u32> {
    let mut out = BTreeMap::new();
    for line in between(doc, "<!-- layers:begin -->", "<!-- layers:end -->").lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() < 4 {
            continue;
        }
        let Ok(layer) = cells[1].parse::<u32>() else { continue };
        for module in ticked(cells[2]) {
            assert!(out.insert(module.clone(), layer).is_none(), "docs/ARCHITECTURE.md names {module} twice");
        }
    }
    out
}

/// The upward imports the document allows: "`a` -> `b`" pairs.
fn allowed(doc: &str) -> BTreeSet<(String, String)> {
    let mut out = BTreeSet::new();
    let list = between(doc, "<!-- upward:begin -->", "<!-- upward:end -->");
    for item in list.split("\n- ") {
        let head = item.split(": ").next().unwrap_or("");
        for pair in head.split(", ") {
            if let [a, b] = ticked(pair).as_slice() {
                out.insert((a.clone(), b.clone()));
            }
        }
    }
    out
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// `src/a/b.rs` and `src/a/b/mod.rs` -> `a::b`.
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().to_string()).collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    parts.join("::")
}

/// The table's unit a module belongs to: the longest entry that is it or holds it.
fn unit_of<'a>(module: &str, units: &'a BTreeMap<String, u32>) -> Option<&'a String> {
    units.keys().filter(|u| module == u.as_str() || module.starts_with(&format!("{u}::"))).max_by_key(|u| u.len())
}

/// The module paths `text`, the source of module `module`, names through `crate::` and
/// `super::`.
fn imports(text: &str, module: &str) -> Vec<String> {
    let code = match text.find("#[cfg(test)]\nmod tests") {
        Some(at) => &text[..at],
        None => text,
    };
    // Comments name modules without importing them.
    let code: String = code.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n");
    let code = code.as_str();
    let path_after = |rest: &str| -> String { rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == ':').collect() };
    let mut out = Vec::new();
    for (at, _) in code.match_indices("crate::") {
        out.push(path_after(&code[at + 7..]).trim_end_matches(':').to_string());
    }
    // `super` of `a::b` is `a`, whether b is a file (`a/b.rs`) or a folder (`a/b/mod.rs`).
    let mut parent: Vec<&str> = module.split("::").collect();
    parent.pop();
    for (at, _) in code.match_indices("super::") {
        if code[..at].ends_with("crate::") {
            continue;
        }
        let rest = path_after(&code[at + 7..]);
        let mut path = parent.join("::");
        let rest = rest.trim_end_matches(':');
        if !rest.is_empty() {
            path = if path.is_empty() { rest.to_string() } else { format!("{path}::{rest}") };
        }
        out.push(path);
    }
    out
}

#[test]
fn no_module_imports_a_higher_layer_and_no_layer_has_a_circle() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(repo.join("docs/ARCHITECTURE.md")).unwrap();
    let units = layers(&doc);
    let upward = allowed(&doc);
    assert!(units.len() > 20, "the layer table lists {} modules", units.len());
    let src = repo.join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut problems = Vec::new();
    let mut edges: BTreeSet<(String, String)> = BTreeSet::new();
    let mut seen_units = BTreeSet::new();
    for file in &files {
        let module = module_of(&src, file);
        if module == "lib" || module == "main" {
            continue;
        }
        let Some(from) = unit_of(&module, &units) else {
            problems.push(format!(
                "src/{}: module {module} is in no layer of docs/ARCHITECTURE.md's table",
                file.strip_prefix(&src).unwrap().display()
            ));
            continue;
        };
        seen_units.insert(from.clone());
        let text = std::fs::read_to_string(file).unwrap();
        for path in imports(&text, &module) {
            let Some(to) = unit_of(&path, &units) else { continue };
            if to != from {
                edges.insert((from.clone(), to.clone()));
            }
        }
    }
    for unit in units.keys() {
        if !seen_units.contains(unit) {
            problems.push(format!("docs/ARCHITECTURE.md's table names {unit}, which src/ does not hold"));
        }
    }
    for (a, b) in &edges {
        if units[b] > units[a] && !upward.contains(&(a.clone(), b.clone())) {
            problems.push(format!("{a} (layer {}) imports {b} (layer {})", units[a], units[b]));
        }
    }
    for (a, b) in &upward {
        if !edges.contains(&(a.clone(), b.clone())) {
            problems.push(format!("docs/ARCHITECTURE.md allows {a} -> {b}, which the code no longer needs: take it off the list"));
        }
    }
    // Circles within a layer, the allowed upward imports left out.
    let same: BTreeSet<&(String, String)> =
        edges.iter().filter(|(a, b)| units[a] == units[b] && !upward.contains(&(a.clone(), b.clone()))).collect();
    for (a, b) in &same {
        // a -> b closes a circle when b reaches a.
        let mut stack = vec![b.clone()];
        let mut visited = BTreeSet::new();
        while let Some(n) = stack.pop() {
            if n == *a {
                problems.push(format!("{a} -> {b} closes a circle within layer {}", units[a]));
                break;
            }
            if visited.insert(n.clone()) {
                stack.extend(same.iter().filter(|(x, _)| *x == n).map(|(_, y)| y.clone()));
            }
        }
    }
    assert!(problems.is_empty(), "the layers of docs/ARCHITECTURE.md do not hold:\n{}", problems.join("\n"));
}
