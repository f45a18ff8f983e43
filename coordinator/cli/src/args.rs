//! The command line: every command, flag and help text of `coevo`, and each command's flags
//! as the typed options its library call takes (`mod options`: a combination of flags clap
//! cannot refuse is refused there, naming the flags).

use clap::{Args, Parser, Subcommand};
use coevo_common::develop::QueryMechanism;
use coevo_common::evolve::{BodyMode, System};
use coevo_common::scene::CollisionShapes;
use coevo_coordinator::execution::ExecutionFlags;
use coevo_experiment::config::Preset;
use coevo_store::JournalMode;
use std::path::PathBuf;

/// coevo: brain-body co-evolution of modular robots, fast and bit-reproducible.
#[derive(Debug, Parser)]
#[command(name = "coevo", version)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
    /// Log lines (stderr) as plain text or as one JSON object per line, for log shippers.
    #[arg(long, global = true, default_value = "text", value_parser = ["text", "json"])]
    pub log_format: String,
}

/// The top-level commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect bodies: measures, tree-edit distance, development of genotypes.
    #[command(subcommand)]
    Body(BodyCommand),
    /// Simulate one robot on the point-navigation task (with --learn, its whole RevDE job) and
    /// print its fitness, final position, physical sanity figures, simulations, physics steps
    /// and CPU seconds.
    Eval(EvalArgs),
    /// Measure simulation speed (simulated seconds per CPU second) and sanity on reference
    /// robots, and the cost of one full learning job.
    Bench(BenchArgs),
    /// Run one evolutionary experiment on this machine, storing everything in SQLite.
    Run(RunArgs),
    /// Run the paper's design: query {bfs, random} x system {lamarckian, darwinian} x --runs
    /// repetitions, each with its frozen-body control, in one database.
    Study(StudyArgs),
    /// Where a study stands (read-only; works while it runs): per run its generation,
    /// individuals, failures, simulations and CPU time, then the throughput and an ETA.
    Status(StatusArgs),
    /// Export stored results.
    #[command(subcommand)]
    Export(ExportCommand),
    /// Re-simulate the robots selection ranks (each run's final population, or its N best)
    /// with their learned brains: under the run's own physics (the stored fitness must be
    /// reproduced bit for bit), nudged 1 µm at spawn (the chaos floor), under the converged
    /// reference and, for some, twice as finely (the reference's own error); print each
    /// robot's fitnesses and, in fitness units, the median and 90th percentile of
    /// |reference - stored| and Spearman's rank correlation (docs/science.md section 11).
    Fidelity(FidelityArgs),
    /// Re-simulate a stored individual with its learned brain, check that its fitness is
    /// reproduced bit for bit, and write its trajectory and MJCF model.
    Replay(ReplayArgs),
    /// Write the study's report: report.html and report.md, every figure as SVG and PNG in
    /// figures/, every table as CSV in tables/ (efficacy, efficiency, learning delta,
    /// morphological intelligence, diversity, traits, PCA, best robots, settings, compute).
    Report(ReportArgs),
    /// Measure the coordinator's capacity: jobs leased, received, decoded and stored per
    /// second with many fake workers that answer at once.
    BenchDispatch(BenchDispatchArgs),
    /// The fake workers of bench-dispatch (started by it; not for users).
    #[command(hide = true)]
    BenchDispatchWorkers(BenchDispatchWorkersArgs),
}

/// `coevo fidelity`
#[derive(Debug, Args)]
pub struct FidelityArgs {
    /// The database.
    #[arg(long)]
    pub db: PathBuf,
    /// One run (default: every run).
    #[arg(long)]
    pub run: Option<i64>,
    /// Which robots: final (every robot, valid and with hinges, of each run's final
    /// population: what selection ranks) or top (each run's --top best over all
    /// generations).
    #[arg(long, default_value = "final", value_parser = ["final", "top"])]
    pub sample: String,
    /// With --sample top: the best robots (valid, with hinges) of each run (default 10).
    #[arg(long)]
    pub top: Option<usize>,
    /// Robots of the sample (evenly spread) also simulated at twice the reference's rate
    /// and iterations, for the reference's own error (0: none; each costs 4 references).
    #[arg(long, default_value_t = 10)]
    pub reference_error_robots: usize,
    /// Threads (default: every core; the result is the same for any number).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub threads: Option<u64>,
    /// The reference's numerical settings (the model, armature included, stays the run's).
    #[command(flatten)]
    pub reference: ReferenceArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `coevo replay`
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The database.
    #[arg(long)]
    pub db: PathBuf,
    /// The run (1 for a database made by `coevo run`).
    #[arg(long, default_value_t = 1)]
    pub run: i64,
    /// The individual's id within the run.
    #[arg(long)]
    pub individual: u64,
    /// Write the 5 Hz samples (t, x, y, z, yaw) to this CSV.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Write the robot's MuJoCo model here.
    #[arg(long)]
    pub mjcf: Option<PathBuf>,
    /// Write every hinge's servo target at every control step to this CSV (for
    /// tools/mujoco_replay.py, which drives the --mjcf model in MuJoCo with them).
    #[arg(long)]
    pub targets: Option<PathBuf>,
    /// Write a self-contained 3-D replay page here (three.js embedded, nothing loaded from
    /// the network; OUT.html?t=SECONDS opens it paused at that time).
    #[arg(long)]
    pub html: Option<PathBuf>,
}

