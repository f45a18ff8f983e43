//! Dispatch: the [`queue`] of jobs with leases and the [`registry`] of workers behind one
//! mutex, shared by the gRPC [`service`], the coordinator's own evaluation threads and the
//! evaluator (crate::evaluator::QueueEvaluator) that hands the driver's batches over. Failures
//! are data ([`JobFailure`]): failures somebody reports, deadlines missed, and workers lost
//! while holding a job (a crash, taken back if the same process returns) count toward a
//! job's poison limit; leases lost to the network, to a worker that said goodbye or to a
//! stall go back to the queue without counting. The reaper ([`Dispatch::reap`]) measures its own lag: after the
//! coordinator itself was paused, every worker gets a grace period before anyone is reaped.
//!
//! Where the dispatch is in its life (open, draining after a stop, the study complete,
//! closed) is one [`Lifecycle`] under the same lock: the only form "stop" takes.
//!
//! Critical sections are short and never await.

pub mod auth;
pub mod connection_limit;
pub mod lifecycle;
pub mod queue;
pub mod registry;
pub mod service;

use coevo_common::evaluate::Job;
use coevo_common::outcome::{Evaluated, FailureKind, JobFailure, JobOutcome};
use coevo_proto::convert;
pub use lifecycle::Lifecycle;
pub use queue::LOCAL_WORKER;
use queue::{FailureOutcome, JobQueue, PoisonRule, QueueCounts, QueuedJob, ResultOutcome, WireJob};
pub use queue::{JobId, Lease, WorkerId};
use registry::WorkerRegistry;
pub use registry::WorkerSummary;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::Notify;

/// A job's index in its batch and its outcome.
pub type Outcome = (usize, JobOutcome);

/// What a batch's receiver gets.
// Nearly every event is an outcome: boxing it would allocate once per result for the sake of
// the rare `Changed`.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum BatchEvent {
    /// A job's outcome.
    Outcome(Outcome),
    /// The dispatch changed while it was not open (the stop itself, or a job in flight going
    /// back to the queue while draining): look at it again. Never sent while it is open.
    Changed,
}

/// Timing and failure settings (`[dispatch]` in the configuration, or flags).
#[derive(Debug, Clone, PartialEq)]
pub struct DispatchConfig {
    /// How often workers heartbeat.
    pub heartbeat_interval: Duration,
    /// A lease not renewed for this long, or a worker silent this long, is lost (its jobs go
    /// back to the queue, without counting as failures).
    pub lease_timeout: Duration,
    /// When a job that keeps failing is given up.
    pub poison: PoisonRule,
    /// A lease held longer than this is taken back and counts as a failed attempt (None:
    /// derived, [`queue::JobQueue::deadline`]: 20 times the slowest result so far, at least
    /// 10 minutes).
    pub job_timeout: Option<Duration>,
    /// How long a finished study's coordinator keeps answering "study complete" for workers
    /// that may not have heard it yet ([`Dispatch::awaited_workers`]) before it exits.
    pub linger: Duration,
}

impl Default for DispatchConfig {
    fn default() -> Self {
        DispatchConfig {
            heartbeat_interval: Duration::from_millis(500),
            lease_timeout: Duration::from_millis(3000),
            poison: PoisonRule {
                workers: 2,
                failures: 3,
                crashes: 3,
                wait: Duration::from_secs(120),
            },
            job_timeout: None,
            linger: Duration::from_secs(120),
        }
    }
}

impl DispatchConfig {
    /// The default settings with workers heartbeating every `heartbeat` and a lease lost
    /// after six missed heartbeats, never under the default 3 s (what `coevo bench-dispatch`
    /// runs with).
    pub fn with_heartbeat(heartbeat: Duration) -> DispatchConfig {
        let defaults = DispatchConfig::default();
        DispatchConfig {
            heartbeat_interval: heartbeat,
            lease_timeout: (heartbeat * 6).max(defaults.lease_timeout),
            ..defaults
        }
    }

