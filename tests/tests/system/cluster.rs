//! What a long study on shared machines meets sooner or later, as real processes on loopback:
//! a second coordinator started on a database in use.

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
