//! # coevo-proto: the coordinator protocol, `coevo.v1`
//!
//! The `.proto` lives in `coevo/v1/`; `build.rs` compiles it with protox and
//! tonic-prost-build. This crate adds only the conversions between wire messages and the
//! science's types, validating every field, so handlers only ever see valid values.
//!
//! ## Layout
//!
//! * [`v1`]: the generated messages, client and server.
//! * [`convert`]: wire bytes to and from `Job` and `JobResult`, with validation.

/// The generated code of package `coevo.v1`.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod v1 {
    tonic::include_proto!("coevo.v1");
}

pub mod convert;

/// The protocol version this build speaks (0 means unset on the wire).
pub const PROTOCOL_VERSION: u32 = 1;
/// The job encoding version.
pub const JOB_FORMAT: u32 = 1;
/// The result encoding version.
pub const RESULT_FORMAT: u32 = 1;
/// The largest message either side accepts (bytes).
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;