    /// Checks the settings, naming the key.
    pub fn validate(&self) -> Result<(), String> {
        let hb = self.heartbeat_interval.as_millis();
        let lt = self.lease_timeout.as_millis();
        if !(50..=60_000).contains(&hb) {
            return Err(format!(
                "heartbeat_interval_ms = {hb} must be from 50 to 60000"
            ));
        }
        if lt < 3 * hb || lt > 3_600_000 {
            return Err(format!(
                "lease_timeout_ms = {lt} must be at least 3 x heartbeat_interval_ms ({}) and at most 3600000",
                3 * hb
            ));
        }
        if !(1..=100).contains(&self.poison.workers) {
            return Err(format!(
                "poison_workers = {} must be from 1 to 100",
                self.poison.workers
            ));
        }
        if let Some(t) = self.job_timeout
            && !(1..=30 * 86_400).contains(&t.as_secs())
        {
            return Err(format!(
                "job_timeout_secs = {} must be from 1 to 2592000",
                t.as_secs()
            ));
        }
        if self.linger > Duration::from_secs(86_400) {
            return Err(format!(
                "linger_secs = {} must be at most 86400",
                self.linger.as_secs()
            ));
        }
        if !(1..=100).contains(&self.poison.crashes) {
            return Err(format!(
                "poison_crashes = {} must be from 1 to 100",
                self.poison.crashes
            ));
        }
        if self.poison.wait > Duration::from_secs(86_400) {
            return Err(format!(
                "poison_wait_secs = {} must be at most 86400",
                self.poison.wait.as_secs()
            ));
        }
        if !(1..=1000).contains(&self.poison.failures) {
            return Err(format!(
                "poison_failures = {} must be from 1 to 1000",
                self.poison.failures
            ));
        }
        Ok(())
    }

    /// How often the reaper runs: a tenth of the lease timeout, between 10 and 200 ms.
    pub fn reaper_tick(&self) -> Duration {
        (self.lease_timeout / 10).clamp(Duration::from_millis(10), Duration::from_millis(200))
    }

    /// A reaper tick later than this means the coordinator itself was stalled: a third of
    /// the lease timeout (at most 1 s, at least 3 ticks), so a pause that could have cost
    /// anyone a lease is always seen as one.
    pub fn stall_threshold(&self) -> Duration {
        (self.lease_timeout / 3)
            .min(Duration::from_secs(1))
            .max(3 * self.reaper_tick())
    }
}

/// Why a dispatch call was refused (mapped to gRPC status codes by the service).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DispatchError {
    /// The worker id is not registered (re-register).
    #[error("unknown worker `{0}` (register again)")]
    UnknownWorker(String),
    /// The job id is not one of this study's jobs.
    #[error("unknown job {0}")]
    UnknownJob(JobId),
    /// The versions do not match.
    #[error(
        "version mismatch: the worker speaks protocol {worker_protocol} and science {worker_science}, the coordinator protocol {protocol} and science {science}"
    )]
    Version {
        /// The worker's protocol version.
        worker_protocol: u32,
        /// The worker's science version.
        worker_science: u32,
        /// The coordinator's protocol version.
        protocol: u32,
        /// The coordinator's science version.
        science: u32,
    },
}

/// The answer to a report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReportAck {
    /// Whether it changed anything.
    pub accepted: bool,
    /// Why not, when not.
    pub note: String,
}

impl ReportAck {
    fn yes() -> ReportAck {
        ReportAck {
            accepted: true,
            note: String::new(),
        }
    }

    fn no(note: impl Into<String>) -> ReportAck {
        ReportAck {
            accepted: false,
            note: note.into(),
        }
    }
}

/// What the dispatch holds, for the progress display.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DispatchStatus {
    /// The remote workers.
    pub workers: Vec<WorkerSummary>,
    /// Where the current batch's jobs are.
    pub jobs: QueueCounts,
    /// Leases expired and leases requeued (for any reason) so far.
    pub lost_leases: (u64, u64),
    /// Duplicate results that differed from the first (nondeterminism).
    pub mismatches: u64,
    /// Stalls of the coordinator survived.
    pub stalls: u64,
    /// The age of the oldest lease.
    pub oldest_lease: Duration,
}

struct Inner {
    queue: JobQueue,
    registry: WorkerRegistry,
    results: Option<Sender<BatchEvent>>,
    batches: u64,
    lifecycle: Lifecycle,
    mismatches: u64,
    stalls: u64,
}

/// Log lines said once the dispatch lock is released (a blocked stderr must never stall
/// every call behind the lock).
#[derive(Default)]
struct Later(Vec<Box<dyn FnOnce()>>);

