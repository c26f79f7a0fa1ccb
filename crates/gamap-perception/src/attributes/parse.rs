//! Turns an LLM's free-text answer into exactly N attribute names.
//!
//! Models answer the paper's prompts in many shapes: numbered or bulleted markdown lists with
//! bold names and descriptions, JSON (bare or fenced), comma-separated one-liners, plain lines,
//! sometimes after a `<think>` block. Each item keeps only its name ("**Backrest**: the upright
//! part" → "backrest"), lower-cased, without quotes or trailing punctuation; duplicates go.

use std::fmt;

/// Why an answer gives no N attributes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ParseError {
    /// The model declined to answer.
    Refusal {
        /// The start of the answer.
        excerpt: String,
    },
    /// A list, but shorter than asked.
    TooFew {
        /// Attributes asked for.
        want: usize,
        /// What was found.
        got: Vec<String>,
    },
    /// Nothing that looks like a list of names.
    NoList {
        /// The start of the answer.
        excerpt: String,
    },
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParseError::Refusal { excerpt } => write!(f, "is a refusal (\"{excerpt}\")"),
            ParseError::TooFew { want, got } => write!(
                f,
                "lists only {} of the {want} requested attributes ({})",
                got.len(),
                got.join(", ")
            ),
            ParseError::NoList { excerpt } => write!(f, "has no usable list (\"{excerpt}\")"),
        }
    }
}

impl std::error::Error for ParseError {}

/// The first `n` attribute names of `answer`.
pub fn parse_attributes(answer: &str, n: usize) -> Result<Vec<String>, ParseError> {
    let text = strip_think(answer);
    let structured = structured_items(&text);
    let raw = match structured {
        Some(items) if !items.is_empty() => items,
        _ => {
            if is_refusal(&text) {
                return Err(ParseError::Refusal {
                    excerpt: excerpt(&text),
                });
            }
            fallback_items(&text)
        }
    };
    let mut items: Vec<String> = Vec::new();
    for item in raw {
        let name = clean_item(&item);
        if !name.is_empty() && !items.contains(&name) {
            items.push(name);
        }
    }
    if items.len() >= n {
        items.truncate(n);
        Ok(items)
    } else if items.is_empty() {
        Err(if is_refusal(&text) {
            ParseError::Refusal {
                excerpt: excerpt(&text),
            }
        } else {
            ParseError::NoList {
                excerpt: excerpt(&text),
            }
        })
    } else {
        Err(ParseError::TooFew {
            want: n,
            got: items,
        })
    }
}

/// True when the answer reads as a refusal ("I'm sorry, but I can't …").
fn is_refusal(answer: &str) -> bool {
    const PHRASES: [&str; 17] = [
        "i'm sorry",
        "i am sorry",
        "sorry, but",
        "i cannot",
        "i can't",
        "i can not",
        "i'm unable",
        "i am unable",
        "i apologize",
        "i apologise",
        "as an ai",
        "i won't",
        "i will not",
        "cannot assist",
        "can't assist",
        "cannot help",
        "can't help",
    ];
    let head: String = answer
        .chars()
        .take(300)
        .collect::<String>()
        .to_lowercase()
        .replace('\u{2019}', "'");
    PHRASES.iter().any(|p| head.contains(p))
}

/// At most 120 characters of the answer on one line, for error messages.
pub fn excerpt(answer: &str) -> String {
    let flat = answer.split_whitespace().collect::<Vec<_>>().join(" ");
    if flat.chars().count() > 120 {
        format!("{}…", flat.chars().take(120).collect::<String>())
    } else {
        flat
    }
}

/// Drops reasoning models' `<think>…</think>` preamble.
fn strip_think(answer: &str) -> String {
    match (answer.find("<think>"), answer.find("</think>")) {
        (Some(a), Some(b)) if a < b => format!("{}{}", &answer[..a], &answer[b + 8..]),
        // An unclosed block is all thought and no answer.
        (Some(a), None) => answer[..a].to_string(),
        _ => answer.to_string(),
    }
}

/// Items of a JSON answer or a numbered / bulleted list; `None` when there is neither.
fn structured_items(text: &str) -> Option<Vec<String>> {
    // A fenced block: JSON inside is taken as JSON, anything else as the text to read.
    let (body, fenced) = match fenced_block(text) {
        Some(inner) => (inner, true),
        None => (text.to_string(), false),
    };
    if let Some(items) = json_items(&body) {
        return Some(items);
    }
    if let Some(items) = list_items(&body) {
        return Some(items);
    }
    if fenced {
        // A fence around plain lines: read them as lines.
        return Some(fallback_items(&body));
    }
    None
}

