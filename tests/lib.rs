//! # coevo-tests: the integration harness
//!
//! Starts the real `coevo` coordinator and `coevo-worker` processes on loopback with a
//! temporary database, so tests can kill, stop and restart them; the tests are in `tests/`.
//!
//! [`fault_proxy`] puts a fault-injecting TCP proxy (delays, clean drops, resets on a seeded
//! schedule) between a client and a loopback server; [`raw_client`] speaks the protocol by
//! hand, for the tests of what the coordinator refuses.

pub mod fault_proxy;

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
                .args(["build", "--bins", "-p", "coevo-cli", "-p", "coevo-worker"])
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

/// `coevo status --db DB --json`, parsed (it must succeed).
pub fn status_json(db: &Path) -> serde_json::Value {
    let out = coevo(&["status", "--db", &db.to_string_lossy(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("coevo status --json prints JSON")
}

/// Runs `coevo ARGS --threads 2 --quiet --db DIR/NAME.sqlite` on this machine alone and
/// returns its export: a reference for the distributed runs.
pub fn local_export(dir: &Path, name: &str, args: &[&str]) -> String {
    let db = dir.join(format!("{name}.sqlite"));
    let db_text = db.to_string_lossy().into_owned();
    let mut all = args.to_vec();
    all.extend_from_slice(&["--threads", "2", "--quiet", "--db", &db_text]);
    let out = coevo(&all);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    export(&db)
}

/// [`local_export`] of `args`, computed once per build of `coevo`: the export is kept in
/// `target/<profile>/test-references/` under the binary's size and modification time and the
/// arguments (a `--config` file by its contents), so the tests (and test binaries) that
/// compare with the same local run run it once between them. A rebuilt binary has a new key
/// (and the old keys are removed), so a reference never outlives the code that made it; the
/// comparison itself is as strict as ever.
pub fn reference_export(args: &[&str]) -> String {
    use std::hash::{Hash, Hasher};
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let binary = bin_dir().join("coevo");
    let meta = std::fs::metadata(&binary).expect("the coevo binary");
    let modified = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    // The file name: the build's stamp, then the arguments (a configuration file by its
    // contents too), so that a new build can remove the references of the old ones.
    let mut stamp = std::collections::hash_map::DefaultHasher::new();
    (meta.len(), modified).hash(&mut stamp);
    let stamp = format!("{:016x}", stamp.finish());
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    args.hash(&mut hasher);
    for pair in args.windows(2).filter(|p| p[0] == "--config") {
        std::fs::read(pair[1]).unwrap_or_default().hash(&mut hasher);
    }
    let dir = bin_dir().join("test-references");
    let path = dir.join(format!("{stamp}-{:016x}.csv", hasher.finish()));
    if let Ok(text) = std::fs::read_to_string(&path) {
        return text;
    }
    let scratch = tempfile::tempdir().expect("a temporary directory");
    let text = local_export(scratch.path(), "reference", args);
    std::fs::create_dir_all(&dir).expect("the reference cache directory");
    for old in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
        let name = old.file_name().to_string_lossy().into_owned();
        if (name.ends_with(".csv") || name.ends_with(".part")) && !name.starts_with(&stamp) {
            let _ = std::fs::remove_file(old.path());
        }
    }
    // Written under a name of this process's own and renamed: another test process that
    // makes the same reference at the same time (it is the same text) cannot tear it.
    static PARTS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = PARTS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let part = dir.join(format!("{stamp}.{}.{n}.part", std::process::id()));
    std::fs::write(&part, &text).expect("write the reference");
    if std::fs::rename(&part, &path).is_err() {
        let _ = std::fs::remove_file(&part);
    }
    text
}

/// The local smoke run with seed 7: the reference export.
pub fn local_reference() -> String {
    reference_export(&["run", "--preset", "smoke", "--seed", "7"])
}

/// The local smoke study (`--runs 1`, seed 7; 8 runs): the reference export.
pub fn local_study_reference() -> String {
    reference_export(&["study", "--preset", "smoke", "--runs", "1", "--seed", "7"])
}

/// Where a child's stderr goes: `NAME.log` beside the database (read it with [`log_of`]).
fn log_file(dir: &Path, name: &str) -> Stdio {
    let f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join(format!("{name}.log")))
        .expect("log file");
    Stdio::from(f)
}

/// What a child wrote to its log so far.
pub fn log_of(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(format!("{name}.log"))).unwrap_or_default()
}

