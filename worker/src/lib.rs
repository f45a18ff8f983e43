//! # coevo-worker: a thin shell around `coevo_common::evaluate` (run by `coevo-threads`)
//!
//! Connects to a coordinator (with backoff, saying so when it cannot), registers, then runs
//! `threads` evaluation slots until the coordinator's study is complete: one long poll asks
//! for a job per idle slot; each slot evaluates its job on a blocking thread (with the threads
//! of the idle slots lent to its RevDE batches: `coevo_threads::spare_threads`) and delivers
//! the result or the failure, retrying until the coordinator answers.
//! Heartbeats list the jobs held, so their leases stay alive. On shutdown (SIGTERM) a
//! notification drains it: it stops fetching, finishes and reports its jobs (or abandons them
//! past the drain timeout), deregisters and returns. No science and no SQL here.
//!
//! Exit codes of the binary: 0 the study is complete (the coordinator said so, or removed its
//! `--coordinator-file`; `--stay` keeps the worker waiting for the next one instead) or the
//! worker was drained by a signal (`--exit-code-on-stop N` makes that N, as the Kubernetes
//! manifests do with 75), 130 a second signal, 1 any other error (address, files), 3
//! unauthenticated (token), 4 refused (protocol or science version, or an invalid
//! registration), 5 TLS mismatch (a plain `http://` dial to a TLS coordinator), 6 the
//! coordinator it served unreachable for `--coordinator-gone-secs` (`--exit-code-on-gone N`
//! makes that N, as the Kubernetes worker Job does with 0), 7 stopped by a signal before it
//! ever reached a coordinator.
//!
//! ## Layout
//!
//! * [`WorkerConfig`] and [`run`]: wiring and the drain (this file).
//! * [`session`]: the registration, reconnects, fatal refusals and the heartbeat loop.
//! * [`slot`]: the fetcher (one long poll for every idle slot) and the evaluation slots.
//! * [`report`]: delivering a report through transport trouble.
//! * [`tls_probe`]: telling a TLS coordinator dialled over plain http.
//! * [`health`]: the standard gRPC health service for container probes.
//! * [`capacity`]: the default slot count (the container's CPU quota).
//!
//! The evaluation threads themselves (idle slots' threads lent to the running jobs' RevDE
//! batches, CPU time, a job's evaluation with its failures typed) are the crate
//! `coevo-threads` (`worker/threads/`), which the coordinator's own threads use too.

pub mod capacity;
pub mod health;
pub mod report;
pub mod session;
pub mod slot;
pub mod tls_probe;

use coevo_proto::v1::DeregisterRequest;
use std::sync::Arc;
use std::time::Duration;

/// How to run.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// The coordinator's URL, e.g. `http://127.0.0.1:50051`.
    pub coordinator: String,
    /// Evaluation slots (one job per thread; an idle slot's thread helps the running jobs).
    pub threads: usize,
    /// The shared token.
    pub token: Option<String>,
    /// This worker's name (for the coordinator's display).
    pub name: String,
    /// How long a drain may wait for running jobs.
    pub drain_timeout: Duration,
    /// A CA certificate (PEM) to trust for an https:// coordinator.
    pub tls_ca: Option<Vec<u8>>,
    /// Keep running when the coordinator's study is complete (wait for the next study)
    /// instead of exiting 0.
    pub stay: bool,
    /// A file holding the coordinator's URL, read again before every (re)connection: a
    /// coordinator restarted elsewhere is followed, and once the file is removed (the study
    /// is over) the worker ends as for a complete study.
    pub coordinator_file: Option<std::path::PathBuf>,
    /// Once it has reached a coordinator, the worker exits ([`WorkerError::CoordinatorGone`])
    /// when no call has reached it for this long (None: never; `--stay` keeps waiting).
    pub coordinator_gone: Option<Duration>,
}

/// Why the worker stopped with an error.
#[derive(Debug, Clone, thiserror::Error)]
pub enum WorkerError {
    /// The coordinator refused the token.
    #[error("unauthenticated: the coordinator refused the token ({0})")]
    Unauthenticated(String),
    /// The coordinator speaks another protocol or science version.
    #[error("refused by the coordinator: {0}")]
    Refused(String),
    /// The coordinator URL is unusable.
    #[error("invalid coordinator address `{0}`")]
    Address(String),
    /// The coordinator serves TLS but was dialled over plain http.
    #[error(
        "the coordinator at {0} serves TLS, but this worker dials plain http: use https:// in --coordinator and trust its certificate with --tls-ca CA.pem"
    )]
    TlsMismatch(String),
    /// The coordinator it served has been unreachable for `--coordinator-gone-secs`: a
    /// study that ended while this worker was cut off, or a coordinator that is gone.
    #[error(
        "the coordinator at {url} has been unreachable for {secs} s (--coordinator-gone-secs): leaving"
    )]
    CoordinatorGone {
        /// Its address.
        url: String,
        /// How long.
        secs: u64,
    },
}

