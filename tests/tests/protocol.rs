//! The protocol's refusals, spoken by a raw gRPC client to a real coordinator: version
//! mismatches, unknown and stale jobs, malformed and oversized messages, and a few thousand
//! random or mutated messages, after which the coordinator still serves correctly.

use coevo_common::rng::{below, from_u64, uniform};
use coevo_proto::v1::coordinator_client::CoordinatorClient;
use coevo_proto::v1::*;
use coevo_tests::*;
use rand::Rng;
use std::time::Duration;
use tonic::Code;
use tonic::transport::Channel;

type Client = CoordinatorClient<tonic::service::interceptor::InterceptedService<Channel, Token>>;

#[derive(Clone)]
struct Token(&'static str);

impl tonic::service::Interceptor for Token {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        req.metadata_mut().insert(
            "authorization",
            format!("Bearer {}", self.0).parse().unwrap(),
        );
        Ok(req)
    }
}

async fn client(port: u16) -> Client {
    for _ in 0..200 {
        if let Ok(ch) = Channel::from_shared(format!("http://127.0.0.1:{port}"))
            .unwrap()
            .connect()
            .await
        {
            return CoordinatorClient::with_interceptor(ch, Token("s3cret"))
                .max_encoding_message_size(64 * 1024 * 1024);
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    panic!("the coordinator does not answer");
}

fn register(protocol: u32, science: u32) -> RegisterRequest {
    RegisterRequest {
        worker_name: "probe".into(),
        slots: 1,
        protocol_version: protocol,
        science_version: science,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refusals_are_clear_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let reference = local_reference(dir.path());
    let token = token_file(dir.path(), "s3cret");
    let db = dir.path().join("p.sqlite");
    let port = free_port();
    let mut coordinator = start_coordinator(&db, port, &token, false);
    let mut c = client(port).await;

    // Versions.
    let e = c
        .register(register(99, coevo_common::SCIENCE_VERSION))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(
        e.message().contains("protocol 99") && e.message().contains("protocol 1"),
        "{}",
        e.message()
    );
    let e = c
        .register(register(coevo_proto::PROTOCOL_VERSION, 999))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(e.message().contains("science 999"), "{}", e.message());
    let e = c
        .register(RegisterRequest {
            slots: 0,
            ..register(1, 1)
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);

    // A registered probe.
    let me = c
        .register(register(
            coevo_proto::PROTOCOL_VERSION,
            coevo_common::SCIENCE_VERSION,
        ))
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
    // A result for a job that was never handed out.
    let e = c
        .report_result(report(
            12345,
            1,
            report_result_request::Outcome::Result(b"{}".to_vec()),
        ))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    // An unknown worker.
    let e = c
        .heartbeat(HeartbeatRequest {
            worker_id: "nobody".into(),
            state: 1,
            running: 0,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);

    // Lease a real job, then misreport it.
    let jobs = c
        .fetch_jobs(FetchJobsRequest {
            worker_id: me.clone(),
            free_slots: 1,
            wait_ms: 5000,
        })
        .await
        .unwrap()
        .into_inner()
        .jobs;
    assert_eq!(jobs.len(), 1);
    let job = &jobs[0];
    assert!(coevo_proto::convert::decode_job(job.job_format, &job.job, &job.brain).is_ok());
    let e = c
        .report_result(report(
            job.job_id,
            job.attempt,
            report_result_request::Outcome::Result(b"not json".to_vec()),
        ))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    let stale = c
        .report_result(report(
            job.job_id,
            job.attempt + 7,
            report_result_request::Outcome::Result(b"{}".to_vec()),
        ))
        .await;
    // A wrong attempt: ignored as stale.
    let stale = stale.unwrap().into_inner();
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

    // A few thousand random or mutated messages.
    let mut rng = from_u64(42);
    for i in 0..3000u32 {
        let worker = if below(&mut rng, 2) == 0 {
            format!("w{}", rng.next_u64())
        } else {
            "nobody".into()
        };
        let bytes: Vec<u8> = (0..below(&mut rng, 64))
            .map(|_| rng.next_u64() as u8)
            .collect();
        let r = match i % 5 {
            0 => c
                .register(RegisterRequest {
                    worker_name: String::from_utf8_lossy(&bytes).into_owned(),
                    slots: below(&mut rng, 10_000) as u32,
                    protocol_version: below(&mut rng, 3) as u32,
                    science_version: below(&mut rng, 3) as u32,
                })
                .await
                .map(|_| ()),
            1 => c
                .fetch_jobs(FetchJobsRequest {
                    worker_id: worker,
                    free_slots: below(&mut rng, 5) as u32,
                    wait_ms: 0,
                })
                .await
                .map(|_| ()),
            2 => c
                .report_result(ReportResultRequest {
                    worker_id: if uniform(&mut rng) < 0.5 {
                        me.clone()
                    } else {
                        worker
                    },
                    job_id: if uniform(&mut rng) < 0.5 {
                        job.job_id
                    } else {
                        rng.next_u64()
                    },
                    attempt: 1000 + below(&mut rng, 5) as u32,
                    outcome: match below(&mut rng, 3) {
                        0 => Some(report_result_request::Outcome::Result(bytes)),
                        1 => Some(report_result_request::Outcome::Failure(Failure {
                            kind: "x".into(),
                            message: "y".into(),
                            retryable: false,
                        })),
                        _ => None,
                    },
                    result_format: below(&mut rng, 3) as u32,
                    cpu_seconds: [0.0, 2.5, -1.0, f64::NAN, f64::INFINITY]
                        [below(&mut rng, 5) as usize],
                })
                .await
                .map(|_| ()),
            3 => c
                .heartbeat(HeartbeatRequest {
                    worker_id: worker,
                    state: below(&mut rng, 5) as i32,
                    running: 0,
                })
                .await
                .map(|_| ()),
            _ => c
                .deregister(DeregisterRequest { worker_id: worker })
                .await
                .map(|_| ()),
        };
        // Every message gets an answer; none brings the service down.
        let _ = r;
    }
    // Give the probe's lease back and let real workers finish: the results are unchanged.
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
