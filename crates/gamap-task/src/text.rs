//! Outside text inside error sentences: an error is one line whatever the input held, so a
//! name with a newline or a control character in a file is shown escaped (`toke\nizer.json`),
//! as Rust's `{:?}` shows it, instead of breaking the sentence in two. Found by the fuzzer.

/// `s` with its control characters (newlines, tabs, NUL, ...) escaped, the rest unchanged.
pub fn one_line(s: &str) -> String {
    s.chars()
        .flat_map(|c| {
            let escaped: Vec<char> = if c.is_control() {
                c.escape_debug().collect()
            } else {
                vec![c]
            };
            escaped
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped_and_the_rest_kept() {
        assert_eq!(one_line("toke\nizer.json"), "toke\\nizer.json");
        assert_eq!(one_line("a\tb\r\u{0}c"), "a\\tb\\r\\0c");
        assert_eq!(one_line("tv monitor — écran"), "tv monitor — écran");
    }
}
