//! A TOML file's error said for a person: the line and the key, and what is wrong in words,
//! with "did you mean" for an unknown key or value (the nearest by edit distance). The toml
//! crate says `invalid value: integer `-5`, expected usize` on one line and the key on the next;
//! these become one line such as ``line 2: `learning.iterations`: -5 is not a whole number of
//! 0 or more``.

use std::fmt;

/// Where a TOML file is wrong, and how.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// The line (1-based), when it can be found.
    pub line: Option<usize>,
    /// The key (dotted path), when the error names one.
    pub key: Option<String>,
    /// What is wrong, in words.
    pub what: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(line) = self.line {
            write!(f, "line {line}: ")?;
        }
        if let Some(key) = &self.key {
            write!(f, "`{key}`: ")?;
        }
        f.write_str(&self.what)
    }
}

/// A syntax error of `text` (the toml crate's span made a line and column).
pub fn syntax(e: &toml::de::Error, text: &str) -> Problem {
    let at = e.span().map(|s| position(text, s.start));
    Problem {
        line: at.map(|(line, _)| line),
        key: None,
        what: match at {
            Some((_, column)) => format!("column {column}: {}", e.message().trim()),
            None => e.message().trim().to_string(),
        },
    }
}

/// An error deserializing a parsed table: the key from the error's `in `path`` line, the
/// problem in words, the line looked up in `text` (the file) when there is one.
pub fn value(e: &toml::de::Error, text: Option<&str>) -> Problem {
    let full = e.to_string();
    let (message, path) = match full.trim().rsplit_once("\nin `") {
        Some((m, p)) => (
            m.trim().to_string(),
            Some(p.trim_end_matches('`').to_string()),
        ),
        None => (full.trim().to_string(), None),
    };
    let join = |k: &str| match &path {
        Some(p) => format!("{p}.{k}"),
        None => k.to_string(),
    };
    let (key, what) = if let Some((unknown, expected)) = unknown(&message, "unknown field `") {
        let key = join(&unknown);
        let what = match nearest(&unknown, &expected) {
            Some(near) => format!(
                "unknown key; did you mean `{near}`? (the keys here: {})",
                expected.join(", ")
            ),
            None => format!("unknown key (the keys here: {})", expected.join(", ")),
        };
        (Some(key), what)
    } else if let Some((unknown, expected)) = unknown(&message, "unknown variant `") {
        let what = match nearest(&unknown, &expected) {
            Some(near) => format!(
                "`{unknown}` is not one of {}; did you mean `{near}`?",
                expected.join(", ")
            ),
            None => format!("`{unknown}` is not one of {}", expected.join(", ")),
        };
        (path.clone(), what)
    } else {
        (path.clone(), in_words(&message))
    };
    Problem {
        line: text.zip(key.as_deref()).and_then(|(t, k)| line_of(t, k)),
        key,
        what,
    }
}

/// `unknown field `x`, expected one of `a`, `b`` (or `expected `a` or `b``, `expected `a``,
/// `there are no fields`): the unknown name and the expected ones.
fn unknown(message: &str, lead: &str) -> Option<(String, Vec<String>)> {
    let rest = message.strip_prefix(lead)?;
    let (name, rest) = rest.split_once('`')?;
    let expected = rest
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect();
    Some((name.to_string(), expected))
}

/// The name of `candidates` nearest to `word`, when it is near (at most a third of its
/// letters, at least 1, differ).
fn nearest<'a>(word: &str, candidates: &'a [String]) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(1);
    candidates
        .iter()
        .map(|c| (edit_distance(word, c), c.as_str()))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// Levenshtein distance.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1)
                .min(row[j] + 1)
                .min(diagonal + usize::from(ca != *cb));
            diagonal = above;
        }
    }
    row[b.len()]
}

/// serde's `invalid value: integer `-5`, expected usize` and `invalid type: string "x",
/// expected f64` as `-5 is not a whole number of 0 or more`, `"x" is not a number`.
fn in_words(message: &str) -> String {
    let found_expected = message
        .strip_prefix("invalid value: ")
        .or_else(|| message.strip_prefix("invalid type: "))
        .and_then(|m| m.rsplit_once(", expected "));
    let Some((found, expected)) = found_expected else {
        return message.to_string();
    };
    // `integer `-5``, `floating point `1.5``, `string "x"`, `boolean `true``.
    let value = match found.split_once(['`', '"']) {
        Some((_, v)) => {
            let quote = if found.contains('"') { "\"" } else { "" };
            format!("{quote}{}{quote}", v.trim_end_matches(['`', '"']))
        }
        None => found.to_string(),
    };
    let value = match value.as_str() {
        "map" => "a table".to_string(),
        "sequence" => "an array".to_string(),
        "unit variant" => "this value".to_string(),
        _ => value,
    };
    let words = match expected {
        "usize" | "u64" | "u32" | "u16" | "u8" => "a whole number of 0 or more",
        "a sequence" => "an array",
        "string only" => "one of the names (a quoted string)",
        other if other.starts_with("struct ") => "a table",
        "i64" | "i32" | "isize" => "a whole number",
        "f64" | "f32" => "a number",
        "bool" | "a boolean" => "true or false",
        "a string" | "string" => "a quoted string",
        other => other,
    };
    let range = match expected {
        "u32" => " (at most 4294967295)",
        "u16" => " (at most 65535)",
        "u8" => " (at most 255)",
        _ => "",
    };
    format!("{value} is not {words}{range}")
}