/// `coevo report`
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The study's database.
    #[arg(long)]
    pub db: PathBuf,
    /// The directory to write (created if needed; files in it are overwritten).
    #[arg(long)]
    pub out: PathBuf,
    /// An absolute efficiency threshold (m); default: 75% of the highest
    /// final-generation best fitness among the conditions (averaged over runs).
    #[arg(long)]
    pub efficiency_threshold: Option<f64>,
    /// How many best robots to draw per condition.
    #[arg(long, default_value_t = 10)]
    pub best: usize,
    /// Which robots the Fidelity section checks: final (the final populations of the
    /// first --fidelity-runs evolving-body runs of each condition), top (each condition's
    /// --fidelity-top best) or none (leave the section out).
    #[arg(long, default_value = "final", value_parser = ["final", "top", "none"])]
    pub fidelity_sample: String,
    /// With --fidelity-sample final: how many runs of each condition (0: every run; a
    /// reference simulation costs about 100 of the study's).
    #[arg(long, default_value_t = 1)]
    pub fidelity_runs: usize,
    /// With --fidelity-sample top: how many best robots per condition (default 5).
    #[arg(long)]
    pub fidelity_top: Option<usize>,
    /// Checked robots (evenly spread) also simulated twice as finely as the reference.
    #[arg(long, default_value_t = 10)]
    pub fidelity_reference_error_robots: usize,
    /// The Fidelity section's reference.
    #[command(flatten)]
    pub fidelity_reference: ReportReferenceArgs,
}

