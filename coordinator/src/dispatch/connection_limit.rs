//! The server's connection limit: the accepted TCP connections, at most `max` open at once.
//! One past the limit is accepted and closed at once (the worker sees a closed connection and
//! retries with its backoff; the coordinator logs why, at most every 10 s), so a flood of
//! connections (a misconfigured fleet, a client that leaks channels) cannot exhaust the
//! coordinator's memory or file descriptors. The process's open-file limit (`ulimit -n`,
//! often 1024 in a shell) bounds it too: an accept that fails for it (or any other reason) is
//! logged and retried after 100 ms, instead of at once in a busy loop, so the connections
//! beyond it wait in the listen queue. Each connection gets TCP_NODELAY and TCP keepalive
//! here: tonic applies its own TCP settings only to listeners it binds itself. A connection
//! whose client sends nothing within 10 s of the accept is closed, so that silent connections
//! cannot hold the places (over TLS the handshake has its own 10-s timeout too).

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio_stream::Stream;
use tonic::transport::server::{Connected, TcpConnectInfo, TcpIncoming};

/// The default limit (`--max-connections`): a worker holds one connection, so this is far
/// more workers than one coordinator serves (raise `ulimit -n` to match it).
pub const DEFAULT_MAX_CONNECTIONS: usize = 4096;

/// How often a refused connection or a failed accept is logged at most.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// A connection that sends nothing for this long after it was accepted is closed.
pub const SILENT_LIMIT: Duration = Duration::from_secs(10);

/// How long to wait after a failed accept (out of file descriptors) before the next.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);

/// The accepted connections of a listener, at most `max` open at once.
pub struct LimitedIncoming {
    incoming: TcpIncoming,
    open: Arc<AtomicUsize>,
    max: usize,
    refused: u64,
    last_warning: Option<Instant>,
    last_accept_warning: Option<Instant>,
    backoff: Option<Pin<Box<tokio::time::Sleep>>>,
    silent_limit: Duration,
}

impl LimitedIncoming {
    /// The connections of `listener`, at most `max` (at least 1) open at once.
    pub fn new(listener: tokio::net::TcpListener, max: usize) -> LimitedIncoming {
        LimitedIncoming {
            incoming: TcpIncoming::from(listener)
                .with_nodelay(Some(true))
                .with_keepalive(Some(Duration::from_secs(60))),
            open: Arc::new(AtomicUsize::new(0)),
            max: max.max(1),
            refused: 0,
            last_warning: None,
            last_accept_warning: None,
            backoff: None,
            silent_limit: SILENT_LIMIT,
        }
    }

    /// Closes connections silent for `limit` after their accept instead of [`SILENT_LIMIT`].
    pub fn silent_limit(mut self, limit: Duration) -> LimitedIncoming {
        self.silent_limit = limit;
        self
    }

    /// The connections open now (a handle that stays current).
    pub fn open(&self) -> Arc<AtomicUsize> {
        self.open.clone()
    }
}

impl Stream for LimitedIncoming {
    type Item = std::io::Result<LimitedConnection>;

    fn poll_next(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let this = self.get_mut();
        loop {
            if let Some(backoff) = &mut this.backoff {
                if backoff.as_mut().poll(cx).is_pending() {
                    return Poll::Pending;
                }
                this.backoff = None;
            }
            match Pin::new(&mut this.incoming).poll_next(cx) {
                Poll::Ready(Some(Ok(stream))) => {
                    if this.open.load(Ordering::SeqCst) >= this.max {
                        // Closed at once: the client retries, nothing is held for it.
                        drop(stream);
                        this.refused += 1;
                        let now = Instant::now();
                        if this
                            .last_warning
                            .is_none_or(|t| now.duration_since(t) >= WARN_EVERY)
                        {
                            this.last_warning = Some(now);
                            tracing::warn!(
                                max = this.max,
                                refused = this.refused,
                                "a connection refused: {} are open, the limit (--max-connections)",
                                this.max
                            );
                        }
                        continue;
                    }
                    this.open.fetch_add(1, Ordering::SeqCst);
                    return Poll::Ready(Some(Ok(LimitedConnection {
                        stream,
                        open: this.open.clone(),
                        silent: Some(Box::pin(tokio::time::sleep(this.silent_limit))),
                    })));
                }
                Poll::Ready(Some(Err(e))) => {
                    // Out of file descriptors, say: the connection waits in the listen queue.
                    let now = Instant::now();
                    if this
                        .last_accept_warning
                        .is_none_or(|t| now.duration_since(t) >= WARN_EVERY)
                    {
                        this.last_accept_warning = Some(now);
                        tracing::warn!(error = %e, open = this.open.load(Ordering::SeqCst), "cannot accept a connection (raise `ulimit -n`?); retrying");
                    }
                    this.backoff = Some(Box::pin(tokio::time::sleep(ACCEPT_BACKOFF)));
                }
                Poll::Ready(None) => return Poll::Ready(None),
                Poll::Pending => return Poll::Pending,
            }
        }
    }
}

