//! What a long study on shared machines meets sooner or later, as real processes on loopback
//! (fake workers speak the protocol with a raw client): a second coordinator started on a
//! database in use, a job that hangs on a live worker, a job that kills every worker it is
//! handed to, a broken worker alone, a worker back from a partition, a worker cut off when the
//! study completes.

use coevo_proto::v1::{Failure, HeartbeatRequest, ReportResultRequest, report_result_request};
use coevo_tests::raw_client::FakeWorker;
use coevo_tests::*;
use std::time::Duration;

const LONG: Duration = Duration::from_secs(120);

/// A second coordinator on a database in use (a Kubernetes replacement pod, a second
/// `sbatch`): refused with a message naming the file and the first one's process, whether it
/// resumes or starts anew; the first is unaffected and its results are the local run's.
#[test]
fn a_second_coordinator_on_a_database_in_use_is_refused_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("one.sqlite");
    let port = free_port();
    // Serving remote workers only, and none yet: it holds the database and waits.
    let mut first = start_coordinator(&db, port, &token, false);
    let lock = dir.path().join("one.sqlite.lock");
    let holder = format!("pid {} on ", first.id());
    assert!(
        wait_until(LONG, || std::fs::read_to_string(&lock)
            .is_ok_and(|t| t.starts_with(&holder))
            && db.exists()),
        "the first coordinator never claimed its database: {}",
        log_of(dir.path(), "coordinator")
    );
    let db_text = db.to_string_lossy().into_owned();
    for second in [
        vec![
            "run",
            "--resume",
            "--db",
            &db_text,
            "--threads",
            "1",
            "--quiet",
        ],
        vec![
            "study",
            "--resume",
            "--db",
            &db_text,
            "--threads",
            "1",
            "--quiet",
        ],
    ] {
        let out = coevo(&second);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success(),
            "{second:?} was not refused: {stderr}"
        );
        assert!(
            stderr.contains(&format!("{db_text} is in use by another coordinator"))
                && stderr.contains(&holder),
            "{second:?}: {stderr}"
        );
    }
    // The first goes on as if nothing happened.
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first coordinator exited"
    );
    let mut worker = start_worker(port, &token);
    let status = wait_exit(&mut first, LONG).expect("the run finished");
    assert!(status.success(), "{}", log_of(dir.path(), "coordinator"));
    wait_exit(&mut worker, Duration::from_secs(30)).expect("the worker exits");
    assert_eq!(export(&db), reference);
    // Released with the process: the database can be resumed again (it is complete).
    let out = coevo(&[
        "run",
        "--resume",
        "--db",
        &db_text,
        "--threads",
        "1",
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A job that hangs on a live worker (heartbeats listing it for ever, no result): its lease is
/// taken back at the job deadline (`--job-timeout-secs 10`: long enough for every honest smoke
/// job on a loaded machine, whose workers keep the deadline too), counted as a failed attempt, the
/// worker is told to drop it, another worker computes it, and the study ends with the local
/// run's results.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_that_hangs_on_a_live_worker_is_taken_back_at_the_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("hang.sqlite");
    let port = free_port();
    let mut coordinator =
        start_coordinator_with(&db, port, &token, false, &["--job-timeout-secs", "10"]);
    let mut hung = FakeWorker::join(port, "s3cret", "hangs", 1).await;
    let job = hung.fetch_exactly(1).await[0].job_id;
    // The healthy worker does everything else, and the hung job once it is taken back.
    let mut worker = start_worker(port, &token);
    let mut told_to_drop = false;
    let started = std::time::Instant::now();
    while coordinator.try_wait().unwrap().is_none() {
        assert!(
            started.elapsed() < LONG,
            "the study never ended: {}",
            log_of(dir.path(), "coordinator")
        );
        // Heartbeats that list the job for ever: the lease is renewed, and only the deadline
        // takes it back.
        if let Ok(answer) = hung
            .client
            .heartbeat(HeartbeatRequest {
                worker_id: hung.id.clone(),
                state: 1,
                running: 1,
                running_jobs: vec![job],
                delivering_jobs: Vec::new(),
            })
            .await
        {
            let answer = answer.into_inner();
            told_to_drop |= answer.drop_jobs == vec![job];
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    assert!(coordinator.wait().unwrap().success());
    assert!(
        told_to_drop,
        "the hung worker was never told to drop the job"
    );
    wait_exit(&mut worker, Duration::from_secs(30)).expect("the worker exits");
    let log = log_of(dir.path(), "coordinator");
    assert!(
        log.contains("no result within the job deadline") && log.contains("hangs"),
        "{log}"
    );
    assert_eq!(export(&db), reference);
}

/// Fetches one job as worker `name` (a new process): its id. The worker then says nothing more,
/// as a worker killed by its job would.
async fn fetch_one_and_die(port: u16, name: &str) -> u64 {
    FakeWorker::join(port, "s3cret", name, 1)
        .await
        .fetch_exactly(1)
        .await[0]
        .job_id
}

/// A job that kills every worker it is handed to (out of memory, a stack overflow): each
/// worker lost while holding it counts as a crash, and after 3 distinct workers the job is
/// stored as failed with that reason; the study goes on and ends.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_that_kills_its_workers_is_given_up_after_three_and_the_study_ends() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("crash.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let lost = |n: usize| {
        wait_until(LONG, || {
            log_of(dir.path(), "coordinator")
                .matches("worker lost (silent past the lease timeout)")
                .count()
                >= n
        })
    };
    // Lost work goes first: each new worker is handed the job the last one died with.
    let job = fetch_one_and_die(port, "victim-1").await;
    for n in 2..=3 {
        assert!(lost(n - 1), "{}", log_of(dir.path(), "coordinator"));
        assert_eq!(fetch_one_and_die(port, &format!("victim-{n}")).await, job);
    }
    assert!(lost(3));
    let mut worker = start_worker(port, &token);
    let status = wait_exit(&mut coordinator, LONG).expect("the study ends");
    assert!(status.success(), "{}", log_of(dir.path(), "coordinator"));
    wait_exit(&mut worker, Duration::from_secs(30)).expect("the worker exits");
    let log = log_of(dir.path(), "coordinator");
    assert_eq!(
        log.matches("a job that every worker holding it lost: poison, stored as failed")
            .count(),
        1,
        "{log}"
    );
    assert!(
        log.contains("every worker that held it was lost (3 of them"),
        "{log}"
    );
    // Every individual stored, one of them failed.
    assert_eq!(export(&db).lines().count(), 13);
}

/// A broken worker alone (its build refuses every job as invalid) is no evidence against the
/// jobs: they wait for another worker, which computes them when it joins, and the results are
/// the local run's (nothing given up).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_broken_worker_alone_gives_up_nothing_once_a_healthy_worker_joins() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("broken.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let mut broken = FakeWorker::join(port, "s3cret", "broken", 2).await;
    let mut refused = 0;
    let mut healthy = None;
    loop {
        let Ok(got) = broken.fetch(2, 500).await else {
            break;
        };
        if got.study_complete {
            break;
        }
        for j in got.jobs {
            let _ = broken
                .client
                .report_result(ReportResultRequest {
                    worker_id: broken.id.clone(),
                    job_id: j.job_id,
                    attempt: j.attempt,
                    outcome: Some(report_result_request::Outcome::Failure(Failure {
                        kind: "invalid_job".into(),
                        message: "this build cannot decode jobs".into(),
                    })),
                    result_format: 1,
                    cpu_seconds: 0.0,
                })
                .await;
            refused += 1;
        }
        // Alone for a while (it refused several jobs), then a healthy worker joins.
        if refused >= 4 && healthy.is_none() {
            healthy = Some(start_worker(port, &token));
        }
        if coordinator.try_wait().unwrap().is_some() {
            break;
        }
    }
    let status = wait_exit(&mut coordinator, LONG).expect("the study ends");
    assert!(status.success(), "{}", log_of(dir.path(), "coordinator"));
    wait_exit(
        &mut healthy.expect("a healthy worker joined"),
        Duration::from_secs(30),
    )
    .expect("the worker exits");
    assert_eq!(
        export(&db),
        reference,
        "{}",
        log_of(dir.path(), "coordinator")
    );
}

