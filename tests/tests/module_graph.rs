//! The shape of each crate's source: no dependency cycle between the top-level modules of a crate, and no source
//! file over 600 lines unless it is listed below with the one concern it holds.
//!
//! A module's dependencies are the `crate::name` paths its files name outside comments (`use crate::…` and
//! paths in code, `#[cfg(test)]` modules included); `foo.rs` and everything under `foo/` are module `foo`; the crate
//! root (`lib.rs`, `main.rs`) re-exports and is left out. A cycle is reported as the modules of its strongly
//! connected component.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every crate's `src` directory: `crates/*/src` and `xtask/src`.
fn source_dirs() -> Vec<PathBuf> {
    let root = root();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(root.join("crates"))
        .unwrap()
        .map(|e| e.unwrap().path().join("src"))
        .filter(|p| p.is_dir())
        .collect();
    dirs.push(root.join("xtask/src"));
    dirs.sort();
    dirs
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|e| e == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The top-level module a file belongs to (`None` for the crate root).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    let name = first.strip_suffix(".rs").unwrap_or(&first).to_string();
    (!matches!(name.as_str(), "lib" | "main")).then_some(name)
}

/// The code of a file without its comments (line comments and doc comments; block comments are not used here).
fn code(text: &str) -> String {
    text.lines()
        .map(|l| match l.find("//") {
            // A `//` inside a string literal ("http://…") is rare in these crates and only hides code after it.
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The top-level modules named by `crate::…` paths in `code`, with `use crate::{a::…, b}` groups expanded.
fn crate_paths(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let bytes = code.as_bytes();
    let mut at = 0;
    while let Some(i) = code[at..].find("crate::") {
        let start = at + i;
        at = start + "crate::".len();
        // `crate` must be a whole word (not `tag_crate::` or `$crate::`).
        if start > 0
            && (bytes[start - 1].is_ascii_alphanumeric() || b"_$".contains(&bytes[start - 1]))
        {
            continue;
        }
        if bytes.get(at) == Some(&b'{') {
            // A group: the first path segment of each top-level item.
            let mut depth = 0;
            let mut item = String::new();
            for &c in &bytes[at + 1..] {
                match c {
                    b'{' => depth += 1,
                    b'}' if depth == 0 => break,
                    b'}' => depth -= 1,
                    b',' if depth == 0 => {
                        out.extend(first_segment(&item));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                item.push(c as char);
            }
            out.extend(first_segment(&item));
        } else {
            out.extend(first_segment(&code[at..]));
        }
    }
    out
}

fn first_segment(s: &str) -> Option<String> {
    let s = s.trim_start();
    let end = s
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    let seg = &s[..end];
    (!seg.is_empty() && seg != "self" && seg.chars().next().unwrap().is_ascii_lowercase())
        .then(|| seg.to_string())
}

/// Strongly connected components of more than one node (Tarjan's algorithm).
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct State<'a> {
        graph: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on_stack: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a str) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on_stack.insert(v);
        for w in s.graph.get(v).into_iter().flatten() {
            let w = w.as_str();
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if s.on_stack.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = s.stack.pop().unwrap();
                s.on_stack.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp);
            }
        }
    }
    let mut s = State {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out
}

#[test]
fn no_cycle_between_the_modules_of_a_crate() {
    let mut found = Vec::new();
    for src in source_dirs() {
        let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for file in rust_files(&src) {
            let Some(module) = module_of(&src, &file) else {
                continue;
            };
            let text = std::fs::read_to_string(&file).unwrap();
            let deps = graph.entry(module.clone()).or_default();
            deps.extend(
                crate_paths(&code(&text))
                    .into_iter()
                    .filter(|d| *d != module),
            );
        }
        let known: BTreeSet<String> = graph.keys().cloned().collect();
        for deps in graph.values_mut() {
            deps.retain(|d| known.contains(d));
        }
        for comp in cycles(&graph) {
            let edges: Vec<String> = comp
                .iter()
                .flat_map(|a| {
                    graph[a]
                        .iter()
                        .filter(|b| comp.contains(b))
                        .map(move |b| format!("{a} → {b}"))
                })
                .collect();
            found.push(format!(
                "{}: {} ({})",
                src.strip_prefix(root()).unwrap().display(),
                comp.join(", "),
                edges.join(", ")
            ));
        }
    }
    assert!(
        found.is_empty(),
        "modules that depend on each other (move what both need into one of them, or into a third module):\n{}",
        found.join("\n")
    );
}

/// The source files allowed over 600 lines, each with the one concern it holds.
const LONG_FILES: &[(&str, &str)] = &[(
    "crates/tag-gp/src/kernel.rs",
    "the kernels of eqs. 7–8: the Kernel trait and the stationary family that implements it, with its \
     hyperparameters in log space and their gradients",
)];

#[test]
fn no_long_file_with_several_concerns() {
    let root = root();
    let allowed: BTreeMap<&str, &str> = LONG_FILES.iter().copied().collect();
    let mut long = Vec::new();
    let mut stale = Vec::new();
    for src in source_dirs() {
        for file in rust_files(&src) {
            let rel = file
                .strip_prefix(&root)
                .unwrap()
                .to_str()
                .unwrap()
                .to_string();
            let lines = std::fs::read_to_string(&file).unwrap().lines().count();
            match (lines > 600, allowed.contains_key(rel.as_str())) {
                (true, false) => long.push(format!("{rel}: {lines} lines")),
                (false, true) => stale.push(rel),
                _ => {}
            }
        }
    }
    for rel in allowed.keys() {
        assert!(
            root.join(rel).exists(),
            "LONG_FILES names {rel}, which does not exist"
        );
    }
    assert!(
        long.is_empty(),
        "files over 600 lines: split them by concern, or list them in LONG_FILES with the one concern they hold:\n{}",
        long.join("\n")
    );
    assert!(
        stale.is_empty(),
        "LONG_FILES lists files of 600 lines or fewer; take them off the list: {stale:?}"
    );
}

#[test]
fn the_parser_reads_groups_and_paths() {
    let deps = crate_paths(
        "use crate::{agent::{A, B}, nn::Mlp, self};\nlet x = crate::train::run();\n$crate::no",
    );
    assert_eq!(
        deps,
        ["agent", "nn", "train"]
            .map(String::from)
            .into_iter()
            .collect()
    );
    let g: BTreeMap<String, BTreeSet<String>> = [("a", "b"), ("b", "c"), ("c", "a"), ("d", "a")]
        .iter()
        .map(|(a, b)| (a.to_string(), [b.to_string()].into_iter().collect()))
        .collect();
    assert_eq!(
        cycles(&g),
        vec![vec!["a".to_string(), "b".into(), "c".into()]]
    );
}
