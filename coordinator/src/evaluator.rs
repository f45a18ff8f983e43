//! Evaluators: what runs a batch of jobs. The driver hands a batch over and receives each
//! result as it finishes, in any order; [`LocalEvaluator`] runs them on a pool of threads of
//! this machine, [`RemoteEvaluator`] queues them for workers over gRPC (and, optionally, for
//! threads of this machine too). A failed job's outcome is its error message; a finished
//! one carries the CPU time it took where it ran ([`Evaluated`]), for the report's compute
//! table (it is bookkeeping, not science: it never enters a result or the export).

use crate::dispatch::{Dispatch, LOCAL_WORKER};
use coevo_common::evaluate::{Job, JobResult, evaluate};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

/// A finished evaluation: its result and the CPU seconds of the thread that computed it.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// What the job produced.
    pub result: JobResult,
    /// CPU seconds the evaluation took on the thread (local or remote) that ran it.
    pub cpu_seconds: f64,
}

/// Evaluates one job on the calling thread, timing its CPU use.
pub fn evaluate_timed(job: &Job) -> Result<Evaluated, String> {
    let start = thread_cpu_seconds();
    let result = evaluate(job).map_err(|e| e.to_string())?;
    Ok(Evaluated {
        result,
        cpu_seconds: thread_cpu_seconds() - start,
    })
}

/// The calling thread's CPU time so far.
pub fn thread_cpu_seconds() -> f64 {
    cpu_time::ThreadTime::now().as_duration().as_secs_f64()
}

/// Runs batches of jobs.
pub trait Evaluator {
    /// Evaluates `jobs`, calling `on_result(index, result)` for each as it finishes; stops at
    /// the first error `on_result` returns and returns it.
    fn evaluate<E>(
        &self,
        jobs: &[Job],
        on_result: &mut dyn FnMut(usize, Result<Evaluated, String>) -> Result<(), E>,
    ) -> Result<(), E>;
}

/// Evaluates on `threads` threads of this machine, one job per thread at a time.
#[derive(Debug, Clone)]
pub struct LocalEvaluator {
    threads: usize,
}

impl LocalEvaluator {
    /// A pool of `threads` threads (at least one).
    pub fn new(threads: usize) -> LocalEvaluator {
        LocalEvaluator {
            threads: threads.max(1),
        }
    }

    /// The machine's cores.
    pub fn available_threads() -> usize {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

impl Evaluator for LocalEvaluator {
    fn evaluate<E>(
        &self,
        jobs: &[Job],
        on_result: &mut dyn FnMut(usize, Result<Evaluated, String>) -> Result<(), E>,
    ) -> Result<(), E> {
        let next = AtomicUsize::new(0);
        let stop = AtomicBool::new(false);
        std::thread::scope(|scope| {
            let (tx, rx) = std::sync::mpsc::channel();
            for _ in 0..self.threads.min(jobs.len()) {
                let tx = tx.clone();
                let (next, stop) = (&next, &stop);
                scope.spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(job) = jobs.get(i) else { break };
                        if tx.send((i, evaluate_timed(job))).is_err() {
                            break;
                        }
                    }
                });
            }
            drop(tx);
            for (i, result) in rx {
                if let Err(e) = on_result(i, result) {
                    stop.store(true, Ordering::Relaxed);
                    return Err(e);
                }
            }
            Ok(())
        })
    }
}

/// Queues batches on a [`Dispatch`] served to remote workers; `local_threads` threads of this
/// machine take jobs from the same queue.
pub struct RemoteEvaluator {
    dispatch: Arc<Dispatch>,
    local_threads: usize,
}

impl RemoteEvaluator {
    /// An evaluator over `dispatch`.
    pub fn new(dispatch: Arc<Dispatch>, local_threads: usize) -> RemoteEvaluator {
        RemoteEvaluator {
            dispatch,
            local_threads,
        }
    }
}

impl Evaluator for RemoteEvaluator {
    fn evaluate<E>(
        &self,
        jobs: &[Job],
        on_result: &mut dyn FnMut(usize, Result<Evaluated, String>) -> Result<(), E>,
    ) -> Result<(), E> {
        let results = self.dispatch.submit(jobs);
        let stop = AtomicBool::new(false);
        let dispatch = &self.dispatch;
        let outcome = std::thread::scope(|scope| {
            for _ in 0..self.local_threads {
                let stop = &stop;
                scope.spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        match dispatch.lease(LOCAL_WORKER, 1) {
                            Ok(leased) if !leased.is_empty() => {
                                for l in leased {
                                    let outcome = evaluate_timed(&l.job).map_err(|e| (e, false));
                                    let _ = dispatch.report(LOCAL_WORKER, l.id, l.attempt, outcome);
                                }
                            }
                            _ => std::thread::sleep(Duration::from_millis(10)),
                        }
                    }
                });
            }
            let mut received = 0;
            let mut result = Ok(());
            while received < jobs.len() {
                let Ok((i, outcome)) = results.recv() else {
                    break;
                };
                received += 1;
                if let Err(e) = on_result(i, outcome) {
                    result = Err(e);
                    break;
                }
            }
            stop.store(true, Ordering::Relaxed);
            result
        });
        if outcome.is_err() {
            self.dispatch.cancel();
        }
        outcome
    }
}