/// A worker thought lost that comes back (a partition healed: the same process registers
/// again) did not crash: the crash counted against it on the job it held is taken back. Here
/// two crashes make a job poison (`--poison-crashes 2`): job J is held by A, lost with A (cut
/// off), then held by B and lost with B; A came back in between, so J counts one crash, not
/// two, is not given up, and the study's results are the local run's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_back_from_a_partition_takes_back_the_crash_counted_against_it() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("back.sqlite");
    let port = free_port();
    let mut coordinator =
        start_coordinator_with(&db, port, &token, false, &["--poison-crashes", "2"]);
    let lost = |n: usize| {
        log_of(dir.path(), "coordinator")
            .matches("worker lost")
            .count()
            >= n
    };
    let mut a = FakeWorker::join(port, "s3cret", "a", 1).await;
    let job = a.fetch_exactly(1).await[0].job_id;
    // A is cut off: lost with J (J's first crash).
    assert!(wait_until(LONG, || lost(1)), "A was never lost");
    // B takes J (lost work goes first) and is lost with it in turn ...
    let mut b = FakeWorker::join(port, "s3cret", "b", 1).await;
    assert_eq!(b.fetch_exactly(1).await[0].job_id, job);
    // ... but before that, A's partition heals: the same process registers again, and the
    // crash counted against it is taken back.
    let back = FakeWorker::join(port, "s3cret", "a", 1).await;
    assert_eq!(back.id, a.id, "the same process gets its id back");
    assert!(
        wait_until(LONG, || log_of(dir.path(), "coordinator")
            .contains("is back (the same process)")),
        "{}",
        log_of(dir.path(), "coordinator")
    );
    // B is lost with J: J's only crash now (without the retraction: its second, poison).
    assert!(wait_until(LONG, || lost(2)), "B was never lost");
    let mut worker = start_worker(port, &token);
    let status = wait_exit(&mut coordinator, LONG).expect("the study ends");
    let log = log_of(dir.path(), "coordinator");
    assert!(status.success(), "{log}");
    assert!(!log.contains("poison"), "{log}");
    wait_exit(&mut worker, Duration::from_secs(30)).expect("the worker exits");
    assert_eq!(export(&db), reference, "{log}");
}

