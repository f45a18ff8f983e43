//! The coordinator and workers as real processes on loopback: results identical to the local
//! run whatever happens to the workers or the coordinator, and clear refusals.

use coevo_tests::*;
use std::time::Duration;

const LONG: Duration = Duration::from_secs(120);

#[test]
fn two_workers_give_the_local_results_even_when_one_is_killed() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("d.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let mut a = start_worker(port, &token);
    let mut b = start_worker(port, &token);
    // Kill one worker with SIGKILL once the run is under way.
    assert!(wait_until(LONG, || stored(&db) >= 2), "no progress");
    a.kill().unwrap();
    a.wait().unwrap();
    let status = wait_exit(&mut coordinator, LONG).expect("the run finished");
    assert!(status.success());
    // The coordinator told the surviving worker that the study is complete: it exits 0.
    let status = wait_exit(&mut b, Duration::from_secs(20))
        .expect("the worker exits by itself when the study is complete");
    assert!(status.success(), "{status:?}");
    let export = export(&db);
    assert_eq!(
        export, reference,
        "distributed results differ from the local run"
    );
    // No individual lost or duplicated.
    assert_eq!(export.lines().count(), 13);
}

#[test]
fn workers_exit_0_when_the_study_is_complete_unless_they_stay() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("c.sqlite");
    let port = free_port();
    // A long wait for workers that may not have heard the end: the one that stays (it says so
    // when it registers) is not waited for, so the coordinator exits soon after the other.
    let mut coordinator =
        start_coordinator_with(&db, port, &token, false, &["--linger-secs", "90"]);
    let url = format!("http://127.0.0.1:{port}");
    let mut done = start_worker_at(dir.path(), "done", &url, &token, 2);
    let mut stays = start_worker_with(dir.path(), "stays", &url, &token, 1, &["--stay"]);
    let status =
        wait_exit(&mut done, LONG).expect("the worker exits by itself when the study is complete");
    assert_eq!(status.code(), Some(0));
    let left = std::time::Instant::now();
    let status = wait_exit(&mut coordinator, LONG).expect("the run finished");
    assert!(status.success());
    assert!(
        left.elapsed() < Duration::from_secs(30),
        "the coordinator waited {:?} for a worker that stays",
        left.elapsed()
    );
    let log = log_of(dir.path(), "done");
    assert!(log.contains("the study is complete"), "{log}");
    // A finished database served again (a restarted Kubernetes coordinator): a worker that
    // joins it is told at once and exits 0 too.
    let mut late = start_worker_at(dir.path(), "late", &url, &token, 1);
    let mut again = start_coordinator(&db, port, &token, true);
    let status = wait_exit(&mut late, Duration::from_secs(30)).expect("the late worker exits");
    assert_eq!(status.code(), Some(0), "{}", log_of(dir.path(), "late"));
    assert!(
        wait_exit(&mut again, LONG)
            .expect("the resumed coordinator exits")
            .success()
    );
    // --stay: still running, waiting for the next coordinator; SIGTERM ends it with 0.
    std::thread::sleep(Duration::from_secs(1));
    assert!(
        stays.try_wait().unwrap().is_none(),
        "a --stay worker exited"
    );
    terminate(&stays);
    let status = wait_exit(&mut stays, Duration::from_secs(20)).expect("SIGTERM ends it");
    assert_eq!(status.code(), Some(0));
}

#[test]
fn a_restarted_coordinator_is_rejoined_by_its_workers() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("r.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let url = format!("http://127.0.0.1:{port}");
    let mut a = start_worker_at(dir.path(), "a", &url, &token, 1);
    let mut b = start_worker_at(dir.path(), "b", &url, &token, 1);
    assert!(wait_until(LONG, || stored(&db) >= 3), "no progress");
    coordinator.kill().unwrap();
    coordinator.wait().unwrap();
    let before = stored(&db);
    assert!(before < 12, "the run finished before the restart");
    // The workers say that they lost the coordinator, naming it.
    for w in ["a", "b"] {
        assert!(
            wait_until(Duration::from_secs(20), || {
                let log = log_of(dir.path(), w);
                log.contains("cannot reach the coordinator") && log.contains(&url)
            }),
            "worker {w} did not warn:\n{}",
            log_of(dir.path(), w)
        );
    }
    let mut coordinator = start_coordinator(&db, port, &token, true);
    let status = wait_exit(&mut coordinator, LONG).expect("the resumed run finished");
    assert!(status.success());
    for w in [&mut a, &mut b] {
        let _ = w.kill();
        let _ = w.wait();
    }
    assert_eq!(export(&db), reference);
    for w in ["a", "b"] {
        assert!(
            log_of(dir.path(), w).contains("reached the coordinator again"),
            "{}",
            log_of(dir.path(), w)
        );
    }
}

