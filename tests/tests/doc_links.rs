//! Every relative link and `#section` anchor in `README.md`, the crates' READMEs and `docs/` resolves inside the
//! repository: the file exists, the anchor names a heading of it (GitHub's slugs), and no link leaves the
//! repository. Web links are not fetched (CI has no network beyond the package registries).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The Markdown files checked: the top-level ones, each crate's README, and everything under `docs/`.
fn markdown_files(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(root).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "md") {
            out.push(p);
        }
    }
    for entry in std::fs::read_dir(root.join("crates")).unwrap() {
        let p = entry.unwrap().path().join("README.md");
        if p.exists() {
            out.push(p);
        }
    }
    let mut stack = vec![root.join("docs")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|e| e == "md") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The lines outside fenced code blocks, with their 0-based line numbers.
fn unfenced(text: &str) -> Vec<(usize, &str)> {
    let mut fenced = false;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if !fenced {
            out.push((n, line));
        }
    }
    out
}

/// The text outside fenced code blocks and inline code spans, with 0-based line numbers.
fn prose_lines(text: &str) -> Vec<(usize, String)> {
    unfenced(text)
        .into_iter()
        .map(|(n, line)| {
            let mut kept = String::new();
            let mut in_code = false;
            for c in line.chars() {
                if c == '`' {
                    in_code = !in_code;
                } else if !in_code {
                    kept.push(c);
                }
            }
            (n, kept)
        })
        .collect()
}

/// GitHub's anchor of a heading: lower case, inline markup and punctuation dropped (letters, digits, `_`, `-`
/// and spaces kept), spaces as `-`; a repeated slug gets `-1`, `-2`, ….
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    for (_, line) in unfenced(text) {
        if !line.starts_with('#') {
            continue;
        }
        let title = line.trim_start_matches('#').trim();
        // A link in a heading contributes its text only.
        let mut plain = String::new();
        let mut rest = title;
        while let Some(open) = rest.find('[') {
            plain.push_str(&rest[..open]);
            let after = &rest[open + 1..];
            match (after.find("]("), after.find(')')) {
                (Some(close), Some(end)) if close < end => {
                    plain.push_str(&after[..close]);
                    rest = &after[end + 1..];
                }
                _ => {
                    plain.push('[');
                    rest = after;
                }
            }
        }
        plain.push_str(rest);
        let slug: String = plain
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || matches!(c, '_' | '-' | ' '))
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let n = seen.entry(slug.clone()).or_insert(0);
        out.insert(if *n == 0 {
            slug.clone()
        } else {
            format!("{slug}-{n}")
        });
        *n += 1;
    }
    out
}

/// The targets of inline links `[text](target)` and images `![alt](target)` on one line.
fn link_targets(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        let Some(end) = after.find(')') else { break };
        let target = after[..end].split_whitespace().next().unwrap_or("");
        out.push(target.to_string());
        rest = &after[end + 1..];
    }
    out
}

/// `path` with `.` and `..` resolved lexically; `None` when it climbs above `root`.
fn normalise(root: &Path, path: &Path) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out.starts_with(root).then_some(out)
}

#[test]
fn every_relative_link_and_anchor_resolves() {
    let root = normalise(Path::new("/"), &std::fs::canonicalize(root()).unwrap()).unwrap();
    let files = markdown_files(&root);
    assert!(
        files.len() > 10,
        "found only {} Markdown files",
        files.len()
    );
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let own = anchors(&text);
        let name = file.strip_prefix(&root).unwrap().display().to_string();
        for (n, line) in prose_lines(&text) {
            for target in link_targets(&line) {
                if target.is_empty()
                    || target.starts_with("http://")
                    || target.starts_with("https://")
                    || target.starts_with("mailto:")
                {
                    continue;
                }
                checked += 1;
                let (path, anchor) = match target.split_once('#') {
                    Some((p, a)) => (p, Some(a)),
                    None => (target.as_str(), None),
                };
                let here = format!("{name}:{}: ({target})", n + 1);
                if path.is_empty() {
                    if let Some(a) = anchor
                        && !own.contains(a)
                    {
                        broken.push(format!("{here}: no heading #{a} in this file"));
                    }
                    continue;
                }
                if path.starts_with('/') {
                    broken.push(format!(
                        "{here}: an absolute path; link relative to this file"
                    ));
                    continue;
                }
                let Some(resolved) = normalise(&root, &file.parent().unwrap().join(path)) else {
                    broken.push(format!("{here}: points outside the repository"));
                    continue;
                };
                if !resolved.exists() {
                    broken.push(format!("{here}: {} does not exist", resolved.display()));
                    continue;
                }
                if let Some(a) = anchor {
                    let theirs = std::fs::read_to_string(&resolved)
                        .map(|t| anchors(&t))
                        .unwrap_or_default();
                    if !theirs.contains(a) {
                        broken.push(format!("{here}: no heading #{a} in {path}"));
                    }
                }
            }
        }
    }
    assert!(checked > 0, "no relative links found: is the parser right?");
    assert!(
        broken.is_empty(),
        "{} broken links in the docs:\n{}",
        broken.len(),
        broken.join("\n")
    );
}

#[test]
fn slugs_follow_github() {
    let text =
        "# The target: fixed or random?\n## `train` and TAG-SAC (eq. 16)\n## Verdict\n## Verdict\n";
    let a = anchors(text);
    for slug in [
        "the-target-fixed-or-random",
        "train-and-tag-sac-eq-16",
        "verdict",
        "verdict-1",
    ] {
        assert!(a.contains(slug), "{slug} missing from {a:?}");
    }
}
