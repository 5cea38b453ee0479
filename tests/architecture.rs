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
        // `pub(in crate::a)` is a visibility, not a use.
        let visibility = rest[..i].ends_with("(in ");
        rest = &rest[i + "crate::".len()..];
        if before.is_some_and(is_ident) || visibility {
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
    let mut graph: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for (module, rel, text) in library_files() {
        // lib.rs, the root, declares the units.
        if module.is_empty() {
            continue;
        }
        let me = unit(&module).unwrap();
        let text = strip_comments(&text);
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
                .insert(rel.display().to_string());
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

/// The files of `src/` (the library's), each with its module path.
fn library_files() -> Vec<(Vec<String>, PathBuf, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    files
        .into_iter()
        .filter_map(|file| {
            let module = module_of(&src, &file);
            if module.first().is_some_and(|m| m == "cli") || file.ends_with("main.rs") {
                return None;
            }
            let rel = file.strip_prefix(&src).unwrap().to_path_buf();
            let text = std::fs::read_to_string(&file).unwrap();
            Some((module, rel, text))
        })
        .collect()
}

/// The text before its unit tests (`#[cfg(test)] mod tests`), which build their inputs as a
/// user would and are not part of the module's imports.
fn without_tests(text: &str) -> &str {
    match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    }
}

/// The names a file re-exports (`pub use a::b::{C, d::E}`, `pub use a::*`), each with the
/// absolute path it names; a glob is recorded under `*`.
fn re_exports(module: &[String], text: &str) -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    for stmt in text.split(';') {
        let stmt = stmt.trim();
        let Some(body) = stmt
            .strip_prefix("pub use ")
            .or_else(|| stmt.strip_prefix("pub(crate) use "))
            .or_else(|| stmt.strip_prefix("pub(super) use "))
        else {
            continue;
        };
        for path in absolute_paths(module, &format!("use {body};"), &child_modules(text)) {
            if let Some(last) = path.last() {
                out.push((last.clone(), path.clone()));
            }
        }
        if body.ends_with('*') {
            let named = format!("use {}::GLOB;", body.trim_end_matches("::*"));
            if let Some(mut p) = absolute_paths(module, &named, &child_modules(text)).pop() {
                p.pop();
                out.push(("*".into(), p));
            }
        }
    }
    out
}

/// The text without its `pub use` lines: a re-export is the module's front, not a use of it.
fn without_re_exports(text: &str) -> String {
    let mut out = String::new();
    for stmt in text.split_inclusive(';') {
        let t = stmt.trim_start();
        if !(t.starts_with("pub use ")
            || t.starts_with("pub(crate) use ")
            || t.starts_with("pub(super) use "))
        {
            out.push_str(stmt);
        }
    }
    out
}

/// Whether a file defines `name` itself.
fn defines(text: &str, name: &str) -> bool {
    [
        "fn ",
        "struct ",
        "enum ",
        "const ",
        "static ",
        "type ",
        "trait ",
        "mod ",
        "macro_rules! ",
    ]
    .iter()
    .any(|kw| {
        text.match_indices(&format!("{kw}{name}")).any(|(i, m)| {
            let before = text[..i].chars().last();
            let after = text[i + m.len()..].chars().next();
            !before.is_some_and(is_ident) && !after.is_some_and(is_ident)
        })
    })
}

/// The modules a file declares (`mod x;`, `pub mod x;`, `pub(crate) mod x;`).
fn child_modules(text: &str) -> BTreeSet<String> {
    text.lines()
        .filter_map(|line| {
            let line = line.trim();
            let rest = line
                .strip_prefix("pub mod ")
                .or_else(|| line.strip_prefix("mod "))
                .or_else(|| line.strip_prefix("pub(crate) mod "))
                .or_else(|| line.strip_prefix("pub(super) mod "))?;
            rest.strip_suffix(';').map(str::to_string)
        })
        .collect()
}

/// Every module path a file names, made absolute: `crate::`, `super::` (any depth),
/// `self::` and a path through one of its own child modules (`passes::integrate`).
fn absolute_paths(module: &[String], text: &str, children: &BTreeSet<String>) -> Vec<Vec<String>> {
    let mut out = crate_paths(text);
    let mut rest = text;
    while let Some(i) = rest.find(is_ident) {
        let before = rest[..i].chars().last();
        let tail = &rest[i..];
        let word_end = tail.find(|c: char| !is_ident(c)).unwrap_or(tail.len());
        let word = &tail[..word_end];
        let after = &tail[word_end..];
        rest = after;
        if before.is_some_and(|c| is_ident(c) || c == ':') || !after.starts_with("::") {
            continue;
        }
        let mut base: Vec<String> = module.to_vec();
        let mut s = after;
        match word {
            "super" => {
                base.pop();
                while let Some(next) = s.strip_prefix("::super") {
                    base.pop();
                    s = next;
                }
            }
            "self" => {}
            w if children.contains(w) => base.push(w.to_string()),
            _ => continue,
        }
        let mut found = Vec::new();
        paths_from(&s[2..], base.clone(), &mut found);
        if found.is_empty() {
            found.push(base);
        }
        out.extend(found);
    }
    out
}

