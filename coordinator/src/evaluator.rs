//! Evaluators: what runs a batch of jobs. The driver hands a batch over and receives each
//! outcome as it finishes, in any order. There is one: [`QueueEvaluator`] queues the batch
//! on a [`Dispatch`], from which the coordinator's own threads and any remote workers (through
//! the gRPC service) take jobs; [`QueueEvaluator::local`] is the same without a server.
//!
//! What a thread runs is a `coevo_threads::eval_fn::EvalFn`: the science or, in tests of the
//! driver, the dispatch and resume, synthetic results that cost microseconds. The local threads
//! lend themselves to each other's RevDE batches when they are idle, as a worker's slots do
//! (`coevo_threads::spare_threads`; same bits).
//!
//! A finished job carries the CPU time it took where it ran ([`Evaluated`]), for the report's
//! compute table (bookkeeping, not science: it never enters a result or the export). A stop
//! is the dispatch's [`Lifecycle`](crate::dispatch::Lifecycle) leaving `Open`: the
//! evaluator sleeps until an outcome or a change of the dispatch arrives on the batch's
//! channel, and once the dispatch no longer leases it waits at most the drain timeout for the
//! jobs in flight. Every job of a batch is
//! always somewhere (see [`crate::dispatch::queue`]): queued, leased under a lease that
//! expires unless renewed, done or failed, so a batch ends once its jobs are done.

use crate::dispatch::{BatchEvent, BatchJob, Dispatch, DispatchConfig, LOCAL_WORKER, Outcome};
use coevo_common::evaluate::Job;
pub use coevo_common::outcome::Evaluated;
use coevo_common::outcome::{FailureKind, JobFailure, JobOutcome};
use coevo_threads::eval_fn::{EvalFn, science};
use std::sync::Arc;
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

/// The machine's cores.
pub fn available_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// How a batch ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BatchEnd {
    /// Every job's outcome was delivered.
    Complete,
    /// A stop was asked for: the jobs in flight were waited for (up to the drain timeout);
    /// `abandoned` were still running, and the batch's other jobs were never started.
    Stopped {
        /// Outcomes delivered after the stop (the jobs in flight that the drain waited for).
        drained: usize,
        /// Jobs still running when the drain ended.
        abandoned: usize,
    },
}

/// At most this many outcomes are handed over in one group.
pub const MAX_GROUP: usize = 256;

/// Runs batches of jobs.
pub trait Evaluator {
    /// Evaluates `jobs`, calling `on_results` with the outcomes `(index, outcome)` as they
    /// finish, in groups: a group is what had arrived when the evaluator woke (one outcome
    /// when they come slowly, up to [`MAX_GROUP`] when they come faster than they are
    /// stored), so the caller can store a group in one transaction and never holds an outcome
    /// back to wait for others. Stops at the first error `on_results` returns and returns it.
    fn evaluate<E>(
        &self,
        jobs: &[BatchJob],
        on_results: &mut dyn FnMut(Vec<Outcome>) -> Result<(), E>,
    ) -> Result<BatchEnd, E>;
}

/// Queues batches on a [`Dispatch`]; `local_threads` threads of this machine take jobs from
/// it, and so do remote workers when a gRPC service serves the same dispatch.
pub struct QueueEvaluator {
    dispatch: Arc<Dispatch>,
    drain_timeout: Duration,
}

impl QueueEvaluator {
    /// An evaluator over `dispatch` with `local_threads` threads running `eval`; a stop of
    /// the dispatch ([`Dispatch::stop`]) makes it drain: no new jobs, at most
    /// `drain_timeout` for those in flight.
    pub fn new(
        dispatch: Arc<Dispatch>,
        local_threads: usize,
        eval: EvalFn,
        drain_timeout: Duration,
    ) -> QueueEvaluator {
        for i in 0..local_threads {
            let (dispatch, eval) = (dispatch.clone(), eval.clone());
            // Detached: a drain that times out leaves them behind (the process exits).
            let spawned = std::thread::Builder::new()
                .name(format!("coevo-eval-{i}"))
                .spawn(move || local_thread(&dispatch, &*eval));
            if let Err(e) = spawned {
                tracing::error!(error = %e, "cannot start an evaluation thread");
            }
        }
        QueueEvaluator {
            dispatch,
            drain_timeout,
        }
    }

    /// `threads` threads of this machine running the science, no server, no stop.
    pub fn local(threads: usize) -> QueueEvaluator {
        let threads = threads.max(1);
        QueueEvaluator::new(
            Dispatch::new(DispatchConfig::default(), 0, threads as u32),
            threads,
            science(threads),
            Duration::from_secs(60),
        )
    }

    /// The dispatch it queues on.
    pub fn dispatch(&self) -> &Arc<Dispatch> {
        &self.dispatch
    }
}