/// The line (1-based) of `text` where the dotted `key` is set or its table opened: a
/// `[table]` header, then `name = ...` lines (dotted names and quoted keys as written simply).
pub fn line_of(text: &str, key: &str) -> Option<usize> {
    let mut table = String::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if let Some(header) = line.strip_prefix('[') {
            let name = header
                .trim_start_matches('[')
                .split(']')
                .next()
                .unwrap_or("");
            table = clean(name);
            if table == key {
                return Some(i + 1);
            }
            continue;
        }
        let Some((name, _)) = line.split_once('=') else {
            continue;
        };
        if name.trim_start().starts_with('#') {
            continue;
        }
        let name = clean(name);
        let full = if table.is_empty() {
            name
        } else {
            format!("{table}.{name}")
        };
        if full == key || key.starts_with(&format!("{full}.")) {
            return Some(i + 1);
        }
    }
    None
}

/// A key as written (`a . "b"`) as a dotted path (`a.b`).
fn clean(name: &str) -> String {
    name.split('.')
        .map(|part| part.trim().trim_matches('"').trim_matches('\''))
        .collect::<Vec<_>>()
        .join(".")
}

/// The line (1-based) and column (1-based, in characters) of byte `offset` of `text`.
fn position(text: &str, offset: usize) -> (usize, usize) {
    let mut end = offset.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Learning {
        population: usize,
        iterations: usize,
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct File {
        #[serde(default)]
        population: usize,
        learning: Option<Learning>,
    }

    fn problem(text: &str) -> String {
        let table: toml::Table = toml::from_str(text).unwrap();
        let e = toml::Value::Table(table).try_into::<File>().unwrap_err();
        value(&e, Some(text)).to_string()
    }

    #[test]
    fn an_unknown_key_is_named_with_its_line_and_the_nearest_key() {
        assert_eq!(
            problem("populaton = 5\n"),
            "line 1: `populaton`: unknown key; did you mean `population`? (the keys here: population, learning)"
        );
        assert_eq!(
            problem("# a study\n[learning]\npopulation = 4\niteratons = 5\n"),
            "line 4: `learning.iteratons`: unknown key; did you mean `iterations`? (the keys here: population, iterations)"
        );
        // Nothing near: no guess.
        assert_eq!(
            problem("colour = 1\n"),
            "line 1: `colour`: unknown key (the keys here: population, learning)"
        );
    }

    #[test]
    fn a_wrong_value_is_said_in_words_without_rust_types() {
        let text = "[learning]\npopulation = 4\niterations = -5\n";
        let said = problem(text);
        assert_eq!(
            said,
            "line 3: `learning.iterations`: -5 is not a whole number of 0 or more"
        );
        assert!(!said.contains("usize"));
        assert_eq!(
            problem("population = \"many\"\n"),
            "line 1: `population`: \"many\" is not a whole number of 0 or more"
        );
        // A table expected, and an array where a number was: TOML's words, no Rust names.
        assert_eq!(
            problem("learning = 5\n"),
            "line 1: `learning`: 5 is not a table"
        );
        assert_eq!(
            problem("population = [1]\n"),
            "line 1: `population`: an array is not a whole number of 0 or more"
        );
    }

    #[test]
    fn a_syntax_error_gives_its_line_and_column_on_one_line() {
        let text = "seed = 1\npopulation = \n";
        let e = toml::from_str::<toml::Table>(text).unwrap_err();
        let said = syntax(&e, text).to_string();
        assert!(said.starts_with("line 2: column 14: "), "{said}");
        assert!(!said.contains('\n'), "{said}");
    }

    #[test]
    fn edit_distance_and_the_nearest_name() {
        assert_eq!(edit_distance("populaton", "population"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        let names = ["bfs".to_string(), "random".to_string()];
        assert_eq!(nearest("radnom", &names), Some("random"));
        assert_eq!(nearest("dfs", &names), Some("bfs"));
        assert_eq!(nearest("xyzzy", &names), None);
    }
}
