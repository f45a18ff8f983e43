//! The `coevo` binary as these tests run it: a command to spawn, a finished run's output, and
//! the standard output of a run that must succeed (its standard error in the failure message).

use std::process::{Command, Output};

/// A command for the `coevo` binary this test build made.
pub fn command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coevo"))
}

/// Runs `coevo ARGS` to the end.
pub fn coevo(args: &[&str]) -> Output {
    command().args(args).output().expect("run coevo")
}

/// Runs `coevo ARGS`, which must succeed, and returns its standard output.
pub fn run_ok(args: &[&str]) -> String {
    let out = coevo(args);
    assert!(
        out.status.success(),
        "coevo {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 on stdout")
}
