//! Finds out whether a coordinator dialled over plain `http://` actually serves TLS: it sends
//! the start of a TLS handshake and looks at the first byte of the answer (a TLS server
//! answers with a handshake or alert record, 0x16 or 0x15; an HTTP/2 server never starts a
//! frame that way for this input: it closes or sends a GOAWAY frame, whose first byte is a
//! length byte 0x00).

use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// A minimal, truncated TLS 1.2 ClientHello record: enough for a TLS server to answer with an
/// alert.
const HELLO: [u8; 10] = [0x16, 0x03, 0x01, 0x00, 0x05, 0x01, 0x00, 0x00, 0x01, 0x00];

/// Whether the server at `url` (http://HOST:PORT...) answers like a TLS server.
pub async fn speaks_tls(url: &str) -> bool {
    let Some(rest) = url.strip_prefix("http://") else {
        return false;
    };
    let authority = rest.split('/').next().unwrap_or(rest);
    let probe = async {
        let mut s = tokio::net::TcpStream::connect(authority).await.ok()?;
        s.write_all(&HELLO).await.ok()?;
        let mut first = [0u8; 1];
        s.read_exact(&mut first).await.ok()?;
        Some(first[0] == 0x15 || first[0] == 0x16)
    };
    matches!(
        tokio::time::timeout(Duration::from_secs(3), probe).await,
        Ok(Some(true))
    )
}