#[test]
fn sigterm_drains_a_worker_its_job_arrives_and_it_exits_0() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("t.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let mut a = start_worker(port, &token);
    // One worker only: when it is told to stop, it holds a job (the queue is never empty
    // before the end of the run).
    assert!(wait_until(LONG, || stored(&db) >= 1), "no progress");
    let before = stored(&db);
    terminate(&a);
    let status = wait_exit(&mut a, LONG).expect("the worker drained");
    assert!(status.success(), "a drained worker exits 0: {status:?}");
    assert!(
        stored(&db) > before,
        "the drained worker's job was not stored; its log:\n{}\nthe coordinator's:\n{}",
        log_of(dir.path(), "worker-0"),
        log_of(dir.path(), "coordinator")
    );
    // Another worker finishes the run.
    let mut b = start_worker(port, &token);
    assert!(
        wait_exit(&mut coordinator, LONG)
            .expect("finished")
            .success()
    );
    let _ = b.kill();
    let _ = b.wait();
    assert_eq!(export(&db), reference);
}

#[test]
fn a_worker_without_the_right_token_is_refused_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let wrong = token_file(dir.path(), "guess");
    let db = dir.path().join("u.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    for args in [
        vec![
            "--coordinator".to_string(),
            format!("http://127.0.0.1:{port}"),
        ],
        vec![
            "--coordinator".to_string(),
            format!("http://127.0.0.1:{port}"),
            "--token-file".to_string(),
            wrong.to_string_lossy().into_owned(),
        ],
    ] {
        let mut child = command("coevo-worker")
            .args(&args)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let status = wait_exit(&mut child, LONG).expect("the refused worker exits");
        assert!(!status.success());
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert!(
            err.contains("unauthenticated") || err.contains("token"),
            "{err}"
        );
    }
    assert_eq!(stored(&db), 0, "nothing is computed for refused workers");
    let _ = coordinator.kill();
    let _ = coordinator.wait();
}

/// A self-signed certificate for `localhost` and its key, as PEM files in `dir`.
fn self_signed(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let key = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
    let cert = dir.join("cert.pem");
    let private = dir.join("key.pem");
    std::fs::write(&cert, key.cert.pem()).unwrap();
    std::fs::write(&private, key.signing_key.serialize_pem()).unwrap();
    (cert, private)
}

#[test]
fn workers_reach_a_tls_coordinator_and_give_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let (cert, private) = self_signed(dir.path());
    let db = dir.path().join("tls.sqlite");
    let port = free_port();
    let mut coordinator = command("coevo")
        .args([
            "run",
            "--preset",
            "smoke",
            "--seed",
            "7",
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--local-threads",
            "0",
            "--token-file",
            &token.to_string_lossy(),
            "--tls-cert",
            &cert.to_string_lossy(),
            "--tls-key",
            &private.to_string_lossy(),
            "--db",
            &db.to_string_lossy(),
            "--quiet",
        ])
        .spawn()
        .unwrap();
    let mut worker = command("coevo-worker")
        .args([
            "--coordinator",
            &format!("https://localhost:{port}"),
            "--tls-ca",
            &cert.to_string_lossy(),
            "--token-file",
            &token.to_string_lossy(),
            "--threads",
            "2",
        ])
        .spawn()
        .unwrap();
    let status = wait_exit(&mut coordinator, LONG).expect("the TLS run finished");
    assert!(status.success());
    let _ = worker.kill();
    let _ = worker.wait();
    assert_eq!(export(&db), reference);
}

/// A smoke run with `generations = 8` (27 jobs, long enough to pause or stop it midway),
/// served to workers on loopback: its directory, reference export and coordinator.
struct EightGenerations {
    dir: tempfile::TempDir,
    reference: String,
    total: usize,
    token: std::path::PathBuf,
    db: std::path::PathBuf,
    port: u16,
    coordinator: std::process::Child,
}

