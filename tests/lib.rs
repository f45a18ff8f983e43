//! # coevo-tests: the integration harness
//!
//! Starts the real `coevo` coordinator and `coevo-worker` processes on loopback with a
//! temporary database, so tests can kill, stop and restart them; the tests are in `tests/`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The directory holding the workspace's binaries (built on first use if missing). `cargo test
/// --workspace` builds them before any test runs; with `cargo test -p coevo-tests` alone, run
/// `cargo build` first, or the binaries may be stale.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        // target/<profile>/deps/<test binary>
        let exe = std::env::current_exe().expect("test binary path");
        let dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("target directory")
            .to_path_buf();
        if !dir.join("coevo").exists() || !dir.join("coevo-worker").exists() {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let status = Command::new(cargo)
                .args([
                    "build",
                    "--bins",
                    "-p",
                    "coevo-coordinator",
                    "-p",
                    "coevo-worker",
                ])
                .status()
                .expect("cargo build");
            assert!(status.success(), "building the binaries failed");
        }
        dir
    })
}

/// A command for one of the binaries.
pub fn command(name: &str) -> Command {
    Command::new(bin_dir().join(name))
}

/// A free loopback port.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Runs `coevo` to completion.
pub fn coevo(args: &[&str]) -> Output {
    command("coevo").args(args).output().expect("run coevo")
}

/// The CSV export of a database ("" while it cannot be read).
pub fn export(db: &Path) -> String {
    let out = coevo(&["export", "individuals", "--db", &db.to_string_lossy()]);
    if out.status.success() {
        String::from_utf8_lossy(&out.stdout).into_owned()
    } else {
        String::new()
    }
}

/// Individuals stored in a database.
pub fn stored(db: &Path) -> usize {
    export(db).lines().count().saturating_sub(1)
}

/// The local smoke run with seed 7: the reference export.
pub fn local_reference(dir: &Path) -> String {
    let db = dir.join("local.sqlite");
    let out = coevo(&[
        "run",
        "--preset",
        "smoke",
        "--seed",
        "7",
        "--threads",
        "2",
        "--db",
        &db.to_string_lossy(),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    export(&db)
}

/// Starts a coordinator for the smoke run with seed 7 (or resumes `db`) on `port`, serving
/// only remote workers.
pub fn start_coordinator(db: &Path, port: u16, token: &Path, resume: bool) -> Child {
    let listen = format!("127.0.0.1:{port}");
    let db = db.to_string_lossy().into_owned();
    let token = token.to_string_lossy().into_owned();
    let mut args = vec![
        "run",
        "--listen",
        &listen,
        "--local-threads",
        "0",
        "--token-file",
        &token,
        "--db",
        &db,
        "--quiet",
    ];
    if resume {
        args.push("--resume");
    } else {
        args.extend(["--preset", "smoke", "--seed", "7"]);
    }
    command("coevo")
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the coordinator")
}

/// Starts a worker with one thread.
pub fn start_worker(port: u16, token: &Path) -> Child {
    command("coevo-worker")
        .args([
            "--coordinator",
            &format!("http://127.0.0.1:{port}"),
            "--threads",
            "1",
            "--token-file",
            &token.to_string_lossy(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start a worker")
}

/// Waits until `done()` or the timeout; returns whether it became true.
pub fn wait_until(timeout: Duration, mut done: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if done() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    done()
}

/// Waits for a child to exit, killing it past the timeout.
pub fn wait_exit(child: &mut Child, timeout: Duration) -> Option<std::process::ExitStatus> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    let _ = child.kill();
    let _ = child.wait();
    None
}

/// Sends SIGTERM to a child.
pub fn terminate(child: &Child) {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
}

/// Writes the token file.
pub fn token_file(dir: &Path, token: &str) -> PathBuf {
    let p = dir.join(format!("token-{token}"));
    std::fs::write(&p, token).expect("token file");
    p
}
