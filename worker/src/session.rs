//! The session with the coordinator: one registration shared by every slot, made on demand
//! and made again (under a new id) when the coordinator forgot this worker. Connecting retries with backoff and says so at warn
//! level (the URL, TLS or not, the error); a plain-http dial to a TLS coordinator is found out
//! and refused with that reason. Refusals that retrying cannot cure (token, versions, TLS
//! mismatch) are fatal and stop the worker. The heartbeat loop lives here too: it lists the
//! jobs the worker holds, so the coordinator renews exactly those leases.

use crate::{WorkerConfig, WorkerError};
use coevo_proto::v1::coordinator_client::CoordinatorClient;
use coevo_proto::v1::{HeartbeatRequest, RegisterRequest, WorkerState};
use coevo_proto::{MAX_MESSAGE_BYTES, PROTOCOL_VERSION};
use std::collections::BTreeSet;
use std::sync::Mutex;
use std::time::Duration;
use tokio::sync::watch;
use tonic::metadata::MetadataValue;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Request, Status};

/// Adds the token to every request.
#[derive(Clone)]
pub struct Token(Option<MetadataValue<tonic::metadata::Ascii>>);

impl Token {
    /// The header for `token`.
    pub fn new(token: Option<&str>) -> Result<Token, WorkerError> {
        Ok(Token(
            token
                .map(|t| format!("Bearer {t}").parse())
                .transpose()
                .map_err(|_| WorkerError::Unauthenticated("the token is not valid ASCII".into()))?,
        ))
    }
}

impl tonic::service::Interceptor for Token {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        if let Some(t) = &self.0 {
            req.metadata_mut().insert("authorization", t.clone());
        }
        Ok(req)
    }
}

/// A client of the coordinator.
pub type Client = CoordinatorClient<InterceptedService<Channel, Token>>;

/// A status that retrying cannot cure, as the worker's error.
pub fn fatal(status: &Status) -> Option<WorkerError> {
    match status.code() {
        Code::Unauthenticated => Some(WorkerError::Unauthenticated(status.message().to_string())),
        Code::FailedPrecondition => Some(WorkerError::Refused(status.message().to_string())),
        _ => None,
    }
}

/// Why [`Session::current`] gave no registration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoSession {
    /// A fatal refusal stopped the worker (see [`Session::fatal_error`]).
    Fatal,
    /// The worker drains (only for callers that asked to give up then).
    Draining,
}

/// One registration.
#[derive(Clone)]
pub struct Registration {
    /// The client (its channel reconnects by itself).
    pub client: Client,
    /// This worker's id at the coordinator.
    pub worker_id: String,
    /// How often to heartbeat.
    pub heartbeat: Duration,
    /// Which registration of this process this is (1 first).
    pub generation: u64,
}

/// The worker's session.
pub struct Session {
    config: WorkerConfig,
    /// The coordinator's URL and its endpoint (both change when `--coordinator-file` does).
    endpoint: Mutex<(String, Endpoint)>,
    token: Token,
    current: tokio::sync::Mutex<Option<Registration>>,
    generation: std::sync::atomic::AtomicU64,
    /// The jobs this worker holds (running, or with a result not yet delivered).
    pub running: Mutex<BTreeSet<u64>>,
    /// Of those, the ones evaluated whose report is on its way.
    pub delivering: Mutex<BTreeSet<u64>>,
    /// Jobs the coordinator took back at the job deadline: their slots stop waiting for them.
    dropped: watch::Sender<BTreeSet<u64>>,
    /// This process, as it names itself to the coordinator in every registration (name,
    /// process id, start time): the same process registering again is the same worker.
    instance: String,
    /// When a call last reached the coordinator.
    last_contact: Mutex<std::time::Instant>,
    fatal: watch::Sender<Option<WorkerError>>,
    drain: watch::Sender<bool>,
    complete: watch::Sender<bool>,
    health: crate::health::Health,
}

