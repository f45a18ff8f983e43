//! The gRPC service (`coevo.v1.Coordinator`): thin handlers over [`Dispatch`] (every
//! field validated before it reaches it), the token interceptor ([`super::auth`]), message
//! size limits, and the reaper that expires leases and measures its own lag.

use super::auth::TokenCheck;
use super::{Dispatch, DispatchError};
use coevo_common::outcome::{Evaluated, FailureKind, JobFailure};
use coevo_proto::v1::coordinator_server::{Coordinator, CoordinatorServer};
use coevo_proto::v1::{
    DeregisterRequest, DeregisterResponse, FetchJobsRequest, FetchJobsResponse, HeartbeatRequest,
    HeartbeatResponse, LeasedJob, RegisterRequest, RegisterResponse, ReportResultRequest,
    ReportResultResponse, WorkerState, report_result_request,
};
use coevo_proto::{JOB_FORMAT, MAX_MESSAGE_BYTES, convert};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tonic::{Request, Response, Status};

impl From<DispatchError> for Status {
    fn from(e: DispatchError) -> Status {
        match e {
            DispatchError::UnknownWorker(_) | DispatchError::UnknownJob(_) => {
                Status::not_found(e.to_string())
            }
            DispatchError::Version { .. } => Status::failed_precondition(e.to_string()),
        }
    }
}

/// The service over a shared [`Dispatch`].
pub struct CoordinatorService {
    dispatch: Arc<Dispatch>,
}

/// The longest a fetch waits for a job.
const MAX_WAIT: Duration = Duration::from_secs(30);
/// The most slots a worker may have, and the most job ids a heartbeat may list.
const MAX_SLOTS: u32 = 4096;
/// The most jobs one fetch answer carries (paper jobs are about 3 KB: far below the message
/// size limit); a worker with more idle slots asks again.
const MAX_JOBS_PER_ANSWER: usize = 64;
/// The longest worker name or id accepted.
const MAX_NAME: usize = 256;

fn check_name(what: &str, s: &str) -> Result<(), Status> {
    if s.len() > MAX_NAME || s.chars().any(char::is_control) {
        return Err(Status::invalid_argument(format!(
            "{what} must be at most {MAX_NAME} bytes without control characters"
        )));
    }
    Ok(())
}

fn check_worker_id(id: &str) -> Result<(), Status> {
    if id.is_empty() {
        return Err(Status::invalid_argument(
            "worker_id is empty (register first)",
        ));
    }
    if id == super::LOCAL_WORKER {
        return Err(Status::invalid_argument(format!(
            "worker_id `{id}` names the coordinator's own threads (register first)"
        )));
    }
    check_name("worker_id", id)
}

/// The calls' handlers; [`Coordinator`] wraps each to count its refusals.
impl CoordinatorService {
    async fn handle_register(
        &self,
        req: Request<RegisterRequest>,
    ) -> Result<Response<RegisterResponse>, Status> {
        let r = req.into_inner();
        if r.slots == 0 || r.slots > MAX_SLOTS {
            return Err(Status::invalid_argument(format!(
                "slots = {} must be from 1 to {MAX_SLOTS}",
                r.slots
            )));
        }
        check_name("worker_name", &r.worker_name)?;
        if !r.instance.is_empty() {
            check_name("instance", &r.instance)?;
        }
        let id = self.dispatch.register(
            &r.worker_name,
            r.slots,
            &r.instance,
            r.stays,
            (r.protocol_version, r.science_version),
        )?;
        tracing::info!(worker = %r.worker_name, id = %id, slots = r.slots, "worker registered");
        let c = self.dispatch.config();
        Ok(Response::new(RegisterResponse {
            worker_id: id,
            heartbeat_interval_ms: c.heartbeat_interval.as_millis() as u32,
            lease_timeout_ms: c.lease_timeout.as_millis() as u32,
        }))
    }

    async fn handle_fetch_jobs(
        &self,
        req: Request<FetchJobsRequest>,
    ) -> Result<Response<FetchJobsResponse>, Status> {
        let r = req.into_inner();
        check_worker_id(&r.worker_id)?;
        if r.free_slots == 0 || r.free_slots > MAX_SLOTS {
            return Err(Status::invalid_argument(format!(
                "free_slots = {} must be from 1 to {MAX_SLOTS}",
                r.free_slots
            )));
        }
        let deadline = Instant::now() + Duration::from_millis(u64::from(r.wait_ms)).min(MAX_WAIT);
        loop {
            let notified = self.dispatch.notify().notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            let jobs = self.dispatch.lease(
                &r.worker_id,
                (r.free_slots as usize).min(MAX_JOBS_PER_ANSWER),
            )?;
            let now = Instant::now();
            let study_complete = self.dispatch.study_complete();
            if !jobs.is_empty() || now >= deadline || study_complete {
                let job_deadline = self.dispatch.worker_deadline().as_millis() as u64;
                return Ok(Response::new(FetchJobsResponse {
                    jobs: jobs
                        .into_iter()
                        .map(|l| LeasedJob {
                            job_id: l.id,
                            attempt: l.attempt,
                            // Shared with the queue: no copy of the job per lease.
                            job: l.wire.sent.json.clone(),
                            job_format: JOB_FORMAT,
                            brain: l.wire.sent.brain.clone(),
                            brain_rows: l.wire.sent.brain_rows.clone(),
                            deadline_ms: job_deadline,
                        })
                        .collect(),
                    study_complete,
                }));
            }
            let _ = tokio::time::timeout(deadline - now, notified).await;
        }
    }

