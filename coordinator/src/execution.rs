//! How an experiment command executes: its settings, validated once ([`ExecutionConfig`],
//! built from the command line with `TryFrom`, or directly by tests), the database it writes
//! ([`open_experiment`]), and [`run`], which drives every run of the database to its end on
//! this machine's threads and, with a listen address, on remote workers served over gRPC,
//! until done or until the shutdown future resolves (then it stops leasing, waits up to the
//! drain timeout for the jobs in flight, stores them and returns).

use crate::dispatch::auth::{self, AuthError};
use crate::dispatch::queue::PoisonRule;
use crate::dispatch::service::{self, TlsIdentity};
use crate::dispatch::{Dispatch, DispatchConfig, Lifecycle};
use crate::driver::{self, DriveSummary};
use crate::evaluator::{self, QueueEvaluator};
use crate::progress::Progress;
use coevo_experiment::config::{ConfigError, ConfigKeys, ExperimentConfig, Preset};
use coevo_experiment::toml_error;
use coevo_store::writer_lock::WriterLock;
use coevo_store::{JournalMode, Store, StoreError};
use coevo_threads::eval_fn::EvalFn;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long a coordinator whose study is complete serves at least, so that the workers
/// polling or reconnecting then are told (and exit).
const MIN_LINGER: Duration = Duration::from_secs(2);