/// A worker cut off when the study completes (a partition through the fault proxy: it is
/// lost, silent past the lease timeout) still hears it: the finished coordinator keeps
/// answering for up to `--linger-secs` while a worker lost in the last 10 minutes may come
/// back (it used to leave after 2 heartbeats + 3 s), and when the partition heals the worker
/// hears the end, exits 0 and says goodbye, and the coordinator exits then, not at the end of
/// its wait.
#[test]
fn a_worker_cut_off_when_the_study_completes_hears_it_when_the_partition_heals() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("linger.sqlite");
    let port = free_port();
    let proxy = coevo_tests::fault_proxy::FaultProxy::start(
        format!("127.0.0.1:{port}").parse().unwrap(),
        coevo_tests::fault_proxy::FaultConfig::default(),
    );
    let mut coordinator =
        start_coordinator_with(&db, port, &token, false, &["--linger-secs", "90"]);
    // The worker to be cut off dials through the proxy, the other one directly.
    let via_proxy = format!("http://127.0.0.1:{}", proxy.port());
    let mut cut = start_worker_at(dir.path(), "cut", &via_proxy, &token, 1);
    assert!(
        wait_until(LONG, || log_of(dir.path(), "cut")
            .contains("result reported")),
        "{}",
        log_of(dir.path(), "cut")
    );
    proxy.partition();
    let mut direct = start_worker(port, &token);
    let status = wait_exit(&mut direct, LONG).expect("the study ends");
    assert!(status.success(), "{status:?}");
    // Well past the old 2 heartbeats + 3 s (and the 5 s a server stop may take), both still
    // wait.
    std::thread::sleep(Duration::from_secs(12));
    let log = log_of(dir.path(), "coordinator");
    assert!(
        coordinator.try_wait().unwrap().is_none(),
        "the finished coordinator did not wait for the worker that was cut off: {log}"
    );
    assert!(log.contains("worker lost"), "{log}");
    assert!(cut.try_wait().unwrap().is_none(), "the cut-off worker left");
    proxy.end_partition();
    let healed = std::time::Instant::now();
    let status = wait_exit(&mut cut, Duration::from_secs(60)).expect("it hears the end");
    assert_eq!(status.code(), Some(0), "{}", log_of(dir.path(), "cut"));
    assert!(log_of(dir.path(), "cut").contains("the study is complete"));
    let status =
        wait_exit(&mut coordinator, Duration::from_secs(30)).expect("the coordinator exits");
    assert!(status.success(), "{}", log_of(dir.path(), "coordinator"));
    assert!(
        healed.elapsed() < Duration::from_secs(30),
        "the coordinator waited {:?} after everyone heard the end",
        healed.elapsed()
    );
    assert_eq!(export(&db), reference);
}

