//! A fault-injecting TCP proxy for the integration tests.
//!
//! [`FaultProxy`] listens on a loopback port and forwards every connection it accepts to one
//! loopback upstream (a coordinator, say), and on the way delays chunks, closes connections
//! cleanly ("drops") or aborts them with an RST ("resets"), as a [`FaultConfig`] asks. It runs
//! on its own thread with its own single-threaded tokio runtime, so plain `#[test]` functions
//! can use it; dropping it stops the thread and closes every connection.
//!
//! The faults follow a deterministic schedule: each direction of each connection has its own
//! random stream, derived from the seed, the connection's sequence number (0 for the first
//! connection accepted, 1 for the next, ...) and the direction, and every chunk read draws
//! from it the same way. So a seed gives the same fault decision to the n-th chunk of a
//! direction of the k-th connection in every run. (How the bytes are split into chunks is up to
//! the kernel, so the same traffic can still meet its faults at different bytes.)

use std::future::Future;
use std::net::{Ipv4Addr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use coevo_common::rng::{self, Purpose, ScienceRng, Seed, StreamId};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;

/// The largest chunk read at once: each chunk read draws its faults.
const CHUNK: usize = 16 * 1024;
/// How long connecting to the upstream may take before the client is reset.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
/// How long a dropped connection is drained (so that closing it sends no RST).
const DRAIN_TIMEOUT: Duration = Duration::from_secs(1);

/// What a [`FaultProxy`] injects. The default (all zero) forwards cleanly.
///
/// The chances are in thousandths per chunk read, in either direction; values above 1000 act as
/// 1000. One draw decides between reset and drop, so with `reset_per_mille + drop_per_mille <=
/// 1000` they are exact (a reset with `reset_per_mille / 1000`, a drop with
/// `drop_per_mille / 1000`); another, independent draw decides a delay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultConfig {
    /// Seeds the fault schedule (see the [module documentation](self)).
    pub seed: u64,
    /// The chance per chunk, in thousandths, of closing the connection: both directions are
    /// shut down (FIN, no RST) and the chunk is lost.
    pub drop_per_mille: u32,
    /// The chance per chunk, in thousandths, of aborting the connection: both sockets are
    /// closed with `SO_LINGER` 0, so both peers receive an RST, and the chunk is lost.
    pub reset_per_mille: u32,
    /// The longest delay of a chunk, in milliseconds: a delayed chunk waits a uniform time in
    /// `0..max_delay_ms` (microsecond resolution) before it is forwarded. 0 disables delays.
    pub max_delay_ms: u64,
    /// The chance per chunk, in thousandths, of delaying it. A delay holds back the rest of its
    /// direction too, so bytes keep their order.
    pub delay_per_mille: u32,
    /// A connection younger than this (in milliseconds, from when it was accepted) is never
    /// dropped or reset, so clients can make some progress; it can still be delayed.
    pub min_connection_ms: u64,
}

/// What a [`FaultProxy`] has done so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultStats {
    /// Connections accepted.
    pub connections: u64,
    /// Bytes forwarded, both directions together.
    pub bytes_forwarded: u64,
    /// Chunks delayed.
    pub chunks_delayed: u64,
    /// Connections dropped (closed cleanly by a fault).
    pub connections_dropped: u64,
    /// Connections reset (aborted with an RST by a fault).
    pub connections_reset: u64,
}

/// The counters behind [`FaultStats`].
#[derive(Default)]
struct Counters {
    connections: AtomicU64,
    bytes_forwarded: AtomicU64,
    chunks_delayed: AtomicU64,
    connections_dropped: AtomicU64,
    connections_reset: AtomicU64,
}

/// What the proxy's thread and the [`FaultProxy`] handle share.
struct Shared {
    config: FaultConfig,
    healed: AtomicBool,
    /// While set, nothing goes through: chunks read are held, new connections wait.
    partitioned: AtomicBool,
    counters: Counters,
}

