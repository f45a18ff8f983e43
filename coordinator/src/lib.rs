//! # coevo-coordinator: the `coevo` command line and the experiment coordinator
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
//! * [`bench_dispatch`]: `coevo bench-dispatch`: the coordinator's capacity with fake workers.
//! * [`robots`]: named reference robots and seeded random bodies and brains.
//! * [`experiment`]: experiment configs and presets, the pure EA, the driver of runs.
//! * [`execution`]: an experiment command's validated settings, its database, and the run:
//!   threads, server, workers, stop and drain (the binary only parses and reports).
//! * [`shutdown`]: the stop signal and the SIGTERM/SIGINT future.
//! * [`evaluator`]: what runs a batch of jobs (the dispatch queue, served to this machine's
//!   threads and to remote workers), the science or synthetic results for tests.
//! * [`dispatch`]: the job queue with leases, the worker registry, the token, the gRPC
//!   service.
//! * [`storage`]: SQLite, the only code that touches the database.
//! * [`progress`]: the progress bar or log lines.
//! * [`telemetry`]: Prometheus metrics (`--metrics-listen`).
//! * [`status`]: `coevo status`: a study's standing, read-only, while it runs.
//! * [`export`]: `coevo export individuals`.
//! * [`replay`]: `coevo replay`: re-simulate a stored individual and check its fitness.
//! * [`report`]: `coevo report`: the study's analysis as tables, figures and a page.
//! * [`figure_style`]: the embedded font, the condition colours, SVG/PNG output.
//! * [`body_drawing`]: schematic drawings of bodies (`coevo body draw`, best robots).

pub mod bench;
pub mod bench_dispatch;
pub mod body_drawing;
pub mod body_inspect;
pub mod cli;
pub mod dispatch;
pub mod evaluator;
pub mod execution;
pub mod experiment;
pub mod export;
pub mod fidelity;
pub mod figure_style;
pub mod json_output;
pub mod progress;
pub mod replay;
pub mod replay_page;
pub mod report;
pub mod robot_eval;
pub mod robots;
pub mod shutdown;
pub mod status;
pub mod storage;
pub mod telemetry;