/// `coevo bench-dispatch`
#[derive(Debug, Args)]
pub struct BenchDispatchArgs {
    /// Fake workers, each on its own connection, in another process.
    #[arg(long, default_value_t = 1000)]
    pub workers: usize,
    /// Evaluation slots of each fake worker.
    #[arg(long, default_value_t = 32)]
    pub slots: u32,
    /// Jobs in the batch (paper-size: 440 x 14 brains).
    #[arg(long, default_value_t = 20000)]
    pub jobs: usize,
    /// How often the fake workers heartbeat, in ms.
    #[arg(long, default_value_t = 500)]
    pub heartbeat_interval_ms: u64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `coevo bench-dispatch-workers`
#[derive(Debug, Args)]
pub struct BenchDispatchWorkersArgs {
    /// The coordinator's URL.
    #[arg(long)]
    pub coordinator: String,
    /// Fake workers.
    #[arg(long)]
    pub workers: usize,
    /// Slots of each.
    #[arg(long)]
    pub slots: u32,
}

/// Which configuration to start from, and what to override (not with --resume: a resumed
/// experiment keeps its stored configuration).
#[derive(Debug, Clone, Args)]
pub struct ConfigArgs {
    /// The starting configuration: paper (the paper's numbers), quick (about 13 minutes of
    /// 2 cores for a run), smoke (seconds, for tests).
    #[arg(long, default_value = "paper", conflicts_with = "resume", value_parser = named::<Preset>)]
    pub preset: Preset,
    /// A TOML file laid over the preset (any key of the configuration), and the coordinator's
    /// `[dispatch]` settings. With --resume only its `[dispatch]` table is read (a resumed
    /// experiment keeps its stored configuration).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The seed.
    #[arg(long, conflicts_with = "resume")]
    pub seed: Option<u64>,
}

/// Where and how to run.
#[derive(Debug, Clone, Args)]
pub struct ExecutionArgs {
    /// Evaluation threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Continue the experiment stored in --db (after a crash or a kill).
    #[arg(long)]
    pub resume: bool,
    /// Print nothing but errors.
    #[arg(long)]
    pub quiet: bool,
    /// Serve jobs to remote workers (`coevo-worker --coordinator http://ADDR`) on this
    /// address, e.g. 0.0.0.0:50051.
    #[arg(long)]
    pub listen: Option<String>,
    /// With --listen: evaluation threads of this machine besides the workers (0: workers only;
    /// default: --threads, or every core).
    #[arg(long, requires = "listen")]
    pub local_threads: Option<usize>,
    /// A file holding the shared token every worker must present (an empty file is an
    /// error).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// With --listen on a non-loopback address: serve without a token (refused otherwise).
    #[arg(long, requires = "listen")]
    pub insecure: bool,
    /// With --listen: how often workers heartbeat, in ms (default 500; `[dispatch]
    /// heartbeat_interval_ms`).
    #[arg(long, requires = "listen")]
    pub heartbeat_interval_ms: Option<u64>,
    /// With --listen: a lease not renewed by a heartbeat for this long, or a worker silent
    /// this long, goes back to the queue, in ms (default 3000, at least 3 heartbeats;
    /// `[dispatch] lease_timeout_ms`). A lost lease never counts as a failure.
    #[arg(long, requires = "listen")]
    pub lease_timeout_ms: Option<u64>,
    /// A job whose evaluation failed on this many distinct workers is given up as poison and
    /// stored as failed (default 2; `[dispatch] poison_workers`).
    #[arg(long)]
    pub poison_workers: Option<usize>,
    /// ... or that failed this many times in all (default 3; `[dispatch] poison_failures`).
    #[arg(long)]
    pub poison_failures: Option<usize>,
    /// ... or that was held by this many distinct workers that were lost while holding it (a
    /// job that kills its worker; a worker that comes back takes its count back; default 3;
    /// `[dispatch] poison_crashes`).
    #[arg(long)]
    pub poison_crashes: Option<usize>,
    /// A job that failed on one remote worker alone, with nobody else to try it, waits this
    /// long (seconds) for another worker before it may be given up (default 120, 0: no wait;
    /// `[dispatch] poison_wait_secs`).
    #[arg(long)]
    pub poison_wait_secs: Option<u64>,
    /// The job deadline, in seconds: a lease held this long without a result is taken back
    /// (a hang is a failure: it counts toward the poison rule) and its worker told to drop it
    /// (default: 20 times the slowest result so far, never under 600; `[dispatch]
    /// job_timeout_secs`).
    #[arg(long)]
    pub job_timeout_secs: Option<u64>,
    /// With --listen: once the study is complete, how long (seconds, at least 2) to keep
    /// answering "study complete" to workers that may not have heard it (connected ones that
    /// have not said goodbye, except those started with --stay, and ones lost in the last 10
    /// minutes that may come back) before exiting; it exits as soon as all of them said
    /// goodbye (default 120; `[dispatch] linger_secs`).
    #[arg(long, requires = "listen")]
    pub linger_secs: Option<u64>,
    /// With --listen: at most this many connections open at once; one more is closed at once
    /// and logged (each worker holds one; default 4096; `[dispatch] max_connections`).
    #[arg(long, requires = "listen")]
    pub max_connections: Option<usize>,
    /// On SIGTERM or SIGINT: how long to wait for the jobs in flight before exiting, in
    /// seconds (default 60; `[dispatch] drain_timeout_secs`). A second signal exits at once.
    #[arg(long)]
    pub drain_timeout_secs: Option<u64>,
    /// The exit status after a signal stopped the experiment before it was complete (default
    /// 0; the Kubernetes manifests use 75 so that the Job starts the pod again and it resumes).
    #[arg(long, default_value_t = 0)]
    pub exit_code_on_stop: u8,
    /// Serve Prometheus metrics (names `coevo_*`) over HTTP at this address, e.g.
    /// 0.0.0.0:9464 (scrape `http://ADDR/metrics`).
    #[arg(long)]
    pub metrics_listen: Option<String>,
    /// SQLite's journal: wal (the default for a new database) or delete (use it when the
    /// database is on NFS, Lustre or another network file system). With --resume, the
    /// database keeps its own unless this is given.
    #[arg(long, value_parser = named::<JournalMode>)]
    pub journal_mode: Option<JournalMode>,
    /// With --listen: serve over TLS with this certificate chain (PEM); workers then dial
    /// https:// and trust it with --tls-ca.
    #[arg(long, requires_all = ["listen", "tls_key"])]
    pub tls_cert: Option<PathBuf>,
    /// The TLS certificate's private key (PEM).
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
}

impl ExecutionArgs {
    /// The library's settings these flags give (validated by `ExecutionConfig::try_from`).
    pub fn flags(&self) -> ExecutionFlags {
        ExecutionFlags {
            threads: self.threads,
            quiet: self.quiet,
            listen: self.listen.clone(),
            local_threads: self.local_threads,
            token_file: self.token_file.clone(),
            insecure: self.insecure,
            heartbeat_interval_ms: self.heartbeat_interval_ms,
            lease_timeout_ms: self.lease_timeout_ms,
            poison_workers: self.poison_workers,
            poison_failures: self.poison_failures,
            poison_crashes: self.poison_crashes,
            poison_wait_secs: self.poison_wait_secs,
            job_timeout_secs: self.job_timeout_secs,
            linger_secs: self.linger_secs,
            max_connections: self.max_connections,
            drain_timeout_secs: self.drain_timeout_secs,
            metrics_listen: self.metrics_listen.clone(),
            journal_mode: self.journal_mode,
            tls_cert: self.tls_cert.clone(),
            tls_key: self.tls_key.clone(),
        }
    }
}

/// `coevo status`
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The study's SQLite database.
    #[arg(long)]
    pub db: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `coevo run`
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Configuration.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The query mechanism: bfs or random.
    #[arg(long, conflicts_with = "resume")]
    #[arg(value_parser = named::<QueryMechanism>)]
    pub query: Option<QueryMechanism>,
    /// The evolution system: lamarckian or darwinian.
    #[arg(long, conflicts_with = "resume")]
    #[arg(value_parser = named::<System>)]
    pub system: Option<System>,
    /// Evolving bodies, or the frozen-body control: evolving or frozen.
    #[arg(long, conflicts_with = "resume")]
    #[arg(value_parser = named::<BodyMode>)]
    pub body: Option<BodyMode>,
    /// The SQLite database to write (or, with --resume, to continue).
    #[arg(long, default_value = "coevo.sqlite")]
    pub db: PathBuf,
    /// Execution.
    #[command(flatten)]
    pub execution: ExecutionArgs,
}