/// A worker whose coordinator is gone (here killed mid-study; the same as a study that ended
/// while the worker was cut off) leaves with status 6 (or `--exit-code-on-gone`) once it has
/// been unreachable for `--coordinator-gone-secs`, instead of retrying for ever; with `--stay`
/// it keeps waiting.
#[test]
fn a_worker_leaves_when_its_coordinator_has_been_unreachable_for_the_configured_time() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("gone.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let url = format!("http://127.0.0.1:{port}");
    let gone = ["--coordinator-gone-secs", "3"];
    let mut leaves = start_worker_with(dir.path(), "leaves", &url, &token, 1, &gone);
    // As the Kubernetes worker Job runs it: leaving is a success, so the Job completes.
    let mut succeeds = start_worker_with(
        dir.path(),
        "succeeds",
        &url,
        &token,
        1,
        &[gone[0], gone[1], "--exit-code-on-gone", "0"],
    );
    let mut stays = start_worker_with(
        dir.path(),
        "stays",
        &url,
        &token,
        1,
        &[gone[0], gone[1], "--stay", "--drain-timeout-secs", "2"],
    );
    assert!(wait_until(LONG, || stored(&db) >= 2), "no progress");
    coordinator.kill().unwrap();
    coordinator.wait().unwrap();
    let killed = std::time::Instant::now();
    let status =
        wait_exit(&mut leaves, Duration::from_secs(30)).expect("the worker leaves by itself");
    let after = killed.elapsed();
    assert_eq!(status.code(), Some(6), "{}", log_of(dir.path(), "leaves"));
    assert!(
        after >= Duration::from_secs(2) && after < Duration::from_secs(15),
        "left {after:?} after the coordinator died"
    );
    assert!(
        log_of(dir.path(), "leaves").contains("has been unreachable for"),
        "{}",
        log_of(dir.path(), "leaves")
    );
    let status = wait_exit(&mut succeeds, Duration::from_secs(30)).expect("it leaves too");
    assert_eq!(status.code(), Some(0), "{}", log_of(dir.path(), "succeeds"));
    assert!(log_of(dir.path(), "succeeds").contains("has been unreachable for"));
    assert!(
        stays.try_wait().unwrap().is_none(),
        "the --stay worker left"
    );
    // (Its job's result cannot be delivered: the drain waits its 2 s for it.)
    terminate(&stays);
    wait_exit(&mut stays, Duration::from_secs(30)).expect("SIGTERM ends it");
}

/// Results that do not answer their job (a worker built from another commit with the same
/// science version, or a token holder forging them): one with a truncated learned brain, one
/// with another job's body. Both refused naming what is wrong, nothing of them stored: the
/// study's results are the local run's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn results_that_do_not_answer_their_job_are_refused_and_never_stored() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("forged.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let mut forger = FakeWorker::join(port, "s3cret", "forger", 4).await;
    let leased = forger.fetch_exactly(4).await;
    let me = forger.id.clone();
    // Each job computed honestly, as a worker would.
    let computed: Vec<_> = leased
        .iter()
        .map(|l| {
            let job =
                coevo_proto::convert::decode_job(l.job_format, &l.job, &l.brain_rows, &l.brain)
                    .unwrap();
            coevo_common::evaluate::evaluate(&job).unwrap()
        })
        .collect();
    // A job whose body has hinges (a weight to truncate), and one with another body.
    let first = (0..computed.len())
        .find(|&i| !computed[i].learned_weights.is_empty())
        .expect("a body with hinges among the four");
    let other = (0..computed.len())
        .find(|&i| computed[i].tree != computed[first].tree)
        .expect("two of the four jobs have different bodies");
    let report = |result: &coevo_common::evaluate::JobResult| ReportResultRequest {
        worker_id: me.clone(),
        job_id: leased[first].job_id,
        attempt: leased[first].attempt,
        outcome: Some(report_result_request::Outcome::Result(
            coevo_proto::convert::encode_result(result),
        )),
        result_format: coevo_proto::RESULT_FORMAT,
        cpu_seconds: 1.0,
    };
    let mut truncated = computed[first].clone();
    truncated.learned_weights.pop();
    let mut swapped = computed[first].clone();
    swapped.tree = computed[other].tree.clone();
    swapped.measures = computed[other].measures.clone();
    for (forged, says) in [
        (truncated, "learned weights, the body's brain reads"),
        (swapped, "is not the one the job's genotype develops into"),
    ] {
        let e = forger
            .client
            .report_result(report(&forged))
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert!(
            e.message().contains("the result does not answer its job")
                && e.message().contains(says),
            "{}",
            e.message()
        );
    }
    let log = log_of(dir.path(), "coordinator");
    assert!(
        log.contains("forger") && log.contains("does not answer its job"),
        "{log}"
    );
    // The forger leaves (its other leases go back when it falls silent); a real worker
    // computes everything.
    drop(forger);
    let mut worker = start_worker(port, &token);
    let status = wait_exit(&mut coordinator, LONG).expect("the study ends");
    assert!(status.success(), "{}", log_of(dir.path(), "coordinator"));
    wait_exit(&mut worker, Duration::from_secs(30)).expect("the worker exits");
    assert_eq!(export(&db), reference);
}

