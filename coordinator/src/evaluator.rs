//! Evaluators: what runs a batch of jobs. The driver hands a batch over and receives each
//! result as it finishes, in any order; [`LocalEvaluator`] runs them on a pool of threads of
//! this machine (remote workers come behind the same seam).

use coevo_common::evaluate::{EvalError, Job, JobResult, evaluate};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Runs batches of jobs.
pub trait Evaluator {
    /// Evaluates `jobs`, calling `on_result(index, result)` for each as it finishes; stops at
    /// the first error `on_result` returns and returns it.
    fn evaluate<E>(
        &self,
        jobs: &[Job],
        on_result: &mut dyn FnMut(usize, Result<JobResult, EvalError>) -> Result<(), E>,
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
        on_result: &mut dyn FnMut(usize, Result<JobResult, EvalError>) -> Result<(), E>,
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
                        if tx.send((i, evaluate(job))).is_err() {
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