impl Later {
    fn say(&mut self, line: impl FnOnce() + 'static) {
        self.0.push(Box::new(line));
    }

    fn run(self) {
        for line in self.0 {
            line();
        }
    }
}

/// The shared dispatch state.
pub struct Dispatch {
    inner: Mutex<Inner>,
    notify: Notify,
    local_wakeup: Condvar,
    config: DispatchConfig,
}

/// The id of a job: a digest of its run, individual and the bytes a worker is sent (see
/// [`queue::JobId`]; the brain rows the body reads, not the whole 49 KB brain: a digest of
/// that was 5% of a 1,000-worker batch's coordinator time).
pub fn job_id(run: i64, individual: u64, wire: &WireJob) -> JobId {
    convert::digest(&[
        &run.to_le_bytes(),
        &individual.to_le_bytes(),
        &wire.sent.json,
        &wire.sent.rows_le_bytes(),
        &wire.sent.brain,
    ])
}

/// The digest a result is compared by: its wire form's.
pub fn result_digest(evaluated: &Evaluated) -> u64 {
    convert::digest(&[&convert::encode_result(&evaluated.result)])
}

/// One job of a batch, with the run and individual it belongs to (they make its id). The job
/// is borrowed from the driver's candidates: the queue keeps only its wire form.
#[derive(Debug, Clone, Copy)]
pub struct BatchJob<'a> {
    /// The run's id in the database.
    pub run: i64,
    /// The individual's id within the run.
    pub individual: u64,
    /// The job.
    pub job: &'a Job,
}

