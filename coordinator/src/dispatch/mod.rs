//! Dispatch: the queue of jobs with leases and the registry of workers, shared by the gRPC
//! service, the in-process evaluation threads and the [`RemoteEvaluator`]
//! (crate::evaluator::RemoteEvaluator) that hands the driver's batches over. Failures are
//! data: a worker reports them as such, a lost lease is one, and a job that fails
//! `max_attempts` times is returned to the driver as failed, which records it as invalid.
//!
//! All state sits behind one mutex held only for short, non-async critical sections.

pub mod service;

use crate::evaluator::Evaluated;
use coevo_common::evaluate::Job;
use std::collections::{BTreeSet, HashMap, VecDeque};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::Notify;

/// A job's id on the wire: unique within one coordinator process.
pub type JobId = u64;

/// What a batch's receiver gets: the job's index in the batch and its outcome.
pub type Outcome = (usize, Result<Evaluated, String>);

/// Timing and retry settings.
#[derive(Debug, Clone)]
pub struct DispatchConfig {
    /// How often workers heartbeat.
    pub heartbeat_interval: Duration,
    /// A worker silent this long loses its leases.
    pub lease_timeout: Duration,
    /// Attempts before a job is recorded as failed.
    pub max_attempts: u32,
}

impl Default for DispatchConfig {
    fn default() -> Self {
        DispatchConfig {
            heartbeat_interval: Duration::from_millis(500),
            lease_timeout: Duration::from_millis(3000),
            max_attempts: 3,
        }
    }
}

/// Why a dispatch call was refused (mapped to gRPC status codes by the service).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DispatchError {
    /// The worker id is not registered (re-register).
    #[error("unknown worker `{0}` (register again)")]
    UnknownWorker(String),
    /// The job id was never handed out by this coordinator.
    #[error("unknown job {0}")]
    UnknownJob(JobId),
    /// The versions do not match.
    #[error("{0}")]
    Version(String),
}

struct JobEntry {
    index: usize,
    job: Arc<Job>,
    bytes: Arc<(Vec<u8>, Vec<u8>)>,
    attempt: u32,
    lease: Option<String>,
    failures: Vec<String>,
    done: bool,
}

struct WorkerEntry {
    name: String,
    slots: u32,
    last_seen: Instant,
    leases: BTreeSet<JobId>,
    draining: bool,
    completed: u64,
}

#[derive(Default)]
struct Inner {
    epoch: u64,
    next_job: u64,
    next_worker: u64,
    pending: VecDeque<JobId>,
    jobs: HashMap<JobId, JobEntry>,
    workers: HashMap<String, WorkerEntry>,
    results: Option<Sender<Outcome>>,
}

/// A worker as the progress display shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerSummary {
    /// Its name.
    pub name: String,
    /// Its evaluation slots.
    pub slots: u32,
    /// Jobs it completed.
    pub completed: u64,
    /// Jobs it holds now.
    pub running: usize,
}

/// A job handed to a worker: its id, attempt, wire bytes and decoded form.
#[derive(Debug, Clone)]
pub struct Lease {
    /// The job id.
    pub id: JobId,
    /// Which attempt this is (1 first).
    pub attempt: u32,
    /// The job as it travels: its JSON without the brain, and the brain's bytes.
    pub bytes: Arc<(Vec<u8>, Vec<u8>)>,
    /// The job itself (for the in-process threads).
    pub job: Arc<Job>,
}

/// The shared dispatch state.
pub struct Dispatch {
    inner: Mutex<Inner>,
    notify: Notify,
    config: DispatchConfig,
}

/// The name of the in-process evaluation threads' lease holder.
pub const LOCAL_WORKER: &str = "local";