/// The content of the first ``` fence, without the language tag.
fn fenced_block(text: &str) -> Option<String> {
    let start = text.find("```")?;
    let after = &text[start + 3..];
    let newline = after.find('\n')?;
    let rest = &after[newline + 1..];
    let end = rest.find("```").unwrap_or(rest.len());
    Some(rest[..end].to_string())
}

/// Items of a JSON array or object found in `text`.
fn json_items(text: &str) -> Option<Vec<String>> {
    let t = text.trim();
    let mut candidates = vec![t.to_string()];
    for (open, close) in [('[', ']'), ('{', '}')] {
        if let (Some(a), Some(b)) = (t.find(open), t.rfind(close))
            && a < b
        {
            candidates.push(t[a..=b].to_string());
        }
    }
    candidates.iter().find_map(|c| {
        let value: serde_json::Value = serde_json::from_str(c).ok()?;
        let items = json_value_items(&value);
        (!items.is_empty()).then_some(items)
    })
}

const LABEL_KEYS: [&str; 8] = [
    "affordance",
    "attribute",
    "part",
    "feature",
    "geometric",
    "name",
    "label",
    "title",
];

fn json_value_items(value: &serde_json::Value) -> Vec<String> {
    use serde_json::Value;
    match value {
        Value::Array(elements) => elements
            .iter()
            .filter_map(|e| match e {
                Value::String(s) => Some(s.clone()),
                Value::Object(map) => LABEL_KEYS
                    .iter()
                    .find_map(|k| map.get(*k).and_then(Value::as_str))
                    .or_else(|| map.values().find_map(Value::as_str))
                    .map(str::to_string),
                _ => None,
            })
            .collect(),
        Value::Object(map) => {
            // A list under a telling key first ("affordances": [...]), then any list.
            let arrays: Vec<(&String, &Value)> = map.iter().filter(|(_, v)| v.is_array()).collect();
            if let Some((_, v)) = arrays
                .iter()
                .find(|(k, _)| LABEL_KEYS.iter().any(|l| k.to_lowercase().contains(l)))
                .or_else(|| arrays.first())
            {
                return json_value_items(v);
            }
            if map.len() == 1
                && let Some(inner @ Value::Object(_)) = map.values().next()
            {
                return json_value_items(inner);
            }
            if map.values().all(Value::is_string) {
                // {"1": "sitting"} or {"attribute_1": ...} name by value; {"Backrest": "a
                // description"} names by key.
                let generic = map.keys().all(|k| {
                    k.chars().any(|c| c.is_ascii_digit())
                        || LABEL_KEYS.iter().any(|l| k.to_lowercase().contains(l))
                });
                return if generic {
                    map.values()
                        .filter_map(Value::as_str)
                        .map(str::to_string)
                        .collect()
                } else {
                    map.keys().cloned().collect()
                };
            }
            Vec::new()
        }
        _ => Vec::new(),
    }
}

/// Items of numbered lines (preferred) or bulleted lines, at their shallowest indentation so
/// sub-bullets under a numbered item are not taken for items.
fn list_items(text: &str) -> Option<Vec<String>> {
    let mut numbered: Vec<(usize, String)> = Vec::new();
    let mut bullets: Vec<(usize, String)> = Vec::new();
    for line in text.lines() {
        let indent = line.len() - line.trim_start().len();
        let t = line.trim_start();
        let unmarked = t.trim_start_matches(['*', '_', '#', ' ']);
        if let Some((number, rest)) = numbered_marker(unmarked) {
            for item in split_inline_numbers(rest, number) {
                numbered.push((indent, item));
            }
        } else if let Some(rest) = bullet_marker(t) {
            bullets.push((indent, rest.to_string()));
        }
    }
    let chosen = if numbered.is_empty() {
        bullets
    } else {
        numbered
    };
    let shallowest = chosen.iter().map(|(i, _)| *i).min()?;
    Some(
        chosen
            .into_iter()
            .filter(|(i, _)| *i == shallowest)
            .map(|(_, s)| s)
            .collect(),
    )
}