impl Session {
    /// A session for `config` (nothing is dialled yet).
    pub fn new(
        config: WorkerConfig,
        health: crate::health::Health,
    ) -> Result<Session, WorkerError> {
        let url = config.coordinator.clone();
        let endpoint = endpoint_for(&url, config.tls_ca.as_deref())?;
        let token = Token::new(config.token.as_deref())?;
        // (The name cut to 200 bytes: the coordinator takes at most 256.)
        let mut name = config.name.clone();
        while name.len() > 200 {
            name.pop();
        }
        let instance = format!(
            "{name}/{}/{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos())
        );
        Ok(Session {
            config,
            endpoint: Mutex::new((url, endpoint)),
            token,
            current: tokio::sync::Mutex::new(None),
            generation: std::sync::atomic::AtomicU64::new(0),
            running: Mutex::new(BTreeSet::new()),
            delivering: Mutex::new(BTreeSet::new()),
            dropped: watch::channel(BTreeSet::new()).0,
            instance,
            last_contact: Mutex::new(std::time::Instant::now()),
            fatal: watch::channel(None).0,
            drain: watch::channel(false).0,
            complete: watch::channel(false).0,
            health,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &WorkerConfig {
        &self.config
    }

    /// Stops the worker with a fatal error (kept even before anyone waits for it).
    pub fn set_fatal(&self, e: &WorkerError) {
        self.fatal.send_replace(Some(e.clone()));
    }

    /// Starts the drain: slots stop fetching, heartbeats say so.
    pub fn start_drain(&self) {
        self.drain.send_replace(true);
    }

    /// The coordinator said its study is complete. Unless the worker stays (`--stay`), its
    /// slots end and the worker exits 0; returns whether it does.
    pub fn study_complete(&self) -> bool {
        if self.config.stay {
            return false;
        }
        if !self.complete.send_replace(true) {
            tracing::info!(coordinator = %self.url(), "the study is complete: exiting");
        }
        true
    }

    /// Whether the study is complete (and the worker does not stay).
    pub fn is_complete(&self) -> bool {
        *self.complete.borrow()
    }

    /// Resolves once the study is complete and the worker does not stay.
    pub async fn completed(&self) {
        let mut rx = self.complete.subscribe();
        if rx.wait_for(|c| *c).await.is_err() {
            std::future::pending::<()>().await;
        }
    }

    /// Whether the worker drains, as a notification.
    pub fn draining(&self) -> watch::Receiver<bool> {
        self.drain.subscribe()
    }

    /// Resolves with the first fatal error.
    pub async fn fatal_error(&self) -> WorkerError {
        let mut rx = self.fatal.subscribe();
        loop {
            if let Some(e) = rx.borrow_and_update().clone() {
                return e;
            }
            if rx.changed().await.is_err() {
                std::future::pending::<()>().await;
            }
        }
    }

    /// The coordinator took `jobs` back at the job deadline: those still held are dropped
    /// (no longer listed, their results never reported) and their slots freed; a hung
    /// evaluation's thread is abandoned to finish, or not, on its own.
    pub fn drop_jobs(&self, jobs: &[u64]) {
        let mut held = self.running.lock().unwrap_or_else(|p| p.into_inner());
        for id in jobs {
            if held.remove(id) {
                tracing::warn!(
                    job = id,
                    "the coordinator took this job back at its deadline (no result in time): dropping it"
                );
                self.dropped.send_modify(|d| {
                    d.insert(*id);
                });
            }
        }
    }

    /// A new lease of job `id` starts: an earlier drop of it (which came while its result
    /// was being delivered) no longer applies.
    pub fn undrop(&self, id: u64) {
        self.dropped.send_if_modified(|d| d.remove(&id));
    }

    /// Resolves once job `id` is dropped ([`Session::drop_jobs`]), and forgets that it was.
    pub async fn dropped(&self, id: u64) {
        let mut rx = self.dropped.subscribe();
        if rx.wait_for(|d| d.contains(&id)).await.is_err() {
            std::future::pending::<()>().await;
        }
        self.dropped.send_modify(|d| {
            d.remove(&id);
        });
    }

    /// A call reached the coordinator.
    pub fn contact(&self) {
        *self.last_contact.lock().unwrap_or_else(|p| p.into_inner()) = std::time::Instant::now();
    }

    /// How long since a call last reached the coordinator.
    pub fn since_contact(&self) -> Duration {
        self.last_contact
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .elapsed()
    }

    /// The jobs held now.
    pub fn running_jobs(&self) -> Vec<u64> {
        self.running
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
            .copied()
            .collect()
    }

    /// Registration `generation` is no longer valid (the coordinator forgot this worker).
    pub async fn invalidate(&self, generation: u64) {
        let mut g = self.current.lock().await;
        if g.as_ref().is_some_and(|r| r.generation == generation) {
            *g = None;
            self.health.set_serving(false).await;
        }
    }

    /// The current registration, connecting and registering (with backoff, for as long as it
    /// takes) when there is none. Errs for a fatal refusal, and, with `until_drain`, when the
    /// worker starts draining while it waits.
    pub async fn current(&self, until_drain: bool) -> Result<Registration, NoSession> {
        let mut drain = self.draining();
        if until_drain && *drain.borrow() {
            return Err(NoSession::Draining);
        }
        let mut g = self.current.lock().await;
        if let Some(r) = g.as_ref() {
            return Ok(r.clone());
        }
        let mut backoff = Duration::from_millis(100);
        let mut failures = 0u32;
        let mut since_warn = tokio::time::Instant::now();
        loop {
            match self.register().await {
                Ok(r) => {
                    if failures > 0 {
                        tracing::warn!(coordinator = %self.url(), worker_id = %r.worker_id, "reached the coordinator again");
                    }
                    *g = Some(r.clone());
                    self.health.set_serving(true).await;
                    return Ok(r);
                }
                Err(Err(fatal)) => {
                    self.set_fatal(&fatal);
                    return Err(NoSession::Fatal);
                }
                Err(Ok(why)) => {
                    failures += 1;
                    if failures == 1 || since_warn.elapsed() >= Duration::from_secs(30) {
                        since_warn = tokio::time::Instant::now();
                        tracing::warn!(
                            coordinator = %self.url(),
                            tls = self.url().starts_with("https://"),
                            attempts = failures,
                            error = %why,
                            "cannot reach the coordinator; retrying"
                        );
                    }
                    let url = self.url();
                    if failures == 3
                        && url.starts_with("http://")
                        && crate::tls_probe::speaks_tls(&url).await
                    {
                        let e = WorkerError::TlsMismatch(url);
                        self.set_fatal(&e);
                        return Err(NoSession::Fatal);
                    }
                    tokio::select! {
                        () = tokio::time::sleep(backoff) => {}
                        _ = drain.wait_for(|d| *d), if until_drain => return Err(NoSession::Draining),
                    }
                    backoff = (backoff * 2).min(Duration::from_secs(3));
                }
            }
        }
    }

    /// The coordinator's URL now.
    pub fn url(&self) -> String {
        self.endpoint
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .0
            .clone()
    }

    /// With `--coordinator-file`: whether it names another coordinator than the one this
    /// registration dials (or is gone): the registration is then dropped and made again.
    pub fn coordinator_moved(&self) -> bool {
        let Some(file) = &self.config.coordinator_file else {
            return false;
        };
        match std::fs::read_to_string(file) {
            Ok(text) => {
                let url = text.trim();
                !url.is_empty() && url != self.url()
            }
            Err(e) => e.kind() == std::io::ErrorKind::NotFound,
        }
    }

    /// With `--coordinator-file`: the URL it holds now (the endpoint follows it); a removed
    /// file ends the worker as a complete study does.
    fn follow_coordinator_file(&self) -> Result<(), Result<String, WorkerError>> {
        let Some(file) = &self.config.coordinator_file else {
            return Ok(());
        };
        let url = match std::fs::read_to_string(file) {
            Ok(text) => text.trim().to_string(),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if self.study_complete() {
                    tracing::info!(file = %file.display(), "the coordinator's address file is gone: the study is over");
                }
                return Err(Ok(format!("{} is gone", file.display())));
            }
            Err(e) => return Err(Ok(format!("cannot read {}: {e}", file.display()))),
        };
        let mut current = self.endpoint.lock().unwrap_or_else(|p| p.into_inner());
        if !url.is_empty() && url != current.0 {
            let endpoint = endpoint_for(&url, self.config.tls_ca.as_deref()).map_err(Err)?;
            tracing::warn!(from = %current.0, to = %url, "the coordinator moved (its address file changed)");
            *current = (url, endpoint);
        }
        Ok(())
    }

    /// One connect and register: Ok, or Err(Ok(reason)) to retry, or Err(Err(fatal)).
    async fn register(&self) -> Result<Registration, Result<String, WorkerError>> {
        self.follow_coordinator_file()?;
        let endpoint = self
            .endpoint
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .1
            .clone();
        let channel = endpoint.connect().await.map_err(|e| Ok(error_chain(&e)))?;
        let mut client = CoordinatorClient::with_interceptor(channel, self.token.clone())
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES);
        let reg = client
            .register(RegisterRequest {
                worker_name: self.config.name.clone(),
                slots: self.config.threads as u32,
                protocol_version: PROTOCOL_VERSION,
                science_version: coevo_common::SCIENCE_VERSION,
                instance: self.instance.clone(),
                stays: self.config.stay,
            })
            .await
            .map_err(|s| match fatal(&s) {
                Some(f) => Err(f),
                // Hopeless: the registration itself is refused (`--threads 5000`, a name over
                // 256 bytes), and would be every time.
                None if s.code() == Code::InvalidArgument => Err(WorkerError::Refused(format!(
                    "the coordinator refused this worker's registration: {}",
                    s.message()
                ))),
                None => Ok(s.to_string()),
            })?
            .into_inner();
        let generation = self
            .generation
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst)
            + 1;
        self.contact();
        tracing::info!(worker_id = %reg.worker_id, "registered");
        Ok(Registration {
            client,
            worker_id: reg.worker_id,
            heartbeat: Duration::from_millis(u64::from(reg.heartbeat_interval_ms.max(50))),
            generation,
        })
    }

