//! Conversions between wire bytes and the science's types. Decoding validates everything the
//! science's own readers validate (genome structure, brain size, tree, config ranges), so a
//! malformed message is refused with a reason and never reaches a handler.

use crate::{JOB_FORMAT, RESULT_FORMAT};
use coevo_common::SCIENCE_VERSION;
use coevo_common::evaluate::{Job, JobResult};
use coevo_common::genotype::brain::{BrainGenotype, ROWS};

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

/// A job without its brain: the brain travels as raw bytes beside it (a quarter the size of
/// its JSON).
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct WireJob {
    body: coevo_common::genotype::BodyGenotype,
    query: coevo_common::develop::QueryMechanism,
    config: coevo_common::config::EvalConfig,
    seed: u64,
    learn: bool,
}

/// A job as it travels to a worker: its JSON without the brain, and the brain rows its body
/// reads (see `LeasedJob` in the `.proto`).
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedJob {
    /// The JSON without the brain (job format 1).
    pub json: crate::Bytes,
    /// The brain rows sent, strictly increasing.
    pub brain_rows: Vec<u32>,
    /// Those rows of the brain, SLOTS little-endian f64 each.
    pub brain: crate::Bytes,
}

impl EncodedJob {
    /// The rows as little-endian u32 bytes (for digests of what a worker is sent).
    pub fn rows_le_bytes(&self) -> Vec<u8> {
        self.brain_rows
            .iter()
            .flat_map(|r| r.to_le_bytes())
            .collect()
    }
}

/// Encodes a job for a worker: its JSON without the brain, and only the brain rows its body
/// reads ([`Job::brain_rows`]; none when the body cannot be laid out). The job a worker
/// decodes from it has zeros in every other row and evaluates to the same bits.
pub fn encode_job(job: &Job) -> EncodedJob {
    let wire = WireJob {
        body: job.body.clone(),
        query: job.query,
        config: job.config.clone(),
        seed: job.seed,
        learn: job.learn,
    };
    let rows = job.brain_rows().unwrap_or_default();
    EncodedJob {
        json: serde_json::to_vec(&wire).unwrap_or_default().into(),
        brain_rows: rows.iter().map(|&r| r as u32).collect(),
        brain: job.brain.rows_to_le_bytes(&rows).into(),
    }
}

/// Decodes and validates a job: `brain` holds the rows `brain_rows` of its brain (every other
/// row is zero).
pub fn decode_job(
    format: u32,
    bytes: &[u8],
    brain_rows: &[u32],
    brain: &[u8],
) -> Result<Job, WireError> {
    if format != JOB_FORMAT {
        return Err(WireError::Format {
            what: "job",
            found: format,
            expected: JOB_FORMAT,
        });
    }
    let invalid = |what, message: String| WireError::Invalid { what, message };
    let wire: WireJob = serde_json::from_slice(bytes).map_err(|e| invalid("job", e.to_string()))?;
    if brain_rows.len() > ROWS {
        return Err(invalid(
            "brain",
            format!("{} brain rows sent, a brain has {ROWS}", brain_rows.len()),
        ));
    }
    let rows: Vec<usize> = brain_rows.iter().map(|&r| r as usize).collect();
    let brain = BrainGenotype::from_rows_le_bytes(&rows, brain).map_err(|m| invalid("brain", m))?;
    let job = Job {
        body: wire.body,
        brain,
        query: wire.query,
        config: wire.config,
        seed: wire.seed,
        learn: wire.learn,
    };
    job.config
        .validate()
        .map_err(|message| WireError::Invalid {
            what: "job config",
            message,
        })?;
    // The rows sent must be the ones the body reads: a zero in a row it reads would change the
    // result silently.
    if let Some(read) = job.brain_rows()
        && read != rows
    {
        return Err(invalid(
            "brain",
            format!("the body reads brain rows {read:?}, but rows {rows:?} were sent"),
        ));
    }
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

/// Validates a reported CPU time: finite and not negative.
pub fn decode_cpu_seconds(seconds: f64) -> Result<f64, WireError> {
    if seconds.is_finite() && seconds >= 0.0 {
        Ok(seconds)
    } else {
        Err(WireError::Invalid {
            what: "cpu_seconds",
            message: format!("{seconds} is not a CPU time (finite, >= 0)"),
        })
    }
}

/// A stable 64-bit digest (FNV-1a) of byte strings, each length-prefixed: the same bytes give
/// the same digest on every machine and build. The coordinator derives job ids from it (so a
/// restarted coordinator recognises its predecessor's jobs, and another study's are unknown to
/// it) and compares results by it.
pub fn digest(parts: &[&[u8]]) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut h = OFFSET;
    let mut eat = |b: u8| {
        h ^= u64::from(b);
        h = h.wrapping_mul(PRIME);
    };
    for part in parts {
        for b in (part.len() as u64).to_le_bytes() {
            eat(b);
        }
        for &b in *part {
            eat(b);
        }
    }
    h
}

