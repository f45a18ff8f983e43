//! What a thread does with a job ([`EvalFn`]): the science ([`science`]: the timed evaluation
//! with a pool of spare threads, a panic turned into a failure), or in the coordinator's tests
//! synthetic results that cost microseconds (`coevo_coordinator::synthetic`).

use crate::spare_threads::SpareThreads;
use coevo_common::evaluate::Job;
use coevo_common::outcome::JobOutcome;
use std::sync::Arc;

/// What a thread does with a job.
pub type EvalFn = Arc<dyn Fn(&Job) -> JobOutcome + Send + Sync>;

/// The science for `threads` local threads: `coevo_threads::evaluate_timed` with one pool
/// of spare threads among them, a panic turned into a failure
/// (`coevo_threads::evaluate_caught`).
pub fn science(threads: usize) -> EvalFn {
    let spare = SpareThreads::new(threads);
    Arc::new(move |job: &Job| crate::evaluate_caught(job, &spare))
}