/// The configuration of eight generations, at a path that does not change, so that its
/// reference run is made once for the three tests that use it (see `reference_export`).
fn eight_generations_config() -> String {
    static PATH: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    PATH.get_or_init(|| {
        let shared = bin_dir().join("test-references");
        std::fs::create_dir_all(&shared).unwrap();
        let config = shared.join("gen8.toml");
        let text = "generations = 8\n";
        if std::fs::read_to_string(&config).ok().as_deref() != Some(text) {
            let part = shared.join(format!("gen8.toml.{}", std::process::id()));
            std::fs::write(&part, text).unwrap();
            std::fs::rename(&part, &config).unwrap();
        }
        config.to_string_lossy().into_owned()
    })
    .clone()
}

impl EightGenerations {
    fn start() -> EightGenerations {
        let dir = tempfile::tempdir().unwrap();
        let config = eight_generations_config();
        let smoke = [
            "run", "--preset", "smoke", "--seed", "7", "--config", &config,
        ];
        let reference = reference_export(&smoke);
        let token = token_file(dir.path(), "s3cret");
        let db = dir.path().join("served.sqlite");
        let port = free_port();
        let coordinator = start_serving(&smoke, &db, port, &token, &[]);
        EightGenerations {
            total: reference.lines().count() - 1,
            reference,
            token,
            db,
            port,
            coordinator,
            dir,
        }
    }

    fn worker(&self, name: &str, threads: u32) -> std::process::Child {
        let url = format!("http://127.0.0.1:{}", self.port);
        start_worker_at(self.dir.path(), name, &url, &self.token, threads)
    }
}

#[test]
fn a_smoke_study_through_a_faulty_network_gives_the_local_results() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_study_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("faulty.sqlite");
    let port = free_port();
    // Drops, resets and delays on a fixed schedule, between the coordinator and both workers.
    // The schedule is per chunk, so a faster machine (a shorter study, fewer chunks) meets
    // fewer faults: at 4 + 4 per mille a 2.6-GHz machine's study once met none; at 10 + 10 it
    // met 6 (about 300 chunks old enough to close, so none would be a 1-in-400 event); at
    // 20 + 20, 1 in 200,000.
    let proxy = coevo_tests::fault_proxy::FaultProxy::start(
        format!("127.0.0.1:{port}").parse().unwrap(),
        coevo_tests::fault_proxy::FaultConfig {
            seed: 11,
            drop_per_mille: 20,
            reset_per_mille: 20,
            delay_per_mille: 30,
            max_delay_ms: 400,
            min_connection_ms: 300,
        },
    );
    let started = std::time::Instant::now();
    let study = ["study", "--preset", "smoke", "--runs", "1", "--seed", "7"];
    let mut coordinator = start_serving(&study, &db, port, &token, &[]);
    let url = format!("http://127.0.0.1:{}", proxy.port());
    let mut a = start_worker_at(dir.path(), "a", &url, &token, 2);
    let mut b = start_worker_at(dir.path(), "b", &url, &token, 2);
    let status = wait_exit(&mut coordinator, Duration::from_secs(600));
    let faulty_seconds = started.elapsed().as_secs_f64();
    for w in [&mut a, &mut b] {
        let _ = w.kill();
        let _ = w.wait();
    }
    let stats = proxy.stats();
    let log = log_of(dir.path(), "coordinator");
    assert!(status.expect("the study finished").success(), "{log}");
    assert_eq!(export(&db), reference, "the network changed the results");
    // The faults did happen.
    assert!(
        stats.connections_dropped + stats.connections_reset > 0,
        "{stats:?}"
    );
    assert!(stats.chunks_delayed > 0, "{stats:?}");
    assert!(stats.connections > 2, "workers reconnected: {stats:?}");
    // Every slot of every worker survived the faults: each still reported results at the end.
    for w in ["a", "b"] {
        let log = log_of(dir.path(), w);
        let reported: Vec<&str> = log
            .lines()
            .filter(|l| l.contains("result reported"))
            .collect();
        let last = &reported[reported.len().saturating_sub(12)..];
        for slot in ["slot=0", "slot=1"] {
            assert!(
                last.iter().any(|l| l.contains(slot)),
                "worker {w}'s {slot} stopped reporting:\n{log}"
            );
        }
    }
    eprintln!("fault-proxy study: {faulty_seconds:.1} s; proxy {stats:?}");
}

