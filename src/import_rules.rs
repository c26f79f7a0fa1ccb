//! The module map's import rules (`docs/architecture.md`), checked over every `crate::` path in
//! the library's sources: data flows one way, from the task's vocabulary up to the panel, and
//! ground truth reaches the agent's side only through the components named *privileged*.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Each module and the modules it may use, lowest layer first. A module may use only modules
/// listed before it, so the list is also the one-way order of the data flow.
const LAYERS: &[(&str, &[&str])] = &[
    ("text", &[]),
    ("geometry", &[]),
    ("task", &["text", "geometry"]),
    ("rng", &[]),
    ("cache_dir", &[]),
    ("http", &[]),
    ("observation", &["geometry"]),
    ("sim", &["task", "geometry", "rng", "observation"]),
    ("attributes", &["task", "cache_dir", "http"]),
    ("models", &["text", "attributes", "cache_dir", "http"]),
    (
        "perception",
        &[
            "task",
            "geometry",
            "rng",
            "observation",
            "attributes",
            "models",
        ],
    ),
    (
        "mapping",
        &["task", "geometry", "observation", "perception"],
    ),
    ("planning", &["geometry", "rng", "observation", "mapping"]),
    (
        "config",
        &["task", "attributes", "perception", "mapping", "planning"],
    ),
    (
        "agent",
        &[
            "task",
            "geometry",
            "rng",
            "observation",
            "attributes",
            "perception",
            "mapping",
            "planning",
            "config",
        ],
    ),
    (
        "eval",
        &[
            "task",
            "geometry",
            "rng",
            "observation",
            "sim",
            "attributes",
            "perception",
            "mapping",
            "planning",
            "config",
            "agent",
        ],
    ),
    (
        "viz",
        &[
            "task",
            "geometry",
            "observation",
            "sim",
            "perception",
            "mapping",
            "planning",
            "config",
            "agent",
            "eval",
        ],
    ),
    (
        "ui",
        &[
            "task",
            "geometry",
            "observation",
            "sim",
            "attributes",
            "perception",
            "mapping",
            "planning",
            "config",
            "agent",
            "eval",
            "viz",
        ],
    ),
];

/// The simulator's ground truth on the agent's side: only these files, and only these paths.
/// `FrameTruth` is the frame's ground truth that the runner hands to privileged components; it
/// and the labels it holds live in `task::truth`, below the simulator, so that the privileged
/// components need not depend on the simulator. The compiler cannot tell a privileged file from
/// a zero-shot one: this list does.
const PRIVILEGED: &[(&str, &str)] = &[
    // The routing type: ground truth passes through, to privileged scorers only.
    ("perception/scorer.rs", "task::truth::FrameTruth"),
    ("agent/mod.rs", "task::truth::FrameTruth"),
    // The privileged oracle scorer and detector read labels and instances.
    ("perception/oracle.rs", "task::truth::FrameTruth"),
    ("perception/oracle.rs", "task::truth::PartKind"),
    ("agent/detector.rs", "task::truth::FrameTruth"),
    ("agent/detector.rs", "task::truth::InstanceId"),
];

/// The layers on the agent's side, which may name ground truth only in [`PRIVILEGED`] files.
const AGENT_SIDE: &[&str] = &[
    "attributes",
    "models",
    "perception",
    "mapping",
    "planning",
    "config",
    "agent",
];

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
    out
}

/// The `crate::…` paths a file's non-test code names (`use` lines, braces expanded one level,
/// and inline paths), without comments.
fn crate_paths(text: &str) -> BTreeSet<String> {
    let code = text.split("#[cfg(test)]").next().unwrap_or_default();
    let mut paths = BTreeSet::new();
    let mut statement = String::new();
    for line in code.lines() {
        let line = line.split("//").next().unwrap_or_default();
        statement.push_str(line.trim());
        statement.push(' ');
        if !line.contains(';') && !line.contains('{') && !line.contains('}') {
            continue;
        }
        let mut rest = statement.as_str();
        while let Some(i) = rest.find("crate::") {
            let after = &rest[i + "crate::".len()..];
            let end = after
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(after.len());
            let head = after[..end].trim_end_matches(':');
            if after[end..].starts_with('{') {
                // `crate::a::b::{C, d::E}`: one path per item.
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
        statement.clear();
    }
    paths
}

#[test]
fn modules_import_only_the_layers_below_them_and_ground_truth_only_where_privileged() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in sources(&src) {
        let relative = file
            .strip_prefix(&src)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        let module = relative
            .split('/')
            .next()
            .unwrap()
            .trim_end_matches(".rs")
            .to_string();
        if matches!(
            module.as_str(),
            "lib" | "main" | "cli" | "import_rules" | "fuzz"
        ) || relative.ends_with("/tests.rs")
        {
            continue;
        }
        let Some((_, allowed)) = LAYERS.iter().find(|(m, _)| *m == module) else {
            broken.push(format!("{relative}: module '{module}' is not in LAYERS"));
            continue;
        };
        let text = std::fs::read_to_string(&file).unwrap();
        for path in crate_paths(&text) {
            checked += 1;
            let target = path.split("::").next().unwrap_or_default();
            if target == module || target == "Observation" || target == "Action" {
                continue;
            }
            let privileged = PRIVILEGED
                .iter()
                .any(|(f, p)| *f == relative && path.starts_with(p));
            if path.starts_with("task::truth") && AGENT_SIDE.contains(&module.as_str()) {
                if !privileged {
                    broken.push(format!("{relative}: crate::{path} (ground truth)"));
                }
                continue;
            }
            if !allowed.contains(&target) {
                broken.push(format!("{relative}: crate::{path}"));
            }
        }
    }
    assert!(
        checked > 200,
        "only {checked} paths found: is the parser broken?"
    );
    assert!(
        broken.is_empty(),
        "imports against the rules:\n{}",
        broken.join("\n")
    );
}

#[test]
fn layers_only_name_modules_listed_before_them() {
    for (i, (module, allowed)) in LAYERS.iter().enumerate() {
        for a in *allowed {
            assert!(
                LAYERS[..i].iter().any(|(m, _)| m == a),
                "{module} may use {a}, which is not below it"
            );
        }
    }
}

#[test]
fn the_path_parser_reads_use_lines_braces_and_inline_paths() {
    let text = "use crate::a::{B, c::D as E};\n// use crate::comment;\nfn f() { crate::g::h(); }\nuse crate::x::Y;\n#[cfg(test)]\nuse crate::t::T;\n";
    let paths: Vec<String> = crate_paths(text).into_iter().collect();
    assert_eq!(paths, ["a::B", "a::c::D", "g::h", "x::Y"]);
}