    /// Heartbeats until dropped: the jobs held, and whether the worker drains. Losing the
    /// coordinator (transport errors) and finding it again are said at warn level.
    pub async fn heartbeat_loop(&self) {
        let mut draining = self.draining();
        let mut failing_since: Option<tokio::time::Instant> = None;
        let mut last_warn = tokio::time::Instant::now();
        loop {
            let Ok(mut r) = self.current(false).await else {
                return;
            };
            let state = if *draining.borrow() {
                WorkerState::Draining
            } else {
                WorkerState::Active
            };
            let running = self.running_jobs();
            let sent = r
                .client
                .heartbeat(HeartbeatRequest {
                    worker_id: r.worker_id.clone(),
                    state: state as i32,
                    running: running.len() as u32,
                    delivering_jobs: {
                        let d = self.delivering.lock().unwrap_or_else(|p| p.into_inner());
                        running
                            .iter()
                            .copied()
                            .filter(|id| d.contains(id))
                            .collect()
                    },
                    running_jobs: running,
                })
                .await;
            match sent {
                Ok(answer) => {
                    self.contact();
                    if let Some(since) = failing_since.take() {
                        tracing::warn!(coordinator = %self.url(), after_s = since.elapsed().as_secs(), "reached the coordinator again");
                    }
                    let answer = answer.into_inner();
                    self.drop_jobs(&answer.drop_jobs);
                    if answer.study_complete && self.study_complete() {
                        return;
                    }
                }
                Err(s) if s.code() == Code::NotFound => {
                    self.contact();
                    tracing::warn!(worker_id = %r.worker_id, "the coordinator forgot this worker (restarted, or it thought us lost): registering again");
                    self.invalidate(r.generation).await;
                    continue;
                }
                Err(s) => {
                    if let Some(f) = fatal(&s) {
                        self.set_fatal(&f);
                        return;
                    }
                    if self.coordinator_moved() {
                        // Registering again dials the address the file names now.
                        self.invalidate(r.generation).await;
                        continue;
                    }
                    let now = tokio::time::Instant::now();
                    if failing_since.is_none() || now - last_warn >= Duration::from_secs(30) {
                        last_warn = now;
                        tracing::warn!(
                            coordinator = %self.url(),
                            tls = self.url().starts_with("https://"),
                            error = %s,
                            "cannot reach the coordinator; retrying (finished results are kept)"
                        );
                    }
                    failing_since.get_or_insert(now);
                }
            }
            // A drain is told at once (the coordinator then leases this worker nothing more).
            tokio::select! {
                () = tokio::time::sleep(r.heartbeat) => {}
                changed = draining.changed() => {
                    if changed.is_err() {
                        tokio::time::sleep(r.heartbeat).await;
                    }
                }
            }
        }
    }
}

