//! The worker's evaluation slots and the one fetcher that feeds them. The fetcher long-polls
//! for as many jobs as there are idle slots, in one call (a 32-thread worker keeps one poll
//! open, not 32: a thousand such workers cost a coordinator 1,000 polls, not 32,000), and
//! hands each job to an idle slot, which evaluates it on a blocking thread and delivers the
//! report. A transient error never ends the fetcher: it waits with backoff and tries again (a
//! forgotten registration is made again first). While a job is held (running, or its report
//! not yet delivered) it is listed in the heartbeats, so its lease stays alive. The fetcher
//! ends when the worker drains or the coordinator says its study is complete; each slot then
//! finishes its job and ends. The slots share one [`SpareThreads`] pool: an idle slot's thread
//! runs episodes of the running jobs' RevDE batches (same bits).

use crate::report::{Delivery, deliver};
use crate::session::{Session, fatal};
use coevo_common::outcome::{FailureKind, JobFailure};
use coevo_proto::v1::{FetchJobsRequest, LeasedJob, ReportResultRequest, report_result_request};
use coevo_proto::{RESULT_FORMAT, convert};
use coevo_threads::spare_threads::SpareThreads;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{Mutex, OwnedSemaphorePermit, Semaphore, mpsc};
use tonic::Code;

/// The most jobs one fetch asks for (a paper job is about 3 KB on the wire, its body's brain
/// rows included: 64 stay far below the 16 MiB message limit, whatever the thread count).
const MAX_JOBS_PER_FETCH: usize = 64;

/// A job for a slot, with the idle-slot permit it holds until the slot is done with it.
type Handed = (LeasedJob, OwnedSemaphorePermit);

/// Starts the fetcher and `threads` slots in `tasks`; they end together (see the module).
pub fn start(session: &Arc<Session>, threads: usize, tasks: &mut tokio::task::JoinSet<()>) {
    let idle = Arc::new(Semaphore::new(threads));
    let (hand, jobs) = mpsc::channel::<Handed>(threads);
    let jobs = Arc::new(Mutex::new(jobs));
    let spare = SpareThreads::new(threads);
    tasks.spawn(fetch(session.clone(), idle, hand));
    for slot in 0..threads {
        tasks.spawn(run(session.clone(), jobs.clone(), spare.clone(), slot));
    }
}