/// Why an experiment could not be set up or run.
#[derive(Debug, thiserror::Error)]
pub enum ExecutionError {
    /// A setting is out of range or inconsistent.
    #[error("{0}")]
    Setting(String),
    /// The token, or serving without one.
    #[error(transparent)]
    Auth(#[from] AuthError),
    /// A file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The experiment configuration.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// The database.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The database is in use by another coordinator.
    #[error(transparent)]
    InUse(#[from] coevo_store::writer_lock::LockError),
    /// The listen address cannot be bound.
    #[error("cannot listen on {addr}: {source}")]
    Listen {
        /// The address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// The metrics endpoint.
    #[error(transparent)]
    Metrics(#[from] crate::telemetry::MetricsError),
    /// The async runtime or the server failed.
    #[error("the coordinator's server: {0}")]
    Server(String),
}

/// An experiment command's settings as given (flags, or the `[dispatch]` table of a
/// `--config` file), before validation; [`ExecutionConfig::try_from`] checks them. Plain data:
/// the binary fills it from its command line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExecutionFlags {
    /// Evaluation threads (None: every core).
    pub threads: Option<usize>,
    /// Print nothing but errors.
    pub quiet: bool,
    /// Serve remote workers on this address.
    pub listen: Option<String>,
    /// With a server: this machine's threads besides the workers (None: `threads`).
    pub local_threads: Option<usize>,
    /// The file holding the shared token.
    pub token_file: Option<PathBuf>,
    /// Serve a non-loopback address without a token.
    pub insecure: bool,
    /// How often workers heartbeat (ms).
    pub heartbeat_interval_ms: Option<u64>,
    /// When a lease or a silent worker is lost (ms).
    pub lease_timeout_ms: Option<u64>,
    /// Distinct workers a job may fail on before it is poison.
    pub poison_workers: Option<usize>,
    /// Failures in all before a job is poison.
    pub poison_failures: Option<usize>,
    /// Workers lost while holding a job before it is poison.
    pub poison_crashes: Option<usize>,
    /// How long a job failed by one worker alone waits for another (s).
    pub poison_wait_secs: Option<u64>,
    /// The job deadline (s; None: derived).
    pub job_timeout_secs: Option<u64>,
    /// How long a finished study waits for workers that may not have heard it (s).
    pub linger_secs: Option<u64>,
    /// At most this many connections open at once.
    pub max_connections: Option<usize>,
    /// How long a stop waits for the jobs in flight (s).
    pub drain_timeout_secs: Option<u64>,
    /// Serve Prometheus metrics at this address.
    pub metrics_listen: Option<String>,
    /// The database's journal.
    pub journal_mode: Option<JournalMode>,
    /// Serve over TLS with this certificate chain (PEM)...
    pub tls_cert: Option<PathBuf>,
    /// ... and this private key (PEM).
    pub tls_key: Option<PathBuf>,
}

/// The coordinator's `[dispatch]` settings in a `--config` TOML file (flags override them).
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DispatchFile {
    /// How often workers heartbeat (ms).
    pub heartbeat_interval_ms: Option<u64>,
    /// When a lease or a silent worker is lost (ms).
    pub lease_timeout_ms: Option<u64>,
    /// Distinct workers a job may fail on before it is poison.
    pub poison_workers: Option<usize>,
    /// Failures in all before a job is poison.
    pub poison_failures: Option<usize>,
    /// Workers lost while holding a job before it is poison.
    pub poison_crashes: Option<usize>,
    /// How long a job failed by one worker alone waits for another (s).
    pub poison_wait_secs: Option<u64>,
    /// How long a stop waits for the jobs in flight (s).
    pub drain_timeout_secs: Option<u64>,
    /// A lease held this long is taken back as a failed attempt (s; default derived).
    pub job_timeout_secs: Option<u64>,
    /// How long a finished study waits for workers that may not have heard it (s).
    pub linger_secs: Option<u64>,
    /// At most this many connections open at once.
    pub max_connections: Option<usize>,
}

impl DispatchFile {
    /// Splits a `--config` file into its `[dispatch]` table and the rest (the experiment
    /// configuration's keys; None when there are none).
    pub fn split(text: &str) -> Result<(DispatchFile, Option<ConfigKeys>), ExecutionError> {
        let mut value: toml::Table = toml::from_str(text)
            .map_err(|e| ConfigError::Parse(toml_error::syntax(&e, text).to_string()))?;
        let dispatch = match value.remove("dispatch") {
            None => DispatchFile::default(),
            Some(v) => v.try_into().map_err(|e: toml::de::Error| {
                let mut problem = toml_error::value(&e, None);
                problem.key = Some(match problem.key.take() {
                    Some(k) => format!("dispatch.{k}"),
                    None => "dispatch".to_string(),
                });
                problem.line = problem
                    .key
                    .as_deref()
                    .and_then(|k| toml_error::line_of(text, k));
                ExecutionError::Setting(problem.to_string())
            })?,
        };
        let rest = (!value.is_empty()).then(|| ConfigKeys {
            table: value,
            text: text.to_string(),
        });
        Ok((dispatch, rest))
    }

    /// Fills the settings not given on the command line.
    pub fn fill(&self, args: &mut ExecutionFlags) {
        args.heartbeat_interval_ms = args.heartbeat_interval_ms.or(self.heartbeat_interval_ms);
        args.lease_timeout_ms = args.lease_timeout_ms.or(self.lease_timeout_ms);
        args.poison_workers = args.poison_workers.or(self.poison_workers);
        args.poison_failures = args.poison_failures.or(self.poison_failures);
        args.poison_crashes = args.poison_crashes.or(self.poison_crashes);
        args.poison_wait_secs = args.poison_wait_secs.or(self.poison_wait_secs);
        args.drain_timeout_secs = args.drain_timeout_secs.or(self.drain_timeout_secs);
        args.job_timeout_secs = args.job_timeout_secs.or(self.job_timeout_secs);
        args.linger_secs = args.linger_secs.or(self.linger_secs);
        args.max_connections = args.max_connections.or(self.max_connections);
    }
}

/// Serving remote workers.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Where to listen.
    pub listen: SocketAddr,
    /// The shared token (None: none required; only on loopback unless `insecure`).
    pub token: Option<String>,
    /// Serve over TLS with this identity.
    pub tls: Option<TlsIdentity>,
    /// At most this many connections open at once (`--max-connections`).
    pub max_connections: usize,
}

/// Everything an experiment command needs to execute, validated.
#[derive(Debug, Clone)]
pub struct ExecutionConfig {
    /// Evaluation threads of this machine.
    pub local_threads: usize,
    /// Serve remote workers, or not.
    pub server: Option<ServerConfig>,
    /// Leases, heartbeats and the poison rule.
    pub dispatch: DispatchConfig,
    /// How long a stop waits for the jobs in flight.
    pub drain_timeout: Duration,
    /// Print nothing but errors.
    pub quiet: bool,
    /// Serve Prometheus metrics here.
    pub metrics_listen: Option<SocketAddr>,
    /// The database's journal (None: WAL for a new database, a resumed one keeps its own).
    pub journal_mode: Option<JournalMode>,
}

impl ExecutionConfig {
    /// `threads` threads of this machine, no server, default settings.
    pub fn local(threads: usize) -> ExecutionConfig {
        ExecutionConfig {
            local_threads: threads.max(1),
            server: None,
            dispatch: DispatchConfig::default(),
            drain_timeout: Duration::from_secs(60),
            quiet: true,
            journal_mode: None,
            metrics_listen: None,
        }
    }
}

impl TryFrom<&ExecutionFlags> for ExecutionConfig {
    type Error = ExecutionError;

    fn try_from(a: &ExecutionFlags) -> Result<ExecutionConfig, ExecutionError> {
        let defaults = DispatchConfig::default();
        let dispatch = DispatchConfig {
            heartbeat_interval: a
                .heartbeat_interval_ms
                .map_or(defaults.heartbeat_interval, Duration::from_millis),
            lease_timeout: a
                .lease_timeout_ms
                .map_or(defaults.lease_timeout, Duration::from_millis),
            poison: PoisonRule {
                workers: a.poison_workers.unwrap_or(defaults.poison.workers),
                failures: a.poison_failures.unwrap_or(defaults.poison.failures),
                crashes: a.poison_crashes.unwrap_or(defaults.poison.crashes),
                wait: a
                    .poison_wait_secs
                    .map_or(defaults.poison.wait, Duration::from_secs),
            },
            job_timeout: a.job_timeout_secs.map(Duration::from_secs),
            linger: a.linger_secs.map_or(defaults.linger, Duration::from_secs),
        };
        dispatch.validate().map_err(ExecutionError::Setting)?;
        let drain = a.drain_timeout_secs.unwrap_or(60);
        if drain > 86_400 {
            return Err(ExecutionError::Setting(format!(
                "drain_timeout_secs = {drain} must be at most 86400"
            )));
        }
        let threads = a.threads.unwrap_or_else(evaluator::available_threads);
        if threads == 0 || threads > 4096 {
            return Err(ExecutionError::Setting(format!(
                "--threads {threads} must be from 1 to 4096"
            )));
        }
        let token = a.token_file.as_deref().map(auth::read_token).transpose()?;
        let server = match &a.listen {
            None => None,
            Some(addr) => {
                let listen = addr
                    .to_socket_addrs()
                    .ok()
                    .and_then(|mut it| it.next())
                    .ok_or_else(|| {
                        ExecutionError::Setting(format!(
                            "--listen {addr} is not an address (e.g. 0.0.0.0:50051)"
                        ))
                    })?;
                auth::check_exposure(listen, token.as_deref(), a.insecure)?;
                let read = |p: &Path| {
                    std::fs::read(p).map_err(|source| ExecutionError::Read {
                        path: p.to_path_buf(),
                        source,
                    })
                };
                let tls = match (&a.tls_cert, &a.tls_key) {
                    (Some(cert), Some(key)) => {
                        let id = TlsIdentity {
                            cert_pem: read(cert)?,
                            key_pem: read(key)?,
                        };
                        // Parsed now, so a bad certificate or key is an error before anything
                        // is served or stored.
                        service::check_tls(&id).map_err(|e| {
                            ExecutionError::Setting(format!(
                                "--tls-cert {} / --tls-key {}: {e}",
                                cert.display(),
                                key.display()
                            ))
                        })?;
                        Some(id)
                    }
                    _ => None,
                };
                let max_connections = a
                    .max_connections
                    .unwrap_or(crate::dispatch::connection_limit::DEFAULT_MAX_CONNECTIONS);
                if !(1..=1_000_000).contains(&max_connections) {
                    return Err(ExecutionError::Setting(format!(
                        "max_connections = {max_connections} must be from 1 to 1000000"
                    )));
                }
                Some(ServerConfig {
                    listen,
                    token,
                    tls,
                    max_connections,
                })
            }
        };
        let local_threads = match &server {
            None => threads,
            Some(_) => a.local_threads.unwrap_or(threads),
        };
        Ok(ExecutionConfig {
            local_threads,
            server,
            dispatch,
            drain_timeout: Duration::from_secs(drain),
            quiet: a.quiet,
            journal_mode: a.journal_mode,
            metrics_listen: a
                .metrics_listen
                .as_deref()
                .map(|addr| {
                    addr.to_socket_addrs()
                        .ok()
                        .and_then(|mut it| it.next())
                        .ok_or_else(|| {
                            ExecutionError::Setting(format!(
                                "--metrics-listen {addr} is not an address (e.g. 0.0.0.0:9464)"
                            ))
                        })
                })
                .transpose()?,
        })
    }
}

/// Where a new experiment's configuration comes from: a preset, the experiment keys of a
/// `--config` file laid over it, and a seed that overrides both.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentSource {
    /// The preset.
    pub preset: Preset,
    /// The `--config` file's keys other than `[dispatch]` (None: none).
    pub keys: Option<ConfigKeys>,
    /// The seed (None: the preset's or the file's).
    pub seed: Option<u64>,
}

/// Creates the database of a new experiment from the preset, the `--config` file's
/// experiment keys and `plan`, or (with `resume`) opens the stored one; in `journal` mode
/// when given (a new database: WAL otherwise; a resumed one keeps its own), with a warning
/// when the database is in WAL mode on a network file system. In WAL mode its checkpoints
/// run on a thread of their own ([`coevo_store::checkpoint`]). The database is claimed
/// first ([`WriterLock`]): a second coordinator on it is refused, naming the first.
pub fn open_experiment(
    source: &ExperimentSource,
    resume: bool,
    db: &Path,
    journal: Option<JournalMode>,
    plan: impl FnOnce(ExperimentConfig) -> Result<Vec<(u32, ExperimentConfig)>, ConfigError>,
) -> Result<Store, ExecutionError> {
    // Before anything is read or written (a resume may migrate the schema).
    let lock = WriterLock::acquire(db, &this_process())?;
    if !lock.held() {
        tracing::warn!(
            db = %db.display(),
            "the file system of the database does not support locks: a second coordinator on it cannot be refused (start only one)"
        );
    }
    let mut store = if resume {
        if source.keys.is_some() {
            return Err(ExecutionError::Setting(
                "with --resume the stored configuration is kept: --config may hold only a [dispatch] table".into(),
            ));
        }
        let mut store = Store::open(db)?;
        if let Some(mode) = journal {
            store.set_journal_mode(mode)?;
        }
        store
    } else {
        create_experiment(source, db, journal, plan)?
    };
    if store.in_wal_mode()?
        && let Some(fs) = coevo_store::file_system::network_file_system(db)
    {
        tracing::warn!(
            db = %db.display(),
            file_system = %fs,
            "the database is on a network file system ({fs}) in WAL mode, which SQLite does not support there: use --journal-mode delete (or a local disk)"
        );
    }
    store.hold(lock);
    store.checkpoint_in_background()?;
    Ok(store)
}

/// This coordinator, as the lock file names it: process id, host and start time.
fn this_process() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "an unknown host".into());
    let since = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    format!(
        "pid {} on {host}, since unix time {since}",
        std::process::id()
    )
}