impl Dispatch {
    /// Empty dispatch. `epoch` separates the job ids of successive coordinator processes
    /// (a restarted coordinator never accepts a result for a job of its predecessor).
    pub fn new(config: DispatchConfig, epoch: u64) -> Arc<Dispatch> {
        let mut inner = Inner {
            epoch,
            ..Inner::default()
        };
        inner.workers.insert(
            LOCAL_WORKER.to_string(),
            WorkerEntry {
                name: LOCAL_WORKER.to_string(),
                slots: 0,
                last_seen: Instant::now(),
                leases: BTreeSet::new(),
                draining: false,
                completed: 0,
            },
        );
        Arc::new(Dispatch {
            inner: Mutex::new(inner),
            notify: Notify::new(),
            config,
        })
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The settings.
    pub fn config(&self) -> &DispatchConfig {
        &self.config
    }

    /// Waits for new jobs (or a timeout).
    pub fn notify(&self) -> &Notify {
        &self.notify
    }

    /// Queues a batch; outcomes arrive on the returned receiver, one per job.
    pub fn submit(&self, jobs: &[Job]) -> Receiver<Outcome> {
        let (tx, rx) = channel();
        let mut g = self.lock();
        g.jobs.retain(|_, j| !j.done && j.lease.is_some());
        g.pending.clear();
        for (index, job) in jobs.iter().enumerate() {
            let id = (g.epoch << 40) | g.next_job;
            g.next_job += 1;
            g.jobs.insert(
                id,
                JobEntry {
                    index,
                    bytes: Arc::new(coevo_proto::convert::encode_job(job)),
                    job: Arc::new(job.clone()),
                    attempt: 1,
                    lease: None,
                    failures: Vec::new(),
                    done: false,
                },
            );
            g.pending.push_back(id);
        }
        g.results = Some(tx);
        drop(g);
        self.notify.notify_waiters();
        rx
    }

    /// Drops every queued job (the driver stopped).
    pub fn cancel(&self) {
        let mut g = self.lock();
        g.pending.clear();
        g.jobs.clear();
        g.results = None;
    }

    /// Registers a worker; checks the protocol and science versions.
    pub fn register(
        &self,
        name: &str,
        slots: u32,
        protocol: u32,
        science: u32,
    ) -> Result<String, DispatchError> {
        if protocol != coevo_proto::PROTOCOL_VERSION || science != coevo_common::SCIENCE_VERSION {
            return Err(DispatchError::Version(format!(
                "version mismatch: the worker speaks protocol {protocol} and science {science}, the coordinator protocol {} and science {}",
                coevo_proto::PROTOCOL_VERSION,
                coevo_common::SCIENCE_VERSION
            )));
        }
        let mut g = self.lock();
        g.next_worker += 1;
        let id = format!("w{}-{}", g.epoch, g.next_worker);
        g.workers.insert(
            id.clone(),
            WorkerEntry {
                name: name.to_string(),
                slots,
                last_seen: Instant::now(),
                leases: BTreeSet::new(),
                draining: false,
                completed: 0,
            },
        );
        Ok(id)
    }

    /// Leases up to `n` jobs to `worker`.
    pub fn lease(&self, worker: &str, n: usize) -> Result<Vec<Lease>, DispatchError> {
        let mut g = self.lock();
        let w = g
            .workers
            .get_mut(worker)
            .ok_or_else(|| DispatchError::UnknownWorker(worker.to_string()))?;
        w.last_seen = Instant::now();
        if w.draining {
            return Ok(Vec::new());
        }
        let mut out = Vec::new();
        while out.len() < n {
            let Some(id) = g.pending.pop_front() else {
                break;
            };
            let Some(j) = g.jobs.get_mut(&id) else {
                continue;
            };
            j.lease = Some(worker.to_string());
            out.push(Lease {
                id,
                attempt: j.attempt,
                bytes: j.bytes.clone(),
                job: j.job.clone(),
            });
        }
        if let Some(w) = g.workers.get_mut(worker) {
            w.leases.extend(out.iter().map(|l| l.id));
        }
        Ok(out)
    }

    /// Whether `worker` holds the lease of attempt `attempt` of `job`: an error for an
    /// unknown worker or job, Ok(Some(note)) when the report would be ignored (duplicate or
    /// stale), Ok(None) when it is the current one.
    pub fn check_lease(
        &self,
        worker: &str,
        job: JobId,
        attempt: u32,
    ) -> Result<Option<String>, DispatchError> {
        let g = self.lock();
        if !g.workers.contains_key(worker) {
            return Err(DispatchError::UnknownWorker(worker.to_string()));
        }
        let j = g.jobs.get(&job).ok_or(DispatchError::UnknownJob(job))?;
        Ok(if j.done {
            Some("duplicate: the job is already done".into())
        } else if j.lease.as_deref() != Some(worker) || j.attempt != attempt {
            Some("stale: the lease has moved on".into())
        } else {
            None
        })
    }

    /// A worker's report. Ok(false) for a duplicate or stale report (ignored).
    pub fn report(
        &self,
        worker: &str,
        job: JobId,
        attempt: u32,
        outcome: Result<Evaluated, (String, bool)>,
    ) -> Result<(bool, String), DispatchError> {
        let mut g = self.lock();
        if !g.workers.contains_key(worker) {
            return Err(DispatchError::UnknownWorker(worker.to_string()));
        }
        let max = self.config.max_attempts;
        let Some(j) = g.jobs.get_mut(&job) else {
            return Err(DispatchError::UnknownJob(job));
        };
        if j.done {
            return Ok((false, "duplicate: the job is already done".into()));
        }
        if j.lease.as_deref() != Some(worker) || j.attempt != attempt {
            return Ok((false, "stale: the lease has moved on".into()));
        }
        j.lease = None;
        let index = j.index;
        let mut finished = None;
        let mut requeue = false;
        match outcome {
            Ok(mut evaluated) => {
                j.done = true;
                evaluated.result.restore_learned_brain(&j.job.brain);
                finished = Some(Ok(evaluated));
            }
            Err((message, retryable)) => {
                j.failures.push(message.clone());
                if retryable && j.attempt < max {
                    j.attempt += 1;
                    requeue = true;
                } else {
                    j.done = true;
                    finished = Some(Err(format!(
                        "failed after {} attempt(s): {}",
                        j.attempt,
                        j.failures.join("; ")
                    )));
                }
            }
        }
        if let Some(w) = g.workers.get_mut(worker) {
            w.leases.remove(&job);
            w.completed += u64::from(finished.is_some());
        }
        if requeue {
            g.pending.push_back(job);
        }
        if let (Some(outcome), Some(tx)) = (finished, &g.results) {
            let _ = tx.send((index, outcome));
        }
        drop(g);
        if requeue {
            self.notify.notify_waiters();
        }
        Ok((true, String::new()))
    }

    /// A heartbeat.
    pub fn heartbeat(&self, worker: &str, draining: bool) -> Result<(), DispatchError> {
        let mut g = self.lock();
        let w = g
            .workers
            .get_mut(worker)
            .ok_or_else(|| DispatchError::UnknownWorker(worker.to_string()))?;
        w.last_seen = Instant::now();
        w.draining = draining;
        Ok(())
    }

    /// A worker leaves: its leases go back to the queue.
    pub fn deregister(&self, worker: &str) -> Result<(), DispatchError> {
        let mut g = self.lock();
        let w = g
            .workers
            .remove(worker)
            .ok_or_else(|| DispatchError::UnknownWorker(worker.to_string()))?;
        Self::requeue(
            &mut g,
            w.leases,
            self.config.max_attempts,
            "its worker left",
        );
        drop(g);
        self.notify.notify_waiters();
        Ok(())
    }

    fn requeue(g: &mut Inner, leases: BTreeSet<JobId>, max: u32, why: &str) {
        for id in leases {
            let Some(j) = g.jobs.get_mut(&id) else {
                continue;
            };
            if j.done {
                continue;
            }
            j.lease = None;
            j.failures.push(format!("attempt {}: {why}", j.attempt));
            if j.attempt < max {
                j.attempt += 1;
                g.pending.push_front(id);
            } else {
                j.done = true;
                let msg = format!(
                    "failed after {} attempt(s): {}",
                    j.attempt,
                    j.failures.join("; ")
                );
                let index = j.index;
                if let Some(tx) = &g.results {
                    let _ = tx.send((index, Err(msg)));
                }
            }
        }
    }

    /// Expires the leases of workers silent for longer than the lease timeout; returns how
    /// many workers were dropped.
    pub fn reap(&self, now: Instant) -> usize {
        let mut g = self.lock();
        let timeout = self.config.lease_timeout;
        let dead: Vec<String> = g
            .workers
            .iter()
            .filter(|(id, w)| {
                id.as_str() != LOCAL_WORKER && now.duration_since(w.last_seen) > timeout
            })
            .map(|(id, _)| id.clone())
            .collect();
        for id in &dead {
            if let Some(w) = g.workers.remove(id) {
                tracing::warn!(worker = %w.name, leases = w.leases.len(), "worker lost: its jobs go back to the queue");
                Self::requeue(
                    &mut g,
                    w.leases,
                    self.config.max_attempts,
                    "its worker stopped heartbeating",
                );
            }
        }
        drop(g);
        if !dead.is_empty() {
            self.notify.notify_waiters();
        }
        dead.len()
    }

    /// The connected workers (not the local threads).
    pub fn workers(&self) -> Vec<WorkerSummary> {
        let g = self.lock();
        let mut v: Vec<WorkerSummary> = g
            .workers
            .iter()
            .filter(|(id, _)| id.as_str() != LOCAL_WORKER)
            .map(|(_, w)| WorkerSummary {
                name: w.name.clone(),
                slots: w.slots,
                completed: w.completed,
                running: w.leases.len(),
            })
            .collect();
        v.sort_by(|a, b| a.name.cmp(&b.name));
        v
    }
}