#[test]
fn a_coordinator_paused_three_times_gives_the_local_results() {
    let mut run = EightGenerations::start();
    let mut w = run.worker("w", 2);
    for quarter in 1..=3 {
        assert!(
            wait_until(LONG, || stored(&run.db) >= run.total * quarter / 4),
            "no progress"
        );
        signal(&run.coordinator, "-STOP");
        std::thread::sleep(Duration::from_secs(5));
        signal(&run.coordinator, "-CONT");
    }
    let status = wait_exit(&mut run.coordinator, LONG);
    let _ = w.kill();
    let _ = w.wait();
    let log = log_of(run.dir.path(), "coordinator");
    assert!(status.expect("the run finished").success(), "{log}");
    assert_eq!(
        export(&run.db),
        run.reference,
        "the pauses changed the results\n{log}"
    );
    assert!(
        log.contains("stalled"),
        "the coordinator noticed its stalls:\n{log}"
    );
    assert!(!log.contains("poison"), "{log}");
    assert!(
        !log.contains("worker lost"),
        "the stall grace kept the worker:\n{log}"
    );
}

#[test]
fn sigterm_stops_the_coordinator_cleanly_and_resume_finishes_identically() {
    let mut run = EightGenerations::start();
    let mut a = run.worker("a", 2);
    let mut b = run.worker("b", 1);
    assert!(
        wait_until(LONG, || stored(&run.db) >= run.total / 3),
        "no progress"
    );
    terminate(&run.coordinator);
    let status = wait_exit(&mut run.coordinator, LONG).expect("the coordinator stopped");
    let log = log_of(run.dir.path(), "coordinator");
    assert!(status.success(), "SIGTERM exits 0: {status:?}\n{log}");
    assert!(log.contains("continue with: coevo run --resume"), "{log}");
    assert!(
        stored(&run.db) < run.total,
        "the run finished before the stop"
    );
    // The workers are still there and reconnect to the resumed coordinator.
    let mut coordinator = start_coordinator(&run.db, run.port, &run.token, true);
    let status = wait_exit(&mut coordinator, LONG).expect("the resumed run finished");
    for w in [&mut a, &mut b] {
        let _ = w.kill();
        let _ = w.wait();
    }
    assert!(
        status.success(),
        "{}",
        log_of(run.dir.path(), "coordinator")
    );
    assert_eq!(export(&run.db), run.reference);
}

#[test]
fn a_plain_http_worker_is_refused_by_a_tls_coordinator_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let (cert, private) = self_signed(dir.path());
    let db = dir.path().join("tls.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator_with(
        &db,
        port,
        &token,
        false,
        &[
            "--tls-cert",
            &cert.to_string_lossy(),
            "--tls-key",
            &private.to_string_lossy(),
        ],
    );
    let mut worker = start_worker_at(
        dir.path(),
        "plain",
        &format!("http://127.0.0.1:{port}"),
        &token,
        1,
    );
    let status = wait_exit(&mut worker, LONG).expect("the worker gives up");
    let log = log_of(dir.path(), "plain");
    assert_eq!(status.code(), Some(5), "{log}");
    assert!(
        log.contains("serves TLS") && log.contains("https://"),
        "{log}"
    );
    assert_eq!(stored(&db), 0);
    let _ = coordinator.kill();
    let _ = coordinator.wait();
}

