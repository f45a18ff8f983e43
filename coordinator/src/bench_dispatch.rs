//! `coevo bench-dispatch`: what one coordinator holds. The real coordinator service (token,
//! heartbeat interval and lease timeout as configured, the evaluator and SQLite storage of a
//! study) serves one batch of jobs of the paper's size (its preset: 440 x 14 brains) to fake
//! workers run in another process (`coevo bench-dispatch-workers`, see [`fake_workers`]) that
//! behave like real ones: each has its own connection, registers with S slots, heartbeats
//! at the coordinator's interval listing the jobs it holds, long-polls, sends the token, and
//! answers each job at once with the job's own result as a worker would send it, without the
//! physics (its body developed, a learned weight for every weight of its brain layout, so the
//! coordinator's Lamarckian write-back and storage do a real result's work). The coordinator
//! keeps every evaluated individual until the batch is done, as the driver does for its
//! selection. It reports jobs per second end to end (first lease to the last result stored
//! and checkpointed into the database file), the p50 and p99 lease latency
//! (a fetch's round trip when a job was waiting), heartbeats per second and the coordinator's
//! peak resident memory (`VmHWM`), and that memory before the batch.

use crate::dispatch::{BatchJob, Dispatch, DispatchConfig, service};
use crate::evaluator::{Evaluator, QueueEvaluator};
use coevo_common::evaluate::placeholder;
use coevo_experiment::config::Preset;
use coevo_experiment::ea::{self, Individual};
use coevo_store::{Store, StoreError};
use serde::{Deserialize, Serialize};
use std::io::BufRead;
use std::time::{Duration, Instant};

/// Why the benchmark could not measure.
#[derive(Debug, thiserror::Error)]
pub enum BenchDispatchError {
    /// A file, the runtime, the socket or the fake workers' process.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The benchmark's database.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A job or result that does not decode, or a result that does not answer its job.
    #[error("{0}")]
    Wire(String),
    /// The fake workers failed, exited early or did not all register.
    #[error("{0}")]
    Workers(String),
    /// A fake worker's gRPC call or connection failed for good (the message names it).
    #[error("{0}")]
    Grpc(String),
}

impl From<coevo_proto::convert::WireError> for BenchDispatchError {
    fn from(e: coevo_proto::convert::WireError) -> Self {
        BenchDispatchError::Wire(e.to_string())
    }
}

/// What the fake workers measured, the one JSON line their process prints.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClientFigures {
    /// Leases timed (fetches that found a job waiting, after the first).
    pub leases: usize,
    /// The median lease latency (ms).
    pub lease_latency_p50_ms: f64,
    /// The 99th percentile lease latency (ms).
    pub lease_latency_p99_ms: f64,
    /// Heartbeats sent.
    pub heartbeats: u64,
    /// The fake workers' wall time (s).
    pub seconds: f64,
}

/// What `coevo bench-dispatch` measured (`--json`: these keys; text: one line).
#[derive(Debug, Clone, Serialize)]
pub struct BenchDispatchReport {
    /// Fake workers registered.
    pub workers_connected: usize,
    /// Slots of each.
    pub slots_per_worker: u32,
    /// Jobs evaluated and stored.
    pub jobs: usize,
    /// Bytes of one job's whole brain.
    pub job_brain_bytes: usize,
    /// Mean bytes a fetch answer carries per job.
    pub job_wire_bytes_mean: f64,
    /// First lease to the last result stored and checkpointed (s).
    pub seconds: f64,
    /// Jobs per second, end to end.
    pub jobs_per_second: f64,
    /// What checking one result against its job costs (us).
    pub check_result_us_per_job: f64,
    /// The median lease latency (ms).
    pub lease_latency_p50_ms: f64,
    /// The 99th percentile lease latency (ms).
    pub lease_latency_p99_ms: f64,
    /// Leases timed.
    pub lease_latency_samples: usize,
    /// Heartbeats per second received.
    pub heartbeats_per_second: f64,
    /// The workers' heartbeat interval (ms).
    pub heartbeat_interval_ms: u64,
    /// The coordinator's resident memory before the batch (MB).
    pub rss_before_batch_mb: f64,
    /// The coordinator's peak resident memory (MB).
    pub peak_rss_mb: f64,
}

