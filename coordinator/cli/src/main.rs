//! `coevo`: parses the command line, runs the library, prints its report or a one-line error.
//!
//! * [`args`]: the clap definition of every command, flag and help text, and each command's
//!   flags as the typed options its library call takes;
//! * [`experiment_command`]: `run` and `study`: the configuration, the database, the run until
//!   done or the first signal, how it ended;
//! * this file: one library call per command, its typed report printed (`--json`:
//!   `serde::Serialize`; text: `Display`), the logs.

mod args;
mod experiment_command;

use anyhow::Result;
use args::{BodyCommand, Cli, Command, ExportCommand};
use clap::Parser;
use coevo_coordinator::{bench, bench_dispatch, body_inspect, json_output, robot_eval};
use coevo_report::{export, fidelity, replay, status};
use coevo_store::Store;
use std::io::Write;

/// `report` as indented JSON (short arrays on one line).
fn print_json(report: &impl serde::Serialize) -> Result<()> {
    let value = serde_json::to_value(report)?;
    writeln!(std::io::stdout().lock(), "{}", json_output::pretty(&value))?;
    Ok(())
}

/// `report` as JSON or as its text.
fn print_report(report: &(impl serde::Serialize + std::fmt::Display), json: bool) -> Result<()> {
    if json {
        print_json(report)
    } else {
        write!(std::io::stdout().lock(), "{report}")?;
        Ok(())
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Body(body) => match body {
            BodyCommand::Measures { tree, limits } => {
                print_json(&body_inspect::measures(&tree, limits.max_modules as usize)?)
            }
            BodyCommand::Ted { a, b } => print_json(&body_inspect::ted(&a, &b)?),
            BodyCommand::Random {
                query,
                seed,
                limits,
            } => print_json(&body_inspect::random(
                query,
                seed,
                limits.max_modules as usize,
            )),
            BodyCommand::Develop {
                genome,
                query,
                limits,
            } => print_json(&body_inspect::develop_file(
                &genome,
                query,
                limits.max_modules as usize,
            )?),
            BodyCommand::Draw { tree, out, caption } => {
                let tree = body_inspect::read_tree(&tree)?;
                Ok(coevo_report::body_drawing::write(&out, &tree, caption)?)
            }
            BodyCommand::Mjcf {
                tree,
                collision,
                armature,
            } => {
                let tree = body_inspect::read_tree(&tree)?;
                let physics = coevo_common::config::PhysicsConfig {
                    armature,
                    ..Default::default()
                };
                let model = coevo_common::mjcf::to_mjcf(&tree, collision, &physics)?;
                write!(std::io::stdout().lock(), "{model}")?;
                Ok(())
            }
        },
        Command::Eval(args) => print_report(&robot_eval::run(&args.options())?, args.json),
        Command::Bench(args) => print_report(&bench::run(&args.options())?, args.json),
        Command::Run(args) => experiment_command::run(&args),
        Command::Study(args) => experiment_command::study(&args),
        Command::Status(args) => {
            let store = Store::open_read_only(&args.db)?;
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            print_report(&status::read(&store, now)?, args.json)
        }
        Command::Export(ExportCommand::Individuals { db, format }) => {
            let store = Store::open_for_reading(&db)?;
            let mut out = std::io::BufWriter::new(std::io::stdout().lock());
            Ok(export::individuals(&store, format, &mut out)?)
        }
        Command::Export(ExportCommand::Populations { db }) => {
            let store = Store::open_for_reading(&db)?;
            let mut out = std::io::BufWriter::new(std::io::stdout().lock());
            Ok(export::populations(&store, &mut out)?)
        }
        Command::Report(args) => {
            let options = args.options().map_err(anyhow::Error::msg)?;
            let store = Store::open_for_reading(&args.db)?;
            let written = coevo_report::report::write(&store, &args.out, &options)?;
            for m in &written.missing {
                eprintln!("note: {m}");
            }
            println!(
                "wrote {} ({} figures as SVG and PNG, {} tables as CSV)",
                written.html.display(),
                written.figures.len(),
                written.tables.len()
            );
            Ok(())
        }
        Command::Fidelity(args) => {
            let options = args.options().map_err(anyhow::Error::msg)?;
            print_report(&fidelity::run(&options)?, args.json)
        }
        Command::Replay(args) => print_json(&replay::run(&args.options())?),
        Command::BenchDispatch(args) => {
            let options = args.options().map_err(anyhow::Error::msg)?;
            let mut workers = std::process::Command::new(std::env::current_exe()?);
            workers.arg("bench-dispatch-workers");
            print_report(&bench_dispatch::run(&options, workers)?, args.json)
        }
        Command::BenchDispatchWorkers(args) => {
            let token = std::env::var("COEVO_BENCH_TOKEN").unwrap_or_default();
            let figures = bench_dispatch::fake_workers::run(
                &args.coordinator,
                &token,
                args.workers,
                args.slots,
            )?;
            println!("{}", serde_json::to_string(&figures)?);
            Ok(())
        }
    }
}

/// The error and its causes on one line, each said once.
fn said_once(e: &anyhow::Error) -> String {
    coevo_threads::error_line::said_once(e.chain().map(|c| c.to_string()))
}

/// `--log-format json`: every line on stderr is a JSON log event.
static JSON_LOGS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether stderr lines are JSON log events.
fn json_logs() -> bool {
    JSON_LOGS.load(std::sync::atomic::Ordering::Relaxed)
}

fn main() {
    let cli = Cli::parse();
    let json = cli.log_format == "json";
    // With JSON logs the progress lines are log events (info, target coevo::progress), shown
    // by default.
    let default_filter = if json {
        "warn,coevo::progress=info"
    } else {
        "warn"
    };
    let logs = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        // Colours only on a terminal: log files, containers and batch systems get plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter)),
        );
    if json {
        JSON_LOGS.store(true, std::sync::atomic::Ordering::Relaxed);
        logs.json().init();
    } else {
        logs.init();
    }
    if let Err(e) = run(cli) {
        // One line: the error and its causes.
        if json_logs() {
            tracing::error!("{}", said_once(&e));
        } else {
            eprintln!("error: {}", said_once(&e));
        }
        std::process::exit(1);
    }
}
