//! The evaluation threads of a machine: what the worker's slots and the coordinator's own
//! threads share, below both (the coordinator does not depend on the worker). A job runs on
//! its thread and borrows idle ones for its RevDE batches ([`spare_threads`]); its CPU time is
//! its own thread's plus its helpers' ([`thread_cpu_seconds`]); and its outcome is typed: an
//! error of the science is a [`FailureKind::Evaluation`], a panic a [`FailureKind::Panic`]
//! with its message ([`evaluate_caught`]).
//!
//! ## Layout
//!
//! * [`error_line`]: how both binaries say an error, its causes on one line, each once;
//! * [`eval_fn`]: what a thread does with a job ([`eval_fn::EvalFn`]), and the science as one;
//! * [`spare_threads`]: the pool of a machine's evaluation threads, and the episodes of a
//!   batch run on the idle ones (same bits however many);
//! * this file: [`thread_cpu_seconds`], [`evaluate_timed`], [`evaluate_caught`],
//!   [`panic_message`].

pub mod error_line;
pub mod eval_fn;
pub mod spare_threads;

use coevo_common::evaluate::{Job, evaluate_with};
use coevo_common::outcome::{Evaluated, FailureKind, JobFailure, JobOutcome};
use spare_threads::SpareThreads;
use std::sync::Arc;

/// The calling thread's CPU time so far (bookkeeping for the compute table, never science).
pub fn thread_cpu_seconds() -> f64 {
    cpu_time::ThreadTime::now().as_duration().as_secs_f64()
}

/// Evaluates one job on the calling thread and whatever threads of `spare` are idle, timing
/// its CPU use (all of those threads'); an error of the science is an evaluation failure.
pub fn evaluate_timed(job: &Job, spare: &Arc<SpareThreads>) -> JobOutcome {
    let threads = spare.job();
    let start = thread_cpu_seconds();
    let result = evaluate_with(job, &threads)
        .map_err(|e| JobFailure::new(FailureKind::Evaluation, e.to_string()))?;
    Ok(Evaluated {
        result,
        cpu_seconds: thread_cpu_seconds() - start + threads.helper_cpu_seconds(),
    })
}

/// [`evaluate_timed`], a panic (of the job's own thread or of a helper's) turned into a
/// failure with the panic's message.
pub fn evaluate_caught(job: &Job, spare: &Arc<SpareThreads>) -> JobOutcome {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| evaluate_timed(job, spare)))
        .unwrap_or_else(|p| Err(JobFailure::new(FailureKind::Panic, panic_message(&*p))))
}

/// A panic's message (its payload as text, or a placeholder when it is neither `&str` nor
/// `String`).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic whose payload is not text".to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panics_message_is_kept_whatever_its_type() {
        let caught = std::panic::catch_unwind(|| panic!("plain")).unwrap_err();
        assert_eq!(panic_message(&*caught), "plain");
        let n = 3;
        let caught = std::panic::catch_unwind(|| panic!("formatted {n}")).unwrap_err();
        assert_eq!(panic_message(&*caught), "formatted 3");
        let caught = std::panic::catch_unwind(|| std::panic::panic_any(7u8)).unwrap_err();
        assert_eq!(panic_message(&*caught), "a panic whose payload is not text");
    }

    #[test]
    fn cpu_time_moves_forward() {
        let a = thread_cpu_seconds();
        let mut x = 0u64;
        for i in 0..2_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(x);
        assert!(thread_cpu_seconds() > a);
    }
}
