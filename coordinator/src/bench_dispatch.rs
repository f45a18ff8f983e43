//! `coevo bench-dispatch`: the coordinator's capacity. Many light in-process gRPC clients act
//! as workers that answer every job at once with a canned result; the coordinator leases,
//! receives, decodes and stores (SQLite, one transaction per result) a batch of jobs. Reports
//! jobs per second end to end and how many workers were connected.

use crate::dispatch::{BatchJob, Dispatch, DispatchConfig, service};
use crate::evaluator::{Evaluator, QueueEvaluator};
use crate::experiment::config::Preset;
use crate::experiment::ea::{self, Individual};
use crate::shutdown::StopSignal;
use crate::storage::Store;
use coevo_common::evaluate::placeholder;
use coevo_proto::v1::coordinator_client::CoordinatorClient;
use coevo_proto::v1::{
    FetchJobsRequest, RegisterRequest, ReportResultRequest, report_result_request,
};
use serde_json::{Value, json};
use std::time::Instant;

/// Runs the benchmark with `workers` clients over `jobs` jobs.
pub fn run(workers: usize, jobs: usize) -> anyhow::Result<Value> {
    let dir = tempfile::tempdir()?;
    let store = Store::create(&dir.path().join("bench.sqlite"))?;
    let mut config = Preset::Smoke.config();
    config.population = jobs.max(2);
    let run_id = store.add_run(0, &config)?;
    let (candidates, _) = ea::initial(&config);
    let batch: Vec<_> = candidates
        .iter()
        .map(|c| BatchJob {
            run: run_id,
            individual: c.id,
            job: c.job.clone(),
        })
        .collect();
    // The canned answer: a placeholder result (what a failed job records), valid on the wire.
    let mut canned = placeholder(&batch[0].job);
    canned.invalid = false;
    let canned = coevo_proto::convert::encode_result(&canned);

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))?;
    let addr = listener.local_addr()?;
    // The fake clients do not heartbeat: a long lease timeout keeps them registered.
    let dispatch = Dispatch::new(
        DispatchConfig {
            lease_timeout: std::time::Duration::from_secs(600),
            ..DispatchConfig::default()
        },
        1,
        0,
    );
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    runtime.spawn(service::serve(
        dispatch.clone(),
        listener,
        None,
        None,
        async move {
            let _ = stopped.await;
        },
    ));
    // The clients share a few HTTP/2 connections, as many workers behind few hosts would.
    let clients = runtime.block_on(async {
        let mut channels = Vec::new();
        for _ in 0..8 {
            let ch = loop {
                if let Ok(c) = tonic::transport::Channel::from_shared(format!("http://{addr}"))?
                    .connect()
                    .await
                {
                    break c;
                }
            };
            channels.push(ch);
        }
        let mut handles = Vec::new();
        for w in 0..workers {
            let mut client = CoordinatorClient::new(channels[w % channels.len()].clone());
            let canned = canned.clone();
            handles.push(tokio::spawn(async move {
                let id = client
                    .register(RegisterRequest {
                        worker_name: format!("fake-{w}"),
                        slots: 1,
                        protocol_version: coevo_proto::PROTOCOL_VERSION,
                        science_version: coevo_common::SCIENCE_VERSION,
                    })
                    .await?
                    .into_inner()
                    .worker_id;
                loop {
                    let jobs = client
                        .fetch_jobs(FetchJobsRequest {
                            worker_id: id.clone(),
                            free_slots: 1,
                            wait_ms: 1000,
                        })
                        .await?
                        .into_inner()
                        .jobs;
                    for j in jobs {
                        client
                            .report_result(ReportResultRequest {
                                worker_id: id.clone(),
                                job_id: j.job_id,
                                attempt: j.attempt,
                                outcome: Some(report_result_request::Outcome::Result(
                                    canned.clone(),
                                )),
                                result_format: coevo_proto::RESULT_FORMAT,
                                cpu_seconds: 0.0,
                            })
                            .await?;
                    }
                }
                #[allow(unreachable_code)]
                Ok::<(), tonic::Status>(())
            }));
        }
        Ok::<_, anyhow::Error>(handles)
    })?;
    // Wait until every client is registered (heartbeats are not sent: keep the lease timeout
    // out of the way by finishing well within it per job).
    let t0 = Instant::now();
    while dispatch.workers().len() < workers && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let connected = dispatch.workers().len();
    let start = Instant::now();
    let mut stored = 0usize;
    let evaluator = QueueEvaluator::new(
        dispatch.clone(),
        0,
        crate::evaluator::science(),
        StopSignal::new(),
        std::time::Duration::from_secs(60),
    );
    evaluator.evaluate(&batch, &mut |i, outcome| {
        let c = &candidates[i];
        let evaluated = outcome.map_err(|e| anyhow::anyhow!("{e}"))?;
        store.insert_individual(
            run_id,
            &Individual {
                id: c.id,
                generation: 0,
                parents: None,
                body: c.job.body.clone(),
                brain: c.job.brain.clone(),
                result: evaluated.result,
                error: None,
                cpu_seconds: Some(evaluated.cpu_seconds),
            },
        )?;
        stored += 1;
        Ok::<(), anyhow::Error>(())
    })?;
    let seconds = start.elapsed().as_secs_f64();
    let _ = stop.send(());
    for h in clients {
        h.abort();
    }
    Ok(json!({
        "workers_connected": connected,
        "jobs": stored,
        "seconds": seconds,
        "jobs_per_second": stored as f64 / seconds,
    }))
}
