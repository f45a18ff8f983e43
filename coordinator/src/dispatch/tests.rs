//! The dispatch as the service and the evaluator use it: registration, leases renewed by
//! heartbeats, results from anyone, poison jobs, stall grace, draining.

use super::*;
use crate::synthetic::synthetic;
use coevo_common::outcome::FailureKind;

const V: (u32, u32) = (coevo_proto::PROTOCOL_VERSION, coevo_common::SCIENCE_VERSION);

fn batch(n: usize) -> Vec<BatchJob<'static>> {
    let (candidates, _) =
        coevo_experiment::ea::initial(&coevo_experiment::config::Preset::Smoke.config());
    // The batch borrows its jobs; a test's few candidates live as long as the process.
    let candidates: &'static [_] = Vec::leak(candidates);
    candidates
        .iter()
        .take(n)
        .map(|c| BatchJob {
            run: 1,
            individual: c.id,
            job: &c.job,
        })
        .collect()
}

fn quick() -> DispatchConfig {
    DispatchConfig {
        heartbeat_interval: Duration::from_millis(50),
        lease_timeout: Duration::from_millis(200),
        ..DispatchConfig::default()
    }
}

fn eval(l: &Lease) -> Evaluated {
    synthetic(0)(&queue::decode_wire(&l.wire).unwrap()).unwrap()
}

#[test]
fn versions_are_checked_and_named() {
    let d = Dispatch::new(quick(), 1, 0);
    let e = d.register("w", 1, "w/1", false, (1, V.1)).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("protocol 1") && text.contains(&format!("protocol {}", V.0)),
        "{text}"
    );
}

#[test]
fn job_ids_are_stable_and_separate_runs() {
    let b = batch(2);
    let w = WireJob::of(b[0].job);
    assert_eq!(job_id(1, 0, &w), job_id(1, 0, &w));
    assert_ne!(
        job_id(1, 0, &w),
        job_id(2, 0, &w),
        "the same robot in another run"
    );
    assert_ne!(job_id(1, 0, &w), job_id(1, 1, &w));
}

#[test]
fn a_result_is_accepted_from_anyone_and_a_differing_copy_is_counted() {
    let d = Dispatch::new(quick(), 1, 0);
    let rx = d.submit(&batch(1));
    let a = d.register("alpha", 1, "alpha/1", false, V).unwrap();
    let l = d.lease(&a, 1).unwrap().remove(0);
    // A worker of a previous coordinator process (unknown id) delivers first: accepted.
    let ack = d.report_result("w0-9", l.id, eval(&l)).unwrap();
    assert!(ack.accepted);
    let Ok(BatchEvent::Outcome((index, outcome))) = rx.try_recv() else {
        panic!("an outcome")
    };
    assert_eq!(index, 0);
    assert!(outcome.is_ok());
    // The lease holder's identical copy: a duplicate.
    let ack = d.report_result(&a, l.id, eval(&l)).unwrap();
    assert!(!ack.accepted && ack.note.contains("identical"), "{ack:?}");
    // A different copy: nondeterminism, named.
    let mut other = eval(&l);
    other.result.post_fitness += 1e-12;
    let ack = d.report_result(&a, l.id, other).unwrap();
    assert!(ack.note.contains("DIFFERS"), "{ack:?}");
    assert_eq!(d.status().mismatches, 1);
    assert!(matches!(
        d.report_result(&a, 42, eval(&l)),
        Err(DispatchError::UnknownJob(42))
    ));
}

#[test]
fn heartbeats_renew_leases_and_requeue_what_they_do_not_list() {
    let d = Dispatch::new(quick(), 1, 0);
    let _rx = d.submit(&batch(2));
    let a = d.register("alpha", 2, "alpha/1", false, V).unwrap();
    let leases = d.lease(&a, 2).unwrap();
    assert_eq!(leases.len(), 2);
    std::thread::sleep(Duration::from_millis(150));
    // The worker runs only the first (the second's fetch answer was lost).
    d.heartbeat(&a, false, &[leases[0].id], &[]).unwrap();
    let s = d.status();
    assert_eq!((s.jobs.running, s.jobs.queued), (1, 1));
    // Renewed: still running after the original lease timeout.
    std::thread::sleep(Duration::from_millis(100));
    d.heartbeat(&a, false, &[leases[0].id], &[]).unwrap();
    d.reap(Instant::now(), Duration::ZERO);
    assert_eq!(d.status().jobs.running, 1);
    // Silent past the lease timeout: lost, its job queued again, nothing failed.
    std::thread::sleep(Duration::from_millis(250));
    assert_eq!(d.reap(Instant::now(), Duration::ZERO), 1);
    let s = d.status();
    assert_eq!((s.jobs.running, s.jobs.queued, s.jobs.failed), (0, 2, 0));
    assert!(d.workers().is_empty());
}

#[test]
fn after_a_stall_nobody_is_reaped() {
    let d = Dispatch::new(quick(), 1, 0);
    let _rx = d.submit(&batch(1));
    let a = d.register("alpha", 1, "alpha/1", false, V).unwrap();
    d.lease(&a, 1).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    // The reaper's tick came 5 s late: the coordinator was paused. Grace, not reaping.
    assert_eq!(d.reap(Instant::now(), Duration::from_secs(5)), 0);
    assert_eq!(d.status().stalls, 1);
    assert_eq!(d.reap(Instant::now(), Duration::ZERO), 0);
    assert_eq!(d.status().jobs.running, 1);
    // ... for one lease timeout.
    std::thread::sleep(Duration::from_millis(250));
    assert_eq!(d.reap(Instant::now(), Duration::ZERO), 1);
}

