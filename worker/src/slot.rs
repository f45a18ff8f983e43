//! One evaluation slot: fetch one job (long poll), evaluate it on a blocking thread, deliver
//! the report, again, until the worker drains. A transient error never ends a slot: it waits
//! with backoff and tries again (a forgotten registration is made again first). While a job
//! is held (running, or its report not yet delivered) it is listed in the heartbeats, so its
//! lease stays alive.

use crate::report::{Delivery, deliver};
use crate::session::{Session, fatal};
use coevo_common::evaluate::evaluate;
use coevo_proto::outcome::{FailureKind, JobFailure};
use coevo_proto::v1::{FetchJobsRequest, LeasedJob, ReportResultRequest, report_result_request};
use coevo_proto::{RESULT_FORMAT, convert};
use std::sync::Arc;
use std::time::Duration;
use tonic::Code;

/// Runs slot number `slot` until the worker drains (or a fatal refusal).
pub async fn run(session: Arc<Session>, slot: usize) {
    let mut draining = session.draining();
    let mut backoff = Duration::from_millis(100);
    loop {
        // Also gives up waiting for a connection when the drain starts.
        let Ok(mut r) = session.current(true).await else {
            return;
        };
        let fetch = r.client.fetch_jobs(FetchJobsRequest {
            worker_id: r.worker_id.clone(),
            free_slots: 1,
            wait_ms: 2000,
        });
        // Not cancelled by a drain: an answer on its way may hold a lease, which is this
        // worker's job to finish (a draining worker is leased nothing more, so the poll ends
        // within its 2 s).
        let answer = fetch.await;
        let jobs = match answer {
            Ok(a) => {
                backoff = Duration::from_millis(100);
                a.into_inner().jobs
            }
            Err(s) => {
                if let Some(f) = fatal(&s) {
                    session.set_fatal(&f);
                    return;
                }
                if s.code() == Code::NotFound {
                    session.invalidate(r.generation).await;
                } else {
                    tracing::debug!(status = %s, "fetch failed; retrying");
                    tokio::select! {
                        () = tokio::time::sleep(backoff) => {}
                        _ = draining.wait_for(|d| *d) => return,
                    }
                    backoff = (backoff * 2).min(Duration::from_secs(3));
                }
                continue;
            }
        };
        tracing::debug!(jobs = jobs.len(), "fetched");
        for leased in jobs {
            if run_job(&session, leased, slot).await == Delivery::Fatal {
                return;
            }
        }
        if *draining.borrow() {
            return;
        }
    }
}

/// Evaluates one leased job and delivers its report; the job is listed as held meanwhile.
async fn run_job(session: &Session, leased: LeasedJob, slot: usize) -> Delivery {
    let id = leased.job_id;
    session
        .running
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .insert(id);
    let (outcome, cpu_seconds) = evaluate_leased(&leased).await;
    let request = ReportResultRequest {
        worker_id: String::new(),
        job_id: id,
        attempt: leased.attempt,
        outcome: Some(match outcome {
            Ok(bytes) => report_result_request::Outcome::Result(bytes),
            Err(failure) => report_result_request::Outcome::Failure(failure.to_wire()),
        }),
        result_format: RESULT_FORMAT,
        cpu_seconds,
    };
    let delivered = deliver(session, request, slot).await;
    session
        .running
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .remove(&id);
    delivered
}

/// The job's result bytes or its failure, and the CPU seconds it took.
async fn evaluate_leased(leased: &LeasedJob) -> (Result<Vec<u8>, JobFailure>, f64) {
    let job = match convert::decode_job(leased.job_format, &leased.job, &leased.brain) {
        Ok(job) => job,
        Err(e) => {
            return (
                Err(JobFailure::new(FailureKind::InvalidJob, e.to_string())),
                0.0,
            );
        }
    };
    let ran = tokio::task::spawn_blocking(move || {
        let start = thread_cpu_seconds();
        evaluate(&job).map(|r| (r, thread_cpu_seconds() - start))
    })
    .await;
    match ran {
        Ok(Ok((result, seconds))) => (Ok(convert::encode_result(&result)), seconds),
        Ok(Err(e)) => (
            Err(JobFailure::new(FailureKind::Evaluation, e.to_string())),
            0.0,
        ),
        Err(e) => (Err(JobFailure::new(FailureKind::Panic, e.to_string())), 0.0),
    }
}

/// The calling thread's CPU time so far (reported with each result, for the study's compute
/// table).
fn thread_cpu_seconds() -> f64 {
    cpu_time::ThreadTime::now().as_duration().as_secs_f64()
}