fn create_experiment(
    source: &ExperimentSource,
    db: &Path,
    journal: Option<JournalMode>,
    plan: impl FnOnce(ExperimentConfig) -> Result<Vec<(u32, ExperimentConfig)>, ConfigError>,
) -> Result<Store, ExecutionError> {
    let mut base = match &source.keys {
        Some(keys) => ExperimentConfig::from_keys(source.preset, keys)?,
        None => source.preset.config(),
    };
    if let Some(seed) = source.seed {
        base.seed = seed;
    }
    let runs = plan(base)?;
    let store = Store::create_with(db, journal.unwrap_or_default())?;
    for (repetition, c) in &runs {
        store.add_run(*repetition, c)?;
    }
    Ok(store)
}

/// What [`run`] did.
#[derive(Debug, Clone)]
pub struct Executed {
    /// The drive's summary (`interrupted` when a stop ended it early).
    pub summary: DriveSummary,
    /// The address the server listened on.
    pub bound: Option<SocketAddr>,
}

/// Drives every unfinished run of `store` to its end with `eval` on this machine's threads
/// and (with a server) on remote workers, until done or `shutdown` resolves.
pub fn run(
    config: &ExecutionConfig,
    store: &Store,
    progress: &mut Progress,
    eval: EvalFn,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<Executed, ExecutionError> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("coevo-coordinator")
        .enable_all()
        .build()
        .map_err(|e| ExecutionError::Server(e.to_string()))?;
    // Worker ids of successive coordinator processes differ (an old id is never mistaken for
    // someone else's).
    let epoch = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.as_millis() as u64 & 0xFF_FFFF);
    let dispatch = Dispatch::new(config.dispatch.clone(), epoch, config.local_threads as u32);
    {
        let dispatch = dispatch.clone();
        runtime.spawn(async move {
            shutdown.await;
            tracing::warn!("stop requested: no new leases");
            // At once, not when the driver next looks: nothing more is handed out, the
            // evaluator drains, a linger ends.
            dispatch.stop();
        });
    }
    if let Some(listen) = config.metrics_listen {
        let exporter = {
            let _inside = runtime.enter();
            crate::telemetry::install(listen)?
        };
        runtime.spawn(exporter);
        let followed = dispatch.clone();
        runtime.spawn(crate::telemetry::follow(move || {
            let s = followed.status();
            crate::telemetry::Reading {
                jobs: [s.jobs.queued, s.jobs.running, s.jobs.done, s.jobs.failed].map(|n| n as u64),
                workers: s.workers.len() as u64,
                worker_slots: s.workers.iter().map(|w| u64::from(w.slots)).sum(),
                oldest_lease: s.oldest_lease,
                lease_expiries: s.lost_leases.0,
                leases_requeued: s.lost_leases.1,
                result_mismatches: s.mismatches,
                stalls: s.stalls,
            }
        }));
        tracing::info!(%listen, "metrics at http://{listen}/metrics");
    }
    let evaluator = QueueEvaluator::new(
        dispatch.clone(),
        config.local_threads,
        eval,
        config.drain_timeout,
    );
    let Some(server) = &config.server else {
        let summary = driver::drive(store, &evaluator, progress)?;
        return Ok(Executed {
            summary,
            bound: None,
        });
    };
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(server.listen))
        .map_err(|source| ExecutionError::Listen {
            addr: server.listen.to_string(),
            source,
        })?;
    let bound = listener
        .local_addr()
        .map_err(|e| ExecutionError::Server(e.to_string()))?;
    let tls = if server.tls.is_some() { " (TLS)" } else { "" };
    let events = progress.mode() == crate::progress::ProgressMode::Events;
    if events {
        // `--log-format json`: every stderr line a JSON object.
        tracing::warn!(%bound, tls = server.tls.is_some(), "coordinator listening on {bound}{tls}");
    } else {
        if !config.quiet {
            eprintln!("coordinator listening on {bound}{tls}");
        }
        tracing::info!(%bound, "listening");
    }
    progress.watch_workers(dispatch.clone());
    runtime.spawn(watch_capacity(
        dispatch.clone(),
        bound,
        config.local_threads == 0,
    ));
    let (stop_server, server_stopped) = tokio::sync::oneshot::channel::<()>();
    // A server that ends before the drive (it cannot, short of an error) stops the drive
    // with its reason instead of leaving it waiting for workers that cannot connect.
    let server_error = std::sync::Arc::new(std::sync::Mutex::new(None::<String>));
    let serving = {
        let (dispatch, server_error) = (dispatch.clone(), server_error.clone());
        let (token, tls) = (server.token.clone(), server.tls.clone());
        let max_connections = server.max_connections;
        runtime.spawn(async move {
            let stopped = async move {
                let _ = server_stopped.await;
            };
            let served = service::serve(
                dispatch.clone(),
                listener,
                token,
                tls,
                max_connections,
                stopped,
            )
            .await;
            // The server is stopped only once the dispatch is closed. Ending while it drains
            // after a signal (or closes) is logged but not the run's error, as before the
            // lifecycle: the stop's own summary and `--resume` line are what the user needs.
            let lifecycle = dispatch.lifecycle();
            if matches!(lifecycle, Lifecycle::Draining | Lifecycle::Closed { .. }) {
                if let Err(e) = served {
                    tracing::error!(error = %e, "the server failed while the coordinator stopped");
                }
            } else {
                let why = match served {
                    Err(e) => e.to_string(),
                    Ok(()) => "it stopped".to_string(),
                };
                tracing::error!(error = %why, "the server failed: stopping the experiment");
                *server_error.lock().unwrap_or_else(|p| p.into_inner()) = Some(why);
                dispatch.stop();
            }
        })
    };
    let summary = driver::drive(store, &evaluator, progress);
    if matches!(&summary, Ok(s) if !s.interrupted) {
        // The study is done: the workers' next fetch or heartbeat says so, and they exit
        // (and deregister). Serve a little longer so they hear it: at least 2 s (a worker
        // reconnecting now hears it too), then for as long as some worker may not have heard
        // it (connected and no goodbye yet, or lost without one in the last 10 minutes: it
        // may be reconnecting through a partition), at most `linger` (`--linger-secs`); a
        // worker that declared --stay is not waited for, and a signal ends the wait. (A
        // coordinator started again on the finished database serves its 2 s too, telling the
        // workers that reach it meanwhile.)
        dispatch.complete_study();
        let linger = config.dispatch.linger.max(MIN_LINGER);
        let dispatch = dispatch.clone();
        let quiet = config.quiet;
        runtime.block_on(async move {
            let start = tokio::time::Instant::now();
            let mut said = false;
            loop {
                let waited = start.elapsed();
                // A stop while lingering closes the dispatch.
                if waited >= linger || dispatch.lifecycle().is_closed() {
                    break;
                }
                if waited >= MIN_LINGER {
                    let awaited = dispatch.awaited_workers();
                    if awaited.is_empty() {
                        break;
                    }
                    if !said {
                        said = true;
                        let secs = linger.saturating_sub(waited).as_secs();
                        if events {
                            // `--log-format json`: the line as an event, shown by default.
                            tracing::warn!(workers = ?awaited, "the study is complete: waiting up to {secs} s for {} worker(s) that may not have heard it (--linger-secs)", awaited.len());
                        } else {
                            tracing::info!(workers = ?awaited, "waiting for workers that may not have heard the end");
                            if !quiet {
                                eprintln!(
                                    "the study is complete: waiting up to {secs} s for {} worker(s) that may not have heard it ({}; --linger-secs; Ctrl-C ends the wait)",
                                    awaited.len(),
                                    awaited.join(", ")
                                );
                            }
                        }
                    }
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        });
    }
    dispatch.close();
    let _ = stop_server.send(());
    // A graceful stop waits for open long polls (2 s); past 5 s the server is dropped.
    if runtime
        .block_on(async { tokio::time::timeout(Duration::from_secs(5), serving).await })
        .is_err()
    {
        tracing::warn!("the server did not stop within 5 s");
    }
    runtime.shutdown_timeout(Duration::from_secs(1));
    let summary = summary?;
    if let Some(why) = server_error
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .take()
    {
        return Err(ExecutionError::Server(why));
    }
    Ok(Executed {
        summary,
        bound: Some(bound),
    })
}

/// How long without any connected worker (and nothing evaluating) before the coordinator
/// warns.
const NO_WORKER_WARNING: Duration = Duration::from_secs(30);

/// What the capacity watch says at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CapacityNote {
    /// The periodic info line.
    Capacity,
    /// Jobs wait and no worker has been connected for this long.
    NoWorker(Duration),
}