/// The fetcher: while a slot is idle, asks for as many jobs as slots are idle.
async fn fetch(session: Arc<Session>, idle: Arc<Semaphore>, hand: mpsc::Sender<Handed>) {
    let mut draining = session.draining();
    let mut backoff = Duration::from_millis(100);
    loop {
        // Wait for an idle slot (or the drain), then take every idle slot there is.
        let first = tokio::select! {
            p = idle.clone().acquire_owned() => match p {
                Ok(p) => p,
                Err(_) => return,
            },
            _ = draining.wait_for(|d| *d) => return,
        };
        let mut permits = vec![first];
        while permits.len() < MAX_JOBS_PER_FETCH
            && let Ok(p) = idle.clone().try_acquire_owned()
        {
            permits.push(p);
        }
        // Also gives up waiting for a connection when the drain starts.
        let Ok(mut r) = session.current(true).await else {
            return;
        };
        let fetch = r.client.fetch_jobs(FetchJobsRequest {
            worker_id: r.worker_id.clone(),
            free_slots: permits.len() as u32,
            wait_ms: 2000,
        });
        // Not cancelled by a drain: an answer on its way may hold leases, which are this
        // worker's jobs to finish (a draining worker is leased nothing more, so the poll ends
        // within its 2 s).
        let answer = fetch.await;
        let jobs = match answer {
            Ok(a) => {
                backoff = Duration::from_millis(100);
                let a = a.into_inner();
                // A complete study leases nothing; the worker ends unless it stays.
                if a.study_complete && a.jobs.is_empty() {
                    if session.study_complete() {
                        return;
                    }
                    // --stay: ask again now and then (a complete study answers at once).
                    drop(permits);
                    tokio::select! {
                        () = tokio::time::sleep(Duration::from_secs(2)) => {}
                        _ = draining.wait_for(|d| *d) => return,
                    }
                    continue;
                }
                a.jobs
            }
            Err(s) => {
                drop(permits);
                if let Some(f) = fatal(&s) {
                    session.set_fatal(&f);
                    return;
                }
                if s.code() == Code::NotFound || session.coordinator_moved() {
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
        tracing::debug!(jobs = jobs.len(), asked = permits.len(), "fetched");
        // Held from now (before a slot starts on it): its lease is renewed meanwhile.
        for j in &jobs {
            session
                .running
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .insert(j.job_id);
        }
        // Each job takes an idle slot's permit; the permits left over free their slots. (The
        // coordinator never leases more than asked; one that did would see the extra jobs'
        // leases lapse, as they are not held.)
        let mut permits = permits.into_iter();
        let mut jobs = jobs.into_iter();
        while let Some(job) = jobs.next() {
            let Some(permit) = permits.next() else {
                tracing::error!(
                    job = job.job_id,
                    "leased more jobs than asked for: left to expire"
                );
                session
                    .running
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .remove(&job.job_id);
                continue;
            };
            if let Err(mpsc::error::SendError((job, _))) = hand.send((job, permit)).await {
                // The slots are gone (a fatal refusal): nothing will run these; stop
                // renewing their leases.
                let mut held = session.running.lock().unwrap_or_else(|p| p.into_inner());
                held.remove(&job.job_id);
                for j in jobs {
                    held.remove(&j.job_id);
                }
                return;
            }
        }
        if *draining.borrow() {
            return;
        }
    }
}

/// Slot number `slot`: evaluates the jobs it is handed until the fetcher ends (or a fatal
/// refusal).
async fn run(
    session: Arc<Session>,
    jobs: Arc<Mutex<mpsc::Receiver<Handed>>>,
    spare: Arc<SpareThreads>,
    slot: usize,
) {
    loop {
        let next = jobs.lock().await.recv().await;
        let Some((leased, permit)) = next else {
            return;
        };
        let delivered = run_job(&session, leased, &spare, slot).await;
        drop(permit);
        if delivered == Delivery::Fatal {
            return;
        }
    }
}

/// Evaluates one leased job and delivers its report; the job is listed as held meanwhile.
async fn run_job(
    session: &Session,
    leased: LeasedJob,
    spare: &Arc<SpareThreads>,
    slot: usize,
) -> Delivery {
    let id = leased.job_id;
    session.undrop(id);
    // The job deadline the coordinator sent: past it, the evaluation is given up here too
    // (its thread abandoned) and a timeout reported, so the slot takes new work.
    let deadline = match leased.deadline_ms {
        0 => Duration::MAX,
        ms => Duration::from_millis(ms),
    };
    let (outcome, cpu_seconds) = tokio::select! {
        done = evaluate_leased(&leased, spare) => done,
        () = tokio::time::sleep(deadline), if leased.deadline_ms > 0 => {
            tracing::warn!(job = id, deadline_secs = deadline.as_secs(), "no result within the job deadline: giving the evaluation up (its thread is abandoned)");
            (
                Err(JobFailure::new(
                    FailureKind::Timeout,
                    format!(
                        "the evaluation took longer than the job deadline of {} s on the worker",
                        deadline.as_secs()
                    ),
                )),
                0.0,
            )
        }
        // Taken back at the job deadline: nobody wants the result; the slot takes new work
        // (`drop_jobs` already stopped listing the job).
        () = session.dropped(id) => return Delivery::Declined("dropped at the job deadline".into()),
    };
    let request = ReportResultRequest {
        worker_id: String::new(),
        job_id: id,
        attempt: leased.attempt,
        outcome: Some(match outcome {
            Ok(bytes) => report_result_request::Outcome::Result(bytes),
            Err(failure) => report_result_request::Outcome::Failure(
                coevo_proto::outcome::failure_to_wire(&failure),
            ),
        }),
        result_format: RESULT_FORMAT,
        cpu_seconds,
    };
    // Evaluated: from now on the deadline does not apply (the report may be held up).
    session
        .delivering
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .insert(id);
    let delivered = deliver(session, request, slot).await;
    session
        .running
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .remove(&id);
    session
        .delivering
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .remove(&id);
    delivered
}

/// The job's result bytes or its failure, and the CPU seconds it took (its slot's thread and
/// the threads lent to it).
async fn evaluate_leased(
    leased: &LeasedJob,
    spare: &Arc<SpareThreads>,
) -> (Result<Vec<u8>, JobFailure>, f64) {
    let job = match convert::decode_job(
        leased.job_format,
        &leased.job,
        &leased.brain_rows,
        &leased.brain,
    ) {
        Ok(job) => job,
        Err(e) => {
            return (
                Err(JobFailure::new(FailureKind::InvalidJob, e.to_string())),
                0.0,
            );
        }
    };
    let spare = spare.clone();
    let ran =
        tokio::task::spawn_blocking(move || coevo_threads::evaluate_caught(&job, &spare)).await;
    match ran {
        Ok(Ok(evaluated)) => (
            Ok(convert::encode_result(&evaluated.result)),
            evaluated.cpu_seconds,
        ),
        Ok(Err(failure)) => (Err(failure), 0.0),
        // Outside the evaluation itself (the blocking task could not run or finish).
        Err(e) => (Err(JobFailure::new(FailureKind::Panic, e.to_string())), 0.0),
    }
}
