//! No import circles between the modules of one crate (docs/architecture.md,
//! "Invariants"). Cargo refuses circles between crates; inside a crate nothing
//! does, and one crept in unseen once (`grpc::learner` ↔ `grpc::push`), so this
//! test reads every member's `src/` and fails on a circle, naming its files and
//! the paths that tie them.
//!
//! What counts as an import of module A by module B: a path in B's code (a `use`
//! tree or a path in an expression) that starts with `crate`, `super` or `self` and
//! resolves into A, where A is neither B nor one of B's descendants (a parent that
//! declares, re-exports or uses its own children is structure, not a circle).
//! Comments, string literals and `#[cfg(test)]` modules are not read; an inline
//! `mod name { … }` is part of its file, with `super` resolved from inside it.

use roam_tests::workspace_root;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type ModPath = Vec<String>;
/// Module → imported module → the paths that tie them.
type Graph = BTreeMap<ModPath, BTreeMap<ModPath, BTreeSet<String>>>;

/// The workspace members, from the root manifest.
fn members() -> Vec<PathBuf> {
    let text = std::fs::read_to_string(workspace_root().join("Cargo.toml")).expect("root Cargo.toml");
    let manifest: toml::Table = text.parse().expect("root Cargo.toml is TOML");
    manifest["workspace"]["members"]
        .as_array()
        .expect("workspace.members is an array")
        .iter()
        .map(|m| workspace_root().join(m.as_str().expect("a member is a string")))
        .collect()
}

/// Every module file of a library crate's `src/`, by module path (`lib.rs` is the
/// root `[]`, `a/mod.rs` and `a.rs` are `[a]`). `main.rs` beside a `lib.rs` and
/// `src/bin/` are other crates and are left out.
fn module_files(src: &Path) -> BTreeMap<ModPath, PathBuf> {
    let mut files = BTreeMap::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.expect("a directory entry").path();
            let rel = path.strip_prefix(src).expect("under src").to_path_buf();
            if path.is_dir() {
                if rel != Path::new("bin") {
                    stack.push(path);
                }
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let mut segs: ModPath = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
            let last = segs.pop().expect("a file name");
            match last.as_str() {
                "lib.rs" | "mod.rs" => {}
                "main.rs" if segs.is_empty() => {
                    if src.join("lib.rs").exists() {
                        continue;
                    }
                }
                name => segs.push(name.trim_end_matches(".rs").to_string()),
            }
            files.insert(segs, path);
        }
    }
    files
}

/// The code of a file with comments and string and char literals blanked out
/// (replaced by spaces, so positions and braces of the code stay as they were).
fn code_only(text: &str) -> String {
    let b: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(b.len());
    let mut i = 0;
    let blank = |out: &mut String, from: &[char]| {
        out.extend(from.iter().map(|c| if *c == '\n' { '\n' } else { ' ' }))
    };
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        let end = if c == '/' && next == Some('/') {
            b[i..].iter().position(|c| *c == '\n').map_or(b.len(), |p| i + p)
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            let mut j = i;
            loop {
                if j + 1 >= b.len() {
                    break b.len();
                }
                if b[j] == '/' && b[j + 1] == '*' {
                    depth += 1;
                    j += 2;
                } else if b[j] == '*' && b[j + 1] == '/' {
                    depth -= 1;
                    j += 2;
                    if depth == 0 {
                        break j;
                    }
                } else {
                    j += 1;
                }
            }
        } else if c == 'r' && (next == Some('#') || next == Some('"')) && (i == 0 || !is_ident(b[i - 1])) {
            let hashes = b[i + 1..].iter().take_while(|c| **c == '#').count();
            if b.get(i + 1 + hashes) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let close: String = std::iter::once('"').chain(std::iter::repeat_n('#', hashes)).collect();
            let rest: String = b[i + 2 + hashes..].iter().collect();
            rest.find(&close).map_or(b.len(), |p| i + 2 + hashes + rest[..p].chars().count() + close.len())
        } else if c == '"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != '"' {
                j += if b[j] == '\\' { 2 } else { 1 };
            }
            (j + 1).min(b.len())
        } else if c == '\'' && next == Some('\\') {
            // `'\n'`, `'\''`, `'\u{…}'`: the closing quote comes after the escaped char.
            b.get(i + 3..).and_then(|r| r.iter().position(|c| *c == '\'')).map_or(b.len(), |p| i + 4 + p)
        } else if c == '\'' && b.get(i + 2) == Some(&'\'') {
            i + 3
        } else {
            out.push(c);
            i += 1;
            continue;
        };
        blank(&mut out, &b[i..end]);
        i = end;
    }
    out
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// One path the file names, with the inline modules it stands in.
struct Reference {
    path: Vec<String>,
    inline: Vec<String>,
}

