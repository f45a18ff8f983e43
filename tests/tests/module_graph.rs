//! No circle between modules (issue 29): in every crate of the workspace, at every level of its
//! module tree, the modules of one folder refer to each other without a circle. A reference
//! from anywhere inside module `a` (its file and its submodules) to anywhere inside its
//! sibling `b` is an arrow `a -> b`; arrows between a module and its own submodules do not
//! count (a folder and its files are one unit to the rest of the crate). So
//! `dispatch/mod.rs -> telemetry -> dispatch` is a circle between the siblings `dispatch`
//! and `telemetry`, and `body/grid <-> body/tree` one between the children of `body`.
//!
//! References are the paths of code (comments and doc links are not read) that start with
//! `crate::`, `super::` or `self::`, `use` groups included; a path resolves to the deepest
//! module it names, following re-exports (`pub use`) to where a name is defined; a bare path
//! counts when a glob import (`use super::*`) makes it name a module. Test code counts like any
//! other. Crate roots are found from every `Cargo.toml` of the workspace (not the vendored
//! rapier): `src/lib.rs`, `src/main.rs`, the `path` of a `[lib]` or `[[bin]]`, and every
//! integration test and benchmark (`tests/x.rs`, `tests/x/main.rs`, `benches/...`). Not read:
//! paths inside macros (`$crate::`), `#[path]` attributes.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// One module of a crate: its path from the crate root and its file.
#[derive(Debug, Clone)]
struct Module {
    path: Vec<String>,
    file: PathBuf,
}

/// One arrow of code: to the module path `to`, on `line`. With `exact > 0` (a bare path through
/// a glob import, or a `use` of a bare name) it counts only if its first `exact` segments name
/// a module.
#[derive(Debug, Clone)]
struct Reference {
    to: Vec<String>,
    line: usize,
    exact: usize,
}

/// A name a module re-exports (`pub use`): `name` in module `at` stands for `target`.
#[derive(Debug, Clone)]
struct Reexport {
    at: Vec<String>,
    name: String,
    target: Vec<String>,
    exact: usize,
}

/// What a file's code says of other modules.
#[derive(Debug, Default)]
struct Said {
    refs: Vec<Reference>,
    reexports: Vec<Reexport>,
}