#[cfg(test)]
mod digest_tests {
    use super::digest;

    #[test]
    fn digests_are_stable_and_separate_parts() {
        // Fixed forever (computed independently: FNV-1a 64 of 5u64 LE then b"coevo").
        assert_eq!(digest(&[b"coevo"]), 0x9f65_d4e6_b89e_6172);
        assert_ne!(digest(&[b"ab", b"c"]), digest(&[b"a", b"bc"]));
        assert_ne!(digest(&[b"job"]), digest(&[b"jo"]));
    }
}

#[cfg(test)]
mod job_tests {
    use super::*;
    use coevo_common::config::EvalConfig;
    use coevo_common::develop::QueryMechanism;
    use coevo_common::genotype::BodyGenotype;
    use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
    use coevo_common::rng::from_u64;

    /// A job whose body has at least two hinges.
    fn job() -> Job {
        let mut tracker = InnovationTracker::new();
        (0..)
            .map(|seed| Job {
                body: BodyGenotype::random(
                    &mut tracker,
                    &CppnMutationConfig::default(),
                    &mut from_u64(seed),
                ),
                brain: BrainGenotype::random(&mut from_u64(1000 + seed)),
                query: QueryMechanism::Bfs,
                config: EvalConfig::default(),
                seed,
                learn: true,
            })
            .find(|j| j.brain_rows().is_some_and(|r| r.len() >= 2))
            .unwrap()
    }

    fn decode(e: &EncodedJob) -> Result<Job, WireError> {
        decode_job(JOB_FORMAT, &e.json, &e.brain_rows, &e.brain)
    }

    #[test]
    fn a_job_travels_with_its_bodys_rows_only() {
        let job = job();
        let e = encode_job(&job);
        let rows = job.brain_rows().unwrap();
        assert_eq!(e.brain_rows.len(), rows.len());
        assert_eq!(e.brain.len(), rows.len() * 14 * 8);
        let back = decode(&e).unwrap();
        assert_eq!((back.body.clone(), back.seed), (job.body.clone(), job.seed));
        for r in 0..ROWS {
            for s in 0..14 {
                let expected = if rows.contains(&r) {
                    job.brain.get(r, s)
                } else {
                    0.0
                };
                assert_eq!(back.brain.get(r, s).to_bits(), expected.to_bits());
            }
        }
        // Encoding what a worker decoded gives the same bytes (the digests agree).
        assert_eq!(encode_job(&back), e);
    }

    #[test]
    fn rows_that_are_not_the_bodys_are_refused_with_the_reason() {
        let e = encode_job(&job());
        let refused = |e: &EncodedJob| decode(e).unwrap_err().to_string();
        // A row missing (and its bytes with it): the body would read a zero.
        let mut missing = e.clone();
        missing.brain_rows.pop();
        missing.brain = e.brain.slice(..e.brain.len() - 14 * 8);
        assert!(
            refused(&missing).contains("but rows"),
            "{}",
            refused(&missing)
        );
        // A row the body does not read, added.
        let mut extra = e.clone();
        let spare = (0..ROWS as u32)
            .find(|r| !e.brain_rows.contains(r))
            .unwrap();
        extra.brain_rows.push(spare);
        extra.brain_rows.sort_unstable();
        extra.brain = [&e.brain[..], &[0u8; 14 * 8]].concat().into();
        assert!(refused(&extra).contains("but rows"), "{}", refused(&extra));
        // More rows than a brain has, out of range, or repeated.
        let mut many = e.clone();
        many.brain_rows = vec![0; ROWS + 1];
        assert!(refused(&many).contains("441 brain rows sent"));
        let mut out = e.clone();
        *out.brain_rows.last_mut().unwrap() = 440;
        assert!(refused(&out).contains("row 440 is out of range"));
        let mut twice = e.clone();
        twice.brain_rows[1] = twice.brain_rows[0];
        assert!(refused(&twice).contains("strictly increasing"));
        // A brain of the wrong length.
        let mut short = e.clone();
        short.brain = e.brain.slice(1..);
        assert!(refused(&short).contains("bytes"), "{}", refused(&short));
    }
}