/// Every `crate` / `super` / `self` path of a file's code: `use` trees expanded,
/// paths in expressions as written; `#[cfg(test)]` modules skipped.
fn references(code: &str) -> Vec<Reference> {
    let toks = tokens(code);
    let mut refs = Vec::new();
    let mut inline: Vec<(String, usize)> = Vec::new(); // (name, brace depth inside it)
    let mut depth = 0usize;
    let mut i = 0;
    while i < toks.len() {
        let t = toks[i].as_str();
        if t == "#" && toks.get(i + 1).map(String::as_str) == Some("[") && is_cfg_test(&toks[i..]) {
            // Skip the attribute and the item it guards when that item is a module.
            let after = toks[i..].iter().position(|t| t == "]").map_or(toks.len(), |p| i + p + 1);
            if toks.get(after).map(String::as_str) == Some("mod") {
                i = skip_item(&toks, after);
                continue;
            }
        }
        match t {
            "{" => depth += 1,
            "}" => {
                depth = depth.saturating_sub(1);
                if inline.last().is_some_and(|(_, d)| *d > depth) {
                    inline.pop();
                }
            }
            "mod" if toks.get(i + 2).map(String::as_str) == Some("{") => {
                inline.push((toks[i + 1].clone(), depth + 1));
            }
            "use" => {
                let end = toks[i..].iter().position(|t| t == ";").map_or(toks.len(), |p| i + p);
                for path in expand_use(&toks[i + 1..end]) {
                    refs.push(Reference { path, inline: inline.iter().map(|(n, _)| n.clone()).collect() });
                }
                i = end;
                continue;
            }
            "crate" | "super" | "self" if toks.get(i + 1).map(String::as_str) == Some("::") => {
                let mut path = vec![t.to_string()];
                let mut j = i + 1;
                while toks.get(j).map(String::as_str) == Some("::")
                    && toks.get(j + 1).is_some_and(|t| t.chars().all(is_ident))
                {
                    path.push(toks[j + 1].clone());
                    j += 2;
                }
                refs.push(Reference { path, inline: inline.iter().map(|(n, _)| n.clone()).collect() });
                i = j;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    refs
}

/// Identifiers, `::` and single punctuation characters.
fn tokens(code: &str) -> Vec<String> {
    let chars: Vec<char> = code.chars().collect();
    let mut toks = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() {
            i += 1;
        } else if is_ident(c) {
            let start = i;
            while i < chars.len() && is_ident(chars[i]) {
                i += 1;
            }
            toks.push(chars[start..i].iter().collect());
        } else if c == ':' && chars.get(i + 1) == Some(&':') {
            toks.push("::".to_string());
            i += 2;
        } else {
            toks.push(c.to_string());
            i += 1;
        }
    }
    toks
}

/// Whether the attribute starting at `toks[0]` (`#`) is `#[cfg(test)]`.
fn is_cfg_test(toks: &[String]) -> bool {
    let words: Vec<&str> = toks.iter().take(6).map(String::as_str).collect();
    words == ["#", "[", "cfg", "(", "test", ")"]
}

/// The index after a `mod name { … }` or `mod name;` starting at `toks[at]`.
fn skip_item(toks: &[String], at: usize) -> usize {
    let mut depth = 0usize;
    for (k, t) in toks.iter().enumerate().skip(at) {
        match t.as_str() {
            ";" if depth == 0 => return k + 1,
            "{" => depth += 1,
            "}" => {
                depth -= 1;
                if depth == 0 {
                    return k + 1;
                }
            }
            _ => {}
        }
    }
    toks.len()
}

/// The full paths of a `use` tree (`a::{b, c::{d, e as f}, *}` → `a::b`, `a::c::d`, …);
/// only the module part matters, so `as` aliases and `*` end a path.
fn expand_use(toks: &[String]) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    expand_into(toks, &[], &mut out);
    out
}

fn expand_into(toks: &[String], prefix: &[String], out: &mut Vec<Vec<String>>) {
    let mut path = prefix.to_vec();
    let mut i = 0;
    while i < toks.len() {
        match toks[i].as_str() {
            "::" | "pub" | "(" | ")" => i += 1,
            "{" => {
                let close = matching_brace(toks, i);
                for part in split_top_level(&toks[i + 1..close]) {
                    expand_into(part, &path, out);
                }
                return;
            }
            "as" | "*" => break,
            t if t.chars().all(is_ident) => {
                path.push(t.to_string());
                i += 1;
            }
            _ => i += 1,
        }
    }
    if !path.is_empty() {
        out.push(path);
    }
}

fn matching_brace(toks: &[String], open: usize) -> usize {
    let mut depth = 0usize;
    for (k, t) in toks.iter().enumerate().skip(open) {
        match t.as_str() {
            "{" => depth += 1,
            "}" => {
                depth -= 1;
                if depth == 0 {
                    return k;
                }
            }
            _ => {}
        }
    }
    toks.len()
}

fn split_top_level(toks: &[String]) -> Vec<&[String]> {
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0usize, 0);
    for (k, t) in toks.iter().enumerate() {
        match t.as_str() {
            "{" => depth += 1,
            "}" => depth -= 1,
            "," if depth == 0 => {
                parts.push(&toks[start..k]);
                start = k + 1;
            }
            _ => {}
        }
    }
    parts.push(&toks[start..]);
    parts
}

