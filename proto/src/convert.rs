//! Conversions between wire bytes and the science's types. Decoding validates everything the
//! science's own readers validate (genome structure, brain size, tree, config ranges), so a
//! malformed message is refused with a reason and never reaches a handler.

use crate::{JOB_FORMAT, RESULT_FORMAT};
use coevo_common::SCIENCE_VERSION;
use coevo_common::evaluate::{Job, JobResult};

/// Why a message was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// An encoding version this build does not read.
    #[error("{what} format {found} is not supported (expected {expected})")]
    Format {
        /// What was being decoded.
        what: &'static str,
        /// The version found.
        found: u32,
        /// The version expected.
        expected: u32,
    },
    /// The bytes do not decode to a valid value.
    #[error("invalid {what}: {message}")]
    Invalid {
        /// What was being decoded.
        what: &'static str,
        /// Why.
        message: String,
    },
}

/// Encodes a job.
pub fn encode_job(job: &Job) -> Vec<u8> {
    serde_json::to_vec(job).unwrap_or_default()
}

/// Decodes and validates a job.
pub fn decode_job(format: u32, bytes: &[u8]) -> Result<Job, WireError> {
    if format != JOB_FORMAT {
        return Err(WireError::Format {
            what: "job",
            found: format,
            expected: JOB_FORMAT,
        });
    }
    let job: Job = serde_json::from_slice(bytes).map_err(|e| WireError::Invalid {
        what: "job",
        message: e.to_string(),
    })?;
    job.config
        .validate()
        .map_err(|message| WireError::Invalid {
            what: "job config",
            message,
        })?;
    Ok(job)
}

/// Encodes a result.
pub fn encode_result(result: &JobResult) -> Vec<u8> {
    serde_json::to_vec(result).unwrap_or_default()
}

/// Decodes and validates a result.
pub fn decode_result(format: u32, bytes: &[u8]) -> Result<JobResult, WireError> {
    if format != RESULT_FORMAT {
        return Err(WireError::Format {
            what: "result",
            found: format,
            expected: RESULT_FORMAT,
        });
    }
    let r: JobResult = serde_json::from_slice(bytes).map_err(|e| WireError::Invalid {
        what: "result",
        message: e.to_string(),
    })?;
    if r.science_version != SCIENCE_VERSION {
        return Err(WireError::Invalid {
            what: "result",
            message: format!(
                "computed by science version {}, expected {SCIENCE_VERSION}",
                r.science_version
            ),
        });
    }
    if !(r.pre_fitness.is_finite() && r.post_fitness.is_finite()) {
        return Err(WireError::Invalid {
            what: "result",
            message: "non-finite fitness".into(),
        });
    }
    Ok(r)
}
