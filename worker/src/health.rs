//! The standard gRPC health service (`grpc.health.v1`): NOT_SERVING until the worker is
//! registered with a coordinator, SERVING while it is, NOT_SERVING again while draining.

use tonic_health::ServingStatus;
use tonic_health::server::HealthReporter;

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
