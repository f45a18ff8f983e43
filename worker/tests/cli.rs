//! The `coevo-worker` command line: help, the probe mode, and refusing to start without a
//! coordinator. (Building this test also builds the binary the integration harness runs.)

use std::process::Command;

fn worker(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_coevo-worker"))
        .args(args)
        .output()
        .expect("run coevo-worker")
}

#[test]
fn help_names_every_flag() {
    let out = worker(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--coordinator",
        "--threads",
        "--token-file",
        "--tls-ca",
        "--drain-timeout-secs",
        "--health-listen",
        "--check-health",
    ] {
        assert!(text.contains(flag), "{flag} missing from --help");
    }
}

#[test]
fn a_coordinator_is_required_and_the_probe_fails_without_a_worker() {
    let out = worker(&[]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--coordinator"));
    // Nothing listens on port 1: not healthy.
    let out = worker(&["--check-health", "127.0.0.1:1"]);
    assert_eq!(out.status.code(), Some(1));
    let out = worker(&["--coordinator", "not a url", "--threads", "1"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid coordinator address"));
}
