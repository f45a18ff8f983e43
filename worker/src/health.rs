//! The standard gRPC health service (`grpc.health.v1`). Service `""` (readiness) is
//! NOT_SERVING until the worker is registered with a coordinator, SERVING while it is, and
//! NOT_SERVING again while draining; service `liveness` is SERVING while the process runs.

use tonic_health::ServingStatus;
use tonic_health::server::HealthReporter;

/// The service name that answers SERVING while the process runs.
pub const LIVENESS: &str = "liveness";

/// Asks the health service at `addr` about `service`; true when it is SERVING.
pub async fn check(addr: &str, service: &str) -> bool {
    let Ok(endpoint) = tonic::transport::Endpoint::from_shared(format!("http://{addr}")) else {
        return false;
    };
    let Ok(channel) = endpoint
        .connect_timeout(std::time::Duration::from_secs(2))
        .connect()
        .await
    else {
        return false;
    };
    let mut client = tonic_health::pb::health_client::HealthClient::new(channel);
    let r = client
        .check(tonic_health::pb::HealthCheckRequest {
            service: service.to_string(),
        })
        .await;
    matches!(r, Ok(r) if r.get_ref().status == tonic_health::pb::health_check_response::ServingStatus::Serving as i32)
}

/// A handle that sets the reported status.
#[derive(Clone)]
pub struct Health {
    reporter: Option<HealthReporter>,
}

impl Health {
    /// No health service.
    pub fn none() -> Health {
        Health { reporter: None }
    }

    /// Serves the health service on `listener` in the background.
    pub async fn serve(listener: tokio::net::TcpListener) -> Health {
        let (reporter, service) = tonic_health::server::health_reporter();
        reporter
            .set_service_status("", ServingStatus::NotServing)
            .await;
        reporter
            .set_service_status(LIVENESS, ServingStatus::Serving)
            .await;
        tokio::spawn(async move {
            let _ = tonic::transport::Server::builder()
                .add_service(service)
                .serve_with_incoming(tonic::transport::server::TcpIncoming::from(listener))
                .await;
        });
        Health {
            reporter: Some(reporter),
        }
    }

    /// Reports serving or not.
    pub async fn set_serving(&self, serving: bool) {
        if let Some(r) = &self.reporter {
            let status = if serving {
                ServingStatus::Serving
            } else {
                ServingStatus::NotServing
            };
            r.set_service_status("", status).await;
        }
    }
}