/// The capacity watch as a state machine (time passed in): an info line every 30 s; while
/// jobs wait and no worker has been connected for 30 s, when only workers evaluate, a
/// warning, repeated every 30 s.
struct CapacityWatch {
    workers_only: bool,
    last_seen: Instant,
    last_warn: Option<Instant>,
    last_info: Instant,
}

impl CapacityWatch {
    fn new(workers_only: bool, now: Instant) -> CapacityWatch {
        CapacityWatch {
            workers_only,
            last_seen: now,
            last_warn: None,
            last_info: now,
        }
    }

    fn tick(&mut self, now: Instant, s: &crate::dispatch::DispatchStatus) -> Vec<CapacityNote> {
        let mut notes = Vec::new();
        if !s.workers.is_empty() {
            self.last_seen = now;
        }
        if now - self.last_info >= NO_WORKER_WARNING {
            self.last_info = now;
            notes.push(CapacityNote::Capacity);
        }
        let idle = now - self.last_seen;
        if self.workers_only
            && s.jobs.queued > 0
            && idle >= NO_WORKER_WARNING
            && self.last_warn.is_none_or(|t| now - t >= NO_WORKER_WARNING)
        {
            self.last_warn = Some(now);
            notes.push(CapacityNote::NoWorker(idle));
        }
        notes
    }
}

