//! The gRPC service (`coevo.v1.Coordinator`): thin handlers over [`Dispatch`], a token
//! interceptor, message size limits, and the reaper that expires silent workers' leases.

use super::{Dispatch, DispatchError};
use crate::evaluator::Evaluated;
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
            DispatchError::Version(_) => Status::failed_precondition(e.to_string()),
        }
    }
}

/// The service over a shared [`Dispatch`].
pub struct CoordinatorService {
    dispatch: Arc<Dispatch>,
}

/// The longest a fetch waits for a job.
const MAX_WAIT: Duration = Duration::from_secs(30);

#[tonic::async_trait]
impl Coordinator for CoordinatorService {
    async fn register(
        &self,
        req: Request<RegisterRequest>,
    ) -> Result<Response<RegisterResponse>, Status> {
        let r = req.into_inner();
        if r.slots == 0 || r.slots > 4096 {
            return Err(Status::invalid_argument(format!(
                "slots = {} must be in 1..=4096",
                r.slots
            )));
        }
        let id = self.dispatch.register(
            &r.worker_name,
            r.slots,
            r.protocol_version,
            r.science_version,
        )?;
        tracing::info!(worker = %r.worker_name, id = %id, slots = r.slots, "worker registered");
        let c = self.dispatch.config();
        Ok(Response::new(RegisterResponse {
            worker_id: id,
            heartbeat_interval_ms: c.heartbeat_interval.as_millis() as u32,
            lease_timeout_ms: c.lease_timeout.as_millis() as u32,
        }))
    }

    async fn fetch_jobs(
        &self,
        req: Request<FetchJobsRequest>,
    ) -> Result<Response<FetchJobsResponse>, Status> {
        let r = req.into_inner();
        if r.free_slots == 0 || r.free_slots > 4096 {
            return Err(Status::invalid_argument(format!(
                "free_slots = {} must be in 1..=4096",
                r.free_slots
            )));
        }
        let deadline = Instant::now() + Duration::from_millis(u64::from(r.wait_ms)).min(MAX_WAIT);
        loop {
            let notified = self.dispatch.notify().notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            let jobs = self.dispatch.lease(&r.worker_id, r.free_slots as usize)?;
            let now = Instant::now();
            if !jobs.is_empty() || now >= deadline {
                return Ok(Response::new(FetchJobsResponse {
                    jobs: jobs
                        .into_iter()
                        .map(|l| LeasedJob {
                            job_id: l.id,
                            attempt: l.attempt,
                            job: l.bytes.0.clone(),
                            job_format: JOB_FORMAT,
                            brain: l.bytes.1.clone(),
                        })
                        .collect(),
                }));
            }
            let _ = tokio::time::timeout(deadline - now, notified).await;
        }
    }

    async fn report_result(
        &self,
        req: Request<ReportResultRequest>,
    ) -> Result<Response<ReportResultResponse>, Status> {
        let r = req.into_inner();
        // Who holds what is checked before the payload is decoded: a report for a job this
        // worker does not hold is refused (unknown) or ignored (stale, duplicate) as such.
        if let Some(note) = self
            .dispatch
            .check_lease(&r.worker_id, r.job_id, r.attempt)?
        {
            return Ok(Response::new(ReportResultResponse {
                accepted: false,
                note,
            }));
        }
        let outcome = match r.outcome {
            Some(report_result_request::Outcome::Result(bytes)) => {
                let invalid = |e: convert::WireError| Status::invalid_argument(e.to_string());
                Ok(Evaluated {
                    result: convert::decode_result(r.result_format, &bytes).map_err(invalid)?,
                    cpu_seconds: convert::decode_cpu_seconds(r.cpu_seconds).map_err(invalid)?,
                })
            }
            Some(report_result_request::Outcome::Failure(f)) => {
                Err((format!("{}: {}", f.kind, f.message), f.retryable))
            }
            None => {
                return Err(Status::invalid_argument(
                    "a report needs a result or a failure",
                ));
            }
        };
        let (accepted, note) = self
            .dispatch
            .report(&r.worker_id, r.job_id, r.attempt, outcome)?;
        Ok(Response::new(ReportResultResponse { accepted, note }))
    }

    async fn heartbeat(
        &self,
        req: Request<HeartbeatRequest>,
    ) -> Result<Response<HeartbeatResponse>, Status> {
        let r = req.into_inner();
        let draining = r.state == WorkerState::Draining as i32;
        self.dispatch.heartbeat(&r.worker_id, draining)?;
        Ok(Response::new(HeartbeatResponse {}))
    }

    async fn deregister(
        &self,
        req: Request<DeregisterRequest>,
    ) -> Result<Response<DeregisterResponse>, Status> {
        let r = req.into_inner();
        self.dispatch.deregister(&r.worker_id)?;
        tracing::info!(id = %r.worker_id, "worker deregistered");
        Ok(Response::new(DeregisterResponse {}))
    }
}

/// Checks the shared token on every request: `authorization: Bearer <token>`.
#[derive(Clone)]
pub struct TokenCheck {
    expected: Option<Arc<String>>,
}

impl TokenCheck {
    /// A check for `token` (None: no token required).
    pub fn new(token: Option<String>) -> TokenCheck {
        TokenCheck {
            expected: token.map(Arc::new),
        }
    }
}

impl tonic::service::Interceptor for TokenCheck {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        let Some(expected) = &self.expected else {
            return Ok(req);
        };
        let given = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        match given {
            Some(t) if t == expected.as_str() => Ok(req),
            Some(_) => Err(Status::unauthenticated("wrong token")),
            None => Err(Status::unauthenticated("missing token")),
        }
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

/// Serves the coordinator on `listener` (over TLS with `tls`) until `shutdown` resolves; also
/// runs the reaper.
pub async fn serve(
    dispatch: Arc<Dispatch>,
    listener: tokio::net::TcpListener,
    token: Option<String>,
    tls: Option<TlsIdentity>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), tonic::transport::Error> {
    let reaper = {
        let dispatch = dispatch.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_millis(200));
            loop {
                tick.tick().await;
                dispatch.reap(Instant::now());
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
    let mut builder = tonic::transport::Server::builder();
    if let Some(id) = tls {
        builder = builder.tls_config(tonic::transport::ServerTlsConfig::new().identity(
            tonic::transport::Identity::from_pem(id.cert_pem, id.key_pem),
        ))?;
    }
    let result = builder
        .add_service(service)
        .add_service(health_service)
        .serve_with_incoming_shutdown(
            tonic::transport::server::TcpIncoming::from(listener),
            shutdown,
        )
        .await;
    reaper.abort();
    result
}