/// `text` without its comments (line and block) and with string and char literals blanked,
/// line breaks kept (so lines still count).
fn code_only(text: &str) -> String {
    let b: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == '/' && b.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if b[i] == '*' && b.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if b[i] == '\n' {
                        out.push('\n');
                    }
                    i += 1;
                }
            }
        } else if c == 'r' && (next == Some('#') || next == Some('"')) && !ident_before(&b, i) {
            // A raw string r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == '"' && (0..hashes).all(|h| b.get(j + 1 + h) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                if b[j] == '\n' {
                    out.push('\n');
                }
                j += 1;
            }
            out.push_str("\"\"");
            i = j;
        } else if c == '"' {
            i += 1;
            while i < b.len() && b[i] != '"' {
                if b[i] == '\\' {
                    i += 1;
                }
                if b.get(i) == Some(&'\n') {
                    out.push('\n');
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else if c == '\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a).
            let close = if next == Some('\\') {
                (i + 3..b.len().min(i + 12)).find(|&j| b[j] == '\'')
            } else if b.get(i + 2) == Some(&'\'') {
                Some(i + 2)
            } else {
                None
            };
            match close {
                Some(j) => {
                    out.push_str("' '");
                    i = j + 1;
                }
                None => {
                    out.push(c);
                    i += 1;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

fn ident_before(b: &[char], i: usize) -> bool {
    i > 0 && (is_ident(b[i - 1]) || b[i - 1] == '$')
}

/// Path heads that never name a module of the crate.
const KEYWORDS: &[&str] = &["crate", "super", "self", "Self", "std", "core", "alloc"];

/// What the code of a file of module `here` refers to and re-exports. Inline modules
/// (`mod tests { ... }`) are followed, so `super::` inside one means the file's module.
fn references(text: &str, here: &[String]) -> Said {
    let code = code_only(text);
    let b: Vec<char> = code.chars().collect();
    let mut said = Said::default();
    let mut depth = 0usize;
    let mut inline: Vec<(String, usize)> = Vec::new();
    let mut pending_mod: Option<String> = None;
    let mut globs: Vec<Vec<String>> = Vec::new();
    let mut bare: Vec<(Vec<String>, Reference)> = Vec::new();
    let line_at = |i: usize| b[..i].iter().filter(|&&c| c == '\n').count() + 1;
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if c == '{' {
            depth += 1;
            if let Some(name) = pending_mod.take() {
                inline.push((name, depth));
            }
            i += 1;
            continue;
        }
        if c == '}' {
            if inline.last().is_some_and(|(_, d)| *d == depth) {
                inline.pop();
            }
            depth = depth.saturating_sub(1);
            i += 1;
            continue;
        }
        if c == ';' {
            pending_mod = None;
        }
        if !is_ident(c) || ident_before(&b, i) || (i >= 2 && b[i - 1] == ':' && b[i - 2] == ':') {
            i += 1;
            continue;
        }
        let word: String = b[i..].iter().take_while(|&&c| is_ident(c)).collect();
        let scope: Vec<String> = here
            .iter()
            .cloned()
            .chain(inline.iter().map(|(n, _)| n.clone()))
            .collect();
        let after = skip_space(&b, i + word.len());
        if word == "mod" {
            let name: String = b[after..].iter().take_while(|&&c| is_ident(c)).collect();
            if !name.is_empty() {
                pending_mod = Some(name);
            }
            i = after;
            continue;
        }
        // `use` and `pub use` (`pub(crate) use`, ...): the tree may start with a bare name.
        let (is_use, public, tree_at) = if word == "use" {
            let public = {
                let before: String = b[..i]
                    .iter()
                    .rev()
                    .take(16)
                    .collect::<String>()
                    .chars()
                    .rev()
                    .collect();
                let t = before.trim_end();
                t.ends_with("pub") || t.ends_with(')') && t.contains("pub(")
            };
            (true, public, after)
        } else {
            (false, false, i)
        };
        let head: String = b[tree_at..].iter().take_while(|&&c| is_ident(c)).collect();
        if head.is_empty() {
            i = if is_use { tree_at } else { i + 1 };
            continue;
        }
        let mut j = tree_at + head.len();
        if b.get(j) != Some(&':') || b.get(j + 1) != Some(&':') {
            // `use name;` of a bare name, or an identifier that starts no path.
            if is_use && !head.is_empty() && !KEYWORDS.contains(&head.as_str()) {
                let mut to = scope.clone();
                to.push(head.clone());
                let exact = to.len();
                if public {
                    said.reexports.push(Reexport {
                        at: scope.clone(),
                        name: head.clone(),
                        target: to.clone(),
                        exact,
                    });
                }
                said.refs.push(Reference {
                    to,
                    line: line_at(i),
                    exact,
                });
            }
            i = if is_use {
                tree_at
            } else {
                i + word.len().max(1)
            };
            continue;
        }
        j += 2;
        let (start, exact) = match head.as_str() {
            "crate" => (Vec::new(), 0),
            "super" => (scope[..scope.len().saturating_sub(1)].to_vec(), 0),
            "self" => (scope.clone(), 0),
            _ if KEYWORDS.contains(&head.as_str()) => {
                i = j;
                continue;
            }
            _ => {
                let mut p = scope.clone();
                p.push(head.clone());
                (p, scope.len() + 1)
            }
        };
        let line = line_at(i);
        let mut paths = Vec::new();
        j = path_tail(&b, j, start, &mut paths);
        for (to, glob) in paths {
            if glob {
                globs.push(to.clone());
            }
            if public && let Some(name) = to.last().filter(|_| !glob) {
                said.reexports.push(Reexport {
                    at: scope.clone(),
                    name: name.clone(),
                    target: to.clone(),
                    exact,
                });
            }
            let r = Reference { to, line, exact };
            if exact > 0 && !is_use {
                // A bare path: a child of this module, or a name a glob import brought in.
                bare.push((scope.clone(), r.clone()));
            }
            said.refs.push(r);
        }
        i = j;
    }
    // A bare path `x::y` in a file with `use G::*` may be `G::x::y`.
    for (scope, r) in bare {
        let rest = &r.to[scope.len()..];
        for g in &globs {
            let mut to = g.clone();
            to.extend_from_slice(rest);
            said.refs.push(Reference {
                to,
                line: r.line,
                exact: g.len() + 1,
            });
        }
    }
    said
}

fn skip_space(b: &[char], mut j: usize) -> usize {
    while b.get(j).is_some_and(|c| c.is_whitespace()) {
        j += 1;
    }
    j
}

/// Reads a path's tail at `j` (after a `::`): `a::b::c`, `a::{b, c::d}`, `super::x`, `*`;
/// pushes every full path onto `out` (with whether it ends in a glob); returns where it ended.
fn path_tail(
    b: &[char],
    mut j: usize,
    mut prefix: Vec<String>,
    out: &mut Vec<(Vec<String>, bool)>,
) -> usize {
    loop {
        j = skip_space(b, j);
        if b.get(j) == Some(&'*') {
            out.push((prefix, true));
            return j + 1;
        }
        if b.get(j) == Some(&'{') {
            j += 1;
            loop {
                while b.get(j).is_some_and(|c| c.is_whitespace() || *c == ',') {
                    j += 1;
                }
                match b.get(j) {
                    None => return j,
                    Some('}') => return j + 1,
                    _ => {}
                }
                let before = j;
                j = path_tail(b, j, prefix.clone(), out);
                // Skip what follows an item (` as name`) up to its comma or the brace.
                while b.get(j).is_some_and(|c| *c != ',' && *c != '}') {
                    j += 1;
                }
                if j == before {
                    j += 1;
                }
            }
        }
        let ident: String = b[j..].iter().take_while(|&&c| is_ident(c)).collect();
        if ident.is_empty() {
            out.push((prefix, false));
            return j;
        }
        j += ident.len();
        match ident.as_str() {
            "self" => {}
            "super" => {
                prefix.pop();
            }
            _ => prefix.push(ident),
        }
        if b.get(j) == Some(&':') && b.get(j + 1) == Some(&':') {
            j += 2;
        } else {
            out.push((prefix, false));
            return j;
        }
    }
}

/// The `mod name;` declarations of a file's code (not inline `mod name { ... }`).
fn declared_modules(text: &str) -> Vec<String> {
    let code = code_only(text);
    let mut out = Vec::new();
    for line in code.lines() {
        let t = line.trim();
        let t = t.strip_prefix("pub ").unwrap_or(t);
        let t = t
            .strip_prefix("pub(crate) ")
            .or_else(|| t.strip_prefix("pub(super) "))
            .unwrap_or(t);
        if let Some(rest) = t.strip_prefix("mod ")
            && let Some(name) = rest.strip_suffix(';')
            && name.chars().all(is_ident)
        {
            out.push(name.to_string());
        }
    }
    out
}

/// Every module of the crate whose root file is `root`.
fn crate_modules(root: &Path) -> Vec<Module> {
    let mut out = Vec::new();
    let mut todo = vec![Module {
        path: Vec::new(),
        file: root.to_path_buf(),
    }];
    while let Some(m) = todo.pop() {
        let text = std::fs::read_to_string(&m.file)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", m.file.display()));
        let dir = m.file.parent().unwrap().to_path_buf();
        let stem = m.file.file_stem().unwrap().to_string_lossy().to_string();
        let folder = if m.path.is_empty() || stem == "mod" {
            dir
        } else {
            dir.join(&stem)
        };
        for name in declared_modules(&text) {
            let flat = folder.join(format!("{name}.rs"));
            let nested = folder.join(&name).join("mod.rs");
            let file = if flat.exists() {
                flat
            } else if nested.exists() {
                nested
            } else {
                panic!(
                    "{} declares `mod {name};` but neither {} nor {} exists",
                    m.file.display(),
                    flat.display(),
                    nested.display()
                )
            };
            let mut path = m.path.clone();
            path.push(name);
            todo.push(Module { path, file });
        }
        out.push(m);
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    out
}

/// The circles of a crate's modules, each said as `a -> b (file:line) -> ... -> a`.
fn circles(modules: &[Module], read: impl Fn(&Path) -> String) -> Vec<String> {
    let known: BTreeSet<Vec<String>> = modules.iter().map(|m| m.path.clone()).collect();
    let deepest = |p: &[String]| -> Vec<String> {
        (0..=p.len())
            .rev()
            .map(|n| p[..n].to_vec())
            .find(|q| known.contains(q))
            .unwrap_or_default()
    };
    let said: Vec<Said> = modules
        .iter()
        .map(|m| references(&read(&m.file), &m.path))
        .collect();
    let mut reexports: BTreeMap<(Vec<String>, String), (Vec<String>, usize)> = BTreeMap::new();
    for r in said.iter().flat_map(|s| &s.reexports) {
        reexports.insert((r.at.clone(), r.name.clone()), (r.target.clone(), r.exact));
    }
    let names_module = |p: &[String], exact: usize| {
        exact == 0 || (p.len() >= exact && known.contains(&p[..exact]))
    };
    // The module a path leads to: its deepest module, following re-exports (`pub use`) of the
    // name after it to where that name is defined.
    let resolve = |p: &[String]| -> Vec<String> {
        let mut p = p.to_vec();
        for _ in 0..16 {
            let d = deepest(&p);
            let Some(next) = p.get(d.len()) else {
                return d;
            };
            let Some((target, exact)) = reexports.get(&(d.clone(), next.clone())) else {
                return d;
            };
            if !names_module(target, *exact) {
                return d;
            }
            let mut q = target.clone();
            q.extend_from_slice(&p[d.len() + 1..]);
            if q == p {
                return d;
            }
            p = q;
        }
        deepest(&p)
    };
    // For each folder (a module with children): arrows between its children, with a witness.
    let mut arrows: BTreeMap<Vec<String>, BTreeMap<(String, String), String>> = BTreeMap::new();
    for (m, said) in modules.iter().zip(&said) {
        for r in &said.refs {
            if !names_module(&r.to, r.exact) {
                continue;
            }
            let to = resolve(&r.to);
            // The deepest common ancestor of the two, and the children of it they lie under.
            let common = m.path.iter().zip(&to).take_while(|(a, b)| a == b).count();
            if common == m.path.len() || common == to.len() {
                continue; // a module and its own submodule (or itself)
            }
            let folder = m.path[..common].to_vec();
            let edge = (m.path[common].clone(), to[common].clone());
            arrows
                .entry(folder)
                .or_default()
                .entry(edge)
                .or_insert_with(|| {
                    format!("{}:{} uses {}", m.file.display(), r.line, to.join("::"))
                });
        }
    }
    let mut found = Vec::new();
    for (folder, edges) in &arrows {
        let mut next: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
        for (a, b) in edges.keys() {
            next.entry(a).or_default().push(b);
        }
        // Depth-first search with colours; a grey node reached again closes a circle.
        let mut colour: BTreeMap<&str, u8> = BTreeMap::new();
        let mut stack: Vec<&str> = Vec::new();
        fn visit<'a>(
            n: &'a str,
            next: &BTreeMap<&'a str, Vec<&'a str>>,
            colour: &mut BTreeMap<&'a str, u8>,
            stack: &mut Vec<&'a str>,
            out: &mut Vec<Vec<&'a str>>,
        ) {
            colour.insert(n, 1);
            stack.push(n);
            for &m in next.get(n).map(Vec::as_slice).unwrap_or(&[]) {
                match colour.get(m).copied().unwrap_or(0) {
                    0 => visit(m, next, colour, stack, out),
                    1 => {
                        let at = stack.iter().position(|&s| s == m).unwrap();
                        out.push(stack[at..].to_vec());
                    }
                    _ => {}
                }
            }
            stack.pop();
            colour.insert(n, 2);
        }
        let mut cycles = Vec::new();
        for &n in next.keys() {
            if colour.get(n).copied().unwrap_or(0) == 0 {
                visit(n, &next, &mut colour, &mut stack, &mut cycles);
            }
        }
        for cycle in cycles {
            let name = |s: &str| {
                let mut p = folder.clone();
                p.push(s.to_string());
                p.join("::")
            };
            let mut said = Vec::new();
            for k in 0..cycle.len() {
                let (a, b) = (cycle[k], cycle[(k + 1) % cycle.len()]);
                said.push(format!(
                    "{} -> {} ({})",
                    name(a),
                    name(b),
                    edges[&(a.to_string(), b.to_string())]
                ));
            }
            found.push(said.join("; "));
        }
    }
    found
}

/// The crate roots of the workspace: for each member's `Cargo.toml`, its `src/lib.rs`,
/// `src/main.rs` and the `path` of its `[lib]` and `[[bin]]` sections.
fn crate_roots(workspace: &Path) -> Vec<PathBuf> {
    let mut manifests = Vec::new();
    let mut dirs = vec![workspace.to_path_buf()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                if !["target", "vendor", ".git", "node_modules"].contains(&name.as_str())
                    && !name.starts_with('.')
                {
                    dirs.push(p);
                }
            } else if name == "Cargo.toml" && d != workspace {
                manifests.push(p);
            }
        }
    }
    let mut roots = Vec::new();
    for m in manifests {
        let dir = m.parent().unwrap();
        let text = std::fs::read_to_string(&m).unwrap();
        for file in ["src/lib.rs", "src/main.rs"] {
            if dir.join(file).exists() {
                roots.push(dir.join(file));
            }
        }
        // Integration tests and benchmarks: `tests/x.rs` or `tests/x/main.rs`, each a crate.
        for folder in ["tests", "benches"] {
            let Ok(entries) = std::fs::read_dir(dir.join(folder)) else {
                continue;
            };
            for e in entries {
                let p = e.unwrap().path();
                if p.extension().is_some_and(|x| x == "rs") {
                    roots.push(p);
                } else if p.join("main.rs").exists() {
                    roots.push(p.join("main.rs"));
                }
            }
        }
        let mut section = String::new();
        for line in text.lines() {
            let line = line.trim();
            if line.starts_with('[') {
                section = line.to_string();
            } else if (section == "[lib]" || section == "[[bin]]")
                && let Some(path) = line.strip_prefix("path = ")
            {
                roots.push(dir.join(path.trim_matches('"')));
            }
        }
    }
    roots.sort();
    roots.dedup();
    roots
}

#[test]
fn no_module_of_the_workspace_is_in_a_circle() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let roots = crate_roots(workspace);
    // The crates this check must see (a layout change that hid one would pass vacuously).
    for expected in [
        "common/src/lib.rs",
        "proto/src/lib.rs",
        "coordinator/src/lib.rs",
        "coordinator/cli/src/main.rs",
        "worker/src/main.rs",
        "coordinator/experiment/src/lib.rs",
        "coordinator/store/src/lib.rs",
        "coordinator/report/src/lib.rs",
        "worker/src/lib.rs",
        "worker/threads/src/lib.rs",
        "tests/lib.rs",
    ] {
        assert!(
            roots.contains(&workspace.join(expected)),
            "{expected} is not among the crate roots found: {roots:?}"
        );
    }
    let mut all = Vec::new();
    let mut seen = BTreeSet::new();
    for root in &roots {
        let modules = crate_modules(root);
        let crate_dir = root.strip_prefix(workspace).unwrap().display().to_string();
        for m in &modules {
            seen.insert(format!("{crate_dir}: {}", m.path.join("::")));
        }
        for c in circles(&modules, |f| std::fs::read_to_string(f).unwrap()) {
            all.push(format!("{crate_dir}: {c}"));
        }
    }
    // Modules the check must see, a few in each crate (a parser that lost them would pass).
    for expected in [
        "common/src/lib.rs: body::module",
        "common/src/lib.rs: scene::world",
        "common/src/lib.rs: measures::ted",
        "common/src/lib.rs: genotype::cppn",
        "proto/src/lib.rs: outcome",
        "coordinator/src/lib.rs: dispatch::queue",
        "coordinator/src/lib.rs: dispatch::tests",
        "coordinator/src/lib.rs: driver",
        "coordinator/cli/src/main.rs: args",
        "coordinator/src/lib.rs: dispatch::lifecycle",
        "coordinator/store/src/lib.rs: write",
        "coordinator/report/src/lib.rs: report::figures",
        "coordinator/experiment/src/lib.rs: ea",
        "worker/threads/src/lib.rs: spare_threads",
        "tests/tests/system/main.rs: cluster",
        "common/tests/algorithms/main.rs: physics",
        "coordinator/cli/tests/commands/main.rs: dispatch_faults",
    ] {
        assert!(
            seen.contains(expected),
            "{expected} not found among {seen:?}"
        );
    }
    assert!(seen.len() > 100, "only {} modules found", seen.len());
    assert!(
        all.is_empty(),
        "circles between modules:\n{}",
        all.join("\n")
    );
}

#[test]
fn references_are_read_from_code_with_groups_and_relative_paths() {
    let here = vec!["a".to_string(), "b".to_string()];
    let text = r#"
use crate::{x::Y, z::{w, v::Q}};
use super::c::D; // crate::not_this
/* crate::nor_this */
fn f() { let s = "crate::nor_string"; self::inner::g(); crate::top(); }
macro_rules! m { () => { $crate::macro_path() } }
#[cfg(test)]
mod tests {
    use super::Y;
    fn g() { let q = '\''; super::super::c::Z(); }
}
pub use crate::far::Name;
"#;
    let said = references(text, &here);
    let got: Vec<String> = said
        .refs
        .iter()
        .filter(|r| r.exact == 0)
        .map(|r| format!("{}@{}", r.to.join("::"), r.line))
        .collect();
    assert_eq!(
        got,
        [
            "x::Y@2",
            "z::w@2",
            "z::v::Q@2",
            "a::c::D@3",
            "a::b::inner::g@5",
            "top@5",
            // Inside the inline module `tests`, `super` is the file's module.
            "a::b::Y@9",
            "a::c::Z@10",
            "far::Name@12"
        ]
    );
    assert_eq!(said.reexports.len(), 1);
    assert_eq!(said.reexports[0].at, here);
    assert_eq!(said.reexports[0].name, "Name");
}

#[test]
fn a_circle_through_a_glob_import_and_a_reexport_is_found() {
    let dir = tempfile::tempdir().unwrap();
    let w = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, text).unwrap();
    };
    w("lib.rs", "pub mod a;\npub mod b;\n");
    w("b/mod.rs", "pub mod inner;\npub use inner::Thing;\n");
    w(
        "b/inner.rs",
        "use super::super::a::X;\n#[cfg(test)]\nmod tests {\n    use super::Thing;\n}\n",
    );
    // `b::Thing` through the glob import of the crate root, and `Thing` re-exported by `b`
    // from `b::inner`.
    w("a.rs", "use super::*;\nfn f() {\n    b::Thing::new();\n}\n");
    let modules = crate_modules(&dir.path().join("lib.rs"));
    assert_eq!(modules.len(), 4);
    let found = circles(&modules, |f| std::fs::read_to_string(f).unwrap());
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].contains("a.rs:3 uses b::inner"), "{}", found[0]);
    // Without the glob import there is no way from a to b.
    w("a.rs", "fn f() {\n    b::Thing::new();\n}\n");
    assert!(circles(&modules, |f| std::fs::read_to_string(f).unwrap()).is_empty());
}

