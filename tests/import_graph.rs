//! The import graph of `src/`: no circle of files, and the service's layers
//! import only downwards (ARCHITECTURE.md, "Code map").
//!
//! Every `src/**/*.rs` is read as text with its comments, strings and
//! `#[cfg(test)]` items taken out. An edge A -> B is a path in A that starts
//! with `crate::`, `super::`, `self::`, `chango::` or `chango_engine::` (in
//! `use` trees and in expressions) whose longest prefix naming a module is
//! B's module. Files under `src/engine/` are the engine crate, whose
//! `crate::` is `chango::engine`. A parent's bare `child::item` (a
//! `mod.rs` re-exporting or routing to its own children) is not an import:
//! the parent is the children's facade.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A file's module path in the `chango` namespace (the engine under
/// `engine`), e.g. `service::http::api` for `src/service/http/api/mod.rs`.
fn module_of(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().expect("a file name");
    let stem = last.trim_end_matches(".rs");
    if !matches!(stem, "mod" | "lib" | "main") {
        parts.push(stem.to_string());
    }
    parts
}

/// The source with comments, string and char literals blanked (so that a
/// path in a doc comment or a message is not an import).
fn strip(src: &str) -> String {
    let b: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    let ident = |c: char| c.is_alphanumeric() || c == '_';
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
                    i += 1;
                }
            }
            out.push(' ');
        } else if c == 'r'
            && (i == 0 || !ident(b[i - 1]) || b[i - 1] == 'b')
            && matches!(next, Some('"') | Some('#'))
            && {
                let mut j = i + 1;
                while b.get(j) == Some(&'#') {
                    j += 1;
                }
                b.get(j) == Some(&'"')
            }
        {
            let mut j = i + 1;
            let mut hashes = 0;
            while b[j] == '#' {
                hashes += 1;
                j += 1;
            }
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == '"' && (0..hashes).all(|k| b.get(j + 1 + k) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            i = j;
            out.push_str("\"\"");
        } else if c == '"' {
            i += 1;
            while i < b.len() && b[i] != '"' {
                if b[i] == '\\' {
                    i += 1;
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else if c == '\'' {
            // A char literal ('a', '\n', '\u{..}') or a lifetime ('a).
            if next == Some('\\') {
                let mut j = i + 3;
                while j < b.len() && b[j] != '\'' {
                    j += 1;
                }
                i = j + 1;
                out.push_str("' '");
            } else if b.get(i + 2) == Some(&'\'') {
                i += 3;
                out.push_str("' '");
            } else {
                out.push(c);
                i += 1;
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

/// Take out every item behind `#[cfg(test)]`: an inline module (its
/// braces), a `mod x;` (the name is returned: that file is test-only too),
/// a `use` or any other item up to its `;` or its closing brace.
fn drop_test_items(src: &str) -> (String, Vec<String>) {
    let mut out = String::new();
    let mut test_mods = Vec::new();
    let mut rest = src;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let after = &rest[at + "#[cfg(test)]".len()..];
        let semi = after.find(';').unwrap_or(after.len());
        let brace = after.find('{').unwrap_or(after.len());
        if semi < brace {
            let item = after[..semi].trim();
            if let Some(name) = item.rsplit("mod ").next().filter(|_| item.contains("mod ")) {
                test_mods.push(name.trim().to_string());
            }
            rest = &after[(semi + 1).min(after.len())..];
        } else {
            let mut depth = 0usize;
            let mut end = after.len();
            for (k, ch) in after[brace..].char_indices() {
                match ch {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            end = brace + k + 1;
                            break;
                        }
                    }
                    _ => {}
                }
            }
            rest = &after[end..];
        }
    }
    out.push_str(rest);
    (out, test_mods)
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Expand a `use` tree (`a::{b, c::{d, self}}`) into its paths.
fn expand_use(tree: &str) -> Vec<Vec<String>> {
    fn go(prefix: &[String], t: &str, out: &mut Vec<Vec<String>>) {
        let t = t.trim();
        if t.is_empty() {
            return;
        }
        if let Some(open) = t.find('{') {
            let head: Vec<String> = t[..open]
                .split("::")
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty())
                .collect();
            let mut base = prefix.to_vec();
            base.extend(head);
            let close = t.rfind('}').unwrap_or(t.len());
            let inner = &t[open + 1..close];
            let mut depth = 0;
            let mut start = 0;
            for (k, ch) in inner.char_indices() {
                match ch {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        go(&base, &inner[start..k], out);
                        start = k + 1;
                    }
                    _ => {}
                }
            }
            go(&base, &inner[start..], out);
        } else {
            let t = t.split(" as ").next().unwrap_or(t);
            let mut p = prefix.to_vec();
            for seg in t.split("::").map(str::trim).filter(|s| !s.is_empty()) {
                if seg == "self" && !p.is_empty() {
                    continue;
                }
                p.push(seg.to_string());
            }
            out.push(p);
        }
    }
    let mut out = Vec::new();
    go(&[], tree, &mut out);
    out
}

/// Every path in the (stripped) source that starts at a module root:
/// `use` trees expanded, and `a::b::c` paths elsewhere.
fn paths_in(src: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let roots = ["crate", "super", "self", "chango", "chango_engine"];
    let chars: Vec<(usize, char)> = src.char_indices().collect();
    let mut k = 0;
    while k < chars.len() {
        let (at, c) = chars[k];
        if !is_ident(c) || (k > 0 && (is_ident(chars[k - 1].1) || chars[k - 1].1 == ':')) {
            k += 1;
            continue;
        }
        let word_end = src[at..]
            .find(|ch: char| !is_ident(ch))
            .map_or(src.len(), |e| at + e);
        let word = &src[at..word_end];
        if word == "use" {
            let end = src[word_end..]
                .find(';')
                .map_or(src.len(), |e| word_end + e);
            let tree = src[word_end..end].trim();
            let tree = tree.strip_prefix("::").unwrap_or(tree);
            out.extend(
                expand_use(tree)
                    .into_iter()
                    .filter(|p| p.first().is_some_and(|f| roots.contains(&f.as_str()))),
            );
            while k < chars.len() && chars[k].0 < end {
                k += 1;
            }
            continue;
        }
        if roots.contains(&word) && src[word_end..].starts_with("::") {
            let mut p = vec![word.to_string()];
            let mut pos = word_end;
            while src[pos..].starts_with("::") {
                let s = pos + 2;
                let e = src[s..]
                    .find(|ch: char| !is_ident(ch))
                    .map_or(src.len(), |e| s + e);
                if e == s {
                    break;
                }
                p.push(src[s..e].to_string());
                pos = e;
            }
            out.push(p);
            while k < chars.len() && chars[k].0 < pos {
                k += 1;
            }
            continue;
        }
        while k < chars.len() && chars[k].0 < word_end {
            k += 1;
        }
    }
    out
}

/// A path of `file` made absolute in the `chango` namespace.
fn absolute(module: &[String], in_engine: bool, path: &[String]) -> Option<Vec<String>> {
    let mut segs = path.iter();
    let first = segs.next()?;
    let mut base: Vec<String> = match first.as_str() {
        "crate" if in_engine => vec!["engine".into()],
        "crate" | "chango" => vec![],
        "chango_engine" => vec!["engine".into()],
        "self" => module.to_vec(),
        "super" => {
            let mut m = module.to_vec();
            m.pop()?;
            m
        }
        _ => return None,
    };
    for s in segs {
        if s == "super" {
            base.pop()?;
        } else {
            base.push(s.clone());
        }
    }
    Some(base)
}

/// The file-level graph of `src/`: file -> the files it imports.
fn graph(root: &Path) -> BTreeMap<String, BTreeSet<String>> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).expect("readable src/") {
            let p = e.expect("a directory entry").path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let src = root.join("src");
    let mut files = Vec::new();
    walk(&src, &mut files);
    files.sort();
    let mut modules: BTreeMap<Vec<String>, String> = BTreeMap::new();
    let mut texts = Vec::new();
    let mut test_only: BTreeSet<Vec<String>> = BTreeSet::new();
    for f in &files {
        let rel = f.strip_prefix(&src).expect("under src/");
        let name = format!("src/{}", rel.to_string_lossy());
        if name == "src/main.rs" {
            continue; // the binary: `chango::cli_main()` and nothing else
        }
        let module = module_of(rel);
        let (text, tests) = drop_test_items(&strip(&std::fs::read_to_string(f).expect("utf-8")));
        for t in tests {
            let mut m = module.clone();
            m.push(t);
            test_only.insert(m);
        }
        modules.insert(module.clone(), name.clone());
        texts.push((name, module, text));
    }
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (name, module, text) in &texts {
        if test_only.iter().any(|t| module.starts_with(t)) {
            continue;
        }
        let in_engine = name.starts_with("src/engine/");
        let edges = g.entry(name.clone()).or_default();
        for p in paths_in(text) {
            let Some(abs) = absolute(module, in_engine, &p) else {
                continue;
            };
            let target = (0..=abs.len())
                .rev()
                .find_map(|n| modules.get(&abs[..n]))
                .expect("the crate root is a module");
            if target != name && !(abs.is_empty() && target == "src/lib.rs") {
                edges.insert(target.clone());
            }
        }
    }
    g
}

/// The strongly connected components of more than one node (Tarjan).
fn circles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct T<'a> {
        g: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a str) {
        let n = t.index.len();
        t.index.insert(v, n);
        t.low.insert(v, n);
        t.stack.push(v);
        t.on.insert(v);
        if let Some(next) = t.g.get(v) {
            for w in next {
                let w = w.as_str();
                if !t.index.contains_key(w) {
                    visit(t, w);
                    let lw = t.low[w];
                    let lv = t.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(lw);
                } else if t.on.contains(w) {
                    let iw = t.index[w];
                    let lv = t.low.get_mut(v).expect("visited");
                    *lv = (*lv).min(iw);
                }
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = t.stack.pop().expect("on the stack");
                t.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                t.out.push(comp);
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v);
        }
    }
    t.out
}