/// `coevo study`
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Configuration (its query, system and body are set per run).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Repetitions of each condition.
    #[arg(long, default_value_t = 10, conflicts_with = "resume", value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub runs: u32,
    /// The SQLite database to write (or, with --resume, to continue).
    #[arg(long, default_value = "coevo-study.sqlite")]
    pub db: PathBuf,
    /// Execution.
    #[command(flatten)]
    pub execution: ExecutionArgs,
}

/// `coevo export ...`
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// One row per individual: run, condition, generation, id, parents, pre/post fitness,
    /// invalid flag, measures; ordered by run and id, floats exact.
    Individuals {
        /// The database.
        #[arg(long)]
        db: PathBuf,
        /// Output format: csv or jsonl.
        #[arg(long, default_value = "csv", value_parser = named::<coevo_report::export::Format>)]
        format: coevo_report::export::Format,
    },
    /// One row per member of each completed generation's population (CSV: run, generation,
    /// rank, id), the survivors the analysis averages over.
    Populations {
        /// The database.
        #[arg(long)]
        db: PathBuf,
    },
}

/// `coevo eval`
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The body tree (JSON tree format).
    #[arg(long)]
    pub tree: PathBuf,
    /// The module limit (a larger body is refused).
    #[command(flatten)]
    pub limits: Limits,
    /// A brain genotype (JSON); without it, a random N(0, 1) brain from --seed.
    #[arg(long, conflicts_with = "seed")]
    pub brain: Option<PathBuf>,
    /// Seeds the random brain and the learner.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run the full learning job (RevDE, 280 simulations by default) and report the best.
    #[arg(long)]
    pub learn: bool,
    /// With --learn: threads for the learning job's simulations (default: every core). Each
    /// RevDE batch's episodes run on as many of them as it has episodes; the result is the
    /// same bits for any number.
    #[arg(long, requires = "learn", value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub threads: Option<u64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write the 5 Hz samples (t, x, y, z, yaw) of the (learned) robot's run to this CSV.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Write the (learned) robot's run as a self-contained 3-D replay page here.
    #[arg(long)]
    pub html: Option<PathBuf>,
    /// Drive the body open loop with these servo targets instead of a brain: a CSV as
    /// `coevo replay --targets` writes it (a `t` column, then one column per hinge in brain
    /// order, one row per control step; `#` lines are comments), the last row held once the
    /// rows run out. No CPG, no steering, no learning.
    #[arg(long, conflicts_with_all = ["learn", "brain", "html"])]
    pub targets: Option<PathBuf>,
    /// Physics and task settings.
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

