//! `--metrics-listen ADDR`: the coordinator's Prometheus metrics, served as text at
//! `http://ADDR/metrics` by the `metrics` crate's Prometheus exporter (any path answers; the
//! exposition format is the exporter's, not ours). Every name starts with `coevo_`:
//!
//! | metric | kind | meaning |
//! |---|---|---|
//! | `coevo_jobs{state}` | gauge | jobs of the current batch queued, running, done, failed |
//! | `coevo_workers`, `coevo_worker_slots` | gauge | connected remote workers and their slots |
//! | `coevo_oldest_lease_seconds` | gauge | age of the oldest lease (a hung job grows it up to the job deadline) |
//! | `coevo_individuals_total{outcome}` | counter | individuals stored (`ok` or `failed`) |
//! | `coevo_evaluations_total` | counter | simulations run (`rate()` gives evaluations/s) |
//! | `coevo_simulated_seconds_total` | counter | simulated seconds (`rate()`: sim s/s) |
//! | `coevo_lease_expiries_total` | counter | leases lost to an expiry or a silent worker |
//! | `coevo_leases_requeued_total` | counter | leases given back to the queue for any reason |
//! | `coevo_job_retries_total` | counter | reported failures after which the job was retried |
//! | `coevo_refusals_total{rpc}` | counter | requests refused (invalid, unknown worker or job) |
//! | `coevo_result_mismatches_total` | counter | duplicate results that differed |
//! | `coevo_stalls_total` | counter | stalls of the coordinator survived |
//!
//! Without `--metrics-listen` no recorder is installed and the macros cost next to nothing.

use metrics::{Unit, counter, describe_counter, describe_gauge, gauge};
use std::net::SocketAddr;
use std::time::Duration;

/// Why the metrics endpoint could not be set up.
#[derive(Debug, thiserror::Error)]
#[error("--metrics-listen {addr}: {message}")]
pub struct MetricsError {
    /// The address asked for.
    pub addr: SocketAddr,
    /// Why (the port is taken; a recorder is installed already in this process).
    pub message: String,
}

/// Installs the process's Prometheus recorder and returns the exporter's server, to be
/// spawned on the coordinator's runtime (must be called inside it). Once per process.
pub fn install(
    listen: SocketAddr,
) -> Result<impl std::future::Future<Output = ()> + Send + 'static, MetricsError> {
    let failed = |message: String| MetricsError {
        addr: listen,
        message,
    };
    let (recorder, exporter) = metrics_exporter_prometheus::PrometheusBuilder::new()
        .with_http_listener(listen)
        .build()
        .map_err(|e| failed(e.to_string()))?;
    metrics::set_global_recorder(recorder).map_err(|e| failed(e.to_string()))?;
    describe();
    Ok(async move {
        if let Err(e) = exporter.await {
            tracing::error!(error = ?e, "the metrics endpoint stopped");
        }
    })
}

fn describe() {
    describe_gauge!("coevo_jobs", "Jobs of the current batch by state.");
    describe_gauge!("coevo_workers", "Connected remote workers.");
    describe_gauge!(
        "coevo_worker_slots",
        "Evaluation slots of the connected workers."
    );
    describe_gauge!(
        "coevo_oldest_lease_seconds",
        Unit::Seconds,
        "Age of the oldest lease."
    );
    describe_counter!("coevo_individuals_total", "Individuals stored.");
    describe_counter!("coevo_evaluations_total", "Simulations run.");
    describe_counter!(
        "coevo_simulated_seconds_total",
        Unit::Seconds,
        "Simulated time."
    );
    describe_counter!(
        "coevo_lease_expiries_total",
        "Leases lost to an expiry or a silent worker."
    );
    describe_counter!(
        "coevo_leases_requeued_total",
        "Leases given back to the queue, for any reason."
    );
    describe_counter!(
        "coevo_job_retries_total",
        "Reported failures after which the job was tried again."
    );
    describe_counter!("coevo_refusals_total", "Requests refused, by call.");
    describe_counter!(
        "coevo_result_mismatches_total",
        "Duplicate results that differed from the first."
    );
    describe_counter!("coevo_stalls_total", "Stalls of the coordinator survived.");
}

/// What the gauges and the dispatch's own counters read at one moment (the caller reads
/// them from the dispatch; this module knows nothing of it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// Jobs of the current batch queued, running, done and failed.
    pub jobs: [u64; 4],
    /// Connected remote workers.
    pub workers: u64,
    /// Their evaluation slots.
    pub worker_slots: u64,
    /// The age of the oldest lease.
    pub oldest_lease: Duration,
    /// Leases lost to an expiry or a silent worker, so far.
    pub lease_expiries: u64,
    /// Leases given back to the queue for any reason, so far.
    pub leases_requeued: u64,
    /// Duplicate results that differed, so far.
    pub result_mismatches: u64,
    /// Stalls survived, so far.
    pub stalls: u64,
}

/// Copies `read()` into the gauges and counters once a second, forever.
pub async fn follow(read: impl Fn() -> Reading) {
    loop {
        let r = read();
        for (state, n) in ["queued", "running", "done", "failed"]
            .into_iter()
            .zip(r.jobs)
        {
            gauge!("coevo_jobs", "state" => state).set(n as f64);
        }
        gauge!("coevo_workers").set(r.workers as f64);
        gauge!("coevo_oldest_lease_seconds").set(r.oldest_lease.as_secs_f64());
        gauge!("coevo_worker_slots").set(r.worker_slots as f64);
        counter!("coevo_lease_expiries_total").absolute(r.lease_expiries);
        counter!("coevo_leases_requeued_total").absolute(r.leases_requeued);
        counter!("coevo_result_mismatches_total").absolute(r.result_mismatches);
        counter!("coevo_stalls_total").absolute(r.stalls);
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

/// One individual stored.
pub fn individual_stored(failed: bool, simulations: u64, simulated_seconds: f64) {
    let outcome = if failed { "failed" } else { "ok" };
    counter!("coevo_individuals_total", "outcome" => outcome).increment(1);
    counter!("coevo_evaluations_total").increment(simulations);
    // Counters are integers: whole simulated seconds (each evaluation's share rounds, so the
    // total drifts by well under one per individual).
    counter!("coevo_simulated_seconds_total").increment(simulated_seconds.round() as u64);
}

/// A request refused by the service (`rpc` names the call; `auth` for a missing or wrong
/// token, refused before any call).
pub fn refused(rpc: &'static str) {
    counter!("coevo_refusals_total", "rpc" => rpc).increment(1);
}

/// A reported failure after which the job goes back to the queue.
pub fn retried() {
    counter!("coevo_job_retries_total").increment(1);
}