/// The service's layer of a file: `base`, `store`, `domain`, `work`,
/// `http`, `config` or `root` (the wiring: `mod.rs`, `telemetry.rs`);
/// `None` outside `src/service/`.
fn layer(file: &str) -> Option<&'static str> {
    let rest = file.strip_prefix("src/service/")?;
    Some(match rest.split('/').next()? {
        "base" => "base",
        "store" => "store",
        "domain" => "domain",
        "work" => "work",
        "http" => "http",
        "config.rs" => "config",
        _ => "root",
    })
}

/// The layers each layer may import (besides itself).
fn allowed(from: &str) -> &'static [&'static str] {
    match from {
        "base" => &[],
        "store" => &["base"],
        "domain" => &["base", "store"],
        "work" => &["base", "store", "domain"],
        "config" => &["base", "store", "domain", "work"],
        "http" => &["base", "store", "domain", "work", "config"],
        _ => &["base", "store", "domain", "work", "http", "config"],
    }
}

/// The HTTP modules every route family may use; any other file in
/// `src/service/http/api/` is a route family (a handler module), which
/// never imports another.
const API_SHARED: &[&str] = &[
    "src/service/http/api/mod.rs",
    "src/service/http/api/atmosphere.rs",
    "src/service/http/api/board_data.rs",
    "src/service/http/api/edge.rs",
    "src/service/http/api/embed.rs",
    "src/service/http/api/fit_lookup.rs",
    "src/service/http/api/job_view.rs",
    "src/service/http/api/selecting.rs",
    "src/service/http/api/table_figure.rs",
    "src/service/http/api/version_body.rs",
    "src/service/http/api/versions.rs",
];