/// Starts `coevo ARGS` with stderr to `NAME.log` in `dir` (warnings and up logged).
pub fn spawn_coevo(dir: &Path, name: &str, args: &[String]) -> Child {
    command("coevo")
        .args(args)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(log_file(dir, name))
        .spawn()
        .expect("start coevo")
}

/// Starts `coevo COMMAND` (e.g. `run --preset smoke --seed 7`, or `--resume`) serving only
/// remote workers on loopback `port` with `token`, writing `db`; `extra` flags are appended
/// (and `--linger-secs 3` unless they name it).
/// Its log is `coordinator.log` beside `db`.
pub fn start_serving(
    command: &[&str],
    db: &Path,
    port: u16,
    token: &Path,
    extra: &[&str],
) -> Child {
    let mut args: Vec<String> = command.iter().map(|s| s.to_string()).collect();
    let listen = format!("127.0.0.1:{port}");
    let token = token.to_string_lossy();
    let db_text = db.to_string_lossy();
    args.extend(
        [
            "--listen",
            &listen,
            "--local-threads",
            "0",
            "--token-file",
            &token,
            "--db",
            &db_text,
            "--quiet",
        ]
        .map(String::from),
    );
    args.extend(extra.iter().map(|s| s.to_string()));
    // A finished study waits up to --linger-secs (120 s) for workers lost near its end: the
    // tests that kill workers would wait for them too. 3 s unless a test says otherwise.
    if !extra.contains(&"--linger-secs") {
        args.extend(["--linger-secs", "3"].map(String::from));
    }
    spawn_coevo(db.parent().expect("a directory"), "coordinator", &args)
}

/// Starts a coordinator for the smoke run with seed 7 (or resumes `db`) on `port`, serving
/// only remote workers; `extra` flags are appended.
pub fn start_coordinator_with(
    db: &Path,
    port: u16,
    token: &Path,
    resume: bool,
    extra: &[&str],
) -> Child {
    let command: &[&str] = if resume {
        &["run", "--resume"]
    } else {
        &["run", "--preset", "smoke", "--seed", "7"]
    };
    start_serving(command, db, port, token, extra)
}

/// [`start_coordinator_with`] without extra flags.
pub fn start_coordinator(db: &Path, port: u16, token: &Path, resume: bool) -> Child {
    start_coordinator_with(db, port, token, resume, &[])
}

/// Starts a worker with `threads` threads dialling `url`, its log `NAME.log` in `dir`.
pub fn start_worker_at(dir: &Path, name: &str, url: &str, token: &Path, threads: u32) -> Child {
    start_worker_with(dir, name, url, token, threads, &[])
}

/// [`start_worker_at`] with `extra` flags.
pub fn start_worker_with(
    dir: &Path,
    name: &str,
    url: &str,
    token: &Path,
    threads: u32,
    extra: &[&str],
) -> Child {
    command("coevo-worker")
        .args([
            "--coordinator",
            url,
            "--threads",
            &threads.to_string(),
            "--token-file",
            &token.to_string_lossy(),
            "--name",
            name,
        ])
        .args(extra)
        .env("RUST_LOG", "warn,coevo_worker=info") // warnings, and each result reported with its slot
        .stdout(Stdio::null())
        .stderr(log_file(dir, name))
        .spawn()
        .expect("start a worker")
}

/// Starts a worker with one thread on the loopback coordinator at `port` (its log in the
/// token's directory).
pub fn start_worker(port: u16, token: &Path) -> Child {
    let dir = token.parent().expect("a directory");
    static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let name = format!(
        "worker-{}",
        NEXT.fetch_add(1, std::sync::atomic::Ordering::SeqCst)
    );
    start_worker_at(dir, &name, &format!("http://127.0.0.1:{port}"), token, 1)
}

/// Sends `signal` (e.g. "-STOP") to a child.
pub fn signal(child: &Child, signal: &str) {
    let _ = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status();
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
    signal(child, "-TERM");
}

/// Writes the token file.
pub fn token_file(dir: &Path, token: &str) -> PathBuf {
    let p = dir.join(format!("token-{token}"));
    std::fs::write(&p, token).expect("token file");
    p
}