/// A registration the coordinator refuses as invalid (here `--threads 5000`, over its slot
/// limit) is hopeless: the worker says why and exits 4 at once instead of retrying for ever
/// under "cannot reach the coordinator". And a worker stopped by SIGTERM before it ever
/// reached a coordinator exits 7, not 0 ("the study is complete").
#[test]
fn a_hopeless_registration_and_a_stop_before_any_coordinator_have_their_own_exit_statuses() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("refused.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let url = format!("http://127.0.0.1:{port}");
    let mut greedy = start_worker_at(dir.path(), "greedy", &url, &token, 5000);
    let status = wait_exit(&mut greedy, Duration::from_secs(30))
        .expect("a refused registration ends the worker");
    let log = log_of(dir.path(), "greedy");
    assert_eq!(status.code(), Some(4), "{log}");
    assert!(
        log.contains("refused this worker's registration") && log.contains("slots = 5000"),
        "{log}"
    );
    terminate(&coordinator);
    wait_exit(&mut coordinator, LONG).expect("the coordinator stops");

    let nowhere = format!("http://127.0.0.1:{}", free_port());
    let mut lonely = start_worker_at(dir.path(), "lonely", &nowhere, &token, 1);
    assert!(wait_until(Duration::from_secs(20), || log_of(
        dir.path(),
        "lonely"
    )
    .contains("cannot reach")));
    terminate(&lonely);
    let status = wait_exit(&mut lonely, Duration::from_secs(20)).expect("SIGTERM ends it");
    assert_eq!(status.code(), Some(7), "{}", log_of(dir.path(), "lonely"));
}

/// A real worker with a job past its deadline: a paper-sized job (minutes of simulation)
/// under `--job-timeout-secs 1` is taken back after a second and the worker, told so in a
/// heartbeat answer, drops it (its thread abandoned) and takes new work instead of sitting on
/// it. (Its own timer, sent with the job, fires only 30 s later: the coordinator's comes
/// first.)
#[test]
fn a_worker_drops_an_evaluation_taken_back_at_the_job_deadline() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("slow.sqlite");
    let port = free_port();
    let mut coordinator = start_serving(
        &["run", "--preset", "paper", "--seed", "1"],
        &db,
        port,
        &token,
        &["--job-timeout-secs", "1", "--poison-failures", "1000"],
    );
    let url = format!("http://127.0.0.1:{port}");
    let mut worker = start_worker_at(dir.path(), "slow", &url, &token, 1);
    let gave_up = |n: usize| {
        wait_until(LONG, || {
            log_of(dir.path(), "slow")
                .matches("the coordinator took this job back at its deadline")
                .count()
                >= n
        })
    };
    // Twice: after the first, the slot took another job.
    assert!(gave_up(2), "{}", log_of(dir.path(), "slow"));
    let _ = worker.kill();
    let _ = worker.wait();
    terminate(&coordinator);
    wait_exit(&mut coordinator, LONG).expect("the coordinator stops");
}
