//! Text scans of Rust sources and of `Cargo.lock` for the code fingerprint (`build.rs`).
//!
//! Plain functions over strings, so that `tests/code_fingerprint.rs` tests them on their own.
//! They read the source text with its comments blanked ([`strip_comments`]), not a syntax tree:
//! a mention inside a string literal, or in code that `cfg` leaves out, counts as a use. That
//! only ever adds a component to a stage's fingerprint (a needless rerun), never drops one, and
//! it spares the build a Rust parser (`syn` with full features) for what is a search for a
//! handful of path shapes.

use std::collections::BTreeSet;

/// The source with every comment (`//…`, nested `/* … */`, doc comments) replaced by spaces,
/// newlines kept; string, raw-string and character literals are left as they are.
pub fn strip_comments(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = b.to_vec();
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                let end = src[i..].find('\n').map_or(b.len(), |n| i + n);
                blank(&mut out, i, end);
                i = end;
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let end = block_comment_end(b, i);
                blank(&mut out, i, end);
                i = end;
            }
            b'"' => i = string_end(b, i + 1),
            b'r' if !(i > 0 && is_ident(b[i - 1] as char)) && raw_string_start(b, i).is_some() => {
                let hashes = raw_string_start(b, i).unwrap();
                let close = format!("\"{}", "#".repeat(hashes));
                let body = i + 2 + hashes;
                i = src[body..]
                    .find(&close)
                    .map_or(b.len(), |n| body + n + close.len());
            }
            b'\'' => i = char_literal_end(b, i),
            _ => i += 1,
        }
    }
    String::from_utf8(out).expect("only ASCII bytes were replaced")
}

fn blank(out: &mut [u8], from: usize, to: usize) {
    for c in &mut out[from..to] {
        if *c != b'\n' {
            *c = b' ';
        }
    }
}

/// The end (exclusive) of the block comment opening at `i`; block comments nest in Rust.
fn block_comment_end(b: &[u8], i: usize) -> usize {
    let (mut depth, mut j) = (0usize, i);
    while j + 1 < b.len() {
        if b[j] == b'/' && b[j + 1] == b'*' {
            depth += 1;
            j += 2;
        } else if b[j] == b'*' && b[j + 1] == b'/' {
            depth -= 1;
            j += 2;
            if depth == 0 {
                return j;
            }
        } else {
            j += 1;
        }
    }
    b.len()
}

/// The end (exclusive) of a string literal whose body starts at `i`.
fn string_end(b: &[u8], mut i: usize) -> usize {
    while i < b.len() {
        match b[i] {
            b'\\' => i += 2,
            b'"' => return i + 1,
            _ => i += 1,
        }
    }
    b.len()
}

/// For `r"…"` or `r#"…"#` at `i`, the number of `#`.
fn raw_string_start(b: &[u8], i: usize) -> Option<usize> {
    let hashes = b[i + 1..].iter().take_while(|&&c| c == b'#').count();
    (b.get(i + 1 + hashes) == Some(&b'"')).then_some(hashes)
}

/// Past a character literal (`'x'`, `'\n'`, `'\u{..}'`) at `i`, or past the `'` of a lifetime.
fn char_literal_end(b: &[u8], i: usize) -> usize {
    if b.get(i + 1) == Some(&b'\\') {
        // The escaped character is at i + 2, so the closing quote is at i + 3 or later.
        return b
            .get(i + 3..)
            .and_then(|r| r.iter().position(|&c| c == b'\''))
            .map_or(b.len(), |n| i + 4 + n);
    }
    let len = b.get(i + 1).map_or(1, |&c| utf8_len(c));
    if b.get(i + 1 + len) == Some(&b'\'') {
        i + 2 + len
    } else {
        i + 1
    }
}

