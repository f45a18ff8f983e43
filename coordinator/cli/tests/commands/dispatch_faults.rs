//! The driver, the dispatch and resume in-process, in milliseconds: synthetic results (no
//! physics), fake workers that talk to the dispatch directly and misbehave on a fixed random
//! schedule (lost fetch answers, duplicates, late results after their lease moved on, silences
//! past the lease timeout, deregistration mid-job, reconnects, a stalled coordinator), and a
//! stop in the middle of a run. Every one gives the export of the plain local run.

use coevo_common::rng::{below, from_u64, uniform};
use coevo_coordinator::dispatch::queue::{PoisonRule, decode_wire};
use coevo_coordinator::dispatch::{BatchJob, Dispatch, DispatchConfig, DispatchError, Lease};
use coevo_coordinator::driver::{self, DriveSummary};
use coevo_coordinator::evaluator::{BatchEnd, Evaluator, QueueEvaluator};
use coevo_coordinator::progress::{Progress, ProgressMode};
use coevo_coordinator::synthetic::synthetic;
use coevo_experiment::config::{ExperimentConfig, Preset};
use coevo_report::export;
use coevo_store::Store;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const V: (u32, u32) = (coevo_proto::PROTOCOL_VERSION, coevo_common::SCIENCE_VERSION);
/// Every 11th job (by seed) is refused by the synthetic science, as a bad body would be.
const FAIL_EVERY: u64 = 11;

fn config() -> ExperimentConfig {
    let mut c = Preset::Smoke.config();
    c.population = 16;
    c.offspring = 8;
    c.generations = 6;
    c.seed = 3;
    c
}

fn new_store(dir: &std::path::Path, name: &str) -> Store {
    let store = Store::create(&dir.join(name)).unwrap();
    store.add_run(0, &config()).unwrap();
    let mut other = config();
    other.seed = 4;
    store.add_run(1, &other).unwrap();
    store
}

/// Runs `f`, failing the test (instead of hanging CI) if it takes longer than `seconds`.
fn within<T: Send + 'static>(seconds: u64, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(Duration::from_secs(seconds))
        .unwrap_or_else(|_| panic!("did not finish within {seconds} s (a job was lost?)"))
}

/// Drives every run of `store` through `evaluator` to the end (or to a stop), within 120 s;
/// hands both back for the checks that follow.
fn drive_within(store: Store, evaluator: QueueEvaluator) -> (DriveSummary, Store, QueueEvaluator) {
    within(120, move || {
        let summary = driver::drive(&store, &evaluator, &mut quiet(&store)).unwrap();
        (summary, store, evaluator)
    })
}

fn quiet(store: &Store) -> Progress {
    let (total, stored) = driver::job_counts(store).unwrap();
    Progress::new(ProgressMode::Quiet, total, stored)
}