/// The Python of a virtual environment with `requirement` (a pip requirement such as
/// `mujoco==2.3.7`) installed from the package registry, made on first use and kept in
/// `target/python/NAME` so reruns are fast. Panics (the test fails, it never skips) naming
/// what could not be done: no `python3`, or pip could not install from the registry.
pub fn python_venv(name: &str, requirement: &str) -> PathBuf {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let target = bin_dir().parent().expect("target directory");
    let venv = target.join("python").join(name);
    let python = venv.join("bin").join("python");
    let marker = venv.join("coevo-installed.txt");
    if std::fs::read_to_string(&marker).is_ok_and(|m| m == requirement) && python.exists() {
        return python;
    }
    let _ = std::fs::remove_dir_all(&venv);
    let made = Command::new("python3")
        .args(["-m", "venv"])
        .arg(&venv)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 to make a venv for {requirement}: {e}"));
    assert!(
        made.status.success(),
        "python3 -m venv {} failed: {}",
        venv.display(),
        String::from_utf8_lossy(&made.stderr)
    );
    let pip = Command::new(&python)
        .args([
            "-m",
            "pip",
            "install",
            "--disable-pip-version-check",
            "--quiet",
            requirement,
        ])
        .output()
        .unwrap_or_else(|e| panic!("cannot run pip in {}: {e}", venv.display()));
    assert!(
        pip.status.success(),
        "cannot install {requirement} from the package registry (is PyPI reachable?): {}",
        String::from_utf8_lossy(&pip.stderr)
    );
    std::fs::write(&marker, requirement).expect("venv marker");
    python
}

/// A raw gRPC client of the coordinator's protocol, for fake workers and protocol probes.
pub mod raw_client {
    use coevo_proto::v1::coordinator_client::CoordinatorClient;
    use std::time::Duration;
    use tonic::transport::Channel;

    /// The client, with its token on every call.
    pub type Client =
        CoordinatorClient<tonic::service::interceptor::InterceptedService<Channel, Token>>;

    /// Sends `Bearer TOKEN`.
    #[derive(Clone)]
    pub struct Token(pub &'static str);

    impl tonic::service::Interceptor for Token {
        fn call(
            &mut self,
            mut req: tonic::Request<()>,
        ) -> Result<tonic::Request<()>, tonic::Status> {
            req.metadata_mut().insert(
                "authorization",
                format!("Bearer {}", self.0).parse().expect("ascii"),
            );
            Ok(req)
        }
    }

    /// Connects to the coordinator on loopback `port` with `token` (retrying while it starts).
    pub async fn client(port: u16, token: &'static str) -> Client {
        for _ in 0..400 {
            if let Ok(ch) = Channel::from_shared(format!("http://127.0.0.1:{port}"))
                .expect("a url")
                .connect()
                .await
            {
                return CoordinatorClient::with_interceptor(ch, Token(token))
                    .max_encoding_message_size(64 * 1024 * 1024)
                    .max_decoding_message_size(64 * 1024 * 1024);
            }
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
        panic!("the coordinator does not answer");
    }

    /// A fake worker: a registered raw client.
    pub struct FakeWorker {
        /// Its client.
        pub client: Client,
        /// Its worker id.
        pub id: String,
    }

    impl FakeWorker {
        /// Registers as the process `name` with `slots` at the coordinator on loopback `port`.
        pub async fn join(port: u16, token: &'static str, name: &str, slots: u32) -> FakeWorker {
            let mut client = client(port, token).await;
            let id = client
                .register(register(name, slots))
                .await
                .expect("registered")
                .into_inner()
                .worker_id;
            FakeWorker { client, id }
        }

        /// One long poll for up to `n` jobs (waiting up to `wait_ms`).
        pub async fn fetch(
            &mut self,
            n: u32,
            wait_ms: u32,
        ) -> Result<coevo_proto::v1::FetchJobsResponse, tonic::Status> {
            self.client
                .fetch_jobs(coevo_proto::v1::FetchJobsRequest {
                    worker_id: self.id.clone(),
                    free_slots: n,
                    wait_ms,
                })
                .await
                .map(tonic::Response::into_inner)
        }

        /// Leases until it holds `n` jobs.
        pub async fn fetch_exactly(&mut self, n: usize) -> Vec<coevo_proto::v1::LeasedJob> {
            let mut leased = Vec::new();
            while leased.len() < n {
                let got = self
                    .fetch((n - leased.len()) as u32, 5000)
                    .await
                    .expect("a fetch");
                leased.extend(got.jobs);
            }
            leased
        }
    }

    /// A registration of this build's versions, the process named by `name` alone (another
    /// name: another worker process).
    pub fn register(name: &str, slots: u32) -> coevo_proto::v1::RegisterRequest {
        coevo_proto::v1::RegisterRequest {
            instance: name.into(),
            stays: false,
            worker_name: name.into(),
            slots,
            protocol_version: coevo_proto::PROTOCOL_VERSION,
            science_version: coevo_common::SCIENCE_VERSION,
        }
    }
}