impl Dispatch {
    /// Empty dispatch with `local_slots` of the coordinator's own threads. `epoch` separates
    /// the worker ids of successive coordinator processes.
    pub fn new(config: DispatchConfig, epoch: u64, local_slots: u32) -> Arc<Dispatch> {
        let mut registry = WorkerRegistry::new(epoch);
        if local_slots > 0 {
            registry.register_local(local_slots, Instant::now());
        }
        Arc::new(Dispatch {
            inner: Mutex::new(Inner {
                queue: JobQueue::new(),
                registry,
                results: None,
                batches: 0,
                lifecycle: Lifecycle::Open,
                mismatches: 0,
                stalls: 0,
            }),
            notify: Notify::new(),
            local_wakeup: Condvar::new(),
            config,
        })
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// After a change: long polls and the local threads look again, and so does a draining
    /// evaluator (jobs in flight may have gone back to the queue). Called without the lock.
    fn wake(&self) {
        self.notify.notify_waiters();
        self.local_wakeup.notify_all();
        let g = self.lock();
        if !g.lifecycle.leases()
            && let Some(tx) = &g.results
        {
            let _ = tx.send(BatchEvent::Changed);
        }
    }

    /// A transition of the lifecycle; everything waiting looks again.
    fn transition(&self, next: fn(Lifecycle) -> Lifecycle) {
        {
            let mut g = self.lock();
            g.lifecycle = next(g.lifecycle);
        }
        self.wake();
    }

    /// The settings.
    pub fn config(&self) -> &DispatchConfig {
        &self.config
    }

    /// Woken when jobs are queued (long polls wait on it).
    pub fn notify(&self) -> &Notify {
        &self.notify
    }

    /// Queues a batch; outcomes arrive on the returned receiver, one per job (and, once the
    /// dispatch is no longer open, [`BatchEvent::Changed`] at each change).
    pub fn submit(&self, jobs: &[BatchJob]) -> Receiver<BatchEvent> {
        let (tx, rx) = channel();
        let queued = jobs
            .iter()
            .enumerate()
            .map(|(index, b)| {
                let wire = WireJob::of(b.job);
                QueuedJob::new(job_id(b.run, b.individual, &wire), index, wire)
            })
            .collect();
        let mut g = self.lock();
        g.queue.submit(queued);
        g.results = Some(tx);
        g.batches += 1;
        drop(g);
        self.wake();
        rx
    }

    /// Drops every queued job (the driver stopped).
    pub fn cancel(&self) {
        let mut g = self.lock();
        g.queue.cancel();
        g.results = None;
    }

    /// A stop ([`Lifecycle::stop`]): no new leases from now on (the coordinator drains;
    /// results are still taken), or, once the study is complete, no more lingering.
    pub fn stop(&self) {
        self.transition(Lifecycle::stop);
    }

    /// The study is done ([`Lifecycle::complete`]): nothing will ever be leased again.
    /// Fetches and heartbeats say so from now on (workers exit on it unless told to stay),
    /// and open long polls answer now.
    pub fn complete_study(&self) {
        self.transition(Lifecycle::complete);
    }

    /// Ends the coordinator's own threads ([`Lifecycle::close`]).
    pub fn close(&self) {
        self.transition(Lifecycle::close);
    }

    /// Where the dispatch is in its life.
    pub fn lifecycle(&self) -> Lifecycle {
        self.lock().lifecycle
    }

    /// Whether the study is done (see [`Dispatch::complete_study`]).
    pub fn study_complete(&self) -> bool {
        self.lifecycle().study_complete()
    }

    /// The remote workers a finished study still waits for before its coordinator exits:
    /// those connected that do not stay (`--stay`), until they say goodbye, and those lost
    /// without a goodbye in the last 10 minutes, which may come back to hear the end.
    pub fn awaited_workers(&self) -> Vec<WorkerId> {
        self.lock().registry.awaited(Instant::now())
    }

    /// Registers a worker (a process that registered before, named by `instance`, gets its
    /// id back and the crashes counted against it are taken back); checks the versions.
    pub fn register(
        &self,
        name: &str,
        slots: u32,
        instance: &str,
        stays: bool,
        versions: (u32, u32),
    ) -> Result<WorkerId, DispatchError> {
        let (protocol, science) = versions;
        if protocol != coevo_proto::PROTOCOL_VERSION || science != coevo_common::SCIENCE_VERSION {
            return Err(DispatchError::Version {
                worker_protocol: protocol,
                worker_science: science,
                protocol: coevo_proto::PROTOCOL_VERSION,
                science: coevo_common::SCIENCE_VERSION,
            });
        }
        let mut g = self.lock();
        let (id, again) = g
            .registry
            .register(name, slots, instance, stays, Instant::now());
        let forgiven = if again { g.queue.forgive(&id) } else { 0 };
        drop(g);
        if forgiven > 0 {
            tracing::warn!(worker = %id, jobs = forgiven, "a worker thought lost is back (the same process): it did not crash, and the crashes counted against it are taken back");
        }
        self.wake();
        Ok(id)
    }

    /// Leases up to `n` jobs to `worker` (none while the worker or the coordinator drains).
    pub fn lease(&self, worker: &str, n: usize) -> Result<Vec<Lease>, DispatchError> {
        let now = Instant::now();
        let mut g = self.lock();
        let leases = g.lifecycle.leases();
        let w = g
            .registry
            .touch(worker, now)
            .ok_or_else(|| DispatchError::UnknownWorker(worker.to_string()))?;
        if w.draining || !leases {
            return Ok(Vec::new());
        }
        // The coordinator's own threads hold their leases until they report.
        let expires = if worker == LOCAL_WORKER {
            now + Duration::from_secs(100 * 365 * 86_400)
        } else {
            now + self.config.lease_timeout
        };
        let Inner {
            queue, registry, ..
        } = &mut *g;
        Ok(queue.lease(worker, n, now, expires, || Self::active(registry)))
    }

    /// The workers that can take jobs now (remote and local, with slots, not draining).
    fn active(registry: &WorkerRegistry) -> Vec<String> {
        registry
            .summaries()
            .into_iter()
            .map(|w| w.id)
            .chain(
                registry
                    .contains(LOCAL_WORKER)
                    .then(|| LOCAL_WORKER.to_string()),
            )
            .filter(|id| registry.get(id).is_some_and(|w| !w.draining && w.slots > 0))
            .collect()
    }

    /// For the coordinator's own threads: waits up to `wait` for a job; None once closed.
    pub fn lease_local(&self, wait: Duration) -> Option<Vec<Lease>> {
        let mut g = self.lock();
        loop {
            if g.lifecycle.is_closed() {
                return None;
            }
            if g.lifecycle.leases() {
                let now = Instant::now();
                let Inner {
                    queue, registry, ..
                } = &mut *g;
                let leased = queue.lease(
                    LOCAL_WORKER,
                    1,
                    now,
                    now + Duration::from_secs(3_153_600_000),
                    || Self::active(registry),
                );
                if !leased.is_empty() {
                    return Some(leased);
                }
            }
            let (guard, timeout) = self
                .local_wakeup
                .wait_timeout(g, wait)
                .unwrap_or_else(|p| p.into_inner());
            g = guard;
            if timeout.timed_out() {
                return Some(Vec::new());
            }
        }
    }

    /// A heartbeat: `running` are the jobs the worker holds; their leases are renewed, and
    /// its other leases older than one heartbeat interval go back to the queue. Returns the
    /// jobs it must drop (their lease was taken back at the job deadline). `delivering` (of
    /// `running`) are finished, their reports on the way: no deadline applies to them.
    pub fn heartbeat(
        &self,
        worker: &str,
        draining: bool,
        running: &[JobId],
        delivering: &[JobId],
    ) -> Result<Vec<JobId>, DispatchError> {
        let now = Instant::now();
        let mut g = self.lock();
        let w = g
            .registry
            .touch(worker, now)
            .ok_or_else(|| DispatchError::UnknownWorker(worker.to_string()))?;
        w.draining = draining;
        let missing = g.queue.renew(
            worker,
            running,
            now,
            now + self.config.lease_timeout,
            // A lease handed out recently may not have reached the worker's list yet (the
            // fetch answer and the heartbeat can cross, and be delayed on the way).
            (2 * self.config.heartbeat_interval).max(self.config.lease_timeout / 2),
        );
        g.queue.delivering(worker, delivering);
        let drop_jobs = g.queue.to_drop(worker, running);
        if !missing.is_empty() {
            let who = g.registry.describe(worker);
            drop(g);
            tracing::warn!(worker = %who, jobs = ?missing, "jobs leased to this worker are missing from its heartbeat (a lost fetch answer?): queued again");
            self.wake();
        }
        Ok(drop_jobs)
    }

    /// The deadline a worker is sent with a job: the job deadline now
    /// ([`queue::JobQueue::deadline`]) plus a tenth, at least 30 s, so that the coordinator,
    /// whose lease started earlier and which does not count its own pauses, takes a hung job
    /// back first; a worker's own timeout only frees its slot.
    pub fn worker_deadline(&self) -> Duration {
        let d = self.lock().queue.deadline(self.config.job_timeout);
        d + (d / 10).max(Duration::from_secs(30))
    }

    /// Checks a decoded result against the job it answers (the body its genotype develops
    /// into, that body's measures, the learned weights' count:
    /// [`coevo_common::evaluate::check_result`]), outside the lock. A job that is not pending
    /// (done, unknown) is not checked here: `report_result` answers it.
    pub fn check_result(&self, job: JobId, evaluated: &Evaluated) -> Result<(), String> {
        let wire = self.lock().queue.pending_wire(job);
        let Some(wire) = wire else {
            return Ok(());
        };
        let job = queue::decode_wire(&wire).map_err(|e| e.to_string())?;
        coevo_common::evaluate::check_result(&job, &evaluated.result)
            .map_err(|e| format!("the result does not answer its job: {e}"))
    }

    /// Whether `worker` holds lease `attempt` of `job`.
    pub fn holds(&self, worker: &str, job: JobId, attempt: u32) -> bool {
        matches!(
            self.lock().queue.state(job),
            Some(queue::JobState::Running { worker: w, attempt: a, .. }) if w == worker && *a == attempt
        )
    }

    /// Whether `job` is one of this coordinator's jobs; None while no batch was submitted yet
    /// (a resumed coordinator that is still reading its database cannot tell).
    pub fn knows(&self, job: JobId) -> Option<bool> {
        let g = self.lock();
        (g.batches > 0).then(|| g.queue.knows(job))
    }

    /// A valid result for `job` from `worker` (registered or not: a worker whose coordinator
    /// restarted still delivers what it computed). The first result is accepted; a later one
    /// is compared with it.
    pub fn report_result(
        &self,
        worker: &str,
        job: JobId,
        evaluated: Evaluated,
    ) -> Result<ReportAck, DispatchError> {
        let digest = result_digest(&evaluated);
        let mut later = Later::default();
        let mut g = self.lock();
        g.registry.touch(worker, Instant::now());
        let outcome = g
            .queue
            .complete(worker, job, digest, evaluated, Instant::now())
            .ok_or(DispatchError::UnknownJob(job))?;
        let ack = match outcome {
            ResultOutcome::Accepted {
                index,
                evaluated,
                earlier_failures,
            } => {
                if let Some(w) = g.registry.touch(worker, Instant::now()) {
                    w.completed += 1;
                }
                // A failure a worker reported (not a lost worker, not a deadline: those say
                // nothing of the science) before a success elsewhere.
                if let Some(f) = earlier_failures
                    .iter()
                    .find(|f| !matches!(f.failure.kind, FailureKind::Crash | FailureKind::Timeout))
                {
                    g.mismatches += 1;
                    let (a, b) = (g.registry.describe(&f.worker), g.registry.describe(worker));
                    let error = f.failure.to_string();
                    later.say(move || tracing::error!(job, failed_on = %a, error = %error, computed_by = %b, "nondeterminism or a broken worker: the job failed on one worker and succeeded on another (the result was kept)"));
                }
                if let Some(tx) = &g.results {
                    let _ = tx.send(BatchEvent::Outcome((index, Ok(*evaluated))));
                }
                ReportAck::yes()
            }
            ResultOutcome::Duplicate {
                first_worker,
                identical,
            } => {
                if identical {
                    ReportAck::no("duplicate: the job is done already (identical result)")
                } else if first_worker.is_empty() {
                    ReportAck::no("the job was given up as poison before this result arrived")
                } else {
                    g.mismatches += 1;
                    let (a, b) = (
                        g.registry.describe(&first_worker),
                        g.registry.describe(worker),
                    );
                    let note = format!(
                        "duplicate: the job is done already, and this result DIFFERS from the one {a} delivered (nondeterminism)"
                    );
                    later.say(move || tracing::error!(job, first = %a, second = %b, "nondeterminism: two workers computed different results for the same job (the first was kept); check their builds and CPUs"));
                    ReportAck::no(note)
                }
            }
        };
        drop(g);
        later.run();
        Ok(ack)
    }

    /// A failure of lease `attempt` of `job`, reported by `worker` (or found in its result).
    /// Counts only from the lease holder.
    pub fn report_failure(
        &self,
        worker: &str,
        job: JobId,
        attempt: u32,
        failure: JobFailure,
    ) -> Result<ReportAck, DispatchError> {
        let mut later = Later::default();
        let mut g = self.lock();
        g.registry.touch(worker, Instant::now());
        if failure.kind == FailureKind::Timeout {
            // The worker gave up at the deadline it was sent (a little past the
            // coordinator's own): the slot is free, the job goes back, nothing is counted.
            let held = g.queue.give_back(worker, job, attempt);
            drop(g);
            self.wake();
            return Ok(if held {
                ReportAck::yes()
            } else {
                ReportAck::no("stale: this worker does not hold the job's current lease")
            });
        }
        let who = g.registry.describe(worker);
        let error = failure.to_string();
        later.say(
            move || tracing::warn!(worker = %who, job, attempt, error = %error, "a job failed"),
        );
        let active = Self::active(&g.registry);
        let active: Vec<&str> = active.iter().map(String::as_str).collect();
        let outcome = g
            .queue
            .fail(
                worker,
                job,
                attempt,
                failure,
                self.config.poison,
                &active,
                Instant::now(),
            )
            .ok_or(DispatchError::UnknownJob(job))?;
        let ack = match outcome {
            FailureOutcome::Requeued => {
                crate::telemetry::retried();
                drop(g);
                self.wake();
                later.run();
                return Ok(ReportAck::yes());
            }
            FailureOutcome::Poisoned { index, failure } => {
                let error = failure.to_string();
                later.say(move || tracing::error!(job, error = %error, "poison job: given up, stored as failed"));
                if let Some(tx) = &g.results {
                    let _ = tx.send(BatchEvent::Outcome((index, Err(failure))));
                }
                ReportAck::yes()
            }
            FailureOutcome::Stale => {
                ReportAck::no("stale: this worker does not hold the job's current lease")
            }
        };
        drop(g);
        later.run();
        Ok(ack)
    }

    /// A worker leaves: its leases go back to the queue.
    pub fn deregister(&self, worker: &str) -> Result<(), DispatchError> {
        let mut g = self.lock();
        if !g.registry.remove(worker) {
            return Err(DispatchError::UnknownWorker(worker.to_string()));
        }
        g.queue.release(worker);
        drop(g);
        self.wake();
        Ok(())
    }

    /// The reaper's tick at `now`, `lag` after it was due. A lag over the stall threshold
    /// means the coordinator itself was paused: every worker and lease gets a fresh lease
    /// timeout instead of being reaped. Otherwise expired leases and silent workers' leases go
    /// back to the queue. Returns how many workers were dropped.
    pub fn reap(&self, now: Instant, lag: Duration) -> usize {
        let timeout = self.config.lease_timeout;
        let mut g = self.lock();
        if lag > self.config.stall_threshold() {
            g.stalls += 1;
            g.registry.grace(now);
            g.queue.extend_all(now + timeout, lag);
            drop(g);
            tracing::warn!(
                stalled_ms = lag.as_millis() as u64,
                grace_ms = timeout.as_millis() as u64,
                "the coordinator was stalled (paused, swapped or overloaded): every worker gets a grace period before anyone is reaped"
            );
            return 0;
        }
        let mut later = Later::default();
        let dead = g.registry.silent(now, timeout);
        for id in &dead {
            let who = g.registry.describe(id);
            g.registry.lose(id, now);
            let active = Self::active(&g.registry);
            let active: Vec<&str> = active.iter().map(String::as_str).collect();
            let back = g.queue.lost(id, self.config.poison, &active, now);
            let jobs = back.len();
            later.say(move || tracing::warn!(worker = %who, jobs, "worker lost (silent past the lease timeout): its jobs go back to the queue, each counted as a crash of that worker (taken back if it returns)"));
            for (job, outcome) in back {
                if let FailureOutcome::Poisoned { index, failure } = outcome {
                    let error = failure.to_string();
                    later.say(move || tracing::error!(job, error = %error, "a job that every worker holding it lost: poison, stored as failed"));
                    if let Some(tx) = &g.results {
                        let _ = tx.send(BatchEvent::Outcome((index, Err(failure))));
                    }
                }
            }
        }
        g.registry.prune(now);
        let expired = g.queue.expire(now);
        let deadline = g.queue.deadline(self.config.job_timeout);
        let Inner {
            queue, registry, ..
        } = &mut *g;
        let overdue = queue.overdue(now, deadline, self.config.poison, || Self::active(registry));
        let mut said = Vec::new();
        for (job, worker, outcome) in &overdue {
            let who = g.registry.describe(worker);
            if let FailureOutcome::Poisoned { index, failure } = outcome {
                if let Some(tx) = &g.results {
                    let _ = tx.send(BatchEvent::Outcome((*index, Err(failure.clone()))));
                }
                said.push((*job, who, Some(failure.to_string())));
            } else {
                crate::telemetry::retried();
                said.push((*job, who, None));
            }
        }
        drop(g);
        later.run();
        if !expired.is_empty() {
            tracing::warn!(jobs = ?expired, "leases expired without renewal: queued again");
        }
        for (job, worker, poison) in said {
            match poison {
                None => {
                    tracing::warn!(job, worker = %worker, deadline_secs = deadline.as_secs(), "no result within the job deadline: the lease is taken back, counted as a failed attempt, and the worker is told to drop the job")
                }
                Some(error) => {
                    tracing::error!(job, worker = %worker, error = %error, "no result within the job deadline, and the job is poison: given up, stored as failed")
                }
            }
        }
        if !dead.is_empty() || !expired.is_empty() || !overdue.is_empty() {
            self.wake();
        }
        dead.len()
    }

    /// The connected workers (not the coordinator's own threads).
    pub fn workers(&self) -> Vec<WorkerSummary> {
        self.lock().registry.summaries()
    }

    /// Workers, jobs and counters.
    pub fn status(&self) -> DispatchStatus {
        let g = self.lock();
        DispatchStatus {
            workers: g.registry.summaries(),
            jobs: g.queue.counts(),
            lost_leases: g.queue.lost_leases(),
            mismatches: g.mismatches,
            stalls: g.stalls,
            oldest_lease: g.queue.oldest_lease(Instant::now()),
        }
    }
}

#[cfg(test)]
mod tests;
