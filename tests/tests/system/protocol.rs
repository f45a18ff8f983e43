//! The protocol's refusals, spoken by a raw gRPC client to a real coordinator: version
//! mismatches, unknown and stale jobs, malformed and oversized messages, and a few thousand
//! random invalid messages (reports among them that reach payload decoding: valid leases with
//! garbage payloads), each answered with an error status, with nothing stored; after them
//! the coordinator still serves correctly.

use coevo_common::rng::{below, from_u64};
use coevo_proto::v1::*;
use coevo_tests::raw_client::Client;
use coevo_tests::*;
use rand::Rng;
use std::time::Duration;
use tonic::Code;

async fn client(port: u16) -> Client {
    raw_client::client(port, "s3cret").await
}

fn register(protocol: u32, science: u32) -> RegisterRequest {
    RegisterRequest {
        worker_name: "probe".into(),
        slots: 1,
        protocol_version: protocol,
        science_version: science,
        instance: String::new(),
        stays: false,
    }
}

fn garbage(rng: &mut coevo_common::rng::ScienceRng, max: usize) -> Vec<u8> {
    (0..below(rng, max)).map(|_| rng.next_u64() as u8).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refusals_are_clear_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference();
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("p.sqlite");
    let port = free_port();
    // The probe is a single worker: without a high failure limit its garbage would make the
    // jobs it holds poison (that rule is tested in the dispatch's unit tests).
    let mut coordinator =
        start_coordinator_with(&db, port, &token, false, &["--poison-failures", "1000"]);
    let mut c = client(port).await;
    let p = coevo_proto::PROTOCOL_VERSION;
    let science = coevo_common::SCIENCE_VERSION;

    // Versions: both named.
    for old in [1, p - 1] {
        let e = c.register(register(old, science)).await.unwrap_err();
        assert_eq!(e.code(), Code::FailedPrecondition);
        assert!(
            e.message().contains(&format!("protocol {old}"))
                && e.message().contains(&format!("protocol {p}")),
            "{}",
            e.message()
        );
    }
    let e = c.register(register(p, 999)).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(e.message().contains("science 999"), "{}", e.message());
    let e = c
        .register(RegisterRequest {
            slots: 0,
            ..register(p, science)
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);

    // A registered probe.
    let me = c
        .register(register(p, science))
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let report = |job_id, attempt, outcome| ReportResultRequest {
        worker_id: me.clone(),
        job_id,
        attempt,
        outcome: Some(outcome),
        result_format: 1,
        cpu_seconds: 0.5,
    };
    // An unknown worker.
    let e = c
        .heartbeat(HeartbeatRequest {
            worker_id: "nobody".into(),
            state: 1,
            running: 0,
            running_jobs: vec![],
            delivering_jobs: Vec::new(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);

    // Lease a real job, then report garbage for it: refused, and that attempt failed (a
    // failure report for it afterwards is stale: the lease has moved on).
    let fetch = |worker: String| FetchJobsRequest {
        worker_id: worker,
        free_slots: 1,
        wait_ms: 5000,
    };
    let jobs = c
        .fetch_jobs(fetch(me.clone()))
        .await
        .unwrap()
        .into_inner()
        .jobs;
    assert_eq!(jobs.len(), 1);
    let job = jobs[0].clone();
    // A result for a job that was never handed out (now that a batch is queued: before it a
    // starting coordinator answers `unavailable`, and the worker sends the result again).
    let e = c
        .report_result(report(
            12345,
            1,
            report_result_request::Outcome::Result(b"{}".to_vec()),
        ))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    let decoded =
        coevo_proto::convert::decode_job(job.job_format, &job.job, &job.brain_rows, &job.brain)
            .unwrap();
    // Only the rows the body reads travel (protocol version 3), 14 f64 each.
    assert_eq!(job.brain.len(), job.brain_rows.len() * 14 * 8);
    assert!(job.brain_rows.len() <= 20, "{:?}", job.brain_rows);
    assert_eq!(
        decoded.brain_rows().unwrap_or_default(),
        job.brain_rows
            .iter()
            .map(|&r| r as usize)
            .collect::<Vec<_>>()
    );
    let e = c
        .report_result(report(
            job.job_id,
            job.attempt,
            report_result_request::Outcome::Result(b"not json".to_vec()),
        ))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    let failure = Failure {
        kind: "evaluation".into(),
        message: "x".into(),
    };
    let stale = c
        .report_result(report(
            job.job_id,
            job.attempt,
            report_result_request::Outcome::Failure(failure.clone()),
        ))
        .await
        .unwrap()
        .into_inner();
    assert!(!stale.accepted && stale.note.contains("stale"), "{stale:?}");
    // An oversized message.
    let huge = vec![b'x'; 20 * 1024 * 1024];
    let e = c
        .report_result(report(
            job.job_id,
            job.attempt,
            report_result_request::Outcome::Result(huge),
        ))
        .await
        .unwrap_err();
    assert!(
        matches!(
            e.code(),
            Code::ResourceExhausted | Code::OutOfRange | Code::Internal | Code::Unknown
        ),
        "{e}"
    );
    // A result that decodes but carries an impossible CPU time: refused after decoding.
    let mut valid = coevo_common::evaluate::placeholder(&decoded);
    valid.invalid = false;
    let valid = coevo_proto::convert::encode_result(&valid);

    // A few thousand invalid messages, each refused with an error status.
    let mut rng = from_u64(42);
    let mut reached_decoding = 0;
    for i in 0..3000u32 {
        let unknown = format!("w{}", rng.next_u64());
        let r = match i % 6 {
            0 => c
                .register(match below(&mut rng, 4) {
                    0 => RegisterRequest {
                        slots: [0, 4097, u32::MAX][below(&mut rng, 3)],
                        ..register(p, science)
                    },
                    1 => register(p + 1 + below(&mut rng, 5) as u32, science),
                    2 => register(p, science + 1 + below(&mut rng, 5) as u32),
                    _ => RegisterRequest {
                        worker_name: format!(
                            "bad\u{0}{}",
                            String::from_utf8_lossy(&garbage(&mut rng, 8))
                        ),
                        ..register(p, science)
                    },
                })
                .await
                .map(|_| ()),
            1 => c
                .fetch_jobs(match below(&mut rng, 4) {
                    0 => FetchJobsRequest {
                        wait_ms: 0,
                        ..fetch(unknown)
                    },
                    1 => FetchJobsRequest {
                        free_slots: 0,
                        wait_ms: 0,
                        ..fetch(me.clone())
                    },
                    2 => FetchJobsRequest {
                        wait_ms: 0,
                        ..fetch("local".into())
                    },
                    _ => FetchJobsRequest {
                        wait_ms: 0,
                        ..fetch(String::new())
                    },
                })
                .await
                .map(|_| ()),
            2 => {
                // A report for a job the probe holds, reaching payload decoding: garbage, a
                // result in another format, or a bad CPU time. Each fails that attempt.
                let held = c
                    .fetch_jobs(fetch(me.clone()))
                    .await
                    .unwrap()
                    .into_inner()
                    .jobs;
                let j = held.first().expect("a queued job");
                reached_decoding += 1;
                let mut r = report(
                    j.job_id,
                    j.attempt,
                    report_result_request::Outcome::Result(garbage(&mut rng, 200)),
                );
                match below(&mut rng, 3) {
                    0 => {}
                    1 => {
                        r.outcome = Some(report_result_request::Outcome::Result(valid.clone()));
                        r.result_format = 2 + below(&mut rng, 5) as u32;
                    }
                    _ => {
                        r.outcome = Some(report_result_request::Outcome::Result(valid.clone()));
                        r.cpu_seconds = [-1.0, f64::NAN, f64::INFINITY][below(&mut rng, 3)];
                    }
                }
                c.report_result(r).await.map(|_| ())
            }
            3 => {
                // Reports that do not decode as reports: an unknown failure kind, no outcome,
                // a job nobody handed out.
                let mut r = report(
                    job.job_id,
                    job.attempt,
                    report_result_request::Outcome::Failure(Failure {
                        kind: String::from_utf8_lossy(&garbage(&mut rng, 12)).into_owned() + "?",
                        ..failure.clone()
                    }),
                );
                match below(&mut rng, 3) {
                    0 => {}
                    1 => r.outcome = None,
                    _ => r.job_id = rng.next_u64(),
                }
                c.report_result(r).await.map(|_| ())
            }
            4 => c
                .heartbeat(match below(&mut rng, 4) {
                    // The coordinator's own threads' name is nobody else's.
                    3 => HeartbeatRequest {
                        worker_id: "local".into(),
                        state: 1,
                        running: 0,
                        running_jobs: vec![],
                        delivering_jobs: Vec::new(),
                    },
                    0 => HeartbeatRequest {
                        worker_id: unknown,
                        state: 1,
                        running: 0,
                        running_jobs: vec![],
                        delivering_jobs: Vec::new(),
                    },
                    1 => HeartbeatRequest {
                        worker_id: me.clone(),
                        state: [0, 3, -1, 99][below(&mut rng, 4)],
                        running: 0,
                        running_jobs: vec![],
                        delivering_jobs: Vec::new(),
                    },
                    _ => HeartbeatRequest {
                        worker_id: me.clone(),
                        state: 1,
                        running: 0,
                        running_jobs: (0..5000).collect(),
                        delivering_jobs: Vec::new(),
                    },
                })
                .await
                .map(|_| ()),
            _ => c
                .deregister(DeregisterRequest {
                    worker_id: if below(&mut rng, 2) == 0 {
                        unknown
                    } else {
                        String::new()
                    },
                })
                .await
                .map(|_| ()),
        };
        let e = r.expect_err("an invalid message was accepted");
        assert!(
            matches!(
                e.code(),
                Code::InvalidArgument | Code::NotFound | Code::FailedPrecondition
            ),
            "message {i}: {e}"
        );
    }
    assert!(
        reached_decoding >= 500,
        "reports reached payload decoding {reached_decoding} times"
    );
    assert_eq!(stored(&db), 0, "the fuzz stored something");
    // Give the probe's leases back and let real workers finish: the results are unchanged.
    c.deregister(DeregisterRequest {
        worker_id: me.clone(),
    })
    .await
    .unwrap();
    let mut a = start_worker(port, &token);
    let mut b = start_worker(port, &token);
    let status = tokio::task::spawn_blocking(move || {
        let s = wait_exit(&mut coordinator, Duration::from_secs(120));
        (s, coordinator)
    })
    .await
    .unwrap();
    assert!(status.0.expect("the run finished").success());
    for w in [&mut a, &mut b] {
        let _ = w.kill();
        let _ = w.wait();
    }
    assert_eq!(export(&db), reference);
}
