//! `coevo-worker`: parses flags, installs the SIGTERM handler, runs the worker library.

use anyhow::{Context, Result};
use clap::Parser;
use coevo_worker::{Ended, WorkerConfig, WorkerError, health::Health, run};
use std::path::PathBuf;
use std::time::Duration;

/// Evaluates coevo jobs for a coordinator: `coevo run ... --listen ADDR` on the coordinator,
/// then `coevo-worker --coordinator http://ADDR` on as many machines as you like.
#[derive(Debug, Parser)]
#[command(name = "coevo-worker", version)]
struct Args {
    /// The coordinator's URL, e.g. http://10.0.0.5:50051.
    #[arg(long, required_unless_present_any = ["check_health", "coordinator_file"], conflicts_with = "coordinator_file")]
    coordinator: Option<String>,
    /// A file holding the coordinator's URL (a shared file system, as the SLURM scripts use):
    /// read again before every reconnection, so a coordinator restarted on another node is
    /// followed; once the file is removed the worker exits 0, as for a complete study.
    #[arg(long)]
    coordinator_file: Option<PathBuf>,
    /// The exit status after a signal drained the worker before the study was complete
    /// (default 0; the Kubernetes manifests use 75 so that a Job replaces the pod).
    #[arg(long, default_value_t = 0)]
    exit_code_on_stop: u8,
    /// Jobs evaluated at once, one per thread; an idle one's thread helps the running jobs
    /// (default: the container's CPU quota, cgroup `cpu.max`, rounded up; without a quota,
    /// every core).
    #[arg(long)]
    threads: Option<usize>,
    /// A file holding the shared token.
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// A CA certificate (PEM) to trust when the coordinator URL is https://.
    #[arg(long)]
    tls_ca: Option<PathBuf>,
    /// This worker's name in the coordinator's display (default: the host name).
    #[arg(long)]
    name: Option<String>,
    /// On SIGTERM, how long to let running jobs finish before abandoning them.
    #[arg(long, default_value_t = 60, alias = "drain-timeout")]
    drain_timeout_secs: u64,
    /// Serve the gRPC health service (grpc.health.v1) here, e.g. 0.0.0.0:50052. The image
    /// sets COEVO_HEALTH_LISTEN=0.0.0.0:50052, so its health check works however the worker
    /// is started.
    #[arg(long, env = "COEVO_HEALTH_LISTEN")]
    health_listen: Option<String>,
    /// Probe mode for containers: ask the health service at this address whether the worker
    /// is ready (exit 0) or not (exit 1), then exit.
    #[arg(long, value_name = "ADDR")]
    check_health: Option<String>,
    /// When the coordinator's study is complete, keep waiting for the next study (for a
    /// coordinator that will be started again) instead of exiting 0.
    #[arg(long)]
    stay: bool,
    /// Once it has reached a coordinator, exit with status 6 when no call has reached it for
    /// this many seconds (a study that ended while this worker was cut off, a coordinator
    /// that is gone), instead of retrying for ever. Ignored with --stay.
    #[arg(long, default_value_t = 600)]
    coordinator_gone_secs: u64,
    /// The exit status when it leaves because its coordinator has been unreachable for
    /// --coordinator-gone-secs (default 6). The Kubernetes worker Job uses 0: a pod that missed
    /// the study's end succeeds, so the Job completes instead of restarting it for ever.
    #[arg(long, default_value_t = 6)]
    exit_code_on_gone: u8,
    /// Log lines (stderr) as plain text or as one JSON object per line, for log shippers.
    #[arg(long, default_value = "text", value_parser = ["text", "json"])]
    log_format: String,
    /// With --check-health: ask for liveness (the process runs) instead of readiness.
    #[arg(long, requires = "check_health")]
    liveness: bool,
}

/// The error and its causes on one line, each said once.
fn said_once(e: &anyhow::Error) -> String {
    coevo_threads::error_line::said_once(e.chain().map(|c| c.to_string()))
}

