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
//! * [`robot_eval`]: `coevo eval`: simulate (or learn) one robot and report it.
//! * [`bench`]: `coevo bench`: simulation speed and sanity on reference robots.
//! * [`robots`]: named reference robots and seeded random bodies and brains.

pub mod bench;
pub mod body_inspect;
pub mod cli;
pub mod json_output;
pub mod robot_eval;
pub mod robots;
