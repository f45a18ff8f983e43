//! The stop signal as a future: [`signal`] resolves on the first SIGTERM or SIGINT. The
//! binary gives it to [`crate::execution::run`], which turns it into a stop of the dispatch
//! ([`crate::dispatch::Lifecycle`]); it exits at once on the second (every stored row is
//! complete, as rows are written in transactions).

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