fn utf8_len(first: u8) -> usize {
    match first {
        0xf0.. => 4,
        0xe0.. => 3,
        0xc0.. => 2,
        _ => 1,
    }
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Whether `src[at..]` starts a whole identifier `word` (no identifier character either side).
fn word_at(src: &str, at: usize, word: &str) -> bool {
    src[at..].starts_with(word)
        && !src[..at].chars().next_back().is_some_and(is_ident)
        && !src[at + word.len()..].chars().next().is_some_and(is_ident)
}

/// Byte offsets of every whole-identifier occurrence of `word`.
fn words(src: &str, word: &str) -> Vec<usize> {
    src.match_indices(word)
        .map(|(i, _)| i)
        .filter(|&i| word_at(src, i, word))
        .collect()
}

/// The identifier starting at byte `at`.
fn ident_at(src: &str, at: usize) -> &str {
    let end = src[at..]
        .find(|c: char| !is_ident(c))
        .map_or(src.len(), |n| at + n);
    &src[at..end]
}

/// The names of the stages declared in `src`: the string literal of the `name` field of each
/// `= StageSpec { … }` struct literal (the form every stage uses: `static SPEC: StageSpec =
/// StageSpec { name: "nlpca", … }`).
pub fn stage_names(src: &str) -> Vec<String> {
    let mut out = Vec::new();
    for at in words(src, "StageSpec") {
        let before = src[..at].trim_end();
        let after = src[at + "StageSpec".len()..].trim_start();
        if !before.ends_with('=') || !after.starts_with('{') {
            continue;
        }
        if let Some(n) = top_level_name(&after[1..]) {
            out.push(n);
        }
    }
    out
}

/// The string value of a `name: "…"` field at the top level of a struct literal's body.
fn top_level_name(body: &str) -> Option<String> {
    let mut depth = 0usize;
    for (i, c) in body.char_indices() {
        match c {
            '{' | '[' | '(' => depth += 1,
            '}' | ']' | ')' if depth == 0 => return None,
            '}' | ']' | ')' => depth -= 1,
            'n' if depth == 0 && word_at(body, i, "name") => {
                let rest = body[i + 4..].trim_start().strip_prefix(':')?.trim_start();
                let lit = rest.strip_prefix('"')?;
                return Some(lit[..lit.find('"')?].to_string());
            }
            _ => {}
        }
    }
    None
}

/// Every identifier of the form `jawkit_…` (a workspace crate's library name, e.g.
/// `jawkit_learn`), sorted.
pub fn crate_refs(src: &str) -> BTreeSet<String> {
    src.match_indices("jawkit_")
        .map(|(i, _)| i)
        .filter(|&i| !src[..i].chars().next_back().is_some_and(is_ident))
        .map(|i| ident_at(src, i).to_string())
        .collect()
}

/// Which of the sibling modules `siblings` (modules beside this one, e.g. the other files of
/// `stages/`) the source names: as the head of a path (`log::read_se3`), as the last segment of
/// `super::log` or `stages::log`, or inside a group `super::{log, pca::X}`.
///
/// A head counts only where it can be the sibling: not after `::` (`jawkit_tables::pca::X` is
/// the crate's module), and not when the source imports that name from a crate
/// (`use jawkit_tables::{pca, tracking::{self, Row}}`: then `pca::read` and `tracking::read`
/// are the crate's modules, as an explicit import shadows every other name). Without this, a
/// stage that reads another stage's table through `jawkit_tables::<stage>` would count that
/// stage's code, and every crate it runs, as its own.
pub fn sibling_refs(src: &str, siblings: &BTreeSet<String>) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let imported = crate_imports(src, siblings);
    for s in siblings.iter().filter(|s| !imported.contains(*s)) {
        let as_head = words(src, s)
            .into_iter()
            .any(|i| src[i + s.len()..].starts_with("::") && !src[..i].ends_with("::"));
        let as_tail = ["super::", "stages::"]
            .iter()
            .any(|p| src.contains(&format!("{p}{s}")) && tail_word(src, p, s));
        if as_head || as_tail {
            out.insert(s.clone());
        }
    }
    for p in ["super::{", "stages::{"] {
        for (i, _) in src.match_indices(p) {
            let group = braced(&src[i + p.len() - 1..]);
            out.extend(
                siblings
                    .iter()
                    .filter(|s| !words(group, s).is_empty())
                    .cloned(),
            );
        }
    }
    out
}

/// Whether `prefix` is followed by the whole word `s` somewhere.
fn tail_word(src: &str, prefix: &str, s: &str) -> bool {
    src.match_indices(prefix)
        .any(|(i, _)| word_at(src, i + prefix.len(), s))
}

/// The text from an opening `{` to its matching `}` (or to the end).
fn braced(src: &str) -> &str {
    let mut depth = 0usize;
    for (i, c) in src.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return &src[..=i];
                }
            }
            _ => {}
        }
    }
    src
}