/// `coevo bench`
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Robots to time: plus10 (the headline robot), plus8, random-N (the random-query body
    /// of seed N).
    #[arg(long, value_delimiter = ',', default_values_t = ["plus10".to_string(), "plus8".to_string(), "random-2".to_string(), "random-3".to_string(), "random-6".to_string()])]
    pub robots: Vec<String>,
    /// Timed simulations per robot (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// Skip timing the full learning job.
    #[arg(long)]
    pub no_learning_job: bool,
    /// Skip the evolved set (bodies of a real study's final populations) and the projected
    /// cost of a paper run.
    #[arg(long)]
    pub no_evolved: bool,
    /// Physics and task settings.
    #[command(flatten)]
    pub physics: PhysicsArgs,
}

/// The numerical settings of `coevo fidelity`'s reference (defaults: the converged reference
/// of docs/science.md section 11).
#[derive(Debug, Clone, Args)]
pub struct ReferenceArgs {
    /// The reference's physics rate (Hz; the control rate must divide it).
    #[arg(long, default_value_t = 480)]
    pub physics_hz: u32,
    /// The reference's solver iterations.
    #[arg(long, default_value_t = 8)]
    pub solver_iterations: u32,
    /// The reference's PGS iterations per solver iteration.
    #[arg(long, default_value_t = 6)]
    pub pgs_iterations: u32,
    /// The reference's colliders: full (every box) or plate.
    #[arg(long, default_value = "full", value_parser = named::<CollisionShapes>)]
    pub collision: CollisionShapes,
    /// The reference's speculative contact distance (m).
    #[arg(long, default_value_t = 0.02)]
    pub contact_prediction_m: f64,
    /// The reference's contact recycling: on or off.
    #[arg(long, default_value = "off", value_parser = on_off, action = clap::ArgAction::Set)]
    pub contact_recycling: bool,
}

/// The reference of `coevo report`'s Fidelity section: [`ReferenceArgs`] under `--fidelity-*`
/// names (defaults: the converged reference of docs/science.md section 11).
#[derive(Debug, Clone, Args)]
pub struct ReportReferenceArgs {
    /// The reference's physics rate (Hz; the control rate must divide it).
    #[arg(long = "fidelity-physics-hz", default_value_t = 480)]
    pub physics_hz: u32,
    /// The reference's solver iterations.
    #[arg(long = "fidelity-solver-iterations", default_value_t = 8)]
    pub solver_iterations: u32,
    /// The reference's PGS iterations per solver iteration.
    #[arg(long = "fidelity-pgs-iterations", default_value_t = 6)]
    pub pgs_iterations: u32,
    /// The reference's colliders: full (every box) or plate.
    #[arg(long = "fidelity-collision", default_value = "full", value_parser = named::<CollisionShapes>)]
    pub collision: CollisionShapes,
    /// The reference's speculative contact distance (m).
    #[arg(long = "fidelity-contact-prediction-m", default_value_t = 0.02)]
    pub contact_prediction_m: f64,
    /// The reference's contact recycling: on or off.
    #[arg(long = "fidelity-contact-recycling", default_value = "off", value_parser = on_off, action = clap::ArgAction::Set)]
    pub contact_recycling: bool,
}

impl ReportReferenceArgs {
    /// The reference these flags describe.
    pub fn to_reference(&self) -> coevo_report::fidelity::Reference {
        coevo_report::fidelity::Reference {
            physics_hz: self.physics_hz,
            solver_iterations: self.solver_iterations,
            pgs_iterations: self.pgs_iterations,
            collision: self.collision,
            contact_prediction_m: self.contact_prediction_m,
            contact_recycling: self.contact_recycling,
        }
    }
}

impl ReferenceArgs {
    /// The reference these flags describe.
    pub fn to_reference(&self) -> coevo_report::fidelity::Reference {
        coevo_report::fidelity::Reference {
            physics_hz: self.physics_hz,
            solver_iterations: self.solver_iterations,
            pgs_iterations: self.pgs_iterations,
            collision: self.collision,
            contact_prediction_m: self.contact_prediction_m,
            contact_recycling: self.contact_recycling,
        }
    }
}

/// The physics defaults the flags below show: the science's own (`[physics]` of an
/// experiment's configuration), so that a new science version changes them in one place.
fn physics_default() -> coevo_common::config::PhysicsConfig {
    coevo_common::config::PhysicsConfig::default()
}

