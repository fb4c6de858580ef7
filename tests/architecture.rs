//! The layering of ARCHITECTURE.md holds: no module imports a module above it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// `| rank | module | owns |` rows of the table that follows `heading`.
fn table(text: &str, heading: &str) -> HashMap<String, usize> {
    let start = text.find(heading).unwrap_or_else(|| panic!("ARCHITECTURE.md has no '{heading}'"));
    let mut out = HashMap::new();
    let mut seen = false;
    for l in text[start..].lines().skip(1) {
        let cells: Vec<&str> = l.split('|').map(str::trim).collect();
        if cells.len() >= 4 {
            if let Ok(rank) = cells[1].parse::<usize>() {
                out.insert(cells[2].to_string(), rank);
                seen = true;
            }
        } else if seen {
            break;
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The code of a line: without `//` comments (doc comments included) and string contents.
fn code(line: &str) -> String {
    let mut out = String::new();
    let mut in_str = false;
    let mut prev = ' ';
    let cs: Vec<char> = line.chars().collect();
    let mut i = 0;
    while i < cs.len() {
        let c = cs[i];
        if !in_str && c == '/' && cs.get(i + 1) == Some(&'/') {
            break;
        }
        if c == '"' && prev != '\\' {
            in_str = !in_str;
        } else if !in_str {
            out.push(c);
        }
        prev = c;
        i += 1;
    }
    out
}

/// Modules named by `crate::<name>` and, inside `run/`, `super::<name>` in a file's code.
fn references(text: &str, prefix: &str) -> Vec<String> {
    let mut out = vec![];
    for line in text.lines() {
        let c = code(line);
        let mut rest = c.as_str();
        while let Some(i) = rest.find(prefix) {
            let after = &rest[i + prefix.len()..];
            let name: String = after.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                out.push(name);
            }
            rest = after;
        }
    }
    out
}

#[test]
fn no_module_imports_a_module_above_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let arch = std::fs::read_to_string(root.join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let layers = table(&arch, "## Layers");
    let run_layers = table(&arch, "### `run/`");
    let mut files = vec![];
    rust_files(&root.join("src"), &mut files);
    let mut bad = vec![];
    for f in &files {
        let rel = f.strip_prefix(root.join("src")).unwrap();
        let top = rel.components().next().unwrap().as_os_str().to_string_lossy().trim_end_matches(".rs").to_string();
        if top == "main" || top == "lib" {
            continue;
        }
        let rank = *layers.get(&top).unwrap_or_else(|| panic!("{}: module '{top}' is not in ARCHITECTURE.md's layer table", rel.display()));
        let text = std::fs::read_to_string(f).unwrap();
        for m in references(&text, "crate::") {
            if m == top {
                continue;
            }
            match layers.get(&m) {
                Some(&r) if r < rank => {}
                Some(&r) => bad.push(format!("{}: imports crate::{m} (rank {r}) from rank {rank}", rel.display())),
                // Re-exports at the crate root (`crate::FilmResult`…) are the physics'.
                None if m.chars().next().is_some_and(|c| c.is_ascii_uppercase()) => {}
                None => bad.push(format!("{}: crate::{m} is not in the layer table", rel.display())),
            }
        }
        if top == "run" {
            let sub = rel.components().nth(1).map(|c| c.as_os_str().to_string_lossy().trim_end_matches(".rs").to_string()).unwrap_or_default();
            if sub == "mod" {
                continue;
            }
            let r0 = *run_layers.get(&sub).unwrap_or_else(|| panic!("run/{sub} is not in ARCHITECTURE.md's run/ table"));
            for m in references(&text, "super::") {
                match run_layers.get(&m) {
                    Some(&r) if r < r0 => {}
                    Some(&r) => bad.push(format!("run/{sub} (rank {r0}) imports run::{m} (rank {r})")),
                    None => {}
                }
            }
        }
    }
    assert!(bad.is_empty(), "imports that point up:\n{}", bad.join("\n"));
    // Every module of lib.rs is in the table, so a new one cannot slip past the check.
    let lib = std::fs::read_to_string(root.join("src/lib.rs")).unwrap();
    for l in lib.lines().filter_map(|l| l.trim().strip_prefix("pub mod ")) {
        let m = l.trim_end_matches(';');
        assert!(layers.contains_key(m), "lib.rs module '{m}' is not in ARCHITECTURE.md's layer table");
    }
}

#[test]
fn the_layer_check_sees_an_upward_import() {
    // The checker must not pass vacuously: a reference in code is seen, one in a comment
    // or string is not.
    assert_eq!(references("use crate::run::plan; // crate::study", "crate::"), vec!["run".to_string()]);
    assert!(references("/// see crate::run\nlet s = \"crate::run\";", "crate::").is_empty());
}