    async fn handle_report_result(
        &self,
        req: Request<ReportResultRequest>,
    ) -> Result<Response<ReportResultResponse>, Status> {
        let r = req.into_inner();
        check_worker_id(&r.worker_id)?;
        match self.dispatch.knows(r.job_id) {
            Some(true) => {}
            Some(false) => return Err(DispatchError::UnknownJob(r.job_id).into()),
            // A restarted coordinator serves before its first batch is queued: the worker
            // keeps the result and sends it again.
            None => {
                return Err(Status::unavailable(
                    "the coordinator is starting (no jobs queued yet): send the result again",
                ));
            }
        }
        let ack = match r.outcome {
            Some(report_result_request::Outcome::Result(bytes)) => {
                let decoded = convert::decode_result(r.result_format, &bytes)
                    .and_then(|result| {
                        Ok(Evaluated {
                            result,
                            cpu_seconds: convert::decode_cpu_seconds(r.cpu_seconds)?,
                        })
                    })
                    .map_err(|e| e.to_string())
                    // Well formed, but is it this job's? (Another build, or a forged result.)
                    .and_then(|evaluated| {
                        self.dispatch
                            .check_result(r.job_id, &evaluated)
                            .map(|()| evaluated)
                    });
                match decoded {
                    Ok(evaluated) => {
                        self.dispatch
                            .report_result(&r.worker_id, r.job_id, evaluated)?
                    }
                    Err(e) => {
                        // A result that fails validation fails that attempt when it comes
                        // from the lease holder (kept with the job); either way it is refused.
                        if self.dispatch.holds(&r.worker_id, r.job_id, r.attempt) {
                            self.dispatch.report_failure(
                                &r.worker_id,
                                r.job_id,
                                r.attempt,
                                JobFailure::new(FailureKind::InvalidResult, e.clone()),
                            )?;
                        } else {
                            tracing::warn!(worker = %r.worker_id, job = r.job_id, error = %e, "an invalid result for a job this worker does not hold: refused");
                        }
                        return Err(Status::invalid_argument(e));
                    }
                }
            }
            Some(report_result_request::Outcome::Failure(f)) => {
                let failure = coevo_proto::outcome::failure_from_wire(&f)
                    .map_err(|e| Status::invalid_argument(e.to_string()))?;
                self.dispatch
                    .report_failure(&r.worker_id, r.job_id, r.attempt, failure)?
            }
            None => {
                return Err(Status::invalid_argument(
                    "a report needs a result or a failure",
                ));
            }
        };
        Ok(Response::new(ReportResultResponse {
            accepted: ack.accepted,
            note: ack.note,
        }))
    }

    async fn handle_heartbeat(
        &self,
        req: Request<HeartbeatRequest>,
    ) -> Result<Response<HeartbeatResponse>, Status> {
        let r = req.into_inner();
        check_worker_id(&r.worker_id)?;
        let draining = match WorkerState::try_from(r.state) {
            Ok(WorkerState::Active) => false,
            Ok(WorkerState::Draining) => true,
            _ => {
                return Err(Status::invalid_argument(format!(
                    "state = {} is not a worker state (1 active, 2 draining)",
                    r.state
                )));
            }
        };
        if r.running_jobs.len() > MAX_SLOTS as usize {
            return Err(Status::invalid_argument(format!(
                "running_jobs lists {} jobs, more than {MAX_SLOTS}",
                r.running_jobs.len()
            )));
        }
        let drop_jobs =
            self.dispatch
                .heartbeat(&r.worker_id, draining, &r.running_jobs, &r.delivering_jobs)?;
        Ok(Response::new(HeartbeatResponse {
            study_complete: self.dispatch.study_complete(),
            drop_jobs,
        }))
    }

    async fn handle_deregister(
        &self,
        req: Request<DeregisterRequest>,
    ) -> Result<Response<DeregisterResponse>, Status> {
        let r = req.into_inner();
        check_worker_id(&r.worker_id)?;
        self.dispatch.deregister(&r.worker_id)?;
        tracing::info!(id = %r.worker_id, "worker deregistered");
        Ok(Response::new(DeregisterResponse {}))
    }
}

