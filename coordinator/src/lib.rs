//! # coevo-coordinator: the `coevo` command line and, later, the experiment coordinator
//!
//! The binary (`src/main.rs`) only parses arguments and reports errors; everything it runs
//! lives in this library, with typed errors.
//!
//! ## Layout
//!
//! * [`cli`]: the clap definition of every command and flag.
//! * [`json_output`]: how commands print JSON (pretty, with short arrays on one line).
//! * [`body_inspect`]: `coevo body ...`: measure, compare, develop and sample bodies.

pub mod body_inspect;
pub mod cli;
pub mod json_output;
