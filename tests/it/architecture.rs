//! What the compiler cannot check of `docs/architecture.md`.
//!
//! The layers are crates, so an import against the layer table does not compile; two rules are
//! left to this test:
//! - the crate graph is the page's table (each crate's `gamap-*` dependencies, read from its
//!   `Cargo.toml`, are the ones its row names), so the page cannot drift from the build;
//! - ground truth on the agent's side: `task::truth` (`FrameTruth` and the labels it holds) sits
//!   in the lowest crate, so any crate could name it; in the agent-side crates only the files
//!   named *privileged* below may. Each file's whole text is read, with test modules left out by
//!   item (a `#[cfg(test)]` item, its braces matched), not by cutting the file at its first
//!   `#[cfg(test)]` — which once hid ~1,900 lines of code after an early `mod tests;` line.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The agent-side crates, whose files may name ground truth only where [`PRIVILEGED`] says.
const AGENT_SIDE: &[&str] = &["gamap-perception", "gamap-agent"];

/// The files on the agent's side that may name ground truth, and the paths each may name.
const PRIVILEGED: &[(&str, &str)] = &[
    // The routing type: ground truth passes through, to privileged scorers only.
    (
        "crates/gamap-perception/src/perception/scorer.rs",
        "task::truth::FrameTruth",
    ),
    (
        "crates/gamap-agent/src/agent/mod.rs",
        "task::truth::FrameTruth",
    ),
    // The privileged oracle scorer and detector read labels and instances.
    (
        "crates/gamap-perception/src/perception/oracle.rs",
        "task::truth::FrameTruth",
    ),
    (
        "crates/gamap-perception/src/perception/oracle.rs",
        "task::truth::PartKind",
    ),
    (
        "crates/gamap-agent/src/agent/detector.rs",
        "task::truth::FrameTruth",
    ),
];

fn checkout() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(sources(&path));
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
    out.sort();
    out
}

/// `text` without comments, string literals' contents and `#[cfg(test)]` items: the item after
/// each `#[cfg(test)]` attribute is dropped up to its end (a `;` before any `{`, or the `}` that
/// closes its first `{`). Comments and strings go first so braces inside them do not count.
fn non_test_code(text: &str) -> String {
    // Brace and quote characters as char literals would open a string or a block.
    let text = text
        .replace("'{'", "' '")
        .replace("'}'", "' '")
        .replace("'\"'", "' '");
    let mut code = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '/' if chars.peek() == Some(&'/') => {
                for c in chars.by_ref() {
                    if c == '\n' {
                        code.push('\n');
                        break;
                    }
                }
            }
            '/' if chars.peek() == Some(&'*') => {
                chars.next();
                let mut last = ' ';
                for c in chars.by_ref() {
                    if last == '*' && c == '/' {
                        break;
                    }
                    last = c;
                }
            }
            '"' => {
                code.push('"');
                let mut escaped = false;
                for c in chars.by_ref() {
                    if escaped {
                        escaped = false;
                    } else if c == '\\' {
                        escaped = true;
                    } else if c == '"' {
                        break;
                    }
                }
                code.push('"');
            }
            _ => code.push(c),
        }
    }
    let mut out = String::with_capacity(code.len());
    let mut rest = code.as_str();
    while let Some(i) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..i]);
        let item = &rest[i + "#[cfg(test)]".len()..];
        let end = match (item.find(';'), item.find('{')) {
            (Some(semi), Some(open)) if semi < open => semi + 1,
            (Some(semi), None) => semi + 1,
            (_, Some(open)) => {
                let mut depth = 0usize;
                let mut close = item.len();
                for (j, c) in item[open..].char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                close = open + j + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                close
            }
            (None, None) => item.len(),
        };
        rest = &item[end..];
    }
    out.push_str(rest);
    out
}

/// The `task::truth…` paths a file's non-test code names: `task::truth::X`, and
/// `task::truth::{X, Y}` one path per item.
fn truth_paths(code: &str) -> BTreeSet<String> {
    let mut paths = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("task::truth") {
        let after = &rest[i..];
        let end = after
            .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
            .unwrap_or(after.len());
        let head = after[..end].trim_end_matches(':');
        if after[end..].starts_with('{') {
            let close = after[end..].find('}').map_or(after.len(), |j| end + j);
            for item in after[end + 1..close].split(',') {
                let item = item.split(" as ").next().unwrap_or_default().trim();
                if !item.is_empty() {
                    paths.insert(format!("{head}::{item}"));
                }
            }
        } else {
            paths.insert(head.to_string());
        }
        rest = &after[end..];
    }
    paths
}

