//! Errors said once, in words (issue 30): each message a user met, as it reads now. Every
//! error is one line, says each cause once, names the file, the line and the key, and never a
//! Rust type.

use super::binary::coevo;
use std::path::Path;

/// The one-line error of `coevo ARGS`, which must fail.
fn error_of(args: &[&str]) -> String {
    let out = coevo(args);
    assert!(!out.status.success(), "coevo {args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr).trim_end().to_string();
    assert_eq!(err.lines().count(), 1, "one line expected: {err}");
    err
}

fn run_with_config(dir: &Path, name: &str, toml: &str) -> String {
    let config = dir.join(name);
    std::fs::write(&config, toml).unwrap();
    let db = dir.join(format!("{name}.sqlite"));
    error_of(&[
        "run",
        "--preset",
        "smoke",
        "--config",
        config.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ])
}

/// How many times `needle` is in `haystack`.
fn times(haystack: &str, needle: &str) -> usize {
    haystack.matches(needle).count()
}

#[test]
fn configuration_errors_name_the_line_and_key_once_with_the_key_meant() {
    let dir = tempfile::tempdir().unwrap();
    // Was: `typo.toml: invalid configuration: unknown field `populaton`, expected one of ...:
    // invalid configuration: unknown field `populaton`, expected one of ...` (twice, no line).
    let e = run_with_config(dir.path(), "typo.toml", "seed = 3\npopulaton = 5\n");
    assert!(
        e.contains("typo.toml: invalid configuration: line 2: `populaton`: unknown key; did you mean `population`?"),
        "{e}"
    );
    assert_eq!(times(&e, "unknown key"), 1, "{e}");
    // A nested key: its table's path and its line.
    let e = run_with_config(dir.path(), "nested.toml", "[learning]\niteratons = 5\n");
    assert!(
        e.contains("line 2: `learning.iteratons`: unknown key; did you mean `iterations`?"),
        "{e}"
    );
    // Was: `invalid value: integer `-5`, expected usize in `learning.iterations`` (twice).
    let e = run_with_config(dir.path(), "neg.toml", "[learning]\niterations = -5\n");
    assert!(
        e.contains("line 2: `learning.iterations`: -5 is not a whole number of 0 or more"),
        "{e}"
    );
    assert!(!e.contains("usize"), "{e}");
    assert_eq!(times(&e, "-5"), 1, "{e}");
    // An unknown value of a named enum: the values, and the one meant.
    let e = run_with_config(dir.path(), "query.toml", "query = \"radnom\"\n");
    assert!(
        e.contains("line 1: `query`: `radnom` is not one of bfs, random; did you mean `random`?"),
        "{e}"
    );
    // Was: `population = 1 is out of range: 2..=100000` (a Rust range).
    let e = run_with_config(dir.path(), "range.toml", "population = 1\n");
    assert!(
        e.contains("population = 1: must be from 2 to 100000"),
        "{e}"
    );
    assert!(!e.contains("..="), "{e}");
    let e = run_with_config(dir.path(), "physics.toml", "[physics]\nfriction = -1.0\n");
    assert!(
        e.contains("physics.friction = -1: must be 0 or more"),
        "{e}"
    );
    // A syntax error: line and column, on one line.
    let e = run_with_config(dir.path(), "syntax.toml", "seed = 1\npopulation = \n");
    assert!(
        e.contains("syntax.toml: invalid configuration: line 2: column 14: "),
        "{e}"
    );
    // The coordinator's [dispatch] table too.
    let e = run_with_config(
        dir.path(),
        "dispatch.toml",
        "[dispatch]\nheartbeat_interval = 100\n",
    );
    assert!(
        e.contains("line 2: `dispatch.heartbeat_interval`: unknown key; did you mean `heartbeat_interval_ms`?"),
        "{e}"
    );
}

#[test]
fn a_missing_database_is_no_such_file_and_another_file_is_not_a_database() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.sqlite");
    let missing = missing.to_str().unwrap();
    // Was: `database nope.sqlite: Invalid path: nope.sqlite: Invalid path: nope.sqlite`.
    for args in [
        vec!["status", "--db", missing],
        vec!["export", "individuals", "--db", missing],
        vec!["report", "--db", missing, "--out", "unused"],
    ] {
        let e = error_of(&args);
        assert!(
            e.ends_with(&format!("database {missing}: no such file")),
            "{e}"
        );
        assert!(!e.contains("Invalid path"), "{e}");
        assert_eq!(times(&e, missing), 1, "{e}");
    }
    // In a directory that does not exist: said so, the path once.
    let nested = dir.path().join("nodir").join("x.sqlite");
    let nested = nested.to_str().unwrap();
    let e = error_of(&["status", "--db", nested]);
    assert!(e.contains("no such file (there is no directory "), "{e}");
    assert_eq!(times(&e, nested), 1, "{e}");
    // A new database in a directory that does not exist. Was: `nodir/x.sqlite: cannot lock
    // nodir/x.sqlite.lock (for the database nodir/x.sqlite): No such file or directory (os
    // error 2): No such file or directory (os error 2)`.
    let e = error_of(&["run", "--preset", "smoke", "--db", nested]);
    assert!(
        e.contains(&format!("database {nested}: there is no directory ")),
        "{e}"
    );
    assert_eq!(times(&e, nested), 1, "{e}");
    // Was: `text.txt already holds an experiment (continue it with --resume ...)`, and with
    // --resume `is not a coevo database`.
    let text = dir.path().join("notes.txt");
    std::fs::write(&text, "my notes\n").unwrap();
    let text = text.to_str().unwrap();
    for args in [
        vec!["run", "--preset", "smoke", "--db", text],
        vec!["run", "--resume", "--db", text],
    ] {
        let e = error_of(&args);
        assert!(
            e.contains(&format!("{text} is not a coevo database")),
            "{e}"
        );
        assert!(!e.contains("already holds an experiment"), "{e}");
    }
    assert_eq!(std::fs::read_to_string(text).unwrap(), "my notes\n");
}

#[test]
fn a_body_over_the_module_limit_and_a_study_of_no_runs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // A core and 10 bricks in a row: 11 modules, one over the default limit.
    let mut body = serde_json::json!({"type": "brick"});
    for _ in 0..9 {
        body = serde_json::json!({"type": "brick", "children": {"front": body}});
    }
    let body = serde_json::json!({"type": "core", "children": {"front": body}});
    let tree = dir.path().join("eleven.json");
    std::fs::write(&tree, body.to_string()).unwrap();
    let tree = tree.to_str().unwrap();
    // Was: `rel_size: 1.1` from `body measures` and a simulated robot from `eval` (exit 0).
    for args in [vec!["body", "measures", tree], vec!["eval", "--tree", tree]] {
        let e = error_of(&args);
        assert!(
            e.contains("the body has 11 modules, more than the limit of 10 (--max-modules)"),
            "{e}"
        );
    }
    // Within a limit raised to fit it, it is measured, and simulated.
    for args in [
        vec!["body", "measures", tree, "--max-modules", "11"],
        vec![
            "eval",
            "--tree",
            tree,
            "--max-modules",
            "11",
            "--sim-seconds",
            "1",
        ],
    ] {
        let out = coevo(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // Was: `coevo study --runs 0` succeeded with nothing to run.
    let db = dir.path().join("none.sqlite");
    let out = coevo(&[
        "study",
        "--preset",
        "smoke",
        "--runs",
        "0",
        "--db",
        db.to_str().unwrap(),
    ]);
    // A usage error (clap's, exit status 2) naming the flag.
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("'--runs <RUNS>'"), "{e}");
}