impl Drop for QueueEvaluator {
    fn drop(&mut self) {
        self.dispatch.close();
    }
}

fn local_thread(dispatch: &Dispatch, eval: &(dyn Fn(&Job) -> JobOutcome + Send + Sync)) {
    while let Some(leased) = dispatch.lease_local(Duration::from_millis(500)) {
        for l in leased {
            // From the wire form, exactly as a worker gets it (only the body's brain rows; the
            // queue restores the learned brain into the whole one when the result arrives).
            let outcome = crate::dispatch::queue::decode_wire(&l.wire)
                .map_err(|e| JobFailure::new(FailureKind::InvalidJob, e.to_string()))
                .and_then(|job| eval(&job))
                .and_then(as_on_the_wire);
            let reported = match outcome {
                Ok(evaluated) => dispatch.report_result(LOCAL_WORKER, l.id, evaluated),
                Err(failure) => dispatch.report_failure(LOCAL_WORKER, l.id, l.attempt, failure),
            };
            if let Err(e) = reported {
                // The batch was cancelled under it (the driver stopped).
                tracing::debug!(error = %e, "a local result was not taken");
            }
        }
    }
}

/// A local result exactly as it would arrive from a worker: through its wire form and the
/// same validation, so where a job ran can never change what is stored.
fn as_on_the_wire(e: Evaluated) -> JobOutcome {
    let bytes = coevo_proto::convert::encode_result(&e.result);
    match coevo_proto::convert::decode_result(coevo_proto::RESULT_FORMAT, &bytes) {
        Ok(result) => Ok(Evaluated {
            result,
            cpu_seconds: e.cpu_seconds,
        }),
        Err(err) => Err(JobFailure::new(FailureKind::InvalidResult, err.to_string())),
    }
}

impl Evaluator for QueueEvaluator {
    fn evaluate<E>(
        &self,
        jobs: &[BatchJob],
        on_results: &mut dyn FnMut(Vec<Outcome>) -> Result<(), E>,
    ) -> Result<BatchEnd, E> {
        if !self.dispatch.lifecycle().leases() {
            // Stopped between batches: nothing of this one is handed out.
            return Ok(BatchEnd::Stopped {
                drained: 0,
                abandoned: 0,
            });
        }
        let results = self.dispatch.submit(jobs);
        let mut received = 0;
        let mut at_stop = 0;
        let mut drain_until: Option<Instant> = None;
        // `first` and whatever else has arrived, up to a group.
        let mut deliver = |first: Outcome, received: &mut usize| -> Result<(), E> {
            let mut group = vec![first];
            while group.len() < MAX_GROUP
                && let Ok(next) = results.try_recv()
            {
                if let BatchEvent::Outcome(next) = next {
                    group.push(next);
                }
            }
            *received += group.len();
            on_results(group).inspect_err(|_| self.dispatch.cancel())
        };
        while received < jobs.len() {
            // Read after the submit and after every event: a stop before the batch's channel
            // existed is seen here, one after it arrives on the channel.
            if drain_until.is_none() && !self.dispatch.lifecycle().leases() {
                let running = self.dispatch.status().jobs.running;
                tracing::warn!(
                    running,
                    drain_timeout_s = self.drain_timeout.as_secs(),
                    "stopping: no new jobs; waiting for the jobs in flight"
                );
                drain_until = Some(Instant::now() + self.drain_timeout);
                at_stop = received;
            }
            if let Some(until) = drain_until {
                let running = self.dispatch.status().jobs.running;
                if running == 0 || Instant::now() >= until {
                    let abandoned = self.dispatch.status().jobs.running;
                    // Cancelled first, then emptied: after the cancel nothing more is sent
                    // (nor answered `accepted`), so whatever arrived up to it is stored too,
                    // and nothing accepted is lost between the two.
                    self.dispatch.cancel();
                    while let Ok(event) = results.try_recv() {
                        if let BatchEvent::Outcome(first) = event {
                            deliver(first, &mut received)?;
                        }
                    }
                    if received == jobs.len() {
                        return Ok(BatchEnd::Complete);
                    }
                    return Ok(BatchEnd::Stopped {
                        drained: received - at_stop,
                        abandoned,
                    });
                }
            }
            let event = match drain_until {
                None => results.recv().map_err(|_| RecvTimeoutError::Disconnected),
                Some(until) => {
                    results.recv_timeout(until.saturating_duration_since(Instant::now()))
                }
            };
            match event {
                Ok(BatchEvent::Outcome(first)) => deliver(first, &mut received)?,
                Ok(BatchEvent::Changed) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    // Only a cancel drops the sender: the batch is not complete.
                    return Ok(BatchEnd::Stopped {
                        drained: received - at_stop,
                        abandoned: 0,
                    });
                }
            }
        }
        Ok(BatchEnd::Complete)
    }
}