/// An accepted connection, counted as open until it is dropped.
pub struct LimitedConnection {
    stream: TcpStream,
    open: Arc<AtomicUsize>,
    /// Until its first byte: when it is closed for its silence.
    silent: Option<Pin<Box<tokio::time::Sleep>>>,
}

impl Drop for LimitedConnection {
    fn drop(&mut self) {
        self.open.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Connected for LimitedConnection {
    type ConnectInfo = TcpConnectInfo;

    fn connect_info(&self) -> TcpConnectInfo {
        self.stream.connect_info()
    }
}

impl AsyncRead for LimitedConnection {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        let read = Pin::new(&mut this.stream).poll_read(cx, buf);
        if let Some(silent) = &mut this.silent {
            match &read {
                Poll::Ready(Ok(())) if buf.filled().len() > before => this.silent = None,
                Poll::Ready(_) => {}
                Poll::Pending => {
                    if silent.as_mut().poll(cx).is_ready() {
                        return Poll::Ready(Err(std::io::Error::new(
                            std::io::ErrorKind::TimedOut,
                            "the client sent nothing after connecting",
                        )));
                    }
                }
            }
        }
        read
    }
}

impl AsyncWrite for LimitedConnection {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.get_mut().stream).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.get_mut().stream).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncReadExt;
    use tokio_stream::StreamExt;

    /// Reads until the peer closes (Ok(0)) or `wait` passes (None).
    async fn closed_within(client: &mut TcpStream, wait: Duration) -> Option<bool> {
        let mut byte = [0u8; 1];
        match tokio::time::timeout(wait, client.read(&mut byte)).await {
            Ok(Ok(0)) | Ok(Err(_)) => Some(true),
            Ok(Ok(_)) => Some(false),
            Err(_) => None,
        }
    }

    #[tokio::test]
    async fn a_connection_past_the_limit_is_closed_and_a_freed_place_is_taken_again() {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let mut incoming = LimitedIncoming::new(listener, 2);
        let open = incoming.open();
        let mut a = TcpStream::connect(addr).await.unwrap();
        let first = incoming.next().await.unwrap().unwrap();
        let _b = TcpStream::connect(addr).await.unwrap();
        let _second = incoming.next().await.unwrap().unwrap();
        assert_eq!(open.load(Ordering::SeqCst), 2);
        // The third is closed by the server (the stream yields nothing for it) ...
        let mut c = TcpStream::connect(addr).await.unwrap();
        let waiting = tokio::time::timeout(Duration::from_millis(300), incoming.next()).await;
        assert!(waiting.is_err(), "a third connection was let in");
        assert_eq!(
            closed_within(&mut c, Duration::from_secs(5)).await,
            Some(true)
        );
        // ... while the first two stay open.
        assert_eq!(
            closed_within(&mut a, Duration::from_millis(100)).await,
            None
        );
        assert_eq!(open.load(Ordering::SeqCst), 2);
        // A connection that closes frees its place.
        drop(first);
        assert_eq!(open.load(Ordering::SeqCst), 1);
        let _d = TcpStream::connect(addr).await.unwrap();
        let fourth = tokio::time::timeout(Duration::from_secs(5), incoming.next())
            .await
            .expect("a freed place is taken")
            .unwrap()
            .unwrap();
        assert_eq!(open.load(Ordering::SeqCst), 2);
        assert!(fourth.connect_info().remote_addr().is_some());
    }

    #[tokio::test]
    async fn a_connection_that_sends_nothing_is_closed_and_one_that_speaks_is_not() {
        use tokio::io::AsyncWriteExt;
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let mut incoming =
            LimitedIncoming::new(listener, 4).silent_limit(Duration::from_millis(200));
        let _silent_client = TcpStream::connect(addr).await.unwrap();
        let mut silent = incoming.next().await.unwrap().unwrap();
        let mut speaking_client = TcpStream::connect(addr).await.unwrap();
        let mut speaking = incoming.next().await.unwrap().unwrap();
        speaking_client.write_all(b"x").await.unwrap();
        let mut byte = [0u8; 1];
        assert_eq!(speaking.read(&mut byte).await.unwrap(), 1);
        // The silent one's read fails once the limit passes ...
        let e = tokio::time::timeout(Duration::from_secs(5), silent.read(&mut byte))
            .await
            .expect("closed within the limit")
            .unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::TimedOut);
        // ... while the one that spoke waits as long as it likes.
        let waiting =
            tokio::time::timeout(Duration::from_millis(400), speaking.read(&mut byte)).await;
        assert!(waiting.is_err(), "a connection that spoke was closed");
    }
}