/// Physics and task settings shared by `eval` and `bench` (defaults: the science's,
/// docs/science.md section 10).
#[derive(Debug, Clone, Args)]
pub struct PhysicsArgs {
    /// Collision model: plate (core, bricks and hinge end plates collide; frames and servo
    /// bodies are mass only) or full (every box).
    #[arg(long, default_value_t = physics_default().collision_shapes, value_parser = named::<CollisionShapes>)]
    pub collision: CollisionShapes,
    /// Physics steps per simulated second.
    #[arg(long, default_value_t = physics_default().physics_hz)]
    pub physics_hz: u32,
    /// Solver iterations per step.
    #[arg(long, default_value_t = physics_default().solver_iterations)]
    pub solver_iterations: u32,
    /// Internal PGS iterations per solver iteration.
    #[arg(long, default_value_t = physics_default().pgs_iterations)]
    pub pgs_iterations: u32,
    /// How far apart two shapes may be for the solver to see a (speculative) contact (m).
    #[arg(long, default_value_t = physics_default().contact_prediction_m)]
    pub contact_prediction_m: f64,
    /// rapier's contact recycling: on or off.
    #[arg(long, default_value = if physics_default().contact_recycling { "on" } else { "off" }, value_parser = on_off, action = clap::ArgAction::Set)]
    pub contact_recycling: bool,
    /// Reflected rotor inertia of each hinge (kg m^2; the study's model has 0.002).
    #[arg(long, default_value_t = physics_default().armature)]
    pub armature: f64,
    /// Viscous damping on every angular dof of the multibody (N m s/rad): 0, the study's
    /// model, since science version 5; 0.1, rapier's default, in versions 1 to 4.
    #[arg(long, default_value_t = physics_default().multibody_damping)]
    pub multibody_damping: f64,
    /// Simulated seconds per episode.
    #[arg(long, default_value_t = coevo_common::config::TaskConfig::default().sim_seconds)]
    pub sim_seconds: f64,
    /// Turn the closed-loop steering off.
    #[arg(long)]
    pub no_steering: bool,
    /// RevDE iterations after the initial population (9: 280 simulations).
    #[arg(long, default_value_t = coevo_common::learn::RevDeConfig::default().iterations)]
    pub revde_iterations: usize,
}

impl PhysicsArgs {
    /// The evaluation config these flags describe.
    pub fn to_config(&self) -> coevo_common::config::EvalConfig {
        let mut c = coevo_common::config::EvalConfig::default();
        c.physics.collision_shapes = self.collision;
        c.physics.physics_hz = self.physics_hz;
        c.physics.solver_iterations = self.solver_iterations;
        c.physics.pgs_iterations = self.pgs_iterations;
        c.physics.contact_prediction_m = self.contact_prediction_m;
        c.physics.contact_recycling = self.contact_recycling;
        c.physics.armature = self.armature;
        c.physics.multibody_damping = self.multibody_damping;
        c.task.sim_seconds = self.sim_seconds;
        c.control.steering = !self.no_steering;
        c.learning.iterations = self.revde_iterations;
        c
    }
}

/// `coevo body ...`
#[derive(Debug, Subcommand)]
pub enum BodyCommand {
    /// Print the morphological measures and every module's grid cell of a body tree, as JSON.
    ///
    /// The keys are m, b, h, leaves, depth, width, height (the extents D, W, H), the 8 traits
    /// (rel_size, proportion, rel_num_limbs, symmetry, branching, coverage, rel_num_bricks,
    /// rel_num_hinges), length_of_limbs, joints, and cells: module path ("" for the core,
    /// then faces joined by "/") to [x, y, z].
    Measures {
        /// A body tree in the JSON tree format (or an object with a "tree" key, as printed by
        /// `coevo body random`).
        tree: PathBuf,
        /// Development limits.
        #[command(flatten)]
        limits: Limits,
    },
    /// Print the tree-edit distance between two body trees as {"ted": N}.
    ///
    /// Unit costs; modules labelled core/brick/hinge, every empty face an "e" leaf, children
    /// in canonical face order, rotations not labelled.
    Ted {
        /// The first body tree.
        a: PathBuf,
        /// The second body tree.
        b: PathBuf,
    },
    /// Print a random initial body genotype and the body it develops into, as
    /// {"genome": ..., "tree": ...}.
    Random {
        /// The query mechanism that develops it: bfs or random.
        #[arg(long)]
        #[arg(value_parser = named::<QueryMechanism>)]
        query: QueryMechanism,
        /// The seed of the genotype (the same seed always gives the same genotype).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Development limits.
        #[command(flatten)]
        limits: Limits,
    },
    /// Draw a body tree as a schematic seen from above (module types in colour, hinge axes,
    /// modules off the core's level marked), as SVG or PNG by the file's extension.
    Draw {
        /// The body tree.
        tree: PathBuf,
        /// The file to write: .svg or .png.
        #[arg(long)]
        out: PathBuf,
        /// A caption under the drawing.
        #[arg(long)]
        caption: Option<String>,
    },
    /// Print a body tree as a MuJoCo MJCF model (same boxes, masses, joints, servos, floor).
    Mjcf {
        /// The body tree.
        tree: PathBuf,
        /// Which boxes collide (as in the simulation): plate or full.
        #[arg(long, default_value_t = physics_default().collision_shapes, value_parser = named::<CollisionShapes>)]
        collision: CollisionShapes,
        /// Each hinge's armature (kg m^2; the study's model has 0.002).
        #[arg(long, default_value_t = physics_default().armature)]
        armature: f64,
    },
    /// Develop a body genotype into a body tree and print the tree.
    Develop {
        /// A body genotype as JSON (or an object with a "genome" key, as printed by
        /// `coevo body random`).
        genome: PathBuf,
        /// The query mechanism: bfs or random.
        #[arg(long)]
        #[arg(value_parser = named::<QueryMechanism>)]
        query: QueryMechanism,
        /// Development limits.
        #[command(flatten)]
        limits: Limits,
    },
}

