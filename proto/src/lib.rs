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
//! * [`outcome`]: the wire form of a job's typed outcome (`coevo_common::outcome`: the same
//!   on the worker, the wire, the dispatch and in storage).

/// The generated code of package `coevo.v1`.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod v1 {
    tonic::include_proto!("coevo.v1");
}

pub mod convert;
/// Shared, cheaply cloned bytes (a leased job's fields).
pub use prost::bytes::Bytes;
pub mod outcome;

/// The protocol version this build speaks (0 means unset on the wire). Version 2: heartbeats
/// list the jobs they renew (`running_jobs`), failures are typed, results are accepted from
/// any worker. Version 3: a leased job carries only the brain rows its body reads
/// (`LeasedJob.brain_rows`). A worker of another version is refused at registration with
/// both versions named.
pub const PROTOCOL_VERSION: u32 = 3;
/// The job encoding version.
pub const JOB_FORMAT: u32 = 1;
/// The result encoding version.
pub const RESULT_FORMAT: u32 = 1;
/// The largest message either side accepts (bytes).
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;
