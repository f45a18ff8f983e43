//! # coevo-worker: a thin shell around `coevo_common::evaluate`
//!
//! Connects to a coordinator (with backoff), registers, then runs `threads` evaluation slots:
//! each fetches one job (long poll), evaluates it on a blocking thread and reports the result
//! or the failure. Heartbeats run on their own timer. On shutdown (SIGTERM) it stops fetching,
//! finishes its jobs (or abandons them past the drain timeout), reports, deregisters and
//! returns. No science and no SQL here.
//!
//! ## Layout
//!
//! * [`WorkerConfig`] and [`run`]: the session loop, slots and heartbeats (this file).
//! * [`health`]: the standard gRPC health service for container probes.

pub mod health;

use coevo_common::evaluate::evaluate;
use coevo_proto::v1::coordinator_client::CoordinatorClient;
use coevo_proto::v1::{
    DeregisterRequest, Failure, FetchJobsRequest, HeartbeatRequest, RegisterRequest,
    ReportResultRequest, WorkerState, report_result_request,
};
use coevo_proto::{MAX_MESSAGE_BYTES, PROTOCOL_VERSION, RESULT_FORMAT, convert};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Duration;
use tonic::metadata::MetadataValue;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Request, Status};

/// How to run.
#[derive(Debug, Clone)]
pub struct WorkerConfig {
    /// The coordinator's URL, e.g. `http://127.0.0.1:50051`.
    pub coordinator: String,
    /// Evaluation slots (one job per thread).
    pub threads: usize,
    /// The shared token.
    pub token: Option<String>,
    /// This worker's name (for the coordinator's display).
    pub name: String,
    /// How long a drain may wait for running jobs.
    pub drain_timeout: Duration,
    /// A CA certificate (PEM) to trust for an https:// coordinator.
    pub tls_ca: Option<Vec<u8>>,
}

/// Why the worker stopped with an error.
#[derive(Debug, thiserror::Error)]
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
}

#[derive(Clone)]
struct Token(Option<MetadataValue<tonic::metadata::Ascii>>);

impl tonic::service::Interceptor for Token {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        if let Some(t) = &self.0 {
            req.metadata_mut().insert("authorization", t.clone());
        }
        Ok(req)
    }
}

type Client = CoordinatorClient<InterceptedService<Channel, Token>>;

fn fatal(status: &Status) -> Option<WorkerError> {
    match status.code() {
        Code::Unauthenticated => Some(WorkerError::Unauthenticated(status.message().to_string())),
        Code::FailedPrecondition => Some(WorkerError::Refused(status.message().to_string())),
        _ => None,
    }
}

/// Shared state of one worker process.
struct Shared {
    draining: AtomicBool,
    running: AtomicU32,
    health: health::Health,
}

/// Runs the worker until `shutdown` resolves (then drains) or a fatal refusal.
pub async fn run(
    config: WorkerConfig,
    health: health::Health,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), WorkerError> {
    let mut endpoint = Endpoint::from_shared(config.coordinator.clone())
        .map_err(|_| WorkerError::Address(config.coordinator.clone()))?
        .connect_timeout(Duration::from_secs(3))
        // A connection whose peer vanished (a partition, a dead host) is noticed within
        // seconds, and no call waits forever (the long poll asks for 2 s).
        .http2_keep_alive_interval(Duration::from_secs(2))
        .keep_alive_timeout(Duration::from_secs(4))
        .keep_alive_while_idle(true)
        .timeout(Duration::from_secs(20));
    if config.coordinator.starts_with("https://") {
        let mut tls = tonic::transport::ClientTlsConfig::new();
        if let Some(ca) = &config.tls_ca {
            tls = tls.ca_certificate(tonic::transport::Certificate::from_pem(ca));
        }
        endpoint = endpoint
            .tls_config(tls)
            .map_err(|e| WorkerError::Address(format!("{}: {e}", config.coordinator)))?;
    }
    let token = Token(
        config
            .token
            .as_ref()
            .map(|t| format!("Bearer {t}").parse())
            .transpose()
            .map_err(|_| WorkerError::Unauthenticated("the token is not valid ASCII".into()))?,
    );
    let shared = Arc::new(Shared {
        draining: AtomicBool::new(false),
        running: AtomicU32::new(0),
        health,
    });
    let work = session_loop(&config, endpoint, token, shared.clone());
    tokio::pin!(work);
    tokio::select! {
        r = &mut work => return r,
        () = shutdown => {}
    }
    // Drain: stop fetching, let running jobs finish and report, then leave.
    tracing::info!("draining");
    shared.draining.store(true, Ordering::SeqCst);
    shared.health.set_serving(false).await;
    let drained = tokio::time::timeout(config.drain_timeout, work).await;
    if drained.is_err() {
        tracing::warn!("drain timeout: abandoning running jobs");
    }
    Ok(())
}