/// A refused request is counted (`coevo_refusals_total{rpc}`) and returned as it is.
fn counted<T>(rpc: &'static str, answer: Result<T, Status>) -> Result<T, Status> {
    if let Err(s) = &answer
        && s.code() != tonic::Code::Unavailable
    {
        crate::telemetry::refused(rpc);
    }
    answer
}

#[tonic::async_trait]
impl Coordinator for CoordinatorService {
    async fn register(
        &self,
        req: Request<RegisterRequest>,
    ) -> Result<Response<RegisterResponse>, Status> {
        counted("register", self.handle_register(req).await)
    }

    async fn fetch_jobs(
        &self,
        req: Request<FetchJobsRequest>,
    ) -> Result<Response<FetchJobsResponse>, Status> {
        counted("fetch_jobs", self.handle_fetch_jobs(req).await)
    }

    async fn report_result(
        &self,
        req: Request<ReportResultRequest>,
    ) -> Result<Response<ReportResultResponse>, Status> {
        counted("report_result", self.handle_report_result(req).await)
    }

    async fn heartbeat(
        &self,
        req: Request<HeartbeatRequest>,
    ) -> Result<Response<HeartbeatResponse>, Status> {
        counted("heartbeat", self.handle_heartbeat(req).await)
    }

    async fn deregister(
        &self,
        req: Request<DeregisterRequest>,
    ) -> Result<Response<DeregisterResponse>, Status> {
        counted("deregister", self.handle_deregister(req).await)
    }
}

/// A certificate chain and its private key, PEM, for serving over TLS.
#[derive(Debug, Clone)]
pub struct TlsIdentity {
    /// The certificate chain.
    pub cert_pem: Vec<u8>,
    /// The private key.
    pub key_pem: Vec<u8>,
}

/// Checks that `id` is a usable TLS identity (the certificate and key parse and match).
pub fn check_tls(id: &TlsIdentity) -> Result<(), tonic::transport::Error> {
    tonic::transport::Server::builder()
        .tls_config(tonic::transport::ServerTlsConfig::new().identity(
            tonic::transport::Identity::from_pem(id.cert_pem.clone(), id.key_pem.clone()),
        ))
        .map(|_| ())
}

/// Serves the coordinator on `listener` (over TLS with `tls`, at most `max_connections`
/// connections open at once) until `shutdown` resolves; also runs the reaper.
pub async fn serve(
    dispatch: Arc<Dispatch>,
    listener: tokio::net::TcpListener,
    token: Option<String>,
    tls: Option<TlsIdentity>,
    max_connections: usize,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), tonic::transport::Error> {
    let reaper = {
        let dispatch = dispatch.clone();
        tokio::spawn(async move {
            // The reaper's own lag tells whether the coordinator was stalled (SIGSTOP, a
            // paused VM, swapping): then nobody could have reached it, and nobody is reaped.
            let every = dispatch.config().reaper_tick();
            let mut tick = tokio::time::interval(every);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            let mut last = Instant::now();
            loop {
                tick.tick().await;
                let now = Instant::now();
                dispatch.reap(
                    now,
                    now.saturating_duration_since(last).saturating_sub(every),
                );
                last = now;
            }
        })
    };
    let service = CoordinatorServer::new(CoordinatorService { dispatch })
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let service =
        tonic::service::interceptor::InterceptedService::new(service, TokenCheck::new(token));
    // The standard gRPC health service ("" = serving while the coordinator serves jobs), for
    // container health checks and readiness probes; it needs no token (it reveals nothing).
    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_service_status("", tonic_health::ServingStatus::Serving)
        .await;
    // HTTP/2 keepalive pings find dead connections (a worker's host gone without a FIN), and
    // a request may take at most the longest long poll plus a margin. Connections are
    // limited in number (`super::connection_limit`, which also sets TCP keepalive); there is
    // no per-connection call limit: `coevo bench-dispatch` multiplexes a thousand fake
    // workers on one.
    let mut builder = tonic::transport::Server::builder()
        .http2_keepalive_interval(Some(Duration::from_secs(20)))
        .http2_keepalive_timeout(Some(Duration::from_secs(20)))
        .timeout(MAX_WAIT + Duration::from_secs(30));
    if let Some(id) = tls {
        // A connection that never completes its handshake does not hold a place of the
        // connection limit for ever.
        builder = builder.tls_config(
            tonic::transport::ServerTlsConfig::new()
                .identity(tonic::transport::Identity::from_pem(
                    id.cert_pem,
                    id.key_pem,
                ))
                .timeout(Duration::from_secs(10)),
        )?;
    }
    let result = builder
        .add_service(service)
        .add_service(health_service)
        .serve_with_incoming_shutdown(
            super::connection_limit::LimitedIncoming::new(listener, max_connections),
            shutdown,
        )
        .await;
    reaper.abort();
    result
}
