//! The outcome of one job, typed the same way on every side: a worker makes it, the wire
//! carries it (`coevo_proto::outcome`), the coordinator's dispatch counts it, the driver
//! stores it (its [`Display`](std::fmt::Display) form, read back with
//! [`FromStr`](std::str::FromStr)). A finished job is an [`Evaluated`]; one that could not be
//! finished is a [`JobFailure`] naming its [`FailureKind`]. Pure data: which failures count
//! toward a job's poison limit is the coordinator's dispatch's business.

use crate::evaluate::JobResult;
use std::fmt;
use std::str::FromStr;

/// A finished evaluation: its result and the CPU seconds of the thread that computed it.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// What the job produced.
    pub result: JobResult,
    /// CPU seconds the evaluation took on the thread (local or remote) that ran it
    /// (bookkeeping for the report's compute table; never part of a result or the export).
    pub cpu_seconds: f64,
}

/// What one job ended as.
pub type JobOutcome = Result<Evaluated, JobFailure>;

/// Why an attempt at a job failed. Only failures that somebody reports count toward a job's
/// poison limit; a lease lost to the network is not a failure (the job is simply queued
/// again, see the coordinator's dispatch).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FailureKind {
    /// The worker could not decode the job it was given.
    InvalidJob,
    /// The science refused the job (`coevo_common::evaluate::EvalError`): deterministic.
    Evaluation,
    /// The evaluation panicked.
    Panic,
    /// The coordinator could not accept the worker's result (it failed validation).
    InvalidResult,
    /// No result within the job deadline: the lease was taken back (a hang is a failure).
    Timeout,
    /// The worker was lost (silent past the lease timeout) while it held the job: a job that
    /// kills its worker (out of memory, a stack overflow, a crash in native code) looks so.
    Crash,
}

crate::named_enum!(FailureKind, "failure kind", {
    InvalidJob => "invalid_job",
    Evaluation => "evaluation",
    Panic => "panic",
    InvalidResult => "invalid_result",
    Timeout => "timeout",
    Crash => "crash",
});

/// A failed job, or one failed attempt at it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobFailure {
    /// What kind of failure.
    pub kind: FailureKind,
    /// What went wrong, in words.
    pub message: String,
}

impl JobFailure {
    /// A failure of `kind`.
    pub fn new(kind: FailureKind, message: impl Into<String>) -> JobFailure {
        JobFailure {
            kind,
            message: message.into(),
        }
    }
}

impl fmt::Display for JobFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.kind, self.message)
    }
}

impl std::error::Error for JobFailure {}

impl FromStr for JobFailure {
    type Err = String;

    /// Reads the [`Display`](fmt::Display) form back. Text stored before failures were typed
    /// (no known kind in front) reads as an evaluation failure with the whole text as message.
    fn from_str(s: &str) -> Result<JobFailure, String> {
        Ok(match s.split_once(": ") {
            Some((kind, message)) if kind.parse::<FailureKind>().is_ok() => {
                JobFailure::new(kind.parse()?, message)
            }
            _ => JobFailure::new(FailureKind::Evaluation, s),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_survive_storage() {
        for kind in FailureKind::ALL {
            let f = JobFailure::new(kind, "the body has 11 modules: over the limit");
            assert_eq!(f.to_string().parse::<JobFailure>().unwrap(), f);
        }
        // Free text from an older database.
        let old: JobFailure = "failed after 3 attempt(s): x".parse().unwrap();
        assert_eq!(old.kind, FailureKind::Evaluation);
        assert_eq!(old.message, "failed after 3 attempt(s): x");
    }
}
