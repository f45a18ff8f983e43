//! Stopping: a [`StopSignal`] that the evaluators and the server watch, set when the
//! shutdown future given to [`crate::execution::run`] resolves (the binary resolves it on the
//! first SIGTERM or SIGINT, and exits at once on the second: every stored row is complete, as
//! rows are written in transactions).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A flag set once, when the experiment should stop.
#[derive(Debug, Clone, Default)]
pub struct StopSignal(Arc<AtomicBool>);

impl StopSignal {
    /// Not stopped.
    pub fn new() -> StopSignal {
        StopSignal::default()
    }

    /// Asks everything watching it to stop.
    pub fn stop(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was asked for.
    pub fn is_stopped(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// The first SIGTERM or SIGINT (Ctrl-C). Works as PID 1 in a container: the handler is
/// installed explicitly, so the kernel's "PID 1 ignores default-action signals" rule does not
/// apply.
pub async fn signal() {
    let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(t) => t,
        Err(e) => {
            tracing::error!(error = %e, "cannot install the SIGTERM handler; only Ctrl-C stops cleanly");
            let _ = tokio::signal::ctrl_c().await;
            return;
        }
    };
    tokio::select! {
        _ = term.recv() => {}
        _ = tokio::signal::ctrl_c() => {}
    }
}
