//! The layout holds: no file of a crate refers to a file that refers back to it (by
//! `crate::`, `super::` or a child module's path), and no product crate depends on the
//! training tools (the only user of candle).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().unwrap()
}

/// Every crate's src/ folder in the workspace.
fn crate_sources() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for group in ["", "crates", "tools"] {
        let dir = root().join(group);
        for entry in std::fs::read_dir(&dir).unwrap().flatten() {
            let src = entry.path().join("src");
            if entry.path().join("Cargo.toml").is_file() && src.is_dir() {
                out.push(src);
            }
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let p = entry.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a file below src/: lib.rs and main.rs are the root, a/mod.rs is a.
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        parts.pop();
    }
    parts
}

/// The module paths a file's code names: `crate::a::b`, `super::c`, and children `d::`
/// of its own module, each resolved to the longest prefix that is a module.
fn references(text: &str, me: &[String], modules: &BTreeSet<Vec<String>>) -> BTreeSet<Vec<String>> {
    let mut refs = BTreeSet::new();
    let code: String = text
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let bytes = code.as_bytes();
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut i = 0;
    while i < bytes.len() {
        if !ident(bytes[i]) || (i > 0 && (ident(bytes[i - 1]) || bytes[i - 1] == b':')) {
            i += 1;
            continue;
        }
        let mut j = i;
        while j < bytes.len() && (ident(bytes[j]) || bytes[j] == b':') {
            j += 1;
        }
        let words: Vec<&str> = code[i..j].split("::").filter(|w| !w.is_empty()).collect();
        i = j;
        if words.len() < 2 {
            continue;
        }
        let mut path: Vec<String> = match words[0] {
            "crate" => Vec::new(),
            "super" => me[..me.len().saturating_sub(1)].to_vec(),
            "self" => me.to_vec(),
            w if modules.contains(&[me, &[w.to_string()]].concat()) => {
                let mut p = me.to_vec();
                p.push(w.to_string());
                p
            }
            _ => continue,
        };
        let start = usize::from(matches!(words[0], "crate" | "super" | "self"));
        let mut best = (!path.is_empty() || words[0] == "crate").then(|| path.clone());
        for w in &words[start..] {
            if *w == "super" {
                path.pop();
                best = Some(path.clone());
                continue;
            }
            path.push(w.to_string());
            if modules.contains(&path) {
                best = Some(path.clone());
            } else {
                break;
            }
        }
        if let Some(b) = best {
            if b != me {
                refs.insert(b);
            }
        }
    }
    refs
}

#[test]
fn no_file_refers_to_a_file_that_refers_back() {
    let mut cycles = Vec::new();
    for src in crate_sources() {
        let mut files = Vec::new();
        rust_files(&src, &mut files);
        let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(&src, f)).collect();
        let mut graph: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
        for f in &files {
            let me = module_of(&src, f);
            let text = std::fs::read_to_string(f).unwrap();
            // A test module may lean on its parent; the product's arrows are what count.
            let product = text.split("#[cfg(test)]").next().unwrap_or("");
            graph.entry(me.clone()).or_default().extend(references(product, &me, &modules));
        }
        for (a, targets) in &graph {
            for b in targets {
                // The crate root only declares and re-exports its modules.
                if a.is_empty() || b.is_empty() {
                    continue;
                }
                if graph.get(b).is_some_and(|t| t.contains(a)) && a < b {
                    cycles.push(format!("{}: {} <-> {}", src.display(), a.join("::"), b.join("::")));
                }
            }
        }
    }
    assert!(cycles.is_empty(), "files that refer to each other:\n{}", cycles.join("\n"));
}

#[test]
fn the_checker_sees_a_cycle() {
    let modules: BTreeSet<Vec<String>> =
        [vec![], vec!["a".to_string()], vec!["b".to_string()], vec!["a".to_string(), "c".to_string()]].into_iter().collect();
    let a = references("use crate::b::Thing;\nfn f() { c::g() }", &["a".to_string()], &modules);
    assert!(a.contains(&vec!["b".to_string()]));
    assert!(a.contains(&vec!["a".to_string(), "c".to_string()]));
    let c = references("use super::super::b::X; use super::Y;", &["a".to_string(), "c".to_string()], &modules);
    assert!(c.contains(&vec!["b".to_string()]) && c.contains(&vec!["a".to_string()]), "{c:?}");
}

#[test]
fn no_product_crate_depends_on_the_training_tools() {
    for manifest in ["fmu_src", "model_description", "crates/fmi2", "crates/fmi2-export", "crates/fmi2-import",
        "crates/robot", "crates/locomotion", "crates/foothold", "crates/sim", "crates/plot"]
    {
        let text = std::fs::read_to_string(root().join(manifest).join("Cargo.toml")).unwrap();
        for banned in ["hyq_training", "candle"] {
            assert!(!text.contains(banned), "{manifest} depends on {banned}");
        }
    }
}

/// The workspace crates a manifest's [dependencies] name.
fn internal_dependencies(manifest: &str, crates: &BTreeSet<String>) -> BTreeSet<String> {
    let mut deps = BTreeSet::new();
    let mut in_deps = false;
    for line in manifest.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
        } else if in_deps {
            let name = line.split(['.', ' ', '=']).next().unwrap_or("");
            if crates.contains(name) {
                deps.insert(name.to_string());
            }
        }
    }
    deps
}

#[test]
fn the_readme_table_of_crates_matches_the_manifests() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let table = readme.split("<!-- crates: the test reads this table -->").nth(1).expect("the README's table of crates");
    let rows: Vec<Vec<String>> = table
        .lines()
        .skip(1)
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .map(|l| l.trim_matches('|').split('|').map(|c| c.trim().trim_matches('`').to_string()).collect())
        .collect();
    let crates: BTreeSet<String> = rows.iter().map(|r| r[0].clone()).collect();
    let mut listed_folders = BTreeSet::new();
    for r in &rows {
        let manifest = std::fs::read_to_string(root().join(&r[1]).join("Cargo.toml"))
            .unwrap_or_else(|e| panic!("{}: {e}", r[1]));
        assert!(manifest.contains(&format!("name = \"{}\"", r[0])), "{} is not the package in {}", r[0], r[1]);
        let said: BTreeSet<String> = r[3].split(',').map(|s| s.trim().to_string()).filter(|s| s != "-" && !s.is_empty()).collect();
        assert_eq!(said, internal_dependencies(&manifest, &crates), "the README's uses of {}", r[0]);
        listed_folders.insert(r[1].clone());
    }
    for src in crate_sources() {
        let folder = src.parent().unwrap().strip_prefix(root()).unwrap().to_path_buf();
        assert!(listed_folders.contains(&folder.to_string_lossy().to_string()), "{} is missing from the README's table", folder.display());
    }
}