/// Files that use one another, directly or through others, form a circle; the house has
/// none. A path is followed through re-exports to the file that defines what it names
/// (`super::Block` re-exported by `solve/mod.rs` from `solve/block.rs` is a use of
/// `block.rs`), and a module's own `pub use` lines are its front, not a use. So a parent
/// module may use its children, and a child never the parent it is declared in: what both
/// need lies in a sibling (e.g. `engine/cpu/common.rs`).
#[test]
fn no_file_imports_in_a_circle() {
    let files = library_files();
    let by_module: BTreeMap<Vec<String>, usize> = files
        .iter()
        .enumerate()
        .map(|(k, (m, _, _))| (m.clone(), k))
        .collect();
    let texts: Vec<String> = files
        .iter()
        .map(|(_, _, t)| strip_comments(without_tests(t)))
        .collect();
    let exports: Vec<Vec<(String, Vec<String>)>> = files
        .iter()
        .zip(&texts)
        .map(|((m, _, _), t)| re_exports(m, t))
        .collect();
    // The file that defines what `path` names: its longest module prefix that is a file,
    // followed through that file's re-exports of the next name.
    let resolve = |path: &[String]| -> Option<usize> {
        let mut path = path.to_vec();
        for _ in 0..8 {
            let n = (0..=path.len())
                .rev()
                .find(|&n| by_module.contains_key(&path[..n]))?;
            let file = by_module[&path[..n]];
            let Some(name) = path.get(n) else {
                return Some(file);
            };
            if defines(&texts[file], name) {
                return Some(file);
            }
            let next = exports[file]
                .iter()
                .find(|(e, _)| e == name)
                .map(|(_, p)| p.clone());
            match next {
                Some(p) => path = p,
                None => {
                    let glob = exports[file]
                        .iter()
                        .filter(|(e, _)| e == "*")
                        .map(|(_, p)| p.clone())
                        .find(|p| by_module.get(p).is_some_and(|&g| defines(&texts[g], name)));
                    match glob {
                        Some(mut p) => {
                            p.push(name.clone());
                            path = p;
                        }
                        None => return Some(file),
                    }
                }
            }
        }
        None
    };
    // file -> the files it uses, each with the first path that uses it (for the message).
    let mut edges: Vec<BTreeMap<usize, String>> = vec![BTreeMap::new(); files.len()];
    for (k, (module, _, _)) in files.iter().enumerate() {
        let text = without_re_exports(&texts[k]);
        for path in absolute_paths(module, &text, &child_modules(&texts[k])) {
            if let Some(t) = resolve(&path) {
                if t != k {
                    edges[k].entry(t).or_insert_with(|| path.join("::"));
                }
            }
        }
    }
    let mut circles = BTreeSet::new();
    for start in 0..files.len() {
        // A walk from `start` through larger files only finds each circle once, from its
        // smallest file.
        let mut stack = vec![(start, vec![start])];
        let mut seen = BTreeSet::new();
        while let Some((at, trail)) = stack.pop() {
            for &next in edges[at].keys() {
                if next == start {
                    // Each file, and the path by which it uses the next.
                    let mut hops: Vec<String> = trail
                        .windows(2)
                        .chain([[at, start].as_slice()])
                        .map(|w| format!("{} ({})", files[w[0]].1.display(), edges[w[0]][&w[1]]))
                        .collect();
                    hops.push(files[start].1.display().to_string());
                    circles.insert(hops.join(" -> "));
                } else if next > start && seen.insert(next) {
                    let mut t = trail.clone();
                    t.push(next);
                    stack.push((next, t));
                }
            }
        }
    }
    let circles: Vec<String> = circles.into_iter().collect();
    assert!(
        circles.is_empty(),
        "files that use each other:\n  {}",
        circles.join("\n  ")
    );
    // The walk sees real edges: the CPU engine's root uses its passes.
    let cpu = by_module[&vec!["engine".to_string(), "cpu".to_string()]];
    assert!(!edges[cpu].is_empty());
}

/// The engines are built from a plan and its prepared data (`plan::Setup`) alone: nothing
/// in `engine/` names `Scene` or reaches the scene's file reader or advisor. The scene's
/// enums and constants (`Integrator`, `RK45_STAGES`) and the solve's settings (`Solver`, a
/// plan field) are vocabulary both share. Unit tests may parse a scene to build their
/// inputs, as a user does.
#[test]
fn the_engines_never_read_a_scene() {
    let files = library_files();
    // What scene/ declares that the engines may name.
    let mut shared: BTreeSet<String> = ["Solver".to_string()].into();
    for (module, _, text) in &files {
        if module.first().is_some_and(|m| m == "scene") {
            for line in text.lines() {
                let line = line.trim();
                for kw in ["pub enum ", "pub const "] {
                    if let Some(rest) = line.strip_prefix(kw) {
                        let end = rest.find(|c: char| !is_ident(c)).unwrap_or(rest.len());
                        shared.insert(rest[..end].to_string());
                    }
                }
            }
        }
    }
    let mut wrong = Vec::new();
    for (module, rel, text) in &files {
        if module.first().is_none_or(|m| m != "engine") {
            continue;
        }
        let text = strip_comments(without_tests(text));
        for path in crate_paths(&text) {
            if path.first().is_some_and(|p| p == "scene")
                && path.get(1).is_none_or(|item| !shared.contains(item))
            {
                wrong.push(format!("{}: crate::{}", rel.display(), path.join("::")));
            }
        }
        for word in text.split(|c: char| !is_ident(c)) {
            if word == "Scene" || word == "SceneBuilder" {
                wrong.push(format!("{}: names {word}", rel.display()));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "the engines read the scene:\n  {}",
        wrong.join("\n  ")
    );
    assert!(shared.contains("Integrator") && !shared.contains("Scene"));
}