fn layer_breaches(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<String> {
    let mut out = Vec::new();
    for (from, tos) in g {
        for to in tos {
            if from.starts_with("src/engine/") && !to.starts_with("src/engine/") {
                out.push(format!(
                    "{from} -> {to}: the engine imports nothing of chango"
                ));
            }
            if let (Some(a), Some(b)) = (layer(from), layer(to)) {
                if a != b && !allowed(a).contains(&b) {
                    out.push(format!(
                        "{from} ({a}) -> {to} ({b}): {a} may import only {:?}",
                        allowed(a)
                    ));
                }
            }
            let api = "src/service/http/api/";
            if from.starts_with(api)
                && to.starts_with(api)
                && !API_SHARED.contains(&from.as_str())
                && !API_SHARED.contains(&to.as_str())
            {
                out.push(format!("{from} -> {to}: a route family never imports another (move the shared item down)"));
            }
        }
    }
    out
}

#[test]
fn src_has_no_import_circle_and_keeps_its_layers() {
    // CHANGO_IMPORT_GRAPH_ROOT reads another checkout (e.g. an older
    // commit's tree, to see the check fail on it).
    let root = std::env::var_os("CHANGO_IMPORT_GRAPH_ROOT")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    let g = graph(&root);
    let edges: usize = g.values().map(BTreeSet::len).sum();
    let found = circles(&g);
    for c in &found {
        eprintln!("circle of {} files: {}", c.len(), c.join(", "));
    }
    let breaches = layer_breaches(&g);
    for b in &breaches {
        eprintln!("layer rule broken: {b}");
    }
    println!(
        "import graph of src/: {} files, {} edges, {} circles, {} layer breaches",
        g.len(),
        edges,
        found.len(),
        breaches.len()
    );
    assert!(found.is_empty(), "import circles in src/: {found:?}");
    assert!(breaches.is_empty(), "layer rules broken: {breaches:#?}");
    // The graph is the real one: the wiring reaches every layer.
    assert!(g["src/service/mod.rs"].contains("src/service/http/api/mod.rs"));
    assert!(g["src/service/work/jobs.rs"].contains("src/engine/design/mod.rs"));
}

#[test]
fn the_cycle_finder_finds_a_constructed_circle_and_nothing_else() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut edge = |a: &str, b: &str| {
        g.entry(a.into()).or_default().insert(b.into());
        g.entry(b.into()).or_default();
    };
    edge("a", "b");
    edge("b", "c");
    edge("c", "a");
    edge("d", "a");
    edge("c", "e");
    edge("f", "g");
    edge("g", "f");
    assert_eq!(
        circles(&g),
        vec![
            vec!["a".to_string(), "b".into(), "c".into()],
            vec!["f".to_string(), "g".into()]
        ]
    );
    g.get_mut("g").expect("g").clear();
    assert_eq!(
        circles(&g),
        vec![vec!["a".to_string(), "b".into(), "c".into()]]
    );
}