/// Development limits shared by the body commands.
#[derive(Debug, Clone, Args)]
pub struct Limits {
    /// The module limit of development, core included (the relative size divides by it).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub max_modules: u32,
}

/// Parses `on` or `off`.
fn on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("`{s}`: expected on or off")),
    }
}

/// The library's options from the flags: each command's arguments as the typed options its
/// library call takes (a combination clap cannot refuse is refused here, naming the flags).
mod options {
    use super::*;
    use coevo_coordinator::bench_dispatch::BenchDispatchOptions;
    use coevo_coordinator::dispatch::DispatchConfig;
    use coevo_coordinator::evaluator::available_threads;
    use coevo_coordinator::{bench, robot_eval};
    use coevo_report::fidelity::{FidelityOptions, FidelityPlan, Sample};
    use coevo_report::replay::ReplayOptions;
    use coevo_report::report::analysis;

    /// `--threads N` or every core.
    fn threads(n: Option<u64>) -> usize {
        n.map_or_else(available_threads, |n| n as usize)
    }

    impl EvalArgs {
        /// What `coevo eval` runs.
        pub fn options(&self) -> robot_eval::EvalOptions {
            robot_eval::EvalOptions {
                tree: self.tree.clone(),
                brain: self.brain.clone(),
                seed: self.seed,
                learn: self.learn,
                threads: threads(self.threads),
                trajectory: self.trajectory.clone(),
                html: self.html.clone(),
                targets: self.targets.clone(),
                config: {
                    let mut config = self.physics.to_config();
                    config.develop.max_modules = self.limits.max_modules as usize;
                    config
                },
            }
        }
    }

    impl BenchArgs {
        /// What `coevo bench` times.
        pub fn options(&self) -> bench::BenchOptions {
            bench::BenchOptions {
                robots: self.robots.clone(),
                runs: self.runs,
                learning_job: !self.no_learning_job,
                evolved: !self.no_evolved,
                config: self.physics.to_config(),
            }
        }
    }

    impl FidelityArgs {
        /// What `coevo fidelity` checks.
        pub fn options(&self) -> Result<FidelityOptions, String> {
            let sample = match (self.sample.as_str(), self.top) {
                ("top", top) => Sample::Top(top.unwrap_or(10)),
                (_, None) => Sample::Final,
                (_, Some(_)) => {
                    return Err(
                        "--top applies to --sample top (the default sample is final)".into(),
                    );
                }
            };
            Ok(FidelityOptions {
                db: self.db.clone(),
                run: self.run,
                sample,
                reference: self.reference.to_reference(),
                reference_error_robots: self.reference_error_robots,
                threads: threads(self.threads),
            })
        }
    }

    impl ReportArgs {
        /// What `coevo report` writes.
        pub fn options(&self) -> Result<analysis::Options, String> {
            let sample = match (self.fidelity_sample.as_str(), self.fidelity_top) {
                ("top", top) => Some(Sample::Top(top.unwrap_or(5))),
                (_, Some(_)) => {
                    return Err("--fidelity-top applies to --fidelity-sample top (the default sample is final)".into());
                }
                ("none", None) => None,
                _ => Some(Sample::Final),
            };
            Ok(analysis::Options {
                efficiency_threshold: self.efficiency_threshold,
                best: self.best,
                fidelity: sample.map(|sample| FidelityPlan {
                    sample,
                    runs_per_condition: self.fidelity_runs,
                    reference: self.fidelity_reference.to_reference(),
                    reference_error_robots: self.fidelity_reference_error_robots,
                }),
            })
        }
    }

