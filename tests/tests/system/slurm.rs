//! The SLURM scripts (`deploy/slurm/`) run as SLURM would run them, with its variables set by
//! hand: the coordinator job and a two-task worker array on loopback, the address and token
//! handed over through the shared directory, threads from `SLURM_CPUS_PER_TASK`, the
//! database in `delete` journal mode, a SIGTERM (the wall-time signal) and a resubmission on
//! another address that resumes and that the workers follow, workers that end with the
//! study, late array tasks that exit at once, and results identical to a local run.

use coevo_tests::*;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const LONG: Duration = Duration::from_secs(180);

fn script(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/slurm")
        .join(name)
}

/// Runs `deploy/slurm/NAME` with bash as a batch step would, with SLURM's variables `vars`;
/// stdout and stderr to `LOG.log` in `dir`.
fn sbatch(dir: &Path, name: &str, log: &str, vars: &[(&str, String)]) -> Child {
    let out = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join(format!("{log}.log")))
        .unwrap();
    let mut c = Command::new("bash");
    c.arg(script(name))
        .env("COEVO_DIR", dir.join("shared"))
        .env("COEVO_BIN", bin_dir())
        .env("RUST_LOG", "warn,coevo_worker=info")
        .stdout(Stdio::from(out.try_clone().unwrap()))
        .stderr(Stdio::from(out));
    for (k, v) in vars {
        c.env(k, v);
    }
    c.spawn().expect("bash")
}

fn coordinator(dir: &Path, port: u16, job: &str) -> Child {
    sbatch(
        dir,
        "coordinator.sbatch",
        "coordinator",
        &[
            ("SLURM_JOB_ID", job.to_string()),
            ("SLURMD_NODENAME", "127.0.0.1".to_string()),
            ("COEVO_PORT", port.to_string()),
            (
                "COEVO_STUDY_ARGS",
                "--preset smoke --runs 1 --seed 7".to_string(),
            ),
        ],
    )
}

fn worker(dir: &Path, task: u32, cpus: u32) -> Child {
    sbatch(
        dir,
        "workers.sbatch",
        &format!("worker-{task}"),
        &[
            ("SLURM_JOB_ID", "200".to_string()),
            ("SLURM_ARRAY_TASK_ID", task.to_string()),
            ("SLURM_CPUS_PER_TASK", cpus.to_string()),
            ("SLURMD_NODENAME", format!("node{task}")),
        ],
    )
}

