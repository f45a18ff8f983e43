//! # coevo-coordinator: running experiments, and the commands on single robots
//!
//! The `coevo` binary (the `coevo-cli` package, `coordinator/cli/`) only parses arguments,
//! runs this library and prints the typed report it returns (`serde::Serialize` for `--json`,
//! `Display` for text); everything it runs lives here, with typed errors. Below it: `coevo-experiment` (what an experiment
//! is: configuration, presets, the pure EA), `coevo-store` (the database), `coevo-report`
//! (reading results, which the single-robot commands also use), `coevo-threads` (a machine's
//! evaluation threads), `coevo-proto` and the science, `coevo-common`.
//!
//! ## Layout
//!
//! Running experiments:
//! * [`execution`]: an experiment command's validated settings, its database, and the run:
//!   threads, server, workers, stop and drain.
//! * [`driver`]: the EA loop: advances a database's runs a generation at a time against an
//!   evaluator, storing each result as it arrives.
//! * [`evaluator`]: what runs a batch of jobs (the dispatch queue, served to this machine's
//!   threads and to remote workers).
//! * [`dispatch`]: the job queue with leases (where a lease expires), its lifecycle (open,
//!   draining, complete, closed: the one form a stop takes), the worker registry,
//!   the token, the gRPC service.
//! * [`shutdown`]: the SIGTERM/SIGINT future (a stop is the dispatch's lifecycle).
//! * [`progress`]: the progress bar or log lines.
//! * [`telemetry`]: Prometheus metrics (`--metrics-listen`).
//! * [`synthetic`]: synthetic results that cost microseconds, for tests of all the above.
//! * [`bench_dispatch`]: `coevo bench-dispatch`: the coordinator's capacity with fake workers.
//!
//! Reading results (`report`, `fidelity`, `replay`, `export`, `status`) is the
//! `coevo-report` crate.
//!
//! Single robots:
//! * [`body_inspect`]: `coevo body ...`: measure, compare, develop and sample bodies.
//! * [`robot_eval`]: `coevo eval`: simulate (or learn) one robot and report it.
//! * [`bench`]: `coevo bench`: simulation speed and sanity on reference robots.
//! * [`robots`]: named reference robots and seeded random bodies and brains.
//!
//! * [`json_output`]: how commands print JSON (pretty, with short arrays on one line).
//!
//! The command line (`coordinator/cli/`: `args.rs` the clap definition of every command and
//! flag and the options each one's flags make, `experiment_command.rs` the glue of `run` and
//! `study`, `main.rs` one library call per command and its printing) is the binary's alone: this crate depends on neither clap nor
//! anyhow (`.ci/run` checks it).

pub mod bench;
pub mod bench_dispatch;
pub mod body_inspect;
pub mod dispatch;
pub mod driver;
pub mod evaluator;
pub mod execution;
pub mod json_output;
pub mod progress;
pub mod robot_eval;
pub mod robots;
pub mod shutdown;
pub mod synthetic;
pub mod telemetry;
