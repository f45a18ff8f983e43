//! The shared token: read from its file (an empty file is an error, never "no token"),
//! checked on every request in constant time (`authorization: Bearer <token>`), and the rule
//! that a coordinator reachable from other machines needs one.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use subtle::ConstantTimeEq;
use tonic::{Request, Status};

/// Why a token or listen address was refused.
#[derive(Debug, thiserror::Error)]
pub enum AuthError {
    /// The token file cannot be read.
    #[error("cannot read the token file {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The token file holds no token.
    #[error(
        "the token file {0} is empty (write a token into it, e.g. `head -c 24 /dev/urandom | base64 > {0}`)"
    )]
    Empty(String),
    /// The token cannot travel in a header.
    #[error("the token in {0} is not printable ASCII")]
    NotAscii(String),
    /// A coordinator on a non-loopback address without a token.
    #[error(
        "refusing to listen on {0} without a token: anyone who reaches it could take jobs and send results. Give --token-file FILE (the workers get the same file), or --insecure on a network you trust"
    )]
    OpenToTheNetwork(SocketAddr),
}

/// Reads a token file: surrounding whitespace is trimmed; nothing left is an error.
pub fn read_token(path: &Path) -> Result<String, AuthError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| AuthError::Read {
        path: shown.clone(),
        source,
    })?;
    let token = text.trim();
    if token.is_empty() {
        return Err(AuthError::Empty(shown));
    }
    if !token.bytes().all(|b| b.is_ascii_graphic() || b == b' ') {
        return Err(AuthError::NotAscii(shown));
    }
    Ok(token.to_string())
}

/// Refuses to serve on an address other machines can reach without a token, unless
/// `insecure`.
pub fn check_exposure(
    addr: SocketAddr,
    token: Option<&str>,
    insecure: bool,
) -> Result<(), AuthError> {
    if token.is_none() && !addr.ip().is_loopback() {
        if insecure {
            tracing::warn!(%addr, "serving without a token on a non-loopback address (--insecure): anyone who reaches it can take jobs and send results");
        } else {
            return Err(AuthError::OpenToTheNetwork(addr));
        }
    }
    Ok(())
}

/// Checks the shared token on every request.
#[derive(Clone)]
pub struct TokenCheck {
    expected: Option<Arc<Vec<u8>>>,
}

impl TokenCheck {
    /// A check for `token` (None: no token required).
    pub fn new(token: Option<String>) -> TokenCheck {
        TokenCheck {
            expected: token.map(|t| Arc::new(t.into_bytes())),
        }
    }

    /// Whether `header` (the `authorization` value) carries the token. The comparison takes
    /// the same time wherever the two differ (only their lengths can be told apart).
    pub fn accepts(&self, header: Option<&[u8]>) -> Result<(), Status> {
        let Some(expected) = &self.expected else {
            return Ok(());
        };
        let Some(given) = header.and_then(|v| v.strip_prefix(b"Bearer ")) else {
            crate::telemetry::refused("auth");
            return Err(Status::unauthenticated("missing token"));
        };
        if bool::from(given.ct_eq(expected.as_slice())) {
            Ok(())
        } else {
            crate::telemetry::refused("auth");
            Err(Status::unauthenticated("wrong token"))
        }
    }
}

impl tonic::service::Interceptor for TokenCheck {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        self.accepts(req.metadata().get("authorization").map(|v| v.as_bytes()))?;
        Ok(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_checked_and_empty_ones_refused() {
        let check = TokenCheck::new(Some("s3cret".into()));
        assert!(check.accepts(Some(b"Bearer s3cret")).is_ok());
        for bad in [
            &b"Bearer s3cre"[..],
            b"Bearer s3cret2",
            b"Bearer ",
            b"s3cret",
            b"",
        ] {
            let e = check.accepts(Some(bad)).unwrap_err();
            assert_eq!(e.code(), tonic::Code::Unauthenticated, "{bad:?}");
        }
        assert!(check.accepts(None).is_err());
        assert!(TokenCheck::new(None).accepts(None).is_ok());

        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty");
        std::fs::write(&empty, " \n").unwrap();
        let e = read_token(&empty).unwrap_err();
        assert!(e.to_string().contains("is empty"), "{e}");
        let good = dir.path().join("good");
        std::fs::write(&good, "abc\n").unwrap();
        assert_eq!(read_token(&good).unwrap(), "abc");
        assert!(read_token(&dir.path().join("missing")).is_err());
    }

    #[test]
    fn only_loopback_may_go_without_a_token() {
        let lo: SocketAddr = "127.0.0.1:1".parse().unwrap();
        let any: SocketAddr = "0.0.0.0:1".parse().unwrap();
        assert!(check_exposure(lo, None, false).is_ok());
        assert!(check_exposure(any, Some("t"), false).is_ok());
        let e = check_exposure(any, None, false).unwrap_err();
        assert!(e.to_string().contains("--insecure"), "{e}");
        assert!(check_exposure(any, None, true).is_ok());
    }
}