/// A file's test code is the `#[cfg(test)]` items of the files it is in, or a whole file
/// declared by `#[cfg(test)] mod name;`: those files are left out.
fn test_only_files(files: &[PathBuf]) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    for file in files {
        let text = std::fs::read_to_string(file).unwrap();
        let dir = if file
            .file_name()
            .is_some_and(|n| n == "mod.rs" || n == "lib.rs")
        {
            file.parent().unwrap().to_path_buf()
        } else {
            file.with_extension("")
        };
        let mut rest = text.as_str();
        while let Some(i) = rest.find("#[cfg(test)]") {
            let item = rest[i + "#[cfg(test)]".len()..].trim_start();
            if let Some(decl) = item
                .strip_prefix("mod ")
                .or_else(|| item.strip_prefix("pub mod "))
                && let Some(name) = decl.split(';').next().filter(|n| !n.contains('{'))
            {
                out.insert(dir.join(format!("{}.rs", name.trim())));
                out.insert(dir.join(name.trim()).join("mod.rs"));
            }
            rest = &rest[i + 1..];
        }
    }
    out
}

#[test]
fn ground_truth_reaches_the_agent_side_only_in_privileged_files() {
    let mut broken = Vec::new();
    let mut used = BTreeSet::new();
    for krate in AGENT_SIDE {
        let files = sources(&checkout().join("crates").join(krate).join("src"));
        let tests = test_only_files(&files);
        for file in &files {
            if tests.contains(file) {
                continue;
            }
            let relative = file
                .strip_prefix(checkout())
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/");
            let code = non_test_code(&std::fs::read_to_string(file).unwrap());
            for path in truth_paths(&code) {
                match PRIVILEGED
                    .iter()
                    .position(|(f, p)| *f == relative && path.starts_with(p))
                {
                    Some(i) => {
                        used.insert(i);
                    }
                    None => broken.push(format!("{relative}: {path}")),
                }
            }
        }
    }
    // Every allowance is used: a stale one would be a hole, and a parser that found nothing
    // would pass blind.
    let unused: Vec<_> = (0..PRIVILEGED.len())
        .filter(|i| !used.contains(i))
        .map(|i| format!("{} {}", PRIVILEGED[i].0, PRIVILEGED[i].1))
        .collect();
    assert!(
        unused.is_empty(),
        "PRIVILEGED allows paths no file names: {unused:?}"
    );
    assert!(
        broken.is_empty(),
        "ground truth named outside the privileged files (add a file to PRIVILEGED only for a component named privileged):\n{}",
        broken.join("\n")
    );
}

#[test]
fn test_modules_are_left_out_by_item_not_by_the_first_cfg_test() {
    // An early `mod tests;` line once hid every line after it from the check.
    let text = "#[cfg(test)]\nmod tests;\n\nuse crate::task::truth::FrameTruth;\n\n#[cfg(test)]\nmod inline {\n    use crate::task::truth::PartKind;\n    fn f() { if true { } }\n}\n\nfn g(t: &gamap_task::task::truth::InstanceId) {}\n// use crate::task::truth::Commented;\nconst S: &str = \"task::truth::InString {\";\n";
    let paths: Vec<String> = truth_paths(&non_test_code(text)).into_iter().collect();
    assert_eq!(
        paths,
        ["task::truth::FrameTruth", "task::truth::InstanceId"]
    );
    let braces = "use gamap_task::task::truth::{FrameTruth, PartKind as P};";
    let paths: Vec<String> = truth_paths(&non_test_code(braces)).into_iter().collect();
    assert_eq!(paths, ["task::truth::FrameTruth", "task::truth::PartKind"]);
}

/// The page's crate table: each row's crate and the `gamap-*` crates it may depend on.
fn page_table() -> Vec<(String, BTreeSet<String>)> {
    let page = std::fs::read_to_string(checkout().join("docs/architecture.md")).unwrap();
    let section = page
        .split("## Crates")
        .nth(1)
        .expect("docs/architecture.md has a '## Crates' section");
    let mut rows = Vec::new();
    for line in section.lines().skip_while(|l| !l.starts_with('|')) {
        if !line.starts_with('|') {
            break;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // | layer | crate | offers | may depend on |
        if cells.len() < 5 || !cells[2].starts_with("`gamap") {
            continue;
        }
        let name = cells[2].trim_matches('`').to_string();
        let deps = cells[4]
            .split(',')
            .map(|d| d.trim().trim_matches('`').to_string())
            .filter(|d| d.starts_with("gamap"))
            .collect();
        rows.push((name, deps));
    }
    rows
}

/// A crate's `gamap-*` dependencies as its `Cargo.toml` names them (`[dependencies]` only).
fn manifest_deps(manifest: &Path) -> BTreeSet<String> {
    let text = std::fs::read_to_string(manifest).unwrap();
    let mut deps = BTreeSet::new();
    let mut in_deps = false;
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
            continue;
        }
        if in_deps && line.starts_with("gamap-") {
            deps.insert(line.split([' ', '=', '.']).next().unwrap().to_string());
        }
    }
    deps
}