#[test]
fn a_job_failing_on_two_workers_is_poison_and_reaches_the_driver_as_failed() {
    let d = Dispatch::new(quick(), 1, 0);
    let rx = d.submit(&batch(1));
    let a = d.register("alpha", 1, "alpha/1", false, V).unwrap();
    let b = d.register("beta", 1, "beta/1", false, V).unwrap();
    let f = JobFailure::new(FailureKind::Evaluation, "a hinge outside the brain grid");
    let l = d.lease(&a, 1).unwrap().remove(0);
    assert!(
        d.report_failure(&a, l.id, l.attempt, f.clone())
            .unwrap()
            .accepted
    );
    assert!(rx.try_recv().is_err(), "one failure is retried elsewhere");
    let l = match d.lease(&b, 1).unwrap().pop() {
        Some(l) => l,
        None => panic!("b gets the job"),
    };
    d.report_failure(&b, l.id, l.attempt, f).unwrap();
    let Ok(BatchEvent::Outcome((_, outcome))) = rx.try_recv() else {
        panic!("an outcome")
    };
    let e = outcome.unwrap_err();
    assert_eq!(e.kind, FailureKind::Evaluation);
    assert!(
        e.message
            .starts_with("a hinge outside the brain grid (poison"),
        "{}",
        e.message
    );
    assert!(
        e.message.contains(&a) && e.message.contains(&b),
        "{}",
        e.message
    );
    assert_eq!(d.status().jobs.failed, 1);
}

#[test]
fn a_draining_coordinator_leases_nothing_but_takes_results() {
    let d = Dispatch::new(quick(), 1, 1);
    let rx = d.submit(&batch(3));
    let a = d.register("alpha", 2, "alpha/1", false, V).unwrap();
    let mut leased = d.lease(&a, 2).unwrap();
    assert_eq!(leased.len(), 2);
    d.stop();
    assert_eq!(d.lifecycle(), Lifecycle::Draining);
    assert!(d.lease(&a, 1).unwrap().is_empty());
    let local = d.lease_local(Duration::ZERO);
    assert!(
        local.is_some_and(|l| l.is_empty()),
        "nothing is leased while draining"
    );
    // The stop reached the batch's receiver (the evaluator starts its drain on it).
    assert!(matches!(rx.try_recv(), Ok(BatchEvent::Changed)));
    // Results are still taken while draining.
    let l = leased.remove(0);
    assert!(d.report_result(&a, l.id, eval(&l)).unwrap().accepted);
    assert!(matches!(rx.try_recv(), Ok(BatchEvent::Outcome((_, Ok(_))))));
    assert!(rx.try_recv().is_err());
    // A job in flight going back to the queue (its worker leaves) wakes the evaluator too:
    // nothing runs any more, its drain is over.
    d.deregister(&a).unwrap();
    assert!(matches!(rx.try_recv(), Ok(BatchEvent::Changed)));
    assert_eq!(d.status().jobs.running, 0);
    assert!(!d.study_complete());
    // The study completing after a stop: complete, and closed (nobody lingers).
    d.complete_study();
    assert_eq!(d.lifecycle(), Lifecycle::Closed { complete: true });
    assert!(d.study_complete());
    assert!(
        d.lease_local(Duration::ZERO).is_none(),
        "the local threads end"
    );
}

#[test]
fn an_open_dispatch_sends_its_batch_only_outcomes() {
    let d = Dispatch::new(quick(), 1, 0);
    let rx = d.submit(&batch(2));
    let a = d.register("alpha", 1, "alpha/1", false, V).unwrap();
    let l = d.lease(&a, 1).unwrap().remove(0);
    d.deregister(&a).unwrap();
    assert!(
        rx.try_recv().is_err(),
        "a requeue while open is not an event"
    );
    let b = d.register("beta", 1, "beta/1", false, V).unwrap();
    let l2 = d.lease(&b, 1).unwrap().remove(0);
    assert_eq!(l2.id, l.id);
    d.report_result(&b, l2.id, eval(&l2)).unwrap();
    assert!(matches!(rx.try_recv(), Ok(BatchEvent::Outcome((_, Ok(_))))));
    // Complete, then a signal while lingering: closed, still complete.
    d.complete_study();
    assert_eq!(d.lifecycle(), Lifecycle::Complete);
    assert!(d.lease(&b, 1).unwrap().is_empty());
    d.stop();
    assert_eq!(d.lifecycle(), Lifecycle::Closed { complete: true });
}

#[test]
fn the_stall_threshold_fits_the_shortest_lease_timeout() {
    let shortest = DispatchConfig {
        heartbeat_interval: Duration::from_millis(50),
        lease_timeout: Duration::from_millis(150),
        ..DispatchConfig::default()
    };
    assert!(shortest.validate().is_ok());
    // A pause that could cost a lease (over a third of the timeout) is always a stall, and a
    // tick is not.
    assert!(shortest.stall_threshold() <= shortest.lease_timeout / 3);
    assert!(shortest.stall_threshold() > shortest.reaper_tick());
    let d = DispatchConfig::default();
    assert_eq!(d.reaper_tick(), Duration::from_millis(200));
    assert_eq!(d.stall_threshold(), Duration::from_secs(1));
    let dispatch = Dispatch::new(shortest, 1, 0);
    let _rx = dispatch.submit(&batch(1));
    let a = dispatch.register("alpha", 1, "alpha/1", false, V).unwrap();
    dispatch.lease(&a, 1).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(dispatch.reap(Instant::now(), Duration::from_millis(900)), 0);
    assert_eq!(dispatch.status().stalls, 1);
}

#[test]
fn results_before_the_first_batch_are_asked_again() {
    let d = Dispatch::new(quick(), 1, 0);
    assert_eq!(d.knows(7), None, "a starting coordinator cannot tell");
    let _rx = d.submit(&batch(1));
    assert_eq!(d.knows(7), Some(false));
}