/// A fault-injecting TCP proxy in front of one loopback upstream (see the
/// [module documentation](self)). Dropping it stops its thread and closes all its connections.
pub struct FaultProxy {
    port: u16,
    shared: Arc<Shared>,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl FaultProxy {
    /// Starts listening on 127.0.0.1:0, forwarding every accepted connection to `upstream` (a
    /// loopback `SocketAddr`), injecting faults; runs on its own thread with its own tokio
    /// runtime (current_thread), so it works from plain #[test] functions.
    ///
    /// The port is bound before this returns, so clients can connect at once.
    ///
    /// # Panics
    ///
    /// If `upstream` is not a loopback address, or the listener, the runtime or the thread
    /// cannot be created.
    pub fn start(upstream: SocketAddr, config: FaultConfig) -> FaultProxy {
        assert!(
            upstream.ip().is_loopback(),
            "the fault proxy only forwards to loopback, not {upstream}"
        );
        let listener = std::net::TcpListener::bind((Ipv4Addr::LOCALHOST, 0))
            .expect("bind the fault proxy's listener");
        listener
            .set_nonblocking(true)
            .expect("a non-blocking listener");
        let port = listener
            .local_addr()
            .expect("the listener's address")
            .port();
        let shared = Arc::new(Shared {
            config,
            healed: AtomicBool::new(false),
            partitioned: AtomicBool::new(false),
            counters: Counters::default(),
        });
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("the fault proxy's runtime");
        let (stop, stopped) = oneshot::channel::<()>();
        let thread_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name(format!("fault-proxy-{port}"))
            .spawn(move || {
                runtime.block_on(async move {
                    let listener = TcpListener::from_std(listener).expect("register the listener");
                    tokio::select! {
                        // A send or the sender's drop: stop either way.
                        _ = stopped => {}
                        () = accept_loop(listener, upstream, thread_shared) => {}
                    }
                });
                // Dropping the runtime cancels every connection's task, closing its sockets.
                drop(runtime);
            })
            .expect("spawn the fault proxy's thread");
        FaultProxy {
            port,
            shared,
            stop: Some(stop),
            thread: Some(thread),
        }
    }

    /// The loopback port the proxy listens on.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// What the proxy has done so far.
    pub fn stats(&self) -> FaultStats {
        let c = &self.shared.counters;
        FaultStats {
            connections: c.connections.load(Ordering::SeqCst),
            bytes_forwarded: c.bytes_forwarded.load(Ordering::SeqCst),
            chunks_delayed: c.chunks_delayed.load(Ordering::SeqCst),
            connections_dropped: c.connections_dropped.load(Ordering::SeqCst),
            connections_reset: c.connections_reset.load(Ordering::SeqCst),
        }
    }

    /// Stops injecting (forwards cleanly from now on); used to let a test finish.
    ///
    /// Chunks already being delayed finish their delay; connections stay open.
    pub fn heal(&self) {
        self.shared.healed.store(true, Ordering::SeqCst);
    }

    /// A network partition: from now on nothing goes through either way (each chunk read is
    /// held, so the peers' buffers fill and they see silence, not a closed connection, and a
    /// new connection is accepted but not forwarded), until [`FaultProxy::end_partition`].
    pub fn partition(&self) {
        self.shared.partitioned.store(true, Ordering::SeqCst);
    }

    /// The partition heals: what was held goes through, in order, and new connections are
    /// forwarded again.
    pub fn end_partition(&self) {
        self.shared.partitioned.store(false, Ordering::SeqCst);
    }
}

impl std::fmt::Debug for FaultProxy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaultProxy")
            .field("port", &self.port)
            .field("config", &self.shared.config)
            .field("healed", &self.shared.healed.load(Ordering::SeqCst))
            .field("stats", &self.stats())
            .finish()
    }
}

impl Drop for FaultProxy {
    /// Stops the thread and closes all connections; this takes at most one turn of the
    /// proxy's event loop (nothing in it blocks).
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Accepts connections until the task is cancelled, serving each on its own task.
async fn accept_loop(listener: TcpListener, upstream: SocketAddr, shared: Arc<Shared>) {
    let mut sequence = 0u64;
    loop {
        match listener.accept().await {
            Ok((client, _)) => {
                shared.counters.connections.fetch_add(1, Ordering::SeqCst);
                tokio::spawn(serve(client, upstream, sequence, Arc::clone(&shared)));
                sequence += 1;
            }
            // Out of file descriptors and the like: try again shortly.
            Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
        }
    }
}

/// How forwarding a connection (or one direction of it) ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum End {
    /// End of stream, forwarded as a shutdown of the other side's write half.
    Eof,
    /// A drop fault.
    Drop,
    /// A reset fault.
    Reset,
    /// An I/O error on either side: passed on as a reset of both.
    Failed,
}