#[test]
fn insecure_settings_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("x.sqlite");
    let db = db.to_string_lossy();
    // Reachable from other machines without a token.
    let out = coevo(&[
        "run",
        "--preset",
        "smoke",
        "--listen",
        "0.0.0.0:0",
        "--db",
        &db,
        "--quiet",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("without a token") && err.contains("--insecure"),
        "{err}"
    );
    assert!(!std::path::Path::new(&*db).exists(), "nothing was created");
    // An empty token file is an error, for the coordinator and for a worker.
    let empty = dir.path().join("empty");
    std::fs::write(&empty, "\n").unwrap();
    let out = coevo(&[
        "run",
        "--preset",
        "smoke",
        "--listen",
        "127.0.0.1:0",
        "--token-file",
        &empty.to_string_lossy(),
        "--db",
        &db,
        "--quiet",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("is empty"));
    let out = command("coevo-worker")
        .args([
            "--coordinator",
            "http://127.0.0.1:1",
            "--token-file",
            &empty.to_string_lossy(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("is empty"));
}

#[test]
fn a_second_signal_stops_the_coordinator_at_once_and_resume_is_identical() {
    let mut run = EightGenerations::start();
    let mut a = run.worker("a", 2);
    assert!(
        wait_until(LONG, || stored(&run.db) >= run.total / 3),
        "no progress"
    );
    // The worker freezes with its jobs in hand, so the drain that the first signal starts
    // has something to wait for (until their leases expire); the second signal ends it at
    // once. A first signal that lands between two generations (a busy machine can make that
    // window wide) has nothing to drain and ends the run at once: then the run is resumed
    // and the signals tried again.
    for attempt in 1.. {
        // The log is appended across attempts: only what this attempt wrote counts.
        let seen = log_of(run.dir.path(), "coordinator").len();
        let since = |log: String| log.get(seen..).unwrap_or_default().to_string();
        signal(&a, "-STOP");
        terminate(&run.coordinator);
        let (dir, coordinator) = (run.dir.path(), &mut run.coordinator);
        assert!(
            wait_until(Duration::from_secs(20), || since(log_of(
                dir,
                "coordinator"
            ))
            .contains("stopping: no new jobs")
                || coordinator.try_wait().ok().flatten().is_some()),
            "the first signal started no drain and did not end the run"
        );
        // A drain with jobs in flight (the line names how many) goes on until their leases
        // expire; one with none ends the run at once, like a signal between generations.
        let log = log_of(dir, "coordinator");
        let draining = since(log.clone())
            .lines()
            .find(|l| l.contains("stopping: no new jobs"))
            .is_some_and(|l| !l.contains("running=0"));
        if draining && coordinator.try_wait().ok().flatten().is_none() {
            break;
        }
        assert!(
            attempt < 3,
            "three first signals in a row found nothing in flight: {log}"
        );
        wait_exit(coordinator, Duration::from_secs(20)).expect("the run ended");
        signal(&a, "-CONT");
        let before = stored(&run.db);
        run.coordinator = start_coordinator(&run.db, run.port, &run.token, true);
        assert!(
            wait_until(LONG, || stored(&run.db) > before),
            "no progress after resuming"
        );
    }
    // The second signal once the first one has been taken (the drain has begun), so that a
    // busy machine cannot merge the two into one.
    std::thread::sleep(Duration::from_millis(100));
    terminate(&run.coordinator);
    let status = wait_exit(&mut run.coordinator, Duration::from_secs(10))
        .expect("the second signal exits at once");
    let log = log_of(run.dir.path(), "coordinator");
    assert_eq!(status.code(), Some(130), "{log}");
    assert!(log.contains("second signal"), "{log}");
    // Every stored row is complete: the database opens, exports and resumes identically.
    assert!(stored(&run.db) < run.total);
    signal(&a, "-CONT");
    let mut coordinator = start_coordinator(&run.db, run.port, &run.token, true);
    let status = wait_exit(&mut coordinator, LONG).expect("the resumed run finished");
    let _ = a.kill();
    let _ = a.wait();
    assert!(
        status.success(),
        "{}",
        log_of(run.dir.path(), "coordinator")
    );
    assert_eq!(export(&run.db), run.reference);
}

/// `GET /metrics` over plain HTTP/1.1 (the scrape a Prometheus server makes).
fn scrape(port: u16) -> Option<String> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
        .ok()?;
    let mut body = String::new();
    s.read_to_string(&mut body).ok()?;
    body.starts_with("HTTP/1.1 200").then_some(body)
}

#[test]
fn the_metrics_endpoint_serves_coevo_series_while_a_study_runs() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("m.sqlite");
    let (port, metrics) = (free_port(), free_port());
    let mut coordinator = start_coordinator_with(
        &db,
        port,
        &token,
        false,
        &["--metrics-listen", &format!("127.0.0.1:{metrics}")],
    );
    let mut worker = start_worker(port, &token);
    assert!(wait_until(LONG, || stored(&db) >= 3), "no progress");
    // `coevo status` reads the WAL-mode database beside its writer.
    let status = status_json(&db);
    assert!(status["individuals"].as_u64().unwrap() >= 3, "{status}");
    assert_eq!(status["complete"], false);
    // The gauges follow the dispatch once a second.
    let mut text = String::new();
    assert!(
        wait_until(Duration::from_secs(20), || {
            text = scrape(metrics).unwrap_or_default();
            text.contains("coevo_workers 1")
        }),
        "{text}"
    );
    for series in [
        "coevo_jobs{state=\"queued\"}",
        "coevo_jobs{state=\"running\"}",
        "coevo_jobs{state=\"done\"}",
        "coevo_worker_slots 1",
        "coevo_individuals_total{outcome=\"ok\"}",
        "coevo_evaluations_total",
        "coevo_simulated_seconds_total",
        "coevo_lease_expiries_total",
        "# TYPE coevo_evaluations_total counter",
    ] {
        assert!(text.contains(series), "{series} missing:\n{text}");
    }
    // Every series is ours.
    let body = text.split("\r\n\r\n").nth(1).expect("a body");
    for line in body
        .lines()
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
    {
        assert!(line.starts_with("coevo_"), "{line}");
    }
    assert!(
        wait_exit(&mut coordinator, LONG)
            .expect("the run finished")
            .success()
    );
    let _ = wait_exit(&mut worker, Duration::from_secs(20));
}

/// For Kubernetes Jobs: a process stopped by a signal before the study is complete can exit
/// non-zero (`--exit-code-on-stop`), so the Job starts it again instead of counting it done.
#[test]
fn exit_code_on_stop_marks_an_unfinished_study_for_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("k.sqlite");
    let port = free_port();
    let mut coordinator =
        start_coordinator_with(&db, port, &token, false, &["--exit-code-on-stop", "75"]);
    let url = format!("http://127.0.0.1:{port}");
    let mut w = start_worker_with(
        dir.path(),
        "k",
        &url,
        &token,
        1,
        &["--exit-code-on-stop", "75"],
    );
    assert!(wait_until(LONG, || stored(&db) >= 2), "no progress");
    terminate(&w);
    let status = wait_exit(&mut w, Duration::from_secs(60)).expect("the worker drains");
    assert_eq!(status.code(), Some(75), "{}", log_of(dir.path(), "k"));
    terminate(&coordinator);
    let status = wait_exit(&mut coordinator, LONG).expect("the coordinator stops");
    assert_eq!(status.code(), Some(75));
    // The resumed study (with a worker that sees it through) ends 0 on both sides.
    let mut again = start_coordinator_with(&db, port, &token, true, &["--exit-code-on-stop", "75"]);
    let mut w = start_worker_with(
        dir.path(),
        "k2",
        &url,
        &token,
        1,
        &["--exit-code-on-stop", "75"],
    );
    assert_eq!(
        wait_exit(&mut again, LONG).expect("finished").code(),
        Some(0)
    );
    assert_eq!(
        wait_exit(&mut w, Duration::from_secs(30))
            .expect("the worker ends")
            .code(),
        Some(0)
    );
}

/// `coevo-worker --log-format json`: its warnings (here: no coordinator to reach) are JSON
/// objects, one per line.
#[test]
fn a_worker_with_json_logs_writes_json_lines() {
    let dir = tempfile::tempdir().unwrap();
    let nowhere = free_port();
    let mut w = command("coevo-worker")
        .args([
            "--log-format",
            "json",
            "--coordinator",
            &format!("http://127.0.0.1:{nowhere}"),
        ])
        .stderr(std::process::Stdio::from(
            std::fs::File::create(dir.path().join("w.log")).unwrap(),
        ))
        .spawn()
        .unwrap();
    let log = || std::fs::read_to_string(dir.path().join("w.log")).unwrap_or_default();
    assert!(wait_until(Duration::from_secs(20), || log().contains("cannot reach")));
    let _ = w.kill();
    let _ = w.wait();
    for line in log().lines() {
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"));
        assert!(v["level"].is_string(), "{line}");
    }
}