/// The module a path names, as the longest prefix that is a module file; `None`
/// for a path that leaves the crate (an extern crate, `super` above the root).
fn resolve(from: &ModPath, r: &Reference, modules: &BTreeMap<ModPath, PathBuf>) -> Option<ModPath> {
    let mut here: ModPath = from.iter().chain(&r.inline).cloned().collect();
    let mut segs = r.path.iter().peekable();
    match segs.peek().map(|s| s.as_str()) {
        Some("crate") => {
            here.clear();
            segs.next();
        }
        Some("self") => {
            segs.next();
        }
        Some("super") => {}
        _ => return None,
    }
    while segs.peek().is_some_and(|s| *s == "super") {
        here.pop()?;
        segs.next();
    }
    let mut best = None;
    let mut cur = here.clone();
    if modules.contains_key(&cur) {
        best = Some(cur.clone());
    }
    for s in segs {
        cur.push(s.clone());
        if modules.contains_key(&cur) {
            best = Some(cur.clone());
        }
    }
    // A path that names no module file below `here` still lands in the nearest
    // enclosing module file (an item of it, or of an inline module in it).
    best.or_else(|| {
        let mut up = here;
        loop {
            if modules.contains_key(&up) {
                return Some(up);
            }
            up.pop()?;
        }
    })
}

/// The circles (strongly connected components of more than one module) of a graph.
fn circles(graph: &Graph) -> Vec<Vec<ModPath>> {
    let nodes: Vec<&ModPath> = graph.keys().collect();
    let reach = |from: &ModPath| -> BTreeSet<ModPath> {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.clone()];
        while let Some(n) = stack.pop() {
            for next in graph.get(&n).into_iter().flat_map(|e| e.keys()) {
                if seen.insert(next.clone()) {
                    stack.push(next.clone());
                }
            }
        }
        seen
    };
    let reaches: BTreeMap<&ModPath, BTreeSet<ModPath>> = nodes.iter().map(|n| (*n, reach(n))).collect();
    let mut done = BTreeSet::new();
    let mut out = Vec::new();
    for n in &nodes {
        if done.contains(*n) || !reaches[n].contains(*n) {
            continue;
        }
        let component: Vec<ModPath> = nodes
            .iter()
            .filter(|m| reaches[n].contains(**m) && reaches[*m].contains(*n))
            .map(|m| (*m).clone())
            .collect();
        done.extend(component.iter().cloned());
        if component.len() > 1 {
            out.push(component);
        }
    }
    out
}