    impl ReplayArgs {
        /// What `coevo replay` re-simulates and writes.
        pub fn options(&self) -> ReplayOptions {
            ReplayOptions {
                db: self.db.clone(),
                run: self.run,
                individual: self.individual,
                trajectory: self.trajectory.clone(),
                mjcf: self.mjcf.clone(),
                targets: self.targets.clone(),
                html: self.html.clone(),
            }
        }
    }

    impl BenchDispatchArgs {
        /// What `coevo bench-dispatch` measures (the lease timeout derived from the
        /// heartbeat as the coordinator's default does: [`DispatchConfig::with_heartbeat`]).
        pub fn options(&self) -> Result<BenchDispatchOptions, String> {
            let dispatch = DispatchConfig::with_heartbeat(std::time::Duration::from_millis(
                self.heartbeat_interval_ms,
            ));
            dispatch.validate()?;
            Ok(BenchDispatchOptions {
                workers: self.workers,
                slots: self.slots,
                jobs: self.jobs,
                dispatch,
            })
        }
    }
}

/// Parses one of the science's named enums (`coevo_common::named_enum!`): the names are
/// those of the configuration files, and an unknown one is an error listing them.
fn named<T: std::str::FromStr<Err = String>>(s: &str) -> Result<T, String> {
    s.parse()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `eval` and `bench` repeat the physics defaults as flag defaults: they must stay the
    /// configuration's.
    #[test]
    fn the_physics_flags_default_to_the_configuration_defaults() {
        let cli = Cli::try_parse_from(["coevo", "bench"]).unwrap();
        let Command::Bench(args) = cli.command else {
            panic!("not bench")
        };
        assert_eq!(
            args.physics.to_config(),
            coevo_common::config::EvalConfig::default()
        );
    }

    /// `report` repeats the reference as its `--fidelity-*` flag defaults: they must stay the
    /// reference's.
    #[test]
    fn the_report_reference_flags_default_to_the_reference() {
        let cli = Cli::try_parse_from(["coevo", "report", "--db", "x", "--out", "y"]).unwrap();
        let Command::Report(args) = cli.command else {
            panic!("not report")
        };
        assert_eq!(
            args.fidelity_reference.to_reference(),
            coevo_report::fidelity::Reference::default()
        );
    }

    /// `fidelity` repeats the reference as flag defaults: they must stay the reference's.
    #[test]
    fn the_reference_flags_default_to_the_reference() {
        let cli = Cli::try_parse_from(["coevo", "fidelity", "--db", "x"]).unwrap();
        let Command::Fidelity(args) = cli.command else {
            panic!("not fidelity")
        };
        assert_eq!(
            args.reference.to_reference(),
            coevo_report::fidelity::Reference::default()
        );
    }

    fn command(args: &[&str]) -> Command {
        Cli::try_parse_from(args).unwrap().command
    }

    /// The combinations clap cannot refuse are refused by the options, naming the flags.
    #[test]
    fn a_sample_size_without_its_sample_and_a_bad_heartbeat_are_refused_by_name() {
        let Command::Fidelity(f) = command(&["coevo", "fidelity", "--db", "x", "--top", "3"])
        else {
            panic!("not fidelity")
        };
        assert!(
            f.options()
                .unwrap_err()
                .contains("--top applies to --sample top")
        );
        let Command::Fidelity(f) = command(&[
            "coevo", "fidelity", "--db", "x", "--sample", "top", "--top", "3",
        ]) else {
            panic!("not fidelity")
        };
        let sample = f.options().unwrap().sample;
        assert!(matches!(sample, coevo_report::fidelity::Sample::Top(3)));
        let report = ["coevo", "report", "--db", "x", "--out", "y"];
        let Command::Report(r) = command(&[&report[..], &["--fidelity-top", "2"]].concat()) else {
            panic!("not report")
        };
        let e = r.options().unwrap_err();
        assert!(
            e.contains("--fidelity-top applies to --fidelity-sample top"),
            "{e}"
        );
        let Command::Report(r) = command(&[&report[..], &["--fidelity-sample", "none"]].concat())
        else {
            panic!("not report")
        };
        assert!(r.options().unwrap().fidelity.is_none());
        let Command::BenchDispatch(b) =
            command(&["coevo", "bench-dispatch", "--heartbeat-interval-ms", "10"])
        else {
            panic!("not bench-dispatch")
        };
        let e = b.options().unwrap_err();
        assert!(e.contains("heartbeat_interval_ms = 10"), "{e}");
        let Command::BenchDispatch(b) = command(&["coevo", "bench-dispatch"]) else {
            panic!("not bench-dispatch")
        };
        let d = b.options().unwrap().dispatch;
        assert_eq!(d.lease_timeout, std::time::Duration::from_secs(3));
    }
}