#[test]
fn the_crate_graph_is_the_architecture_pages_table() {
    let table = page_table();
    let mut on_disk: Vec<String> = std::fs::read_dir(checkout().join("crates"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    on_disk.push("gamap".into());
    on_disk.sort();
    let mut in_table: Vec<String> = table.iter().map(|(n, _)| n.clone()).collect();
    in_table.sort();
    assert_eq!(in_table, on_disk, "the page's crates and crates/ differ");
    for (name, page_deps) in &table {
        let manifest = if name == "gamap" {
            checkout().join("Cargo.toml")
        } else {
            checkout().join("crates").join(name).join("Cargo.toml")
        };
        assert_eq!(
            &manifest_deps(&manifest),
            page_deps,
            "{name}: Cargo.toml's gamap dependencies differ from docs/architecture.md's row"
        );
    }
    // Each row may name only crates in rows above it: the table is the one-way order.
    for (i, (name, deps)) in table.iter().enumerate() {
        for d in deps {
            assert!(
                table[..i].iter().any(|(n, _)| n == d),
                "{name} depends on {d}, which is not above it in the table"
            );
        }
    }
}

/// The page's list of `gamap-sim`'s modules, top to bottom: each row's module names (a row may
/// hold several of one rank).
fn sim_module_table() -> Vec<Vec<String>> {
    let page = std::fs::read_to_string(checkout().join("docs/architecture.md")).unwrap();
    let section = page
        .split("**Inside `gamap-sim`**")
        .nth(1)
        .expect("docs/architecture.md lists gamap-sim's modules ('**Inside `gamap-sim`**')");
    section
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .filter_map(|line| {
            let first = line.split('|').nth(1)?.trim();
            first.starts_with('`').then(|| {
                first
                    .split(',')
                    .map(|m| m.trim().trim_matches('`').trim_end_matches('/').to_string())
                    .collect()
            })
        })
        .collect()
}

/// The top-level module a file of `gamap-sim/src` belongs to (`nav` for `nav/grid/tests.rs`).
fn sim_module_of(src: &Path, file: &Path) -> String {
    let relative = file.strip_prefix(src).unwrap();
    let first = relative.components().next().unwrap().as_os_str();
    first.to_string_lossy().trim_end_matches(".rs").to_string()
}

/// The top-level modules `code` names through `crate::…`.
fn crate_modules(code: &str) -> BTreeSet<String> {
    code.match_indices("crate::")
        .filter(|(i, _)| {
            // `gamap_crate::x` is not a path into this crate.
            !code[..*i].ends_with(|c: char| c.is_alphanumeric() || c == '_')
        })
        .map(|(i, m)| {
            code[i + m.len()..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect::<String>()
        })
        .filter(|m| !m.is_empty())
        .collect()
}

#[test]
fn the_simulators_modules_depend_one_way_down_the_pages_list() {
    let table = sim_module_table();
    let rank = |m: &str| table.iter().position(|row| row.iter().any(|r| r == m));
    let src = checkout().join("crates/gamap-sim/src");
    let files = sources(&src);
    let tests = test_only_files(&files);
    let mut listed = BTreeSet::new();
    let mut broken = Vec::new();
    let mut edges = 0;
    for file in files.iter().filter(|f| !tests.contains(*f)) {
        let module = sim_module_of(&src, file);
        if module == "lib" {
            continue;
        }
        listed.insert(module.clone());
        let Some(own) = rank(&module) else {
            broken.push(format!("module `{module}` is not in the page's list"));
            continue;
        };
        let code = non_test_code(&std::fs::read_to_string(file).unwrap());
        for used in crate_modules(&code) {
            edges += usize::from(used != module);
            match rank(&used) {
                Some(r) if r < own || used == module => {}
                _ => broken.push(format!(
                    "{}: `{module}` uses `crate::{used}`, which is not above it",
                    file.strip_prefix(checkout()).unwrap().display()
                )),
            }
        }
    }
    // The list names no module that is gone, and the scan saw the edges there are.
    let stale: Vec<_> = table
        .iter()
        .flatten()
        .filter(|m| !listed.contains(*m))
        .collect();
    assert!(
        stale.is_empty(),
        "the page lists modules gamap-sim no longer has: {stale:?}"
    );
    assert!(
        edges > 20,
        "only {edges} cross-module paths found: the scan is blind"
    );
    assert!(broken.is_empty(), "{}", broken.join("\n"));
}

#[test]
fn a_path_up_the_simulators_list_is_caught() {
    let code = non_test_code(
        "use crate::scene::Scene;\nfn f() { crate::world::World::load(); }\n#[cfg(test)]\nmod tests { use crate::env::Simulator; }\n",
    );
    assert_eq!(
        crate_modules(&code),
        BTreeSet::from(["scene".to_string(), "world".to_string()])
    );
    let table = sim_module_table();
    let rank = |m: &str| table.iter().position(|row| row.iter().any(|r| r == m));
    assert!(rank("scene") < rank("world") && rank("world") < rank("env"));
}