/// Logs what the [`CapacityWatch`] says, once a second.
async fn watch_capacity(dispatch: std::sync::Arc<Dispatch>, bound: SocketAddr, workers_only: bool) {
    let mut watch = CapacityWatch::new(workers_only, Instant::now());
    loop {
        tokio::time::sleep(Duration::from_secs(1)).await;
        let s = dispatch.status();
        for note in watch.tick(Instant::now(), &s) {
            match note {
                CapacityNote::Capacity => tracing::info!(
                    workers = s.workers.len(),
                    slots = s.workers.iter().map(|w| w.slots).sum::<u32>(),
                    queued = s.jobs.queued,
                    running = s.jobs.running,
                    done = s.jobs.done,
                    failed = s.jobs.failed,
                    "capacity"
                ),
                CapacityNote::NoWorker(idle) => tracing::warn!(
                    queued = s.jobs.queued,
                    idle_s = idle.as_secs(),
                    "no worker has been connected for {} s and {} job(s) wait: start workers with `coevo-worker --coordinator http://HOST:{}` (this machine's address; with the --token-file of this coordinator)",
                    idle.as_secs(),
                    s.jobs.queued,
                    bound.port()
                ),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(flags: ExecutionFlags) -> Result<ExecutionConfig, ExecutionError> {
        ExecutionConfig::try_from(&flags)
    }

    fn listen(addr: &str) -> ExecutionFlags {
        ExecutionFlags {
            listen: Some(addr.into()),
            ..Default::default()
        }
    }

    #[test]
    fn no_worker_for_30_s_while_jobs_wait_is_warned_every_30_s() {
        use crate::dispatch::{DispatchStatus, WorkerSummary};
        let t0 = Instant::now();
        let at = |s: u64| t0 + Duration::from_secs(s);
        let waiting = |workers: usize| {
            let mut s = DispatchStatus::default();
            s.jobs.queued = 5;
            s.workers = vec![WorkerSummary::default(); workers];
            s
        };
        let mut w = CapacityWatch::new(true, t0);
        assert!(w.tick(at(29), &waiting(0)).is_empty());
        assert_eq!(
            w.tick(at(30), &waiting(0)),
            vec![
                CapacityNote::Capacity,
                CapacityNote::NoWorker(Duration::from_secs(30))
            ]
        );
        assert!(
            w.tick(at(45), &waiting(0)).is_empty(),
            "not again within 30 s"
        );
        assert_eq!(
            w.tick(at(60), &waiting(0)),
            vec![
                CapacityNote::Capacity,
                CapacityNote::NoWorker(Duration::from_secs(60))
            ]
        );
        // A worker connects: no warning until it has been gone 30 s again.
        assert!(w.tick(at(61), &waiting(1)).is_empty());
        assert!(
            w.tick(at(90), &waiting(0))
                .iter()
                .all(|n| *n == CapacityNote::Capacity)
        );
        assert_eq!(
            w.tick(at(91), &waiting(0)),
            vec![CapacityNote::NoWorker(Duration::from_secs(30))]
        );
        // Nothing waiting, or the coordinator's own threads evaluating: no warning.
        let mut idle = CapacityWatch::new(true, t0);
        assert!(
            idle.tick(at(40), &DispatchStatus::default())
                .iter()
                .all(|n| *n == CapacityNote::Capacity)
        );
        let mut local = CapacityWatch::new(false, t0);
        assert!(
            local
                .tick(at(40), &waiting(0))
                .iter()
                .all(|n| *n == CapacityNote::Capacity)
        );
    }

    #[test]
    fn settings_are_validated() {
        let c = args(ExecutionFlags {
            threads: Some(3),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(c.local_threads, 3);
        assert!(c.server.is_none());
        let c = args(ExecutionFlags {
            local_threads: Some(0),
            heartbeat_interval_ms: Some(200),
            lease_timeout_ms: Some(1000),
            ..listen("127.0.0.1:0")
        })
        .unwrap();
        assert_eq!(c.local_threads, 0);
        assert_eq!(c.dispatch.heartbeat_interval, Duration::from_millis(200));
        let e = args(ExecutionFlags {
            lease_timeout_ms: Some(100),
            ..listen("127.0.0.1:0")
        })
        .unwrap_err();
        assert!(e.to_string().contains("lease_timeout_ms = 100"), "{e}");
        let e = args(listen("0.0.0.0:0")).unwrap_err();
        assert!(e.to_string().contains("without a token"), "{e}");
        assert!(
            args(ExecutionFlags {
                insecure: true,
                ..listen("0.0.0.0:0")
            })
            .is_ok()
        );
        let e = args(listen("nowhere")).unwrap_err();
        assert!(e.to_string().contains("not an address"), "{e}");
        let e = args(ExecutionFlags {
            threads: Some(0),
            ..Default::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("--threads 0"), "{e}");
    }

    #[test]
    fn the_dispatch_table_is_split_from_the_experiment_keys() {
        let (d, rest) = DispatchFile::split(
            "population = 8\n[dispatch]\nlease_timeout_ms = 9000\npoison_workers = 3\n",
        )
        .unwrap();
        assert_eq!(d.lease_timeout_ms, Some(9000));
        assert_eq!(d.poison_workers, Some(3));
        let rest = rest.unwrap().table;
        assert_eq!(rest.len(), 1);
        assert_eq!(rest["population"].as_integer(), Some(8));
        // An unknown key of [dispatch]: its line, its path and the key meant.
        let e = DispatchFile::split("[dispatch]\nlease_timeout = 3\n").unwrap_err();
        assert!(
            e.to_string().starts_with(
                "line 2: `dispatch.lease_timeout`: unknown key; did you mean `lease_timeout_ms`?"
            ),
            "{e}"
        );
        let (_, rest) = DispatchFile::split("[dispatch]\ndrain_timeout_secs = 5\n").unwrap();
        assert!(rest.is_none());
        // Flags win over the file.
        let mut flags = ExecutionFlags {
            lease_timeout_ms: Some(4000),
            ..listen("127.0.0.1:0")
        };
        d.fill(&mut flags);
        let c = ExecutionConfig::try_from(&flags).unwrap();
        assert_eq!(c.dispatch.lease_timeout, Duration::from_millis(4000));
        assert_eq!(c.dispatch.poison.workers, 3);
    }
}