/// Forwards one connection, numbered `sequence`, to `upstream`.
async fn serve(mut client: TcpStream, upstream: SocketAddr, sequence: u64, shared: Arc<Shared>) {
    while_partitioned(&shared).await;
    let born = Instant::now();
    let mut server = match tokio::time::timeout(CONNECT_TIMEOUT, TcpStream::connect(upstream)).await
    {
        Ok(Ok(server)) => server,
        _ => {
            abort(client);
            return;
        }
    };
    let _ = client.set_nodelay(true);
    let _ = server.set_nodelay(true);
    let end = {
        let (client_read, client_write) = client.split();
        let (server_read, server_write) = server.split();
        let config = shared.config;
        let up = pump(
            client_read,
            server_write,
            Schedule::new(config, sequence, 0),
            born,
            &shared,
        );
        let down = pump(
            server_read,
            client_write,
            Schedule::new(config, sequence, 1),
            born,
            &shared,
        );
        both(up, down).await
    };
    // The counters move before the peers can see the fault.
    match end {
        End::Eof => {}
        End::Drop => {
            shared
                .counters
                .connections_dropped
                .fetch_add(1, Ordering::SeqCst);
            close_quietly(client, server).await;
        }
        End::Reset => {
            shared
                .counters
                .connections_reset
                .fetch_add(1, Ordering::SeqCst);
            abort(client);
            abort(server);
        }
        End::Failed => {
            abort(client);
            abort(server);
        }
    }
}

/// Runs both directions until both reach end of stream, or either ends otherwise.
async fn both(up: impl Future<Output = End>, down: impl Future<Output = End>) -> End {
    tokio::pin!(up, down);
    let (mut up_done, mut down_done) = (false, false);
    while !(up_done && down_done) {
        let end = tokio::select! {
            end = &mut up, if !up_done => {
                up_done = true;
                end
            }
            end = &mut down, if !down_done => {
                down_done = true;
                end
            }
        };
        if end != End::Eof {
            return end;
        }
    }
    End::Eof
}

/// Forwards one direction chunk by chunk, drawing the faults of each chunk from `schedule`.
async fn pump<R, W>(
    mut from: R,
    mut to: W,
    mut schedule: Schedule,
    born: Instant,
    shared: &Shared,
) -> End
where
    R: AsyncRead + Unpin,
    W: AsyncWrite + Unpin,
{
    let min_age = Duration::from_millis(shared.config.min_connection_ms);
    let mut buf = vec![0u8; CHUNK];
    loop {
        let n = match from.read(&mut buf).await {
            Ok(0) => {
                let _ = to.shutdown().await;
                return End::Eof;
            }
            Ok(n) => n,
            Err(_) => return End::Failed,
        };
        // Drawn for every chunk, healed or not, so the schedule stays aligned with chunks.
        let fault = schedule.draw();
        if !shared.healed.load(Ordering::SeqCst) {
            if born.elapsed() >= min_age {
                match fault.close {
                    Some(Close::Reset) => return End::Reset,
                    Some(Close::Drop) => return End::Drop,
                    None => {}
                }
            }
            if let Some(delay) = fault.delay {
                shared
                    .counters
                    .chunks_delayed
                    .fetch_add(1, Ordering::SeqCst);
                tokio::time::sleep(delay).await;
            }
        }
        while_partitioned(shared).await;
        if to.write_all(&buf[..n]).await.is_err() {
            return End::Failed;
        }
        shared
            .counters
            .bytes_forwarded
            .fetch_add(n as u64, Ordering::SeqCst);
    }
}

/// Waits for the end of a partition (returns at once when there is none).
async fn while_partitioned(shared: &Shared) {
    while shared.partitioned.load(Ordering::SeqCst) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Shuts both connections down cleanly (FIN), then reads and discards what still arrives for
/// a while, so that closing them sends no RST for unread data.
async fn close_quietly(mut client: TcpStream, mut server: TcpStream) {
    let _ = client.shutdown().await;
    let _ = server.shutdown().await;
    let _ = tokio::time::timeout(DRAIN_TIMEOUT, async {
        tokio::join!(drain(&mut client), drain(&mut server))
    })
    .await;
}

/// Reads until end of stream or an error.
async fn drain(stream: &mut TcpStream) {
    let mut buf = vec![0u8; CHUNK];
    while let Ok(n) = stream.read(&mut buf).await {
        if n == 0 {
            return;
        }
    }
}

/// Closes a connection with an RST (`SO_LINGER` 0).
fn abort(stream: TcpStream) {
    let _ = stream.set_zero_linger();
    drop(stream);
}

/// How a fault closes a connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Close {
    Drop,
    Reset,
}

