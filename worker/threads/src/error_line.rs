//! How both binaries (`coevo` and `coevo-worker`) say an error: its causes on one line, each
//! once. An error that shows its source at the end of its own message would otherwise print it
//! twice, and a context that only named a file the cause names again would repeat the path.

/// The causes of an error, outermost first, on one line, each said once: a cause the line
/// already ends with is left out, and a cause that holds the whole line as a word of its own
/// (a context that only named the file the cause names) replaces it.
pub fn said_once(causes: impl Iterator<Item = String>) -> String {
    causes.fold(String::new(), |line, cause| match () {
        _ if line.is_empty() => cause,
        _ if line.ends_with(&cause) => line,
        _ if holds_word(&cause, &line) => cause,
        _ => format!("{line}: {cause}"),
    })
}

/// Whether `text` holds `word` with no letter, digit, `.`, `/`, `_` or `-` right before or
/// after it.
fn holds_word(text: &str, word: &str) -> bool {
    let inside = |c: Option<char>| c.is_some_and(|c| c.is_alphanumeric() || "./_-".contains(c));
    text.match_indices(word).any(|(at, _)| {
        !inside(text[..at].chars().next_back()) && !inside(text[at + word.len()..].chars().next())
    })
}

#[cfg(test)]
mod tests {
    use super::said_once;

    fn said(causes: &[&str]) -> String {
        said_once(causes.iter().map(|c| c.to_string()))
    }

    #[test]
    fn each_cause_is_said_once_and_no_context_is_lost() {
        // A source shown at the end of its error's own message.
        assert_eq!(
            said(&["database a.sqlite: Invalid path", "Invalid path"]),
            "database a.sqlite: Invalid path"
        );
        // A context that only named the file the cause names.
        assert_eq!(
            said(&["x/notes.txt", "x/notes.txt is not a coevo database"]),
            "x/notes.txt is not a coevo database"
        );
        // A context that is part of a word of the cause is kept.
        assert_eq!(
            said(&["config", "invalid configuration: line 1"]),
            "config: invalid configuration: line 1"
        );
        assert_eq!(said(&["a.toml", "b/a.toml: bad"]), "a.toml: b/a.toml: bad");
        // A short cause found elsewhere in the line is still said.
        assert_eq!(said(&["run 1 failed", "1"]), "run 1 failed: 1");
    }
}
