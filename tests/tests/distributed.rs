//! The coordinator and workers as real processes on loopback: results identical to the local
//! run whatever happens to the workers or the coordinator, and clear refusals.

use coevo_tests::*;
use std::time::Duration;

const LONG: Duration = Duration::from_secs(120);

#[test]
fn two_workers_give_the_local_results_even_when_one_is_killed() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference(dir.path());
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
    let _ = b.kill();
    let _ = b.wait();
    let export = export(&db);
    assert_eq!(
        export, reference,
        "distributed results differ from the local run"
    );
    // No individual lost or duplicated.
    assert_eq!(export.lines().count(), 13);
}

#[test]
fn a_restarted_coordinator_is_rejoined_by_its_workers() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference(dir.path());
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("r.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let mut a = start_worker(port, &token);
    let mut b = start_worker(port, &token);
    assert!(wait_until(LONG, || stored(&db) >= 3), "no progress");
    coordinator.kill().unwrap();
    coordinator.wait().unwrap();
    let before = stored(&db);
    assert!(before < 12, "the run finished before the restart");
    let mut coordinator = start_coordinator(&db, port, &token, true);
    let status = wait_exit(&mut coordinator, LONG).expect("the resumed run finished");
    assert!(status.success());
    for w in [&mut a, &mut b] {
        let _ = w.kill();
        let _ = w.wait();
    }
    assert_eq!(export(&db), reference);
}

#[test]
fn sigterm_drains_a_worker_its_job_arrives_and_it_exits_0() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference(dir.path());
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
        "the drained worker's job was not stored"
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

#[test]
fn workers_reach_a_tls_coordinator_and_give_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference(dir.path());
    let token = token_file(dir.path(), "s3cret");
    let key = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
    let cert = dir.path().join("cert.pem");
    let private = dir.path().join("key.pem");
    std::fs::write(&cert, key.cert.pem()).unwrap();
    std::fs::write(&private, key.signing_key.serialize_pem()).unwrap();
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