impl std::fmt::Display for BenchDispatchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} jobs through {} workers x {} slots in {:.2} s: {:.0} jobs/s (checking a result against its job: {:.0} us); lease latency p50 {:.2} ms, p99 {:.2} ms; {:.0} heartbeats/s; coordinator memory {:.0} MB before the batch, peak {:.0} MB",
            self.jobs,
            self.workers_connected,
            self.slots_per_worker,
            self.seconds,
            self.jobs_per_second,
            self.check_result_us_per_job,
            self.lease_latency_p50_ms,
            self.lease_latency_p99_ms,
            self.heartbeats_per_second,
            self.rss_before_batch_mb,
            self.peak_rss_mb
        )
    }
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchDispatchOptions {
    /// Fake workers.
    pub workers: usize,
    /// Slots of each.
    pub slots: u32,
    /// Jobs in the batch.
    pub jobs: usize,
    /// The coordinator's settings (heartbeat interval, lease timeout).
    pub dispatch: DispatchConfig,
}

/// Peak and current resident memory of this process, in MB (Linux; 0 elsewhere).
pub fn resident_mb() -> (f64, f64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
            .map_or(0.0, |kb| kb / 1024.0)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// Runs the benchmark; the fake workers are `worker_command` (this binary's hidden
/// `bench-dispatch-workers` subcommand) with the coordinator's URL and token appended.
pub fn run(
    options: &BenchDispatchOptions,
    worker_command: std::process::Command,
) -> Result<BenchDispatchReport, BenchDispatchError> {
    let dir = tempfile::tempdir()?;
    let mut store = Store::create(&dir.path().join("bench.sqlite"))?;
    // As a study's driver stores: checkpoints on their own thread.
    store.checkpoint_in_background()?;
    // The paper's configuration: its brains are 440 x 14.
    let mut config = Preset::Paper.config();
    config.population = options.jobs.max(2);
    let run_id = store.add_run(0, &config)?;
    let (candidates, _) = ea::initial(&config);
    let batch: Vec<_> = candidates
        .iter()
        .map(|c| BatchJob {
            run: run_id,
            individual: c.id,
            job: &c.job,
        })
        .collect();
    // What a fetch answer carries per job (JSON and the brain rows its body reads), over the
    // first 200 jobs.
    let sample: Vec<usize> = batch
        .iter()
        .take(200)
        .map(|b| {
            let sent = coevo_proto::convert::encode_job(b.job);
            sent.json.len() + sent.brain.len() + 4 * sent.brain_rows.len()
        })
        .collect();
    let wire_bytes_mean = sample.iter().sum::<usize>() as f64 / sample.len().max(1) as f64;
    // What checking a result against its job costs the coordinator (decoding the job it sent,
    // developing its body, comparing tree, measures and weight count: `Dispatch::check_result`),
    // per result, over the same jobs; it is inside `jobs_per_second` too.
    let check = {
        let wired: Vec<_> = batch
            .iter()
            .take(200)
            .map(|b| {
                let sent = coevo_proto::convert::encode_job(b.job);
                let result = coevo_proto::convert::decode_result(
                    coevo_proto::RESULT_FORMAT,
                    &result_for(b.job),
                )
                .expect("a valid result");
                (sent, result)
            })
            .collect();
        let t = Instant::now();
        for (sent, result) in &wired {
            let job = coevo_proto::convert::decode_job(
                coevo_proto::JOB_FORMAT,
                &sent.json,
                &sent.brain_rows,
                &sent.brain,
            )?;
            coevo_common::evaluate::check_result(&job, result).map_err(|e| {
                BenchDispatchError::Wire(format!("a fake result does not answer its job: {e}"))
            })?;
        }
        t.elapsed().as_secs_f64() * 1e6 / wired.len().max(1) as f64
    };
    let (_, before_mb) = resident_mb();

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let listener = runtime.block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))?;
    let addr = listener.local_addr()?;
    let dispatch = Dispatch::new(options.dispatch.clone(), 1, 0);
    let token = "bench-dispatch-token".to_string();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let served = runtime.spawn(service::serve(
        dispatch.clone(),
        listener,
        Some(token.clone()),
        None,
        crate::dispatch::connection_limit::DEFAULT_MAX_CONNECTIONS,
        async move {
            let _ = stopped.await;
        },
    ));
    let mut command = worker_command;
    command
        .args(["--coordinator", &format!("http://{addr}")])
        .args(["--workers", &options.workers.to_string()])
        .args(["--slots", &options.slots.to_string()])
        .env("COEVO_BENCH_TOKEN", &token)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit());
    let mut child = command.spawn()?;
    let stdout = child.stdout.take().expect("piped");
    // Everyone registered before the batch is queued.
    let t0 = Instant::now();
    while dispatch.workers().len() < options.workers {
        if t0.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            return Err(BenchDispatchError::Workers(format!(
                "only {} of {} fake workers registered within 120 s",
                dispatch.workers().len(),
                options.workers
            )));
        }
        if let Some(status) = child.try_wait()? {
            return Err(BenchDispatchError::Workers(format!(
                "the fake workers exited early ({status})"
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let connected = dispatch.workers().len();
    // Fake workers that fail (an overloaded machine) end the benchmark with their reason
    // instead of leaving it waiting for results that cannot come.
    let child = std::sync::Arc::new(std::sync::Mutex::new(child));
    let batch_done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watchdog = {
        let (child, batch_done, dispatch) = (child.clone(), batch_done.clone(), dispatch.clone());
        std::thread::spawn(move || {
            while !batch_done.load(std::sync::atomic::Ordering::SeqCst) {
                let exited = child.lock().map(|mut c| c.try_wait()).ok();
                if let Some(Ok(Some(status))) = exited {
                    dispatch.stop();
                    return Some(status);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
            None
        })
    };
    let evaluator = QueueEvaluator::new(
        dispatch.clone(),
        0,
        coevo_threads::eval_fn::science(0),
        Duration::from_secs(1),
    );
    let start = Instant::now();
    let mut stored = 0usize;
    // As the driver does, every evaluated individual is kept until the batch is done (its
    // selection needs them), each with its own learned brain.
    let mut kept: Vec<Individual> = Vec::with_capacity(batch.len());
    evaluator.evaluate(&batch, &mut |group| {
        // As the driver stores them: a group that arrived together in one transaction.
        let mut individuals = Vec::with_capacity(group.len());
        for (i, outcome) in group {
            let c = &candidates[i];
            let evaluated = outcome.map_err(|e| BenchDispatchError::Workers(e.to_string()))?;
            individuals.push(Individual {
                id: c.id,
                generation: 0,
                parents: None,
                body: c.job.body.clone(),
                brain: c.job.brain.clone(),
                result: evaluated.result,
                error: None,
                cpu_seconds: Some(evaluated.cpu_seconds),
            });
        }
        let rows: Vec<(i64, &Individual)> = individuals.iter().map(|ind| (run_id, ind)).collect();
        store.insert_individuals(&rows)?;
        stored += rows.len();
        kept.extend(individuals);
        Ok::<(), BenchDispatchError>(())
    })?;
    // Until every stored page is in the database file too: the log's checkpoints count.
    store.checkpoint()?;
    let seconds = start.elapsed().as_secs_f64();
    batch_done.store(true, std::sync::atomic::Ordering::SeqCst);
    if let Ok(Some(status)) = watchdog.join() {
        return Err(BenchDispatchError::Workers(format!(
            "the fake workers exited during the batch ({status}); see their errors above"
        )));
    }
    let (peak_mb, _) = resident_mb();
    drop(kept);
    // The batch is done: the fake workers are told, print their figures and exit.
    dispatch.complete_study();
    let mut line = String::new();
    std::io::BufReader::new(stdout).read_line(&mut line)?;
    let status = child.lock().unwrap_or_else(|p| p.into_inner()).wait()?;
    let _ = stop.send(());
    let _ = runtime.block_on(async { tokio::time::timeout(Duration::from_secs(5), served).await });
    runtime.shutdown_timeout(Duration::from_secs(1));
    if !status.success() {
        return Err(BenchDispatchError::Workers(format!(
            "the fake workers failed ({status})"
        )));
    }
    let clients: ClientFigures = serde_json::from_str(line.trim()).map_err(|e| {
        BenchDispatchError::Workers(format!("the fake workers' figures `{}`: {e}", line.trim()))
    })?;
    Ok(BenchDispatchReport {
        workers_connected: connected,
        slots_per_worker: options.slots,
        jobs: stored,
        job_brain_bytes: batch.first().map_or(0, |b| b.job.brain.weights().len() * 8),
        job_wire_bytes_mean: wire_bytes_mean,
        seconds,
        jobs_per_second: stored as f64 / seconds,
        check_result_us_per_job: check,
        lease_latency_p50_ms: clients.lease_latency_p50_ms,
        lease_latency_p99_ms: clients.lease_latency_p99_ms,
        lease_latency_samples: clients.leases,
        heartbeats_per_second: clients.heartbeats as f64 / clients.seconds.max(1e-9),
        heartbeat_interval_ms: options.dispatch.heartbeat_interval.as_millis() as u64,
        rss_before_batch_mb: before_mb,
        peak_rss_mb: peak_mb,
    })
}

/// A result of a real result's size for `job`: a learned weight for every weight its body's
/// brain layout has (so the coordinator writes them back into a brain of its own, as for a
/// real result), its tree and measures, and a learning curve of the paper's length.
fn result_for(job: &coevo_common::evaluate::Job) -> Vec<u8> {
    let mut r = placeholder(job);
    let weights = coevo_common::genotype::brain::BrainLayout::of(&r.tree).map_or(0, |l| l.len());
    r.invalid = false;
    r.learned_weights = (0..weights).map(|i| i as f64 * 0.001 + 0.5).collect();
    r.learning_curve = (0..11).map(|i| f64::from(i) * 0.01).collect();
    r.simulations = 280;
    coevo_proto::convert::encode_result(&r)
}

pub mod fake_workers {
    //! The fake workers of `coevo bench-dispatch`, in their own process: N workers with S
    //! slots each, every one on its own connection, as the real worker does it (token,
    //! registration, heartbeats listing held jobs at the coordinator's interval, long polls),
    //! answering each job at once (decoded and its body developed, as a worker does). When
    //! the coordinator says the batch is complete they print one JSON line (lease latencies,
    //! heartbeats, seconds) and exit.

    use super::{BenchDispatchError, ClientFigures};
    use coevo_proto::v1::coordinator_client::CoordinatorClient;
    use coevo_proto::v1::{
        FetchJobsRequest, HeartbeatRequest, RegisterRequest, ReportResultRequest, WorkerState,
        report_result_request,
    };
    use std::collections::BTreeSet;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::{Arc, Mutex};
    use std::time::{Duration, Instant};
    use tonic::Request;
    use tonic::metadata::MetadataValue;

    #[derive(Default)]
    struct Tally {
        latencies_us: Mutex<Vec<u64>>,
        heartbeats: AtomicU64,
    }

    /// Runs `workers` fake workers with `slots` slots against `url` until the coordinator's
    /// batch is complete; returns what they measured (printed as one JSON line).
    pub fn run(
        url: &str,
        token: &str,
        workers: usize,
        slots: u32,
    ) -> Result<ClientFigures, BenchDispatchError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
        let tally = Arc::new(Tally::default());
        let header: MetadataValue<_> = format!("Bearer {token}")
            .parse()
            .map_err(|e| BenchDispatchError::Grpc(format!("the token as a gRPC header: {e}")))?;
        let start = Instant::now();
        runtime.block_on(async {
            let mut all = tokio::task::JoinSet::new();
            for w in 0..workers {
                let (url, header, tally) = (url.to_string(), header.clone(), tally.clone());
                all.spawn(async move { worker(w, &url, header, slots, tally).await });
            }
            while let Some(done) = all.join_next().await {
                done.map_err(|e| {
                    BenchDispatchError::Workers(format!("a fake worker's task failed: {e}"))
                })??;
            }
            Ok::<(), BenchDispatchError>(())
        })?;
        let seconds = start.elapsed().as_secs_f64();
        let mut l = tally
            .latencies_us
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        l.sort_unstable();
        let quantile = |q: f64| {
            l.get(((l.len() as f64 - 1.0) * q).round().max(0.0) as usize)
                .map_or(0.0, |us| *us as f64 / 1000.0)
        };
        Ok(ClientFigures {
            leases: l.len(),
            lease_latency_p50_ms: quantile(0.5),
            lease_latency_p99_ms: quantile(0.99),
            heartbeats: tally.heartbeats.load(Ordering::Relaxed),
            seconds,
        })
    }

    async fn worker(
        w: usize,
        url: &str,
        header: MetadataValue<tonic::metadata::Ascii>,
        slots: u32,
        tally: Arc<Tally>,
    ) -> Result<(), BenchDispatchError> {
        let grpc = |e: String| BenchDispatchError::Grpc(format!("fake worker {w}: {e}"));
        let endpoint = tonic::transport::Endpoint::from_shared(url.to_string())
            .map_err(|e| grpc(e.to_string()))?;
        let channel = loop {
            match endpoint.clone().connect().await {
                Ok(c) => break c,
                Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
            }
        };
        let client = CoordinatorClient::with_interceptor(channel, move |mut r: Request<()>| {
            r.metadata_mut().insert("authorization", header.clone());
            Ok(r)
        })
        .max_decoding_message_size(coevo_proto::MAX_MESSAGE_BYTES);
        // Retried as a real worker retries (a thousand connecting at once can see resets).
        let mut pause = Duration::from_millis(50);
        let reg = loop {
            match client
                .clone()
                .register(RegisterRequest {
                    worker_name: format!("fake-{w}"),
                    slots,
                    protocol_version: coevo_proto::PROTOCOL_VERSION,
                    science_version: coevo_common::SCIENCE_VERSION,
                    instance: format!("fake-{w}"),
                    stays: false,
                })
                .await
            {
                Ok(r) => break r.into_inner(),
                Err(s) if pause > Duration::from_secs(20) => return Err(grpc(s.to_string())),
                Err(_) => {
                    tokio::time::sleep(pause).await;
                    pause *= 2;
                }
            }
        };
        let id = reg.worker_id;
        let held = Arc::new(Mutex::new(BTreeSet::new()));
        let beat = {
            let (mut client, id, held, tally) =
                (client.clone(), id.clone(), held.clone(), tally.clone());
            let every = Duration::from_millis(u64::from(reg.heartbeat_interval_ms.max(50)));
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(every).await;
                    let running: Vec<u64> = held
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .iter()
                        .copied()
                        .collect();
                    let answer = client
                        .heartbeat(HeartbeatRequest {
                            worker_id: id.clone(),
                            state: WorkerState::Active as i32,
                            running: running.len() as u32,
                            running_jobs: running,
                            delivering_jobs: Vec::new(),
                        })
                        .await;
                    tally.heartbeats.fetch_add(1, Ordering::Relaxed);
                    if answer.is_ok_and(|a| a.into_inner().study_complete) {
                        return;
                    }
                }
            })
        };
        // As the real worker: one long poll for every idle slot; each leased job is answered
        // by its own task (a slot), concurrently.
        let mut first = true;
        let mut client = client;
        let mut backoff = Duration::from_millis(50);
        let idle = Arc::new(tokio::sync::Semaphore::new(slots as usize));
        loop {
            let mut permits = vec![
                idle.clone()
                    .acquire_owned()
                    .await
                    .map_err(|e| grpc(e.to_string()))?,
            ];
            while permits.len() < 64
                && let Ok(p) = idle.clone().try_acquire_owned()
            {
                permits.push(p);
            }
            let asked = Instant::now();
            let answer = match client
                .fetch_jobs(FetchJobsRequest {
                    worker_id: id.clone(),
                    free_slots: permits.len() as u32,
                    wait_ms: 2000,
                })
                .await
            {
                Ok(a) => a.into_inner(),
                Err(s) if s.code() == tonic::Code::NotFound => {
                    return Err(BenchDispatchError::Workers(format!(
                        "fake worker {w} was dropped by the coordinator (its heartbeats came too late: this machine cannot carry that many workers at this heartbeat interval; try --heartbeat-interval-ms 2000)"
                    )));
                }
                Err(s) => {
                    // An overloaded coordinator (or this process) is retried, as a real
                    // worker does; the figures then show it.
                    tracing::debug!(status = %s, "fetch failed");
                    tokio::time::sleep(backoff).await;
                    backoff = (backoff * 2).min(Duration::from_secs(2));
                    continue;
                }
            };
            backoff = Duration::from_millis(50);
            if answer.study_complete {
                break;
            }
            // The first poll waited for the batch to be queued: not a lease latency.
            if !answer.jobs.is_empty() && !std::mem::take(&mut first) {
                tally
                    .latencies_us
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .push(asked.elapsed().as_micros() as u64);
            }
            let mut permits = permits.into_iter();
            for j in answer.jobs {
                let permit = permits.next();
                held.lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .insert(j.job_id);
                // Each job's own result, as a worker would compute it (its body developed
                // to size the learned weights; no physics), so the coordinator's write-back
                // and storage do a real result's work.
                let job = coevo_proto::convert::decode_job(
                    j.job_format,
                    &j.job,
                    &j.brain_rows,
                    &j.brain,
                )?;
                let result = super::result_for(&job);
                let (mut client, id, held) = (client.clone(), id.clone(), held.clone());
                tokio::spawn(async move {
                    let request = ReportResultRequest {
                        worker_id: id,
                        job_id: j.job_id,
                        attempt: j.attempt,
                        outcome: Some(report_result_request::Outcome::Result(result)),
                        result_format: coevo_proto::RESULT_FORMAT,
                        cpu_seconds: 0.0,
                    };
                    let mut pause = Duration::from_millis(50);
                    while client.report_result(request.clone()).await.is_err() {
                        tokio::time::sleep(pause).await;
                        pause = (pause * 2).min(Duration::from_secs(2));
                    }
                    held.lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .remove(&j.job_id);
                    drop(permit);
                });
            }
        }
        beat.abort();
        Ok(())
    }
}