/// `1.`, `1)`, `(1)`, `1:`, `1 -` at the start of `s`: the number and the rest of the line.
fn numbered_marker(s: &str) -> Option<(usize, &str)> {
    let (inner, paren) = match s.strip_prefix('(') {
        Some(rest) => (rest, true),
        None => (s, false),
    };
    let digits = inner.len() - inner.trim_start_matches(|c: char| c.is_ascii_digit()).len();
    if digits == 0 || digits > 3 {
        return None;
    }
    let number: usize = inner[..digits].parse().ok()?;
    let after = &inner[digits..];
    let rest = if paren {
        after.strip_prefix(')')?
    } else if let Some(r) = after.strip_prefix(['.', ')', ':']) {
        // "3.5 cm" is a number, not a marker.
        if r.starts_with(|c: char| c.is_ascii_digit()) {
            return None;
        }
        r
    } else {
        after.strip_prefix(" - ")?
    };
    if !(rest.is_empty() || rest.starts_with([' ', '\t', '*', '_'])) {
        return None;
    }
    Some((number, rest.trim()))
}

/// "Sitting 2. Resting 3. Working" after a "1." marker: one item per number.
fn split_inline_numbers(rest: &str, number: usize) -> Vec<String> {
    let mut items = Vec::new();
    let mut current = rest;
    let mut next = number + 1;
    loop {
        let marker = [format!(" {next}. "), format!(" {next}) ")]
            .into_iter()
            .filter_map(|m| current.find(&m).map(|p| (p, m.len())))
            .min();
        match marker {
            Some((pos, len)) => {
                items.push(current[..pos].to_string());
                current = &current[pos + len..];
                next += 1;
            }
            None => {
                items.push(current.to_string());
                return items;
            }
        }
    }
}

/// `- x`, `* x`, `• x`, `– x`, `+ x`: the rest of the line.
fn bullet_marker(t: &str) -> Option<&str> {
    let mut chars = t.chars();
    let first = chars.next()?;
    if !matches!(first, '-' | '*' | '•' | '–' | '+' | '·' | '▪' | '◦') {
        return None;
    }
    let rest = chars.as_str();
    rest.starts_with([' ', '\t']).then(|| rest.trim())
}

/// Lines and comma-separated one-liners, for answers without list markers.
fn fallback_items(text: &str) -> Vec<String> {
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.ends_with(':') && !is_chatter(l))
        .collect();
    match lines.as_slice() {
        [] => Vec::new(),
        [one] => {
            let body = match one.split_once(':') {
                Some((head, tail)) if is_label(head) && !tail.trim().is_empty() => tail,
                _ => one,
            };
            split_list(body)
        }
        many => many.iter().map(|l| l.to_string()).collect(),
    }
}

/// "sitting, resting, and working" → three items.
fn split_list(body: &str) -> Vec<String> {
    let mut parts: Vec<String> = body
        .split([',', ';'])
        .map(|p| p.trim().to_string())
        .filter(|p| !p.is_empty())
        .collect();
    if let Some(last) = parts.pop() {
        // "a, b and c": the last comma-free chunk may still join two items.
        let lower = last.to_lowercase();
        let joined = [" and ", " or "].iter().find_map(|sep| {
            lower
                .find(sep)
                .filter(|_| !parts.is_empty())
                .map(|p| (p, sep.len()))
        });
        match joined {
            Some((p, len)) => {
                parts.push(last[..p].to_string());
                parts.push(last[p + len..].to_string());
            }
            None => parts.push(last),
        }
    }
    parts
        .into_iter()
        .map(|p| {
            let l = p.to_lowercase();
            match ["and ", "or "].iter().find(|w| l.starts_with(**w)) {
                Some(w) => p[w.len()..].to_string(),
                None => p,
            }
        })
        .collect()
}

/// Polite filler lines that are not items.
fn is_chatter(line: &str) -> bool {
    const OPENERS: [&str; 11] = [
        "here ",
        "here's",
        "sure",
        "certainly",
        "of course",
        "okay",
        "absolutely",
        "these ",
        "this ",
        "i hope",
        "note:",
    ];
    let l = line.to_lowercase();
    OPENERS.iter().any(|o| l.starts_with(o))
}

/// A heading such as "Affordance attribute" or "Geometric part 2" rather than a name.
fn is_label(head: &str) -> bool {
    const WORDS: [&str; 11] = [
        "attribute",
        "affordance",
        "feature",
        "geometric",
        "characteristic",
        "answer",
        "here",
        "sure",
        "part ",
        "parts",
        "visual",
    ];
    let h = format!("{} ", head.to_lowercase().trim());
    WORDS.iter().any(|w| h.contains(w))
}