fn main() {
    let args = Args::parse();
    let logs = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        // Colours only on a terminal: log files, containers and batch systems get plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        );
    let json = args.log_format == "json";
    if json {
        logs.json().init();
    } else {
        logs.init();
    }
    let exit_code_on_gone = i32::from(args.exit_code_on_gone);
    if let Err(e) = main_inner(args) {
        if json {
            tracing::error!("{}", said_once(&e));
        } else {
            eprintln!("coevo-worker: error: {}", said_once(&e));
        }
        let code = match e.downcast_ref::<WorkerError>() {
            Some(WorkerError::Unauthenticated(_)) => 3,
            Some(WorkerError::Refused(_)) => 4,
            Some(WorkerError::TlsMismatch(_)) => 5,
            Some(WorkerError::CoordinatorGone { .. }) => exit_code_on_gone,
            _ => 1,
        };
        std::process::exit(code);
    }
}

fn main_inner(args: Args) -> Result<()> {
    let token = match &args.token_file {
        Some(p) => {
            let token = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read the token file {}", p.display()))?
                .trim()
                .to_string();
            if token.is_empty() {
                anyhow::bail!("the token file {} is empty", p.display());
            }
            Some(token)
        }
        None => None,
    };
    let threads = match args.threads {
        Some(n) => n.max(1),
        None => {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let (n, source) = coevo_worker::capacity::for_this_process(cores);
            match source {
                coevo_worker::capacity::Source::Quota(file) => {
                    tracing::info!(threads = n, quota = %file, cores, "threads from the CPU quota");
                }
                coevo_worker::capacity::Source::Cores => {
                    tracing::info!(threads = n, "threads: one per core");
                }
            }
            n
        }
    };
    let name = args.name.clone().unwrap_or_else(|| {
        std::fs::read_to_string("/etc/hostname")
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "worker".into())
    });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .max_blocking_threads(threads.max(1) + 1)
        .enable_all()
        .build()?;
    if let Some(addr) = &args.check_health {
        let service = if args.liveness {
            coevo_worker::health::LIVENESS
        } else {
            ""
        };
        let ok = runtime.block_on(coevo_worker::health::check(addr, service));
        std::process::exit(if ok { 0 } else { 1 });
    }
    let coordinator = match (&args.coordinator, &args.coordinator_file) {
        (Some(url), _) => url.clone(),
        (None, Some(file)) => std::fs::read_to_string(file)
            .with_context(|| {
                format!(
                    "cannot read the coordinator's address file {}",
                    file.display()
                )
            })?
            .trim()
            .to_string(),
        (None, None) => String::new(),
    };
    let exit_code_on_stop = args.exit_code_on_stop;
    let ran = runtime.block_on(async move {
        let health = match &args.health_listen {
            Some(addr) => {
                let l = tokio::net::TcpListener::bind(addr)
                    .await
                    .with_context(|| format!("cannot listen on {addr}"))?;
                Health::serve(l).await
            }
            None => Health::none(),
        };
        let config = WorkerConfig {
            coordinator,
            threads,
            token,
            name,
            drain_timeout: Duration::from_secs(args.drain_timeout_secs),
            tls_ca: match &args.tls_ca {
                Some(p) => {
                    Some(std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?)
                }
                None => None,
            },
            stay: args.stay,
            coordinator_file: args.coordinator_file.clone(),
            coordinator_gone: (!args.stay)
                .then(|| Duration::from_secs(args.coordinator_gone_secs.max(1))),
        };
        let shutdown = async {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                    .expect("SIGTERM handler");
            tokio::select! {
                _ = term.recv() => {}
                _ = tokio::signal::ctrl_c() => {}
            }
            // A second signal exits at once (the coordinator requeues what this worker held).
            tokio::spawn(async move {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
                tracing::warn!("second signal: exiting now");
                std::process::exit(130);
            });
        };
        let ended = run(config, health, shutdown).await?;
        Ok::<Ended, anyhow::Error>(ended)
    });
    // An evaluation abandoned by a drain timeout must not hold the process: the runtime would
    // otherwise wait for its blocking thread.
    runtime.shutdown_timeout(Duration::from_millis(500));
    let ended = ran?;
    if ended != Ended::Complete && exit_code_on_stop != 0 {
        tracing::warn!(
            code = exit_code_on_stop,
            "drained before the study was complete"
        );
        std::process::exit(i32::from(exit_code_on_stop));
    }
    if ended == Ended::NeverConnected {
        // Not "complete" (0): it never reached a coordinator at all.
        tracing::warn!("stopped by a signal before reaching any coordinator");
        std::process::exit(7);
    }
    Ok(())
}