/// The names that the `use` declarations of a source bring in from outside the root crate's
/// stage modules: every leaf, `self` of a group (its parent's name) and `as` rename of a `use`
/// whose path starts with a name other than `super`, `self`, `crate`, `stages` or one of
/// `siblings`. `use jawkit_tables::{pca, tracking::{self, Row as R}};` brings `pca`,
/// `tracking` and `R`. The word `use` in a string (`"use --clamp"`) is not followed by a path
/// and brings nothing.
pub fn crate_imports(src: &str, siblings: &BTreeSet<String>) -> BTreeSet<String> {
    let local = ["super", "self", "crate", "stages"];
    let mut out = BTreeSet::new();
    for at in words(src, "use") {
        let end = src[at..].find(';').map_or(src.len(), |n| at + n);
        let tree = src[at + 3..end]
            .trim()
            .trim_start_matches("::")
            .trim_start();
        let root = ident_at(tree, 0);
        let is_path = tree[root.len()..].starts_with("::");
        if is_path && !local.contains(&root) && !siblings.contains(root) {
            use_tree_names(tree, "", &mut out);
        }
    }
    out
}

/// The names a use tree (`a::b::{self, c as d}`) brings in; `parent` is the segment before it.
fn use_tree_names(tree: &str, parent: &str, out: &mut BTreeSet<String>) {
    let tree = tree.trim();
    if let Some(inner) = tree.strip_prefix('{') {
        let inner = inner.strip_suffix('}').unwrap_or(inner);
        for part in top_level_split(inner) {
            use_tree_names(part, parent, out);
        }
        return;
    }
    let head = ident_at(tree, 0);
    let rest = tree[head.len()..].trim_start();
    if let Some(sub) = rest.strip_prefix("::") {
        use_tree_names(sub, head, out);
    } else if let Some(alias) = rest.strip_prefix("as") {
        out.insert(ident_at(alias.trim_start(), 0).to_string());
    } else if head == "self" {
        out.insert(parent.to_string());
    } else if !head.is_empty() {
        out.insert(head.to_string());
    }
}

/// `src` split at the commas outside braces.
fn top_level_split(src: &str) -> Vec<&str> {
    let (mut parts, mut depth, mut from) = (Vec::new(), 0usize, 0);
    for (i, c) in src.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth = depth.saturating_sub(1),
            ',' if depth == 0 => {
                parts.push(&src[from..i]);
                from = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&src[from..]);
    parts
}

/// The `use …;` declarations of a source, joined: what a parent module such as `stages/mod.rs`
/// re-exports, without the expressions that name every stage (`simulate::Simulate` in `all()`).
pub fn use_declarations(src: &str) -> String {
    let mut out = String::new();
    for at in words(src, "use") {
        let end = src[at..].find(';').map_or(src.len(), |n| at + n + 1);
        out.push_str(&src[at..end]);
        out.push('\n');
    }
    out
}

/// The root-crate modules (`crate::workflow`, `crate::pipeline::…`) that a source names, among
/// `modules`.
pub fn crate_module_refs(src: &str, modules: &BTreeSet<String>) -> BTreeSet<String> {
    modules
        .iter()
        .filter(|m| tail_word(src, "crate::", m))
        .cloned()
        .collect()
}

/// The string-literal paths of `include_bytes!`, `include_str!` and `include!` in a source, as
/// written (relative to the source file's folder). A macro argument that is not a plain literal
/// (`concat!(env!("OUT_DIR"), …)`) is left out: it names a build output, made from sources the
/// fingerprint already covers.
pub fn include_paths(src: &str) -> Vec<String> {
    let mut out = Vec::new();
    for m in ["include_bytes!", "include_str!", "include!"] {
        for (i, _) in src.match_indices(m) {
            if src[..i].chars().next_back().is_some_and(is_ident) {
                continue;
            }
            let rest = src[i + m.len()..].trim_start();
            let Some(arg) = rest.strip_prefix('(').map(str::trim_start) else {
                continue;
            };
            if let Some(lit) = arg.strip_prefix('"')
                && let Some(end) = lit.find('"')
            {
                out.push(lit[..end].to_string());
            }
        }
    }
    out
}

/// The `[[package]]` entries of a `Cargo.lock` that come from a registry or git (those with a
/// `source`), in file order. Workspace crates (no `source`) are left out: their sources and
/// manifests are components of their own, so adding a workspace crate or changing one's
/// dependency list does not count as an external change.
pub fn external_lock_entries(lock: &str) -> String {
    lock.split("\n[[package]]\n")
        .skip(1)
        .filter(|p| p.lines().any(|l| l.starts_with("source = ")))
        .flat_map(|p| ["[[package]]\n", p.trim_end(), "\n"])
        .collect()
}