async fn session_loop(
    config: &WorkerConfig,
    endpoint: Endpoint,
    token: Token,
    shared: Arc<Shared>,
) -> Result<(), WorkerError> {
    let mut backoff = Duration::from_millis(100);
    loop {
        if shared.draining.load(Ordering::SeqCst) {
            return Ok(());
        }
        let channel = match endpoint.connect().await {
            Ok(c) => c,
            Err(e) => {
                tracing::info!(error = %e, "coordinator not reachable; retrying");
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(3));
                continue;
            }
        };
        let client = CoordinatorClient::with_interceptor(channel, token.clone())
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
        match session(config, client, shared.clone()).await {
            Ok(()) => return Ok(()),
            Err(SessionEnd::Fatal(e)) => return Err(e),
            Err(SessionEnd::Lost(why)) => {
                tracing::info!(%why, "session lost; reconnecting");
                shared.health.set_serving(false).await;
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(3));
            }
        }
    }
}

enum SessionEnd {
    Fatal(WorkerError),
    Lost(String),
}

fn lost(s: Status) -> SessionEnd {
    match fatal(&s) {
        Some(e) => SessionEnd::Fatal(e),
        None => SessionEnd::Lost(s.to_string()),
    }
}

async fn session(
    config: &WorkerConfig,
    mut client: Client,
    shared: Arc<Shared>,
) -> Result<(), SessionEnd> {
    let reg = client
        .register(RegisterRequest {
            worker_name: config.name.clone(),
            slots: config.threads as u32,
            protocol_version: PROTOCOL_VERSION,
            science_version: coevo_common::SCIENCE_VERSION,
        })
        .await
        .map_err(lost)?
        .into_inner();
    let id = reg.worker_id;
    tracing::info!(worker_id = %id, "registered");
    shared.health.set_serving(true).await;
    let broken = Arc::new(AtomicBool::new(false));
    let heartbeat = {
        let (mut client, id, shared, broken) =
            (client.clone(), id.clone(), shared.clone(), broken.clone());
        let every = Duration::from_millis(u64::from(reg.heartbeat_interval_ms.max(50)));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(every);
            loop {
                tick.tick().await;
                let state = if shared.draining.load(Ordering::SeqCst) {
                    WorkerState::Draining
                } else {
                    WorkerState::Active
                };
                let r = client
                    .heartbeat(HeartbeatRequest {
                        worker_id: id.clone(),
                        state: state as i32,
                        running: shared.running.load(Ordering::SeqCst),
                    })
                    .await;
                if let Err(s) = r
                    && s.code() == Code::NotFound
                {
                    broken.store(true, Ordering::SeqCst);
                    return;
                }
            }
        })
    };
    let mut slots = Vec::new();
    for _ in 0..config.threads {
        let (client, id, shared, broken) =
            (client.clone(), id.clone(), shared.clone(), broken.clone());
        slots.push(tokio::spawn(slot(client, id, shared, broken)));
    }
    let mut end = Ok(());
    for s in slots {
        match s.await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => end = Err(e),
            Err(e) => end = Err(SessionEnd::Lost(e.to_string())),
        }
    }
    heartbeat.abort();
    if shared.draining.load(Ordering::SeqCst) {
        let _ = client.deregister(DeregisterRequest { worker_id: id }).await;
        tracing::info!("deregistered");
    }
    end
}

/// How long a finished result is kept and re-sent while the coordinator cannot be reached.
const REPORT_PATIENCE: Duration = Duration::from_secs(60);