fn exported(store: &Store) -> String {
    let mut out = Vec::new();
    export::individuals(store, export::Format::Csv, &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

fn fast() -> DispatchConfig {
    DispatchConfig {
        heartbeat_interval: Duration::from_millis(10),
        lease_timeout: Duration::from_millis(60),
        poison: PoisonRule {
            workers: 2,
            failures: 3,
            crashes: 3,
            wait: Duration::ZERO,
        },
        job_timeout: None,
        linger: Duration::from_secs(1),
    }
}

/// The reference: two local threads, no faults.
fn local_reference(dir: &std::path::Path) -> (String, driver::DriveSummary) {
    let store = new_store(dir, "local.sqlite");
    let evaluator = QueueEvaluator::new(
        Dispatch::new(DispatchConfig::default(), 0, 2),
        2,
        synthetic(FAIL_EVERY),
        Duration::from_secs(5),
    );
    let summary = driver::drive(&store, &evaluator, &mut quiet(&store)).unwrap();
    (exported(&store), summary)
}

/// A fake worker that misbehaves on a schedule drawn from `seed`, until `done`.
fn faulty_worker(dispatch: Arc<Dispatch>, seed: u64, done: Arc<AtomicBool>, late: Arc<AtomicU64>) {
    let eval = synthetic(FAIL_EVERY);
    let mut rng = from_u64(seed);
    let interval = dispatch.config().heartbeat_interval;
    let timeout = dispatch.config().lease_timeout;
    while !done.load(Ordering::SeqCst) {
        let id = dispatch
            .register(
                &format!("fake-{seed}"),
                2,
                &format!("fake-{seed}"),
                false,
                V,
            )
            .unwrap();
        let mut held: Vec<Lease> = Vec::new();
        let mut forgotten: Vec<Lease> = Vec::new();
        let mut last_beat = Instant::now();
        loop {
            if done.load(Ordering::SeqCst) {
                return;
            }
            if last_beat.elapsed() >= interval {
                last_beat = Instant::now();
                let ids: Vec<u64> = held.iter().map(|l| l.id).collect();
                if let Err(DispatchError::UnknownWorker(_)) =
                    dispatch.heartbeat(&id, false, &ids, &[])
                {
                    break; // Forgotten: register again.
                }
            }
            if held.len() < 2 {
                match dispatch.lease(&id, 1) {
                    Ok(mut l) => held.append(&mut l),
                    Err(_) => break,
                }
            }
            let Some(l) = held.pop() else {
                std::thread::sleep(Duration::from_millis(1));
                continue;
            };
            let roll = uniform(&mut rng);
            if roll < 0.10 {
                // The fetch answer was "lost": the job is never listed nor reported.
                forgotten.push(l);
                continue;
            }
            if roll < 0.14 {
                // Silent past the lease timeout (a partition), then the late result.
                std::thread::sleep(timeout * 2);
                late.fetch_add(1, Ordering::SeqCst);
            }
            let outcome = eval(&decode_wire(&l.wire).unwrap());
            let _ = match outcome {
                Ok(evaluated) => {
                    let twice = uniform(&mut rng) < 0.15;
                    let r = dispatch.report_result(&id, l.id, evaluated.clone());
                    if twice {
                        let _ = dispatch.report_result(&id, l.id, evaluated);
                    }
                    r
                }
                Err(failure) => dispatch.report_failure(&id, l.id, l.attempt, failure),
            };
            if below(&mut rng, 40) == 0 {
                // Leaves mid-batch with a job in hand, comes back as a new registration.
                let _ = dispatch.deregister(&id);
                break;
            }
            // A result for a job forgotten long ago, delivered after all.
            if below(&mut rng, 5) == 0
                && let Some(f) = forgotten.pop()
                && let Ok(evaluated) = eval(&decode_wire(&f.wire).unwrap())
            {
                let _ = dispatch.report_result(&id, f.id, evaluated);
            }
        }
    }
}

#[test]
fn faulty_workers_and_a_stalled_coordinator_give_the_local_results() {
    let dir = tempfile::tempdir().unwrap();
    let (reference, local) = local_reference(dir.path());
    assert!(local.failed > 0, "the synthetic science refuses some jobs");
    assert_eq!(reference.lines().count() as u64, local.evaluated + 1);

    let store = new_store(dir.path(), "faulty.sqlite");
    let dispatch = Dispatch::new(fast(), 1, 0);
    let done = Arc::new(AtomicBool::new(false));
    let late = Arc::new(AtomicU64::new(0));
    let mut threads = Vec::new();
    for seed in 1..=3 {
        let (d, done, late) = (dispatch.clone(), done.clone(), late.clone());
        threads.push(std::thread::spawn(move || {
            faulty_worker(d, seed, done, late)
        }));
    }
    let reaper = {
        let (d, done) = (dispatch.clone(), done.clone());
        std::thread::spawn(move || {
            let mut ticks = 0u64;
            while !done.load(Ordering::SeqCst) {
                ticks += 1;
                // Once in a while the coordinator "was paused" for a second.
                let lag = if ticks % 100 == 20 {
                    Duration::from_secs(2)
                } else {
                    Duration::ZERO
                };
                d.reap(Instant::now(), lag);
                std::thread::sleep(Duration::from_millis(5));
            }
        })
    };
    let evaluator = QueueEvaluator::new(
        dispatch.clone(),
        0,
        synthetic(FAIL_EVERY),
        Duration::from_secs(5),
    );
    let (summary, store, _) = drive_within(store, evaluator);
    done.store(true, Ordering::SeqCst);
    for t in threads {
        t.join().unwrap();
    }
    reaper.join().unwrap();
    let status = dispatch.status();
    assert_eq!(exported(&store), reference, "faults changed the results");
    assert_eq!(
        summary.failed, local.failed,
        "only the science's refusals fail"
    );
    assert_eq!(status.mismatches, 0);
    // The faults happened.
    assert!(status.lost_leases.1 > 0, "{status:?}");
    assert!(late.load(Ordering::SeqCst) > 0);
    assert!(status.stalls > 0);
}

#[test]
fn a_stop_mid_run_then_resume_gives_the_uninterrupted_results() {
    let dir = tempfile::tempdir().unwrap();
    let (reference, _) = local_reference(dir.path());
    let store = new_store(dir.path(), "stopped.sqlite");
    let dispatch = Dispatch::new(DispatchConfig::default(), 0, 2);
    let evaluator = QueueEvaluator::new(
        dispatch.clone(),
        2,
        // Slow enough that the stop lands mid-generation.
        {
            let eval = synthetic(FAIL_EVERY);
            Arc::new(move |job: &coevo_common::evaluate::Job| {
                std::thread::sleep(Duration::from_millis(3));
                eval(job)
            })
        },
        Duration::from_secs(5),
    );
    let stopper = {
        let stop = dispatch.clone();
        let path = dir.path().join("stopped.sqlite");
        std::thread::spawn(move || {
            let reader = Store::open(&path).unwrap();
            // Mid-way through the first generation (32 jobs).
            while driver::job_counts(&reader).unwrap().1 < 10 {
                std::thread::sleep(Duration::from_millis(1));
            }
            stop.stop();
        })
    };
    let (summary, store, evaluator) = drive_within(store, evaluator);
    stopper.join().unwrap();
    assert!(summary.interrupted, "the stop ended the drive early");
    // The drain waited for the jobs in flight (two threads were busy at the stop) and stored
    // them; nothing was abandoned.
    assert!(summary.drained > 0, "{summary:?}");
    assert_eq!(summary.abandoned, 0);
    let (total, stored) = driver::job_counts(&store).unwrap();
    assert!(stored >= 10 && stored < total, "{stored} of {total}");
    drop(evaluator);
    // Resume.
    let evaluator = QueueEvaluator::new(
        Dispatch::new(DispatchConfig::default(), 0, 1),
        1,
        synthetic(FAIL_EVERY),
        Duration::from_secs(5),
    );
    let (summary, store, _) = drive_within(store, evaluator);
    assert!(!summary.interrupted);
    assert_eq!(summary.evaluated, total - stored);
    assert_eq!(exported(&store), reference);
}

#[test]
fn the_execution_stops_when_its_shutdown_future_resolves_and_serves_while_it_runs() {
    use coevo_coordinator::execution::{self, ExecutionConfig, ServerConfig};
    let dir = tempfile::tempdir().unwrap();
    let (reference, _) = local_reference(dir.path());
    let store = new_store(dir.path(), "executed.sqlite");
    let mut settings = ExecutionConfig::local(1);
    // A free port, known before the run starts (the client below dials it).
    let reserved = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = reserved.local_addr().unwrap();
    drop(reserved);
    settings.server = Some(ServerConfig {
        listen: addr,
        token: Some("t".into()),
        tls: None,
        max_connections: 16,
    });
    let path = dir.path().join("executed.sqlite");
    // The shutdown future: a real gRPC client registers, takes a job and delivers its result
    // (so the server serves while the drive runs); then it resolves once 20 individuals are
    // stored.
    let served = Arc::new(AtomicBool::new(false));
    let shutdown = {
        let served = served.clone();
        async move {
            use coevo_proto::v1::coordinator_client::CoordinatorClient;
            use coevo_proto::v1::*;
            let channel = loop {
                let endpoint =
                    tonic::transport::Endpoint::from_shared(format!("http://{addr}")).unwrap();
                if let Ok(c) = endpoint.connect().await {
                    break c;
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            };
            let mut c = CoordinatorClient::with_interceptor(channel, |mut r: tonic::Request<()>| {
                r.metadata_mut()
                    .insert("authorization", "Bearer t".parse().unwrap());
                Ok(r)
            });
            let id = c
                .register(RegisterRequest {
                    worker_name: "probe".into(),
                    slots: 1,
                    protocol_version: coevo_proto::PROTOCOL_VERSION,
                    science_version: coevo_common::SCIENCE_VERSION,
                    instance: String::new(),
                    stays: false,
                })
                .await
                .unwrap()
                .into_inner()
                .worker_id;
            let jobs = c
                .fetch_jobs(FetchJobsRequest {
                    worker_id: id.clone(),
                    free_slots: 1,
                    wait_ms: 10_000,
                })
                .await
                .unwrap()
                .into_inner()
                .jobs;
            let job = coevo_proto::convert::decode_job(
                jobs[0].job_format,
                &jobs[0].job,
                &jobs[0].brain_rows,
                &jobs[0].brain,
            )
            .unwrap();
            let outcome = match synthetic(FAIL_EVERY)(&job) {
                Ok(e) => report_result_request::Outcome::Result(
                    coevo_proto::convert::encode_result(&e.result),
                ),
                Err(f) => report_result_request::Outcome::Failure(
                    coevo_proto::outcome::failure_to_wire(&f),
                ),
            };
            let ack = c
                .report_result(ReportResultRequest {
                    worker_id: id,
                    job_id: jobs[0].job_id,
                    attempt: jobs[0].attempt,
                    outcome: Some(outcome),
                    result_format: coevo_proto::RESULT_FORMAT,
                    cpu_seconds: 0.0,
                })
                .await
                .unwrap()
                .into_inner();
            served.store(ack.accepted, Ordering::SeqCst);
            let reader = Store::open(&path).unwrap();
            while driver::job_counts(&reader).unwrap().1 < 20 {
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
        }
    };
    let slow = {
        let eval = synthetic(FAIL_EVERY);
        Arc::new(move |job: &coevo_common::evaluate::Job| {
            std::thread::sleep(Duration::from_millis(2));
            eval(job)
        })
    };
    let executed = execution::run(&settings, &store, &mut quiet(&store), slow, shutdown).unwrap();
    assert!(executed.summary.interrupted);
    assert_eq!(executed.bound, Some(addr));
    assert!(
        served.load(Ordering::SeqCst),
        "a remote result was accepted while it ran"
    );
    // Resumed by a plain local execution: the uninterrupted results.
    let executed = execution::run(
        &ExecutionConfig::local(2),
        &store,
        &mut quiet(&store),
        synthetic(FAIL_EVERY),
        std::future::pending(),
    )
    .unwrap();
    assert!(!executed.summary.interrupted);
    assert_eq!(exported(&store), reference);
}

/// Outcomes reach the caller in groups (what had arrived together, at most `MAX_GROUP`), each
/// job's exactly once; a group is stored all or none.
#[test]
fn outcomes_come_in_groups_of_what_arrived_and_a_group_is_stored_whole() {
    use coevo_coordinator::dispatch::BatchJob;
    use coevo_coordinator::evaluator::MAX_GROUP;
    use coevo_experiment::ea::{self, Individual};
    let mut c = config();
    c.population = 700;
    let (candidates, _) = ea::initial(&c);
    let batch: Vec<BatchJob> = candidates
        .iter()
        .map(|c| BatchJob {
            run: 1,
            individual: c.id,
            job: &c.job,
        })
        .collect();
    let evaluator = QueueEvaluator::new(
        Dispatch::new(DispatchConfig::default(), 0, 2),
        2,
        synthetic(0),
        Duration::from_secs(10),
    );
    let mut seen = vec![0u32; batch.len()];
    let mut groups = Vec::new();
    evaluator
        .evaluate(&batch, &mut |group| {
            if groups.is_empty() {
                // A slow first store: the outcomes that arrive meanwhile come as one group.
                std::thread::sleep(Duration::from_millis(300));
            }
            groups.push(group.len());
            for (i, outcome) in group {
                assert!(outcome.is_ok());
                seen[i] += 1;
            }
            Ok::<(), ()>(())
        })
        .unwrap();
    assert!(seen.iter().all(|&n| n == 1), "every job exactly once");
    assert!(
        groups.iter().all(|&n| (1..=MAX_GROUP).contains(&n)),
        "{groups:?}"
    );
    assert!(groups.iter().any(|&n| n > 1), "no group: {groups:?}");

    // A group with a row that cannot be stored (its run does not exist) stores nothing.
    let dir = tempfile::tempdir().unwrap();
    let store = new_store(dir.path(), "group.sqlite");
    let individual = |k: usize| Individual {
        id: candidates[k].id,
        generation: 0,
        parents: None,
        body: candidates[k].job.body.clone(),
        brain: candidates[k].job.brain.clone(),
        result: coevo_common::evaluate::placeholder(&candidates[k].job),
        error: None,
        cpu_seconds: Some(0.0),
    };
    let (a, b) = (individual(0), individual(1));
    let run = store.runs().unwrap()[0].run_id;
    assert!(store.insert_individuals(&[(run, &a), (999, &b)]).is_err());
    assert!(store.individuals(run, &[a.id, b.id]).unwrap().is_empty());
    store.insert_individuals(&[(run, &a), (run, &b)]).unwrap();
    assert_eq!(store.individuals(run, &[a.id, b.id]).unwrap().len(), 2);
}

#[test]
fn a_drain_waits_for_the_job_in_flight_and_ends_when_it_goes_back_to_the_queue() {
    let d = Dispatch::new(fast(), 1, 0);
    // No local threads, and a drain that would wait ten minutes: only an event ends it early.
    let evaluator = QueueEvaluator::new(d.clone(), 0, synthetic(0), Duration::from_secs(600));
    let a = d.register("alpha", 2, "alpha/1", false, V).unwrap();
    let (ended, end) = std::sync::mpsc::channel();
    let (delivered, groups) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let (candidates, _) = coevo_experiment::ea::initial(&config());
        let jobs: Vec<BatchJob> = candidates
            .iter()
            .take(3)
            .map(|c| BatchJob {
                run: 1,
                individual: c.id,
                job: &c.job,
            })
            .collect();
        let result = evaluator.evaluate(&jobs, &mut |group| {
            delivered.send(group.len()).unwrap();
            Ok::<(), ()>(())
        });
        let _ = ended.send(result);
    });
    let mut leased = loop {
        let l = d.lease(&a, 2).unwrap();
        if !l.is_empty() {
            break l;
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    assert_eq!(leased.len(), 2);
    let l = leased.remove(0);
    let evaluated = synthetic(0)(&decode_wire(&l.wire).unwrap()).unwrap();
    assert!(d.report_result(&a, l.id, evaluated).unwrap().accepted);
    assert_eq!(groups.recv_timeout(Duration::from_secs(30)), Ok(1));
    d.stop();
    // Draining: it waits for alpha's other job (the batch's third was never leased).
    assert!(end.recv_timeout(Duration::from_millis(300)).is_err());
    // alpha leaves without delivering it: nothing runs any more, the drain is over at once.
    d.deregister(&a).unwrap();
    let result = end
        .recv_timeout(Duration::from_secs(30))
        .expect("the drain ended when nothing ran any more, not at its 600 s timeout");
    assert_eq!(
        result,
        Ok(BatchEnd::Stopped {
            drained: 0,
            abandoned: 0
        })
    );
}
