//! Delivering a report: a finished result (or failure) is kept and re-sent, with backoff,
//! through transport errors, reconnects and coordinator restarts, until the coordinator gives
//! a definite answer (accepted, a duplicate, refused as invalid, or an unknown job) or the
//! worker's drain deadline drops it. The coordinator accepts a valid result from whichever
//! worker delivers it first, so re-sending under a new registration is safe.

use crate::session::{NoSession, Session, fatal};
use coevo_proto::v1::ReportResultRequest;
use std::time::Duration;
use tonic::Code;

/// How a report ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Delivery {
    /// Accepted.
    Accepted,
    /// The coordinator answered but took nothing (duplicate, stale, invalid, unknown job).
    Declined(String),
    /// A fatal refusal stopped the worker.
    Fatal,
}

/// Sends `request` (of slot number `slot`) until the coordinator answers it definitely.
pub async fn deliver(session: &Session, mut request: ReportResultRequest, slot: usize) -> Delivery {
    let mut pause = Duration::from_millis(100);
    let mut tries = 0u32;
    loop {
        let mut r = match session.current(false).await {
            Ok(r) => r,
            Err(NoSession::Fatal | NoSession::Draining) => return Delivery::Fatal,
        };
        request.worker_id = r.worker_id.clone();
        tries += 1;
        match r.client.report_result(request.clone()).await {
            Ok(ack) => {
                let ack = ack.into_inner();
                return if ack.accepted {
                    tracing::info!(
                        slot,
                        job = request.job_id,
                        attempt = request.attempt,
                        "result reported"
                    );
                    Delivery::Accepted
                } else {
                    tracing::warn!(job = request.job_id, attempt = request.attempt, note = %ack.note, "report not taken");
                    Delivery::Declined(ack.note)
                };
            }
            Err(s) if final_answer(s.code(), tries) => {
                tracing::warn!(job = request.job_id, status = %s, tries, "report refused");
                return Delivery::Declined(s.message().to_string());
            }
            Err(s) => {
                if let Some(f) = fatal(&s) {
                    session.set_fatal(&f);
                    return Delivery::Fatal;
                }
                if tries == 1 || tries.is_multiple_of(20) {
                    tracing::warn!(job = request.job_id, tries, status = %s, "cannot deliver a result yet; keeping it and retrying");
                }
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(Duration::from_secs(2));
            }
        }
    }
}

/// Whether a status answers a report for good. Transport trouble (unavailable, deadline,
/// cancelled, aborted) is retried for as long as it takes; an error the coordinator's handler
/// returned (unknown, internal) a few times, in case a connection reset surfaced as one; any
/// other answer (invalid, unknown job, too large, unimplemented) ends it: re-sending the same
/// bytes would get the same answer. The job then drops out of the heartbeats, and its lease
/// goes back to the queue.
fn final_answer(code: Code, tries: u32) -> bool {
    match code {
        Code::Unavailable | Code::DeadlineExceeded | Code::Cancelled | Code::Aborted => false,
        Code::Unknown | Code::Internal => tries >= 10,
        Code::Unauthenticated | Code::FailedPrecondition => false,
        _ => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_transport_trouble_is_retried_for_ever() {
        assert!(!final_answer(Code::Unavailable, 1000));
        assert!(!final_answer(Code::Unknown, 3) && final_answer(Code::Unknown, 10));
        for code in [
            Code::InvalidArgument,
            Code::NotFound,
            Code::OutOfRange,
            Code::ResourceExhausted,
            Code::Unimplemented,
        ] {
            assert!(final_answer(code, 1), "{code:?}");
        }
    }
}