/// The name part of one item, lower-cased, without markup, quotes or trailing punctuation.
fn clean_item(item: &str) -> String {
    let mut s = strip_markup(item);
    s = name_part(&s);
    s = strip_markup(&s);
    // "Seat (the flat surface)" → "seat".
    if let Some(p) = s.find('(')
        && p > 0
    {
        s = s[..p].to_string();
    }
    let s = s
        .trim()
        .trim_end_matches(['.', ',', ';', ':', '!', '?'])
        .trim_start_matches(['-', '–', '—', '•', '.', ':'])
        .trim();
    let s = strip_markup(s);
    s.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_lowercase()
}

/// Removes bold/italic/code markers and surrounding quotes, repeatedly.
fn strip_markup(s: &str) -> String {
    let mut s = s.replace("**", "").replace("__", "").replace('`', "");
    loop {
        let t = s
            .trim()
            .trim_matches(['"', '\'', '“', '”', '‘', '’', '«', '»', '*', '_'])
            .trim()
            .to_string();
        if t == s {
            return s;
        }
        s = t;
    }
}

/// "Backrest: the upright part" → "Backrest"; "Affordance: Sitting" → "Sitting".
fn name_part(s: &str) -> String {
    for sep in [":", " - ", " – ", " — "] {
        if let Some((head, tail)) = s.split_once(sep) {
            let head = head.trim();
            let tail = tail.trim();
            if head.is_empty() {
                return name_part(tail);
            }
            if is_label(head) && !tail.is_empty() {
                return name_part(tail);
            }
            if head.split_whitespace().count() <= 6 {
                return head.to_string();
            }
            // A long head is a sentence that happens to contain the separator.
            return s.to_string();
        }
    }
    s.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(answer: &str, n: usize) -> Vec<String> {
        parse_attributes(answer, n).unwrap_or_else(|e| panic!("{e}\n--- answer:\n{answer}"))
    }

    #[test]
    fn gpt4_numbered_bold_names_with_descriptions() {
        let answer = "Certainly! Here are three geometric part visual features that are typically used to identify a chair:\n\n1. **Backrest**: A vertical or slightly reclined surface that supports the sitter's back.\n2. **Seat**: A flat, horizontal surface where a person sits, usually at knee height.\n3. **Legs**: Typically four vertical supports that elevate the seat off the ground.\n\nThese features together distinguish a chair from a stool or a bench.";
        assert_eq!(parse(answer, 3), ["backrest", "seat", "legs"]);
    }

    #[test]
    fn llama_numbered_with_bold_colon_inside_and_sub_bullets() {
        let answer = "Here are 3 geometric part visual features of a chair:\n\n1. **Seat:** The seat is the flat part.\n   - It is usually cushioned.\n   - It is horizontal.\n2. **Backrest:** Supports the back.\n   - Often slightly curved.\n3. **Four legs:** Hold the chair up.\n";
        assert_eq!(parse(answer, 3), ["seat", "backrest", "four legs"]);
    }

    #[test]
    fn numbers_in_parentheses_and_with_closing_paren() {
        assert_eq!(
            parse("(1) Sitting\n(2) Resting\n(3) Working", 3),
            ["sitting", "resting", "working"]
        );
        assert_eq!(
            parse(
                "1) Seat - flat surface\n2) Backrest – support\n3) Armrest — for arms",
                3
            ),
            ["seat", "backrest", "armrest"]
        );
        assert_eq!(
            parse("**1. Backrest**\n**2. Seat**", 2),
            ["backrest", "seat"]
        );
        assert_eq!(
            parse("### 1. Backrest\nText.\n### 2. Seat\nText.", 2),
            ["backrest", "seat"]
        );
    }

    #[test]
    fn bullets_of_every_kind() {
        assert_eq!(
            parse("- Sitting\n- Resting\n- Leaning", 2),
            ["sitting", "resting"]
        );
        assert_eq!(
            parse("* **Seat** (where you sit)\n* **Legs**", 2),
            ["seat", "legs"]
        );
        assert_eq!(parse("• Pillow\n• Mattress", 2), ["pillow", "mattress"]);
        // A horizontal rule and a bold line are not bullets.
        assert_eq!(
            parse("---\n**Parts**\n- leaf\n- stem\n---", 2),
            ["leaf", "stem"]
        );
    }

    #[test]
    fn json_bare_fenced_and_objects() {
        assert_eq!(
            parse(r#"["Backrest", "Seat", "Legs"]"#, 3),
            ["backrest", "seat", "legs"]
        );
        assert_eq!(parse("```json\n[\"sitting\"]\n```", 1), ["sitting"]);
        assert_eq!(
            parse(
                "Sure, here is the JSON:\n```json\n{\"affordances\": [\"Sitting\", \"Resting\"]}\n```",
                2
            ),
            ["sitting", "resting"]
        );
        assert_eq!(
            parse(
                r#"{"geometric_parts": [{"name": "Screen", "description": "flat"}, {"name": "Bezel"}]}"#,
                2
            ),
            ["screen", "bezel"]
        );
        assert_eq!(
            parse(r#"{"Backrest": "upright part", "Seat": "flat part"}"#, 2),
            ["backrest", "seat"]
        );
        assert_eq!(
            parse(r#"{"1": "sleeping", "2": "lying"}"#, 2),
            ["sleeping", "lying"]
        );
        assert_eq!(
            parse(r#"The parts are ["leaf", "stem", "pot"] as requested."#, 3),
            ["leaf", "stem", "pot"]
        );
    }

    #[test]
    fn comma_separated_one_liners() {
        assert_eq!(
            parse("Sitting, resting, and working.", 3),
            ["sitting", "resting", "working"]
        );
        assert_eq!(
            parse("Affordance attributes: sitting; resting", 2),
            ["sitting", "resting"]
        );
        assert_eq!(
            parse("Backrest, seat and legs", 3),
            ["backrest", "seat", "legs"]
        );
        assert_eq!(parse("\"Sitting.\"", 1), ["sitting"]);
    }

    #[test]
    fn qwen_plain_lines_and_single_answers() {
        assert_eq!(
            parse("Here are the attributes:\n\nSitting\nResting\nWorking\n", 3),
            ["sitting", "resting", "working"]
        );
        assert_eq!(parse("Affordance: Sitting", 1), ["sitting"]);
        assert_eq!(
            parse("Sitting: the chair's main purpose is to be sat on.", 1),
            ["sitting"]
        );
        assert_eq!(
            parse("Geometric part 1: Backrest\nGeometric part 2: Seat", 2),
            ["backrest", "seat"]
        );
    }

    #[test]
    fn reasoning_blocks_are_skipped() {
        let answer = "<think>\nThe user wants 1 affordance. 1. maybe lying? 2. sleeping\n</think>\n\n1. Sleeping";
        assert_eq!(parse(answer, 1), ["sleeping"]);
    }

    #[test]
    fn inline_numbers_split() {
        assert_eq!(
            parse("1. Sitting 2. Resting 3. Working", 3),
            ["sitting", "resting", "working"]
        );
    }

    #[test]
    fn more_than_asked_keeps_the_first_and_duplicates_go() {
        assert_eq!(
            parse("1. Seat\n2. seat.\n3. Legs\n4. Backrest\n5. Armrest", 3),
            ["seat", "legs", "backrest"]
        );
        // Decimal numbers inside items are not markers.
        assert_eq!(
            parse("1. Legs about 0.45 m tall\n2. Seat", 2),
            ["legs about 0.45 m tall", "seat"]
        );
    }

    #[test]
    fn fewer_than_asked_is_an_error_that_lists_what_was_found() {
        let err = parse_attributes("1. Seat\n2. Backrest", 3).unwrap_err();
        assert_eq!(
            err,
            ParseError::TooFew {
                want: 3,
                got: vec!["seat".into(), "backrest".into()]
            }
        );
        assert!(err.to_string().contains("2 of the 3"), "{err}");
        let err = parse_attributes("", 1).unwrap_err();
        assert!(matches!(err, ParseError::NoList { .. }), "{err:?}");
    }

    #[test]
    fn refusals_are_recognised() {
        for answer in [
            "I'm sorry, but I can't help with that request.",
            "I’m sorry, I cannot provide that.",
            "As an AI language model, I am unable to browse images.",
            "I apologize, but I won't answer this.",
        ] {
            let err = parse_attributes(answer, 1).unwrap_err();
            assert!(
                matches!(err, ParseError::Refusal { .. }),
                "{answer}: {err:?}"
            );
            assert!(err.to_string().starts_with("is a refusal"), "{err}");
        }
        // An apology followed by a real list is an answer.
        assert_eq!(
            parse("I'm sorry for the delay! Here you go:\n1. Sitting", 1),
            ["sitting"]
        );
    }

    #[test]
    fn excerpts_are_short_and_on_one_line() {
        let long = "word ".repeat(100);
        let e = excerpt(&long);
        assert!(e.chars().count() <= 121 && e.ends_with('…'), "{e}");
        assert_eq!(excerpt("a\n\n b"), "a b");
    }
}