/// One evaluation slot: fetch one job, evaluate it, report, until draining.
async fn slot(
    mut client: Client,
    id: String,
    shared: Arc<Shared>,
    broken: Arc<AtomicBool>,
) -> Result<(), SessionEnd> {
    loop {
        if shared.draining.load(Ordering::SeqCst) {
            return Ok(());
        }
        if broken.load(Ordering::SeqCst) {
            return Err(SessionEnd::Lost(
                "the coordinator forgot this worker".into(),
            ));
        }
        let fetch = client.fetch_jobs(FetchJobsRequest {
            worker_id: id.clone(),
            free_slots: 1,
            wait_ms: 2000,
        });
        let jobs = tokio::select! {
            r = fetch => r.map_err(lost)?.into_inner().jobs,
            () = wait_for_drain(&shared) => return Ok(()),
        };
        for leased in jobs {
            shared.running.fetch_add(1, Ordering::SeqCst);
            let mut cpu_seconds = 0.0;
            let outcome = match convert::decode_job(leased.job_format, &leased.job, &leased.brain) {
                Err(e) => report_result_request::Outcome::Failure(Failure {
                    kind: "invalid_job".into(),
                    message: e.to_string(),
                    retryable: false,
                }),
                Ok(job) => match tokio::task::spawn_blocking(move || {
                    let start = thread_cpu_seconds();
                    evaluate(&job).map(|r| (r, thread_cpu_seconds() - start))
                })
                .await
                {
                    Ok(Ok((result, seconds))) => {
                        cpu_seconds = seconds;
                        report_result_request::Outcome::Result(convert::encode_result(&result))
                    }
                    Ok(Err(e)) => report_result_request::Outcome::Failure(Failure {
                        kind: "evaluation".into(),
                        message: e.to_string(),
                        retryable: false,
                    }),
                    Err(e) => report_result_request::Outcome::Failure(Failure {
                        kind: "panic".into(),
                        message: e.to_string(),
                        retryable: true,
                    }),
                },
            };
            let request = ReportResultRequest {
                worker_id: id.clone(),
                job_id: leased.job_id,
                attempt: leased.attempt,
                outcome: Some(outcome),
                result_format: RESULT_FORMAT,
                cpu_seconds,
            };
            // Keep a finished result through transport failures (a restart of the
            // coordinator, a partition) for up to REPORT_PATIENCE: it may still be wanted.
            // The coordinator ignores duplicates and results whose lease has moved on.
            let mut delivered = false;
            let since = tokio::time::Instant::now();
            let mut pause = Duration::from_millis(100);
            while since.elapsed() < REPORT_PATIENCE {
                match client.report_result(request.clone()).await {
                    Ok(r) => {
                        let r = r.into_inner();
                        if r.accepted {
                            tracing::info!(
                                job = leased.job_id,
                                attempt = leased.attempt,
                                "result reported"
                            );
                        } else {
                            tracing::warn!(job = leased.job_id, attempt = leased.attempt, note = %r.note, "result not accepted");
                        }
                        delivered = true;
                        break;
                    }
                    Err(s) if s.code() == Code::NotFound || s.code() == Code::InvalidArgument => {
                        tracing::warn!(job = leased.job_id, status = %s, "result refused");
                        delivered = true;
                        break;
                    }
                    Err(s) => {
                        if let Some(e) = fatal(&s) {
                            return Err(SessionEnd::Fatal(e));
                        }
                        tokio::time::sleep(pause).await;
                        pause = (pause * 2).min(Duration::from_secs(2));
                    }
                }
            }
            shared.running.fetch_sub(1, Ordering::SeqCst);
            if !delivered {
                return Err(SessionEnd::Lost("cannot report to the coordinator".into()));
            }
        }
    }
}

async fn wait_for_drain(shared: &Shared) {
    while !shared.draining.load(Ordering::SeqCst) {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The calling thread's CPU time so far (reported with each result, for the study's compute
/// table).
fn thread_cpu_seconds() -> f64 {
    cpu_time::ThreadTime::now().as_duration().as_secs_f64()
}
