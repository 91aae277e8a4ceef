//! ARCHITECTURE.md's invariants, checked: the map stays true.
//!
//! - Every `src/*/Cargo.toml` depends (dev-dependencies included) on exactly the workspace
//!   crates that ARCHITECTURE.md's crate table allows it, and the table lists every crate.
//! - No file in `stages/` names another stage.
//! - The engine knows no jaws; the geometry and the calibration read no files.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// One row of the crate table: what a crate may depend on, normally and for tests.
#[derive(Debug, Default)]
struct Allowed {
    deps: BTreeSet<String>,
    dev: BTreeSet<String>,
}

/// `crate folder -> allowed` from ARCHITECTURE.md's table, whose last column reads e.g.
/// `geometry, table; dev: actor` (short names, without `jawkit-`), or `—` for none.
fn crate_table() -> BTreeMap<String, Allowed> {
    let doc = fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let mut out = BTreeMap::new();
    for line in doc.lines().filter(|l| l.starts_with("| `jawkit-")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let folder = cells[2].trim_matches('`');
        if !folder.starts_with("src/") || folder.contains(',') {
            continue; // the root package's row
        }
        out.insert(folder.to_string(), parse_allowed(cells[cells.len() - 2]));
    }
    out
}

fn parse_allowed(cell: &str) -> Allowed {
    let names = |s: &str| -> BTreeSet<String> {
        s.split(',')
            .map(|n| n.trim().trim_matches('`').to_string())
            .filter(|n| !n.is_empty() && n != "—")
            .collect()
    };
    let (deps, dev) = cell.split_once("dev:").unwrap_or((cell, ""));
    Allowed {
        deps: names(deps.trim_end_matches([';', ' '])),
        dev: names(dev),
    }
}

/// The workspace crates (short names) a Cargo.toml section lists.
fn section_deps(toml: &str, section: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut inside = false;
    for line in toml.lines().map(str::trim) {
        if line.starts_with('[') {
            inside = line == section;
        } else if inside && let Some(name) = line.strip_prefix("jawkit-") {
            let name = name.split(['.', ' ', '=']).next().unwrap_or_default();
            out.insert(name.to_string());
        }
    }
    out
}

fn crate_dirs() -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = fs::read_dir(root().join("src"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("Cargo.toml").is_file())
        .collect();
    dirs.sort();
    dirs
}

#[test]
fn every_crate_depends_on_what_architecture_md_allows() {
    let table = crate_table();
    let mut seen = BTreeSet::new();
    for dir in crate_dirs() {
        let folder = format!("src/{}", dir.file_name().unwrap().to_string_lossy());
        let toml = fs::read_to_string(dir.join("Cargo.toml")).unwrap();
        let allowed = table
            .get(&folder)
            .unwrap_or_else(|| panic!("ARCHITECTURE.md's crate table has no row for {folder}"));
        let deps = section_deps(&toml, "[dependencies]");
        let dev = section_deps(&toml, "[dev-dependencies]");
        assert_eq!(
            deps, allowed.deps,
            "{folder}/Cargo.toml [dependencies] differ from ARCHITECTURE.md's table"
        );
        assert_eq!(
            dev, allowed.dev,
            "{folder}/Cargo.toml [dev-dependencies] differ from ARCHITECTURE.md's table"
        );
        seen.insert(folder);
    }
    let listed: BTreeSet<String> = table.keys().cloned().collect();
    assert_eq!(
        listed, seen,
        "ARCHITECTURE.md lists crates that do not exist"
    );
}

/// Source text with `//` comments removed (doc comments may name examples).
fn code_of(path: &Path) -> String {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split("//").next().unwrap_or_default())
        .collect::<Vec<_>>()
        .join("\n")
}

/// The non-test source files of a crate folder (`tests/`, `tests.rs`, `benches/`, `examples/`
/// and `#[cfg(test)]` modules are tests).
fn sources(dir: &Path) -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                if !["tests", "benches", "examples", "testdata"].contains(&name.as_str()) {
                    stack.push(p);
                }
            } else if name.ends_with(".rs") && name != "tests.rs" {
                let code = code_of(&p);
                let code = code.split("#[cfg(test)]").next().unwrap_or_default();
                out.push((p.clone(), code.to_string()));
            }
        }
    }
    out.sort();
    out
}

/// Whether `code` has `word` as a token (split at anything but letters and digits, so
/// `jawkit` is not `jaw` but `jaw_pose` is), also as a plural (`jaws`, `meshes`).
fn has_word(code: &str, word: &str) -> bool {
    code.to_lowercase()
        .split(|c: char| !c.is_ascii_alphanumeric())
        .any(|t| {
            t.strip_prefix(word)
                .is_some_and(|r| ["", "s", "es"].contains(&r))
        })
}

/// Fails naming the file when a crate's code has one of the words (`::`-paths are matched as
/// text).
fn assert_absent(dir: &str, words: &[&str], rule: &str) {
    for (path, code) in sources(&root().join(dir)) {
        for w in words {
            let found = if w.contains(':') {
                code.to_lowercase().contains(w)
            } else {
                has_word(&code, w)
            };
            assert!(
                !found,
                "{} contains `{w}`, breaking the rule \"{rule}\"",
                path.display()
            );
        }
    }
}

#[test]
fn words_are_matched_as_tokens() {
    assert!(has_word("let jaw_pose = 1;", "jaw"));
    assert!(has_word("two Meshes", "mesh"));
    assert!(!has_word("jawkit-engine/node/1", "jaw"));
}

#[test]
fn the_engine_knows_no_jaws() {
    assert_absent(
        "src/engine",
        &[
            "jaw", "teeth", "tooth", "mandible", "camera", "capture", "mesh", "nlpca", "actor",
        ],
        "the engine knows no jaws",
    );
}

