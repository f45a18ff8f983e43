//! The coordinator's commands end to end with the real binary, and its driver and dispatch
//! in-process, in one test binary (libtest runs all of them on every core at once): each
//! module is one part.

mod binary;
mod cli;
mod dispatch_faults;
mod experiments;
mod report;
