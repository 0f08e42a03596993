//! The documents stay usable: no dead links, and no work history (tracker numbers,
//! which submission did what) in the documents or the code's comments; history goes to
//! CHANGELOG.md.

use std::path::{Path, PathBuf};

/// Every relative link and image in README.md and docs/ points at a file that exists
/// (a document moved or renamed leaves no dead link behind).
#[test]
fn every_relative_link_in_the_documents_resolves() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![repo.join("README.md"), repo.join("CHANGELOG.md")];
    for entry in std::fs::read_dir(repo.join("docs")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "md") {
            files.push(p);
        }
    }
    let mut dead = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        for (n, line) in text.lines().enumerate() {
            let mut rest = line;
            while let Some(at) = rest.find("](") {
                rest = &rest[at + 2..];
                let Some(end) = rest.find(')') else { break };
                let target = rest[..end].split('#').next().unwrap();
                rest = &rest[end..];
                if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                    continue;
                }
                if !file.parent().unwrap().join(target).exists() {
                    dead.push(format!("{}:{}: {target}", file.strip_prefix(&repo).unwrap().display(), n + 1));
                }
            }
        }
    }
    assert!(dead.is_empty(), "dead links:\n{}", dead.join("\n"));
    assert!(files.len() >= 10, "README, CHANGELOG and the docs: {} files", files.len());
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            walk(&p, out);
        } else if p.extension().is_some_and(|e| ["md", "rs", "py", "sh", "toml", "c"].iter().any(|x| e == *x)) {
            out.push(p);
        }
    }
}

/// A tracker number or a named submission: words about how the work went, which a
/// user of the documents or a reader of the code cannot act on.
#[test]
fn no_work_history_in_the_documents_or_the_code() {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![repo.join("README.md"), repo.join("Cargo.toml"), repo.join("build.rs")];
    for dir in ["docs", "src", "tests", "bench", "cases", "ci", "data"] {
        walk(&repo.join(dir), &mut files);
    }
    let mut found = Vec::new();
    for file in &files {
        let Ok(text) = std::fs::read_to_string(file) else { continue };
        for (n, line) in text.lines().enumerate() {
            let lower = line.to_lowercase();
            let numbered_issue = lower.match_indices("issue").any(|(at, _)| {
                let after = lower[at + 5..].trim_start_matches(['s', ' ', '#']);
                after.starts_with(|c: char| c.is_ascii_digit())
            });
            let landing = ["first landing", "second landing", "this landing", "third landing"].iter().any(|w| lower.contains(w));
            // This test's own examples are the exception.
            if (numbered_issue || landing) && !file.ends_with("tests/documents.rs") {
                found.push(format!("{}:{}: {}", file.strip_prefix(&repo).unwrap().display(), n + 1, line.trim()));
            }
        }
    }
    assert!(found.is_empty(), "work history outside CHANGELOG.md:\n{}", found.join("\n"));
}