#[test]
fn the_reader_sees_use_trees_and_paths_but_not_comments_strings_or_tests() {
    let src = r##"
//! See [`crate::service::doc_only`].
use crate::service::{base::time, work::{cache::{self, VersionCache}, jobs}};
use super::store::Store as S;
fn f() { let _ = crate::engine::flight::fly::fly_table(); let _ = "crate::service::in_a_string"; let _c = '"'; }
fn g<'a>(x: &'a str) -> &'a str { self::helper::h(x) }
#[cfg(test)]
mod tests { use crate::service::test_only; }
#[cfg(test)]
use crate::service::test_use;
"##;
    let (text, _) = drop_test_items(&strip(src));
    let mut got: Vec<String> = paths_in(&text).iter().map(|p| p.join("::")).collect();
    got.sort();
    assert_eq!(
        got,
        vec![
            "crate::engine::flight::fly::fly_table",
            "crate::service::base::time",
            "crate::service::work::cache",
            "crate::service::work::cache::VersionCache",
            "crate::service::work::jobs",
            "self::helper::h",
            "super::store::Store",
        ]
    );
    let m: Vec<String> = vec!["service".into(), "work".into(), "jobs".into()];
    assert_eq!(
        absolute(&m, false, &["super".into(), "cache".into()]),
        Some(vec!["service".to_string(), "work".into(), "cache".into()])
    );
    assert_eq!(
        absolute(&["flight".into()], true, &["crate".into(), "models".into()]),
        Some(vec!["engine".to_string(), "models".into()])
    );
}

#[test]
fn a_layer_breach_is_reported() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    g.entry("src/service/work/jobs.rs".into())
        .or_default()
        .insert("src/service/http/api/mod.rs".into());
    g.entry("src/service/http/api/board.rs".into())
        .or_default()
        .insert("src/service/http/api/ops.rs".into());
    g.entry("src/service/http/api/board.rs".into())
        .or_default()
        .insert("src/service/http/api/embed.rs".into());
    let b = layer_breaches(&g);
    assert_eq!(b.len(), 2, "{b:#?}");
    assert!(b[0].contains("board.rs -> src/service/http/api/ops.rs"));
    assert!(b[1].contains("(work) -> src/service/http/api/mod.rs (http)"));
}