/// The import graph of one crate: module → imported module → the paths that tie them.
fn import_graph(src: &Path) -> (BTreeMap<ModPath, PathBuf>, Graph) {
    let modules = module_files(src);
    let mut graph = BTreeMap::new();
    for (module, file) in &modules {
        let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let edges: &mut BTreeMap<ModPath, BTreeSet<String>> = graph.entry(module.clone()).or_default();
        for r in references(&code_only(&text)) {
            let Some(target) = resolve(module, &r, &modules) else { continue };
            if !target.starts_with(module) {
                edges.entry(target).or_default().insert(r.path.join("::"));
            }
        }
    }
    (modules, graph)
}

#[test]
fn no_module_of_any_crate_is_in_an_import_circle() {
    let mut found = Vec::new();
    for member in members() {
        let src = member.join("src");
        let (modules, graph) = import_graph(&src);
        for circle in circles(&graph) {
            let mut lines = Vec::new();
            for a in &circle {
                for (b, paths) in &graph[a] {
                    if circle.contains(b) {
                        let names: Vec<&str> = paths.iter().map(String::as_str).collect();
                        let rel = |m: &ModPath| {
                            modules[m]
                                .strip_prefix(workspace_root())
                                .unwrap_or(&modules[m])
                                .display()
                                .to_string()
                        };
                        lines.push(format!("  {} -> {}: {}", rel(a), rel(b), names.join(", ")));
                    }
                }
            }
            found.push(format!("a circle of {} modules:\n{}", circle.len(), lines.join("\n")));
        }
    }
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
}

/// The checker itself finds the circle it was written for: two sibling modules
/// that name each other, one through a `use` tree, one through an inline path;
/// and it does not count a parent using its child, `super` from an inline
/// module, or a path inside a comment, a string or a `#[cfg(test)]` module.
#[test]
fn the_checker_finds_a_sibling_circle_and_ignores_structure() {
    let dir = tempfile::tempdir().expect("a temp dir");
    let src = dir.path().join("src");
    std::fs::create_dir_all(src.join("grpc")).expect("src/grpc");
    let write = |rel: &str, text: &str| std::fs::write(src.join(rel), text).expect("a source file");
    write("lib.rs", "pub mod grpc;\npub mod other;\npub use grpc::learner::Server;\n");
    write("grpc/mod.rs", "mod learner;\nmod push;\npub use learner::Server;\nfn helper() {}\n");
    write(
        "grpc/learner.rs",
        "use super::{helper, push::{AckStream, serve as s}};\npub struct Server;\n\
         mod inner { use super::Server; }\n",
    );
    write("grpc/push.rs", "pub struct AckStream;\npub fn serve() { let _ = super::learner::run_end(); }\n");
    write(
        "other.rs",
        "// crate::grpc::push is named in a comment\nconst Q: [char; 2] = ['\"', '\\''];\n\
         const S: &str = \"crate::grpc::push\"; /* crate::grpc::push */ const R: &str = r#\"crate::grpc::push\"#;\n\
         #[cfg(test)]\nmod tests { use crate::grpc::push::AckStream; }\npub fn f() { crate::grpc::helper(); }\n",
    );
    let (_, graph) = import_graph(&src);
    let circle = circles(&graph);
    let learner = vec!["grpc".to_string(), "learner".to_string()];
    let push = vec!["grpc".to_string(), "push".to_string()];
    assert_eq!(circle, vec![vec![learner.clone(), push.clone()]], "{graph:#?}");
    assert!(graph[&vec!["other".to_string()]].keys().all(|m| m == &vec!["grpc".to_string()]), "{graph:#?}");
    assert!(graph[&Vec::<String>::new()].is_empty(), "a parent using its children is no edge: {graph:#?}");

    write("grpc/push.rs", "pub struct AckStream;\npub fn serve() {}\n");
    let (_, graph) = import_graph(&src);
    assert!(circles(&graph).is_empty(), "{graph:#?}");
}