/// Runs the worker until the study is complete, `shutdown` resolves (then it drains) or a
/// fatal refusal.
pub async fn run(
    config: WorkerConfig,
    health: health::Health,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<Ended, WorkerError> {
    let drain_timeout = config.drain_timeout;
    let threads = config.threads.max(1);
    let session = Arc::new(session::Session::new(config, health.clone())?);
    // Connect first, so a fatal refusal (token, versions, TLS) ends the worker at once.
    let first = session.current(true);
    tokio::pin!(first);
    tokio::pin!(shutdown);
    tokio::select! {
        r = &mut first => {
            if r.is_err() {
                return Err(session.fatal_error().await);
            }
        }
        () = &mut shutdown => return Ok(Ended::NeverConnected),
    }
    let heartbeat = {
        let session = session.clone();
        tokio::spawn(async move { session.heartbeat_loop().await })
    };
    // Leave once the coordinator has been unreachable for too long (checked every second).
    let watchdog = session.config().coordinator_gone.map(|gone| {
        let session = session.clone();
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(Duration::from_secs(1)).await;
                let silent = session.since_contact();
                if silent >= gone {
                    session.set_fatal(&WorkerError::CoordinatorGone {
                        url: session.url(),
                        secs: silent.as_secs(),
                    });
                    return;
                }
            }
        })
    });
    let _watchdog = AbortOnDrop(watchdog);
    let mut slots = tokio::task::JoinSet::new();
    slot::start(&session, threads, &mut slots);
    let all_slots = async {
        while let Some(ended) = slots.join_next().await {
            if let Err(e) = ended {
                tracing::error!(error = %e, "an evaluation slot panicked");
            }
        }
    };
    tokio::pin!(all_slots);
    let fatal = session.fatal_error();
    tokio::pin!(fatal);
    let completed = session.completed();
    tokio::pin!(completed);
    // Why the work ends: a fatal refusal (looked at first: the slots also end after one), a
    // signal (drain), the study is complete, or every slot ended by itself.
    let (complete, slots_ended) = tokio::select! {
        biased;
        e = &mut fatal => {
            heartbeat.abort();
            return Err(e);
        }
        () = &mut shutdown => (false, false),
        () = &mut all_slots => (false, true),
        () = &mut completed => (true, false),
    };
    // Drain: stop fetching, let running jobs finish and report, then leave. (A complete
    // study has nothing running; the same path deregisters.)
    if !complete && !slots_ended {
        tracing::info!("draining");
    }
    session.start_drain();
    health.set_serving(false).await;
    // A complete study needs no result any more (a slot may still be on a duplicate lease):
    // a few seconds for the reports on their way, not the whole drain timeout.
    let wait = if complete || session.is_complete() {
        drain_timeout.min(Duration::from_secs(5))
    } else {
        drain_timeout
    };
    let drained = tokio::time::timeout(wait, async {
        if slots_ended {
            return Ok(());
        }
        tokio::select! {
            () = &mut all_slots => Ok(()),
            e = &mut fatal => Err(e),
        }
    })
    .await;
    match drained {
        Err(_) => tracing::warn!("drain timeout: abandoning running jobs"),
        Ok(Err(e)) => {
            heartbeat.abort();
            return Err(e);
        }
        Ok(Ok(())) => {}
    }
    heartbeat.abort();
    if let Ok(Ok(mut r)) =
        tokio::time::timeout(Duration::from_secs(5), session.current(false)).await
    {
        let left = r
            .client
            .deregister(DeregisterRequest {
                worker_id: r.worker_id.clone(),
            })
            .await;
        if left.is_ok() {
            tracing::info!("deregistered");
        }
    }
    Ok(if complete || session.is_complete() {
        Ended::Complete
    } else {
        Ended::Drained
    })
}

/// Aborts its task when dropped (the worker's watchdog ends with `run`).
struct AbortOnDrop(Option<tokio::task::JoinHandle<()>>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        if let Some(t) = &self.0 {
            t.abort();
        }
    }
}

/// How a worker that did not fail ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// The coordinator said its study is complete.
    Complete,
    /// A signal drained it before that.
    Drained,
    /// A signal stopped it before it ever reached a coordinator.
    NeverConnected,
}