/// The endpoint for the coordinator at `url`, trusting `tls_ca` for https://.
fn endpoint_for(url: &str, tls_ca: Option<&[u8]>) -> Result<Endpoint, WorkerError> {
    let mut endpoint = Endpoint::from_shared(url.to_string())
        .map_err(|_| WorkerError::Address(url.to_string()))?
        .connect_timeout(Duration::from_secs(3))
        // A connection whose peer vanished (a partition, a dead host) is noticed within
        // seconds, and no call waits forever (the long poll asks for 2 s).
        .http2_keep_alive_interval(Duration::from_secs(2))
        .keep_alive_timeout(Duration::from_secs(4))
        .keep_alive_while_idle(true)
        .timeout(Duration::from_secs(20));
    if url.starts_with("https://") {
        let mut tls = tonic::transport::ClientTlsConfig::new();
        if let Some(ca) = tls_ca {
            tls = tls.ca_certificate(tonic::transport::Certificate::from_pem(ca));
        }
        endpoint = endpoint
            .tls_config(tls)
            .map_err(|e| WorkerError::Address(format!("{url}: {e}")))?;
    } else if !url.starts_with("http://") {
        return Err(WorkerError::Address(format!(
            "{url} (the coordinator's URL starts with http:// or https://)"
        )));
    }
    Ok(endpoint)
}

/// An error with its causes, on one line.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}