#[test]
fn geometry_and_calibration_read_no_files() {
    let io = [
        "std::fs",
        "file::open",
        "image::open",
        "read_to_string",
        "::path",
    ];
    assert_absent("src/geometry", &io, "jawkit-geometry reads no files");
    assert_absent("src/calib", &io, "jawkit-calib reads no files");
}

#[test]
fn no_stage_imports_another_stage() {
    let dir = root().join("stages");
    let stages: Vec<String> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".rs") && n != "mod.rs")
        .map(|n| n.trim_end_matches(".rs").to_string())
        .collect();
    assert!(stages.len() > 10, "stages/ has {} files", stages.len());
    for me in &stages {
        let code = code_of(&dir.join(format!("{me}.rs")));
        for other in stages.iter().filter(|o| *o != me) {
            for path in [format!("super::{other}"), format!("stages::{other}")] {
                assert!(
                    !code.contains(&path),
                    "stages/{me}.rs names another stage (`{path}`): move what they share into a crate under src/"
                );
            }
        }
    }
}

/// Rust source without comments and without the contents of string and char literals, so that
/// only real braces remain; newlines are kept, so line numbers stay. (Raw strings with braces
/// or quotes are not used in the scanned code.)
fn without_literals(code: &str) -> String {
    #[derive(PartialEq)]
    enum At {
        Code,
        Str,
        LineComment,
    }
    let code = ["'{'", "'}'", "'\"'", "'\\\"'"]
        .iter()
        .fold(code.to_string(), |c, lit| c.replace(lit, "' '"));
    let (mut out, mut at, mut escaped) = (String::new(), At::Code, false);
    let mut chars = code.chars().peekable();
    while let Some(c) = chars.next() {
        match at {
            At::Code if c == '/' && chars.peek() == Some(&'/') => at = At::LineComment,
            At::Code if c == '"' => at = At::Str,
            At::Code => out.push(c),
            At::LineComment if c == '\n' => {
                at = At::Code;
                out.push(c);
            }
            At::LineComment => {}
            At::Str if escaped => escaped = false,
            At::Str if c == '\\' => escaped = true,
            At::Str if c == '"' => at = At::Code,
            At::Str if c == '\n' => out.push(c),
            At::Str => {}
        }
    }
    out
}

/// Every function body in `code` as `(name, first line, lines)`: from the line of `fn name` to
/// the line of its closing brace. A declaration without a body (`;` first) is no function, and
/// neither is a function-pointer type (`fn(u32)`).
fn function_lengths(code: &str) -> Vec<(String, usize, usize)> {
    let code = without_literals(code);
    let mut out = Vec::new();
    let mut open: Vec<(String, usize, usize)> = Vec::new();
    let mut pending: Option<(String, usize)> = None;
    let (mut depth, mut nesting) = (0usize, 0i32);
    for (n, line) in code.lines().enumerate() {
        let words: Vec<&str> = line
            .split(|c: char| !(c.is_alphanumeric() || c == '_'))
            .filter(|w| !w.is_empty())
            .collect();
        // Where on the line a function starts (`fn name`, not `fn(` of a pointer type).
        let fn_at = words
            .iter()
            .position(|w| *w == "fn")
            .and_then(|i| words.get(i + 1))
            .and_then(|name| line.find(&format!("fn {name}")).map(|at| (at, *name)));
        for (at, c) in line.char_indices() {
            if let Some((fn_pos, name)) = fn_at
                && at == fn_pos
            {
                pending = Some((name.to_string(), n + 1));
            }
            match c {
                '(' | '[' => nesting += 1,
                ')' | ']' => nesting -= 1,
                ';' if nesting == 0 => pending = None,
                '{' => {
                    depth += 1;
                    if let Some((name, start)) = pending.take() {
                        open.push((name, start, depth));
                    }
                }
                '}' => {
                    if open.last().is_some_and(|o| o.2 == depth) {
                        let (name, start, _) = open.pop().expect("just checked");
                        out.push((name, start, n + 1 - start + 1));
                    }
                    depth = depth.saturating_sub(1);
                }
                _ => {}
            }
        }
    }
    out
}

#[test]
fn function_lengths_are_measured_from_fn_to_its_closing_brace() {
    let code = "fn a(x: [u8; 3]) {\n    let s = \"{\";\n    if x { y }\n}\ntrait T { fn b(&self); }\nfn c() { let f: fn(u8) = g; }\n";
    let got = function_lengths(code);
    assert_eq!(
        got,
        vec![("a".to_string(), 1, 4), ("c".to_string(), 6, 1)],
        "{got:?}"
    );
}

/// "A 300-line function with comment headings is five functions": no function outside tests
/// (in `src/`, `stages/` and `build/`) is longer than 120 lines.
#[test]
fn no_function_outside_tests_is_longer_than_120_lines() {
    let (mut long, mut longest) = (Vec::new(), 0);
    for dir in ["src", "stages", "build"] {
        for (path, _) in sources(&root().join(dir)) {
            let text = fs::read_to_string(&path).unwrap();
            let code = text.split("#[cfg(test)]").next().unwrap_or_default();
            for (name, start, len) in function_lengths(code) {
                longest = longest.max(len);
                if len > 120 {
                    long.push(format!("{}:{start} {name}: {len} lines", path.display()));
                }
            }
        }
    }
    assert!(
        long.is_empty(),
        "split these into functions named for their jobs:\n{}",
        long.join("\n")
    );
    assert!(
        longest > 60,
        "the scan found no function over 60 lines: is it blind?"
    );
    eprintln!("longest function outside tests: {longest} lines");
}