/// The faults drawn for one chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Fault {
    close: Option<Close>,
    delay: Option<Duration>,
}

/// The fault schedule of one direction of one connection.
struct Schedule {
    rng: ScienceRng,
    config: FaultConfig,
}

impl Schedule {
    /// The schedule of `direction` (0: client to upstream, 1: upstream to client) of the
    /// connection numbered `sequence`.
    fn new(config: FaultConfig, sequence: u64, direction: u64) -> Schedule {
        let id = StreamId {
            purpose: Purpose::Tooling,
            generation: sequence,
            individual: direction,
        };
        Schedule {
            rng: rng::stream(Seed(config.seed), id),
            config,
        }
    }

    /// The faults of the next chunk: always three draws, whatever the configuration.
    fn draw(&mut self) -> Fault {
        let c = self.config;
        let close_roll = rng::below(&mut self.rng, 1000) as u32;
        let delay_roll = rng::below(&mut self.rng, 1000) as u32;
        let max_micros = c.max_delay_ms.saturating_mul(1000);
        let micros = rng::below(
            &mut self.rng,
            usize::try_from(max_micros.max(1)).unwrap_or(usize::MAX),
        ) as u64;
        let close = if close_roll < c.reset_per_mille {
            Some(Close::Reset)
        } else if close_roll < c.reset_per_mille.saturating_add(c.drop_per_mille) {
            Some(Close::Drop)
        } else {
            None
        };
        let delay = (delay_roll < c.delay_per_mille && max_micros > 0)
            .then(|| Duration::from_micros(micros));
        Fault { close, delay }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{ErrorKind, Read, Write};
    use std::net::{Shutdown, TcpStream as StdStream};

    const TIMEOUT: Duration = Duration::from_secs(30);

    /// An echo server on loopback: every connection gets its bytes back, then end of stream.
    fn echo_server() -> SocketAddr {
        let listener = std::net::TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
        let addr = listener.local_addr().unwrap();
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(mut stream) = stream else { continue };
                std::thread::spawn(move || {
                    let Ok(mut reader) = stream.try_clone() else {
                        return;
                    };
                    let _ = std::io::copy(&mut reader, &mut stream);
                    let _ = stream.shutdown(Shutdown::Write);
                });
            }
        });
        addr
    }

    /// `n` bytes that depend on their position (a shuffle of chunks would show).
    fn pattern(n: usize) -> Vec<u8> {
        (0..n as u64)
            .map(|i| (i.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 56) as u8)
            .collect()
    }

    fn connect(proxy: &FaultProxy) -> StdStream {
        let stream = StdStream::connect((Ipv4Addr::LOCALHOST, proxy.port())).unwrap();
        stream.set_read_timeout(Some(TIMEOUT)).unwrap();
        stream.set_write_timeout(Some(TIMEOUT)).unwrap();
        stream
    }

    /// Sends `data` through the proxy in writes of `piece` bytes while reading the echo, to
    /// the end of stream.
    fn roundtrip(proxy: &FaultProxy, data: &[u8], piece: usize) -> std::io::Result<Vec<u8>> {
        let mut stream = connect(proxy);
        let mut writer = stream.try_clone()?;
        let sent = data.to_vec();
        let sender = std::thread::spawn(move || -> std::io::Result<()> {
            for part in sent.chunks(piece) {
                writer.write_all(part)?;
            }
            writer.shutdown(Shutdown::Write)
        });
        let mut echoed = Vec::with_capacity(data.len());
        let read = stream.read_to_end(&mut echoed);
        sender.join().unwrap()?;
        read.map(|_| echoed)
    }

    /// The proxy's stats once `done` holds of them (they move just after the bytes do).
    fn stats_when(proxy: &FaultProxy, done: impl Fn(&FaultStats) -> bool) -> FaultStats {
        let start = Instant::now();
        loop {
            let stats = proxy.stats();
            if done(&stats) || start.elapsed() > Duration::from_secs(5) {
                return stats;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn clean_proxy_echoes_a_megabyte_intact() {
        let proxy = FaultProxy::start(echo_server(), FaultConfig::default());
        let data = pattern(1 << 20);
        let echoed = roundtrip(&proxy, &data, 64 * 1024).unwrap();
        assert_eq!(echoed.len(), data.len());
        assert!(echoed == data, "the echo differs from what was sent");
        let expected = FaultStats {
            connections: 1,
            bytes_forwarded: 2 << 20,
            ..FaultStats::default()
        };
        assert_eq!(stats_when(&proxy, |s| *s == expected), expected);
    }

    #[test]
    fn a_partition_holds_everything_until_it_ends() {
        let proxy = FaultProxy::start(echo_server(), FaultConfig::default());
        let mut open = connect(&proxy);
        open.write_all(b"before").unwrap();
        let mut buf = [0u8; 6];
        open.read_exact(&mut buf).unwrap();
        proxy.partition();
        open.set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        open.write_all(b"during").unwrap();
        // Nothing comes back, and the connection is not closed either.
        let e = open.read(&mut buf).unwrap_err();
        assert!(
            matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut),
            "{e}"
        );
        // A new connection is accepted but gets nothing through.
        let mut new = connect(&proxy);
        new.set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        new.write_all(b"fresh!").unwrap();
        assert!(new.read(&mut buf).is_err());
        proxy.end_partition();
        // What was held goes through, in order, on both.
        open.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        open.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"during");
        new.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        new.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"fresh!");
    }

    #[test]
    fn resets_fail_the_connection() {
        let config = FaultConfig {
            seed: 1,
            reset_per_mille: 1000,
            ..FaultConfig::default()
        };
        let proxy = FaultProxy::start(echo_server(), config);
        for i in 1..=3 {
            let mut stream = connect(&proxy);
            stream.write_all(b"hello").unwrap();
            let mut buf = [0u8; 16];
            match stream.read(&mut buf) {
                Err(e) => assert_eq!(e.kind(), ErrorKind::ConnectionReset, "{e}"),
                Ok(n) => panic!("read {n} bytes from a reset connection"),
            }
            let stats = stats_when(&proxy, |s| s.connections_reset == i);
            assert_eq!(stats.connections, i);
            assert_eq!(stats.connections_reset, i);
            assert_eq!(stats.connections_dropped, 0);
            assert_eq!(stats.bytes_forwarded, 0);
        }
    }

    #[test]
    fn drops_close_the_connection_cleanly() {
        let config = FaultConfig {
            seed: 2,
            drop_per_mille: 1000,
            ..FaultConfig::default()
        };
        let proxy = FaultProxy::start(echo_server(), config);
        let mut stream = connect(&proxy);
        stream.write_all(b"hello").unwrap();
        let mut rest = Vec::new();
        // A clean end of stream, no error and no bytes: the chunk was lost.
        assert_eq!(stream.read_to_end(&mut rest).unwrap(), 0);
        let stats = stats_when(&proxy, |s| s.connections_dropped == 1);
        assert_eq!(stats.connections_dropped, 1);
        assert_eq!(stats.connections_reset, 0);
        assert_eq!(stats.bytes_forwarded, 0);
    }

    #[test]
    fn delays_preserve_order() {
        let config = FaultConfig {
            seed: 3,
            delay_per_mille: 500,
            max_delay_ms: 10,
            ..FaultConfig::default()
        };
        let proxy = FaultProxy::start(echo_server(), config);
        let data = pattern(256 * 1024);
        let echoed = roundtrip(&proxy, &data, 1024).unwrap();
        assert_eq!(echoed.len(), data.len());
        assert!(echoed == data, "a delay reordered the bytes");
        let stats = stats_when(&proxy, |s| s.bytes_forwarded == 2 * data.len() as u64);
        assert_eq!(stats.bytes_forwarded, 2 * data.len() as u64);
        assert!(stats.chunks_delayed > 0, "{stats:?}");
        assert_eq!(stats.connections_dropped + stats.connections_reset, 0);
    }

    #[test]
    fn stats_count_connections_and_bytes() {
        let proxy = FaultProxy::start(echo_server(), FaultConfig::default());
        let data = pattern(10_000);
        for _ in 0..3 {
            assert_eq!(roundtrip(&proxy, &data, 1000).unwrap(), data);
        }
        let expected = FaultStats {
            connections: 3,
            bytes_forwarded: 60_000,
            ..FaultStats::default()
        };
        assert_eq!(stats_when(&proxy, |s| *s == expected), expected);
    }

    #[test]
    fn young_connections_are_never_cut() {
        let config = FaultConfig {
            seed: 4,
            reset_per_mille: 500,
            drop_per_mille: 500,
            min_connection_ms: 60_000,
            ..FaultConfig::default()
        };
        let proxy = FaultProxy::start(echo_server(), config);
        let data = pattern(100_000);
        assert_eq!(roundtrip(&proxy, &data, 1000).unwrap(), data);
        let stats = stats_when(&proxy, |s| s.bytes_forwarded == 200_000);
        assert_eq!(stats.connections_dropped + stats.connections_reset, 0);
    }

    #[test]
    fn healing_stops_the_faults() {
        let config = FaultConfig {
            seed: 5,
            reset_per_mille: 1000,
            delay_per_mille: 1000,
            max_delay_ms: 1000,
            ..FaultConfig::default()
        };
        let proxy = FaultProxy::start(echo_server(), config);
        proxy.heal();
        let data = pattern(100_000);
        let start = Instant::now();
        assert_eq!(roundtrip(&proxy, &data, 1000).unwrap(), data);
        assert!(start.elapsed() < Duration::from_secs(5));
        let stats = stats_when(&proxy, |s| s.bytes_forwarded == 200_000);
        assert_eq!(stats.chunks_delayed, 0);
        assert_eq!(stats.connections_reset, 0);
    }

    #[test]
    fn drop_stops_the_proxy_and_closes_connections() {
        let proxy = FaultProxy::start(echo_server(), FaultConfig::default());
        let port = proxy.port();
        let mut stream = connect(&proxy);
        stream.write_all(b"ping").unwrap();
        let mut buf = [0u8; 4];
        stream.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"ping");
        let start = Instant::now();
        drop(proxy);
        assert!(start.elapsed() < Duration::from_secs(2));
        // The open connection ends (cleanly or not), and nothing listens any more.
        let mut rest = Vec::new();
        match stream.read_to_end(&mut rest) {
            Ok(n) => assert_eq!(n, 0),
            Err(e) => assert_ne!(e.kind(), ErrorKind::WouldBlock, "still open: {e}"),
        }
        assert!(StdStream::connect((Ipv4Addr::LOCALHOST, port)).is_err());
    }

    #[test]
    fn schedules_are_deterministic_per_connection_and_direction() {
        let config = FaultConfig {
            seed: 6,
            drop_per_mille: 100,
            reset_per_mille: 100,
            delay_per_mille: 300,
            max_delay_ms: 50,
            min_connection_ms: 0,
        };
        let draws = |sequence, direction| {
            let mut schedule = Schedule::new(config, sequence, direction);
            (0..200).map(|_| schedule.draw()).collect::<Vec<_>>()
        };
        assert_eq!(draws(0, 0), draws(0, 0));
        assert_eq!(draws(7, 1), draws(7, 1));
        assert_ne!(draws(0, 0), draws(1, 0));
        assert_ne!(draws(0, 0), draws(0, 1));
        let other_seed = FaultConfig { seed: 7, ..config };
        let mut schedule = Schedule::new(other_seed, 0, 0);
        assert_ne!(
            draws(0, 0),
            (0..200).map(|_| schedule.draw()).collect::<Vec<_>>()
        );
        // The rates come out about right, and delays stay under the maximum.
        let all: Vec<Fault> = (0..50).flat_map(|k| draws(k, 0)).collect();
        let count = |f: &dyn Fn(&Fault) -> bool| all.iter().filter(|x| f(x)).count();
        let resets = count(&|x| x.close == Some(Close::Reset));
        let drops = count(&|x| x.close == Some(Close::Drop));
        let delays = count(&|x| x.delay.is_some());
        assert!((800..1200).contains(&resets), "{resets} resets in 10000");
        assert!((800..1200).contains(&drops), "{drops} drops in 10000");
        assert!((2700..3300).contains(&delays), "{delays} delays in 10000");
        let max = Duration::from_millis(50);
        assert!(all.iter().all(|x| x.delay.is_none_or(|d| d < max)));
    }

    #[test]
    fn no_faults_configured_draws_none() {
        let mut schedule = Schedule::new(FaultConfig::default(), 0, 0);
        let clean = Fault {
            close: None,
            delay: None,
        };
        assert!((0..1000).all(|_| schedule.draw() == clean));
        let always = FaultConfig {
            reset_per_mille: 1000,
            ..FaultConfig::default()
        };
        let mut schedule = Schedule::new(always, 3, 1);
        assert!((0..1000).all(|_| schedule.draw().close == Some(Close::Reset)));
    }

    #[test]
    #[should_panic(expected = "only forwards to loopback")]
    fn refuses_a_non_loopback_upstream() {
        FaultProxy::start("192.0.2.1:80".parse().unwrap(), FaultConfig::default());
    }
}