#[test]
fn a_circle_between_siblings_is_found_and_one_with_a_submodule_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let w = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, text).unwrap();
    };
    w(
        "lib.rs",
        "pub mod body;\npub mod report;\npub mod telemetry;\n",
    );
    // body/grid <-> body/tree: a circle inside the folder body.
    w(
        "body/mod.rs",
        "pub mod grid;\npub mod tree;\nuse grid::G;\n",
    );
    w("body/grid.rs", "use super::tree::T;\nuse super::Shared;\n");
    w("body/tree.rs", "fn f() { crate::body::grid::g(); }\n");
    // report -> telemetry (one way only), telemetry -> body (one way): no circle.
    w("report.rs", "use crate::telemetry::M;\n");
    w("telemetry.rs", "use crate::body::tree::T;\n");
    let modules = crate_modules(&dir.path().join("lib.rs"));
    assert_eq!(modules.len(), 6);
    let found = circles(&modules, |f| std::fs::read_to_string(f).unwrap());
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("body::grid -> body::tree"),
        "{}",
        found[0]
    );
    // Closing report <-> telemetry makes a second circle, at the top.
    w(
        "telemetry.rs",
        "use crate::body::tree::T;\nuse crate::report::R;\n",
    );
    let found = circles(&modules, |f| std::fs::read_to_string(f).unwrap());
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(found.iter().any(|c| c.starts_with("report -> telemetry")));
}
