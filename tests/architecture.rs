//! The house has one direction. Each module of the library imports only modules below it:
//!
//! ```text
//! study, render  ->  engine::cpu, engine::gpu  ->  engine  ->  plan  ->  scene, output, figure  ->  layout
//! ```
//!
//! `error` and `real` are utilities that every layer uses. The binary (`src/main.rs`,
//! `src/cli/`) sits on top and reaches the library through `motes::`. The CPU and the GPU
//! engine never import each other: what both need is in `engine` (the statistics), in
//! `layout` (the dispatch geometry, the grid's sizes, the rk45 tableau) or in `plan`.
//!
//! The test reads every `crate::` path in `src/` (`use` lines, braces and paths written
//! inline; comments skipped) and fails on an import that goes up or sideways, naming the file.
//! It also prints the module graph, which docs/architecture.md shows.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The library's layers, bottom first. A unit imports only units of a lower layer (and the
/// utilities).
const LAYERS: &[&[&str]] = &[
    &["layout"],
    &["scene", "output", "figure"],
    &["plan"],
    &["engine"],
    &["engine::cpu", "engine::gpu"],
    &["study", "render"],
];

/// Used by every layer, importing nothing above `layout`.
const UTILITIES: &[&str] = &["error", "real"];

fn layer(unit: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&unit))
}

/// The unit a module path belongs to: `engine::cpu` and `engine::gpu` apart from `engine`,
/// otherwise the top-level module.
fn unit(path: &[String]) -> Option<String> {
    let first = path.first()?;
    if first == "engine" {
        if let Some(second) = path.get(1) {
            if second == "cpu" || second == "gpu" {
                return Some(format!("engine::{second}"));
            }
        }
    }
    Some(first.clone())
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("src/ is readable") {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The module path of a file under `src/` (`src/engine/cpu/mod.rs` is `engine::cpu`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The text without `//` comments (doc comments name modules they do not import).
fn strip_comments(text: &str) -> String {
    text.lines()
        .map(|line| match line.find("//") {
            Some(i) => &line[..i],
            None => line,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Every module path a file names through `crate::`: `crate::a::b::C` gives [a, b, C], and
/// `crate::a::{b::C, d}` gives [a, b, C] and [a, d].
fn crate_paths(text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("crate::") {
        let before = rest[..i].chars().last();
        rest = &rest[i + "crate::".len()..];
        if before.is_some_and(is_ident) {
            continue;
        }
        paths_from(rest, Vec::new(), &mut out);
    }
    out
}

/// The paths that start at `text` under `prefix`.
fn paths_from(text: &str, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
    let mut path = prefix;
    let mut s = text;
    loop {
        let s2 = s.trim_start();
        if let Some(inner) = s2.strip_prefix('{') {
            // A group: split at top-level commas up to the matching brace.
            let mut depth = 1;
            let mut start = 0;
            for (k, c) in inner.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            paths_from(&inner[start..k], path.clone(), out);
                            return;
                        }
                    }
                    ',' if depth == 1 => {
                        paths_from(&inner[start..k], path.clone(), out);
                        start = k + 1;
                    }
                    _ => {}
                }
            }
            return;
        }
        let end = s2.find(|c: char| !is_ident(c)).unwrap_or(s2.len());
        if end == 0 {
            break;
        }
        path.push(s2[..end].to_string());
        s = &s2[end..];
        match s.strip_prefix("::") {
            Some(next) => s = next,
            None => break,
        }
    }
    if !path.is_empty() {
        out.push(path);
    }
}

/// unit -> imported unit -> the files that import it.
fn module_graph() -> BTreeMap<String, BTreeMap<String, BTreeSet<String>>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for file in files {
        let module = module_of(&src, &file);
        // The binary: main.rs and cli/ use the library as `motes::`, and `crate::` there is
        // the binary itself.
        if module.is_empty() || module[0] == "cli" {
            continue;
        }
        let me = unit(&module).unwrap();
        let text = strip_comments(&std::fs::read_to_string(&file).unwrap());
        for path in crate_paths(&text) {
            let Some(to) = unit(&path) else { continue };
            // Items re-exported at the crate root (`crate::Error`) are the utilities'.
            if to.starts_with(|c: char| c.is_ascii_uppercase()) || to == me {
                continue;
            }
            graph
                .entry(me.clone())
                .or_default()
                .entry(to)
                .or_default()
                .insert(file.strip_prefix(&src).unwrap().display().to_string());
        }
    }
    graph
}

#[test]
fn the_parser_reads_groups_and_inline_paths() {
    let text = "use crate::layout::{Particle, dispatch::{WORKGROUP_SIZE, dispatch_groups}};\n\
                let x = crate::engine::cpu::grid::table_size(n);\n\
                let y = motes_crate::scene::X;";
    let units: BTreeSet<String> = crate_paths(text).iter().filter_map(|p| unit(p)).collect();
    assert_eq!(
        units,
        ["engine::cpu", "layout"].map(String::from).into(),
        "{:?}",
        crate_paths(text)
    );
    let paths = crate_paths("use crate::a::{b::C, d};");
    assert_eq!(
        paths,
        vec![
            vec!["a".to_string(), "b".into(), "C".into()],
            vec!["a".to_string(), "d".into()]
        ]
    );
}

#[test]
fn no_module_imports_one_above_it() {
    let graph = module_graph();
    let mut wrong = Vec::new();
    eprintln!("module graph of src/ (unit -> what it imports):");
    for (from, tos) in &graph {
        for (to, files) in tos {
            let files: Vec<&str> = files.iter().map(String::as_str).collect();
            eprintln!("  {from} -> {to}  ({})", files.join(", "));
            let ok = if UTILITIES.contains(&from.as_str()) {
                to == "layout" || UTILITIES.contains(&to.as_str())
            } else if UTILITIES.contains(&to.as_str()) {
                true
            } else {
                match (layer(from), layer(to)) {
                    (Some(a), Some(b)) => b < a,
                    _ => false,
                }
            };
            if !ok {
                wrong.push(format!("{from} imports {to} ({})", files.join(", ")));
            }
        }
    }
    // Every unit of the library is in a layer or a utility, so a new module says where it sits.
    for unit in graph.keys().chain(graph.values().flat_map(|t| t.keys())) {
        assert!(
            layer(unit).is_some() || UTILITIES.contains(&unit.as_str()),
            "module {unit} is in no layer of tests/architecture.rs"
        );
    }
    assert!(
        wrong.is_empty(),
        "imports against the house's direction:\n  {}",
        wrong.join("\n  ")
    );
    // The graph is real: the engines import the plan, and the plan the scene.
    assert!(graph["engine::cpu"].contains_key("plan") && graph["plan"].contains_key("scene"));
}
