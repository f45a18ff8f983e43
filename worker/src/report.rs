//! Delivering a report: a finished result (or failure) is kept and re-sent, with backoff,
//! through transport errors, reconnects and coordinator restarts, until the coordinator gives
//! a definite answer (accepted, a duplicate, refused as invalid, or an unknown job) or the
//! worker's drain deadline drops it. The coordinator accepts a valid result from whichever
//! worker delivers it first, so re-sending under a new registration is safe.

use crate::session::{Session, fatal};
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

/// Sends `request` until the coordinator answers it definitely.
pub async fn deliver(session: &Session, mut request: ReportResultRequest) -> Delivery {
    let mut pause = Duration::from_millis(100);
    let mut tries = 0u32;
    loop {
        let Ok(mut r) = session.current().await else {
            return Delivery::Fatal;
        };
        request.worker_id = r.worker_id.clone();
        tries += 1;
        match r.client.report_result(request.clone()).await {
            Ok(ack) => {
                let ack = ack.into_inner();
                return if ack.accepted {
                    tracing::info!(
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
            Err(s) if s.code() == Code::InvalidArgument || s.code() == Code::NotFound => {
                tracing::warn!(job = request.job_id, status = %s, "report refused");
                return Delivery::Declined(s.message().to_string());
            }
            Err(s) => {
                if let Some(f) = fatal(&s) {
                    session.set_fatal(&f);
                    return Delivery::Fatal;
                }
                if tries == 1 || tries % 20 == 0 {
                    tracing::warn!(job = request.job_id, tries, status = %s, "cannot deliver a result yet; keeping it and retrying");
                }
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(Duration::from_secs(2));
            }
        }
    }
}