#[test]
fn the_slurm_scripts_run_a_study_through_a_wall_time_signal_to_the_local_results() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_study_reference();
    let port = free_port();
    // The array starts first (SLURM may schedule it before the coordinator): the workers wait
    // for the coordinator's address file.
    let mut workers = [worker(dir.path(), 1, 2), worker(dir.path(), 2, 1)];
    std::thread::sleep(Duration::from_millis(500));
    let mut first = coordinator(dir.path(), port, "100");
    let shared = dir.path().join("shared");
    let db = shared.join("study.sqlite");
    assert!(wait_until(LONG, || stored(&db) >= 10), "no progress");
    assert_eq!(
        std::fs::read_to_string(shared.join("coordinator.url")).unwrap(),
        format!("http://127.0.0.1:{port}\n")
    );
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(shared.join("token"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o077, 0, "the token is readable only by its owner");
    }
    // A second submission while the first runs: refused before it touches the address file
    // the workers follow, naming the first.
    let mut twice = coordinator(dir.path(), free_port(), "99");
    let status = wait_exit(&mut twice, LONG).expect("the second submission ends");
    assert_eq!(status.code(), Some(1));
    let log = log_of(dir.path(), "coordinator");
    assert!(
        log.contains(&format!(
            "refusing to start: {} is in use by another coordinator (pid ",
            db.display()
        )),
        "{log}"
    );
    assert!(!log.contains("SLURM job 99"), "{log}");
    assert_eq!(
        std::fs::read_to_string(shared.join("coordinator.url")).unwrap(),
        format!("http://127.0.0.1:{port}\n")
    );
    // `coevo status` while the study runs (read-only, beside the writer).
    let status = status_json(&db);
    assert_eq!(status["runs"].as_array().unwrap().len(), 8);
    assert_eq!(status["running"], true, "{status}");
    assert!(status["eta_seconds"].as_f64().unwrap() > 0.0, "{status}");
    assert!(status["individuals"].as_u64().unwrap() >= 10);
    // The wall-time signal (--signal=B:TERM@120): the coordinator stores what is in flight
    // and exits 0; the resubmitted job resumes.
    terminate(&first);
    let status = wait_exit(&mut first, LONG).expect("the coordinator stops on SIGTERM");
    assert!(status.success(), "{}", log_of(dir.path(), "coordinator"));
    let before = stored(&db);
    assert!(
        before < reference.lines().count() - 1,
        "finished before the signal"
    );
    // The resubmission lands elsewhere (another port here): the running workers follow the
    // address file.
    let port2 = free_port();
    let mut second = coordinator(dir.path(), port2, "101");
    let status = wait_exit(&mut second, LONG).expect("the resumed study finishes");
    assert!(status.success(), "{}", log_of(dir.path(), "coordinator"));
    // The workers end with the study.
    for (i, w) in workers.iter_mut().enumerate() {
        let status = wait_exit(w, Duration::from_secs(30)).expect("the worker exits");
        assert_eq!(
            status.code(),
            Some(0),
            "{}",
            log_of(dir.path(), &format!("worker-{}", i + 1))
        );
    }
    assert_eq!(export(&db), reference);
    let log = log_of(dir.path(), "coordinator");
    assert!(log.contains("SLURM job 100") && log.contains("SLURM job 101"));
    assert!(log.contains("--resume"), "the resubmission resumed:\n{log}");
    // Threads from SLURM_CPUS_PER_TASK, one worker per array task, named by node and task.
    let w1 = log_of(dir.path(), "worker-1");
    assert!(
        w1.contains("--threads 2") && w1.contains("--name node1-1"),
        "{w1}"
    );
    assert!(log_of(dir.path(), "worker-2").contains("--threads 1"));
    assert!(w1.contains("the study is complete"), "{w1}");
    assert!(w1.contains("the coordinator moved"), "{w1}");
    // The end is left on the shared file system: no address, a marker, and an array task
    // that starts now exits 0 at once.
    assert!(!shared.join("coordinator.url").exists());
    assert!(shared.join("study.complete").exists());
    let mut late = worker(dir.path(), 3, 1);
    let status = wait_exit(&mut late, Duration::from_secs(20)).expect("a late task ends");
    assert_eq!(status.code(), Some(0));
    assert!(log_of(dir.path(), "worker-3").contains("nothing to do"));
    // The database uses the rollback journal (file header byte 18: 1 rollback, 2 WAL).
    let header = std::fs::read(&db).unwrap();
    assert_eq!(
        header[18], 1,
        "journal mode delete on the shared file system"
    );
    // And `coevo status` reads it: complete.
    let out = coevo(&["status", "--db", &db.to_string_lossy()]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("complete"));
}

#[test]
fn a_worker_without_a_coordinator_address_says_so_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = sbatch(
        dir.path(),
        "workers.sbatch",
        "lonely",
        &[
            ("SLURM_ARRAY_TASK_ID", "1".to_string()),
            ("COEVO_WAIT_SECS", "2".to_string()),
        ],
    );
    let status = wait_exit(&mut w, Duration::from_secs(30)).expect("it gives up");
    assert_eq!(status.code(), Some(1));
    let log = log_of(dir.path(), "lonely");
    assert!(
        log.contains("no coordinator address") && log.contains("coordinator.sbatch"),
        "{log}"
    );
}
