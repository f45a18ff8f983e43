//! `coevo`: parses the command line, runs the library, prints the result or a one-line error.
//!
//! * [`args`]: the clap definition of every command, flag and help text;
//! * this file: each command's glue (settings from the flags, the library call, the printing).

use anyhow::{Context, Result};
use clap::Parser;
mod args;

use args::{BodyCommand, Cli, Command, ConfigArgs, ExecutionArgs, ExportCommand};
use coevo_coordinator::driver;
use coevo_coordinator::execution::{self, DispatchFile, ExecutionConfig, ExperimentSource};
use coevo_coordinator::progress::{Progress, ProgressMode};
use coevo_coordinator::{bench, body_inspect, json_output, robot_eval};
use coevo_experiment::config::{ConfigError, ExperimentConfig};
use coevo_experiment::study_plan;
use coevo_report::export;
use coevo_store::Store;
use std::io::Write;
use std::path::Path;

fn print_json(value: &serde_json::Value) -> Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", json_output::pretty(value))?;
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Body(body) => {
            let value = match body {
                BodyCommand::Measures { tree, limits } => {
                    body_inspect::measures(&tree, limits.max_modules as usize)?
                }
                BodyCommand::Ted { a, b } => body_inspect::ted(&a, &b)?,
                BodyCommand::Random {
                    query,
                    seed,
                    limits,
                } => body_inspect::random(query, seed, limits.max_modules as usize),
                BodyCommand::Draw { tree, out, caption } => {
                    let tree = body_inspect::read_tree(&tree)?;
                    coevo_report::body_drawing::write(&out, &tree, caption)?;
                    return Ok(());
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
                    print!(
                        "{}",
                        coevo_common::mjcf::to_mjcf(&tree, collision, &physics)?
                    );
                    return Ok(());
                }
                BodyCommand::Develop {
                    genome,
                    query,
                    limits,
                } => body_inspect::develop_file(&genome, query, limits.max_modules as usize)?,
            };
            print_json(&value)
        }
        Command::Eval(args) => {
            let report = robot_eval::run(&robot_eval::EvalOptions {
                tree: args.tree,
                brain: args.brain,
                seed: args.seed,
                learn: args.learn,
                threads: args
                    .threads
                    .map_or_else(coevo_coordinator::evaluator::available_threads, |n| {
                        n as usize
                    }),
                trajectory: args.trajectory,
                html: args.html,
                targets: args.targets,
                config: args.physics.to_config(),
            })?;
            if args.json {
                print_json(&report)
            } else {
                print_eval(&report);
                Ok(())
            }
        }
        Command::Status(args) => {
            let store = Store::open_read_only(&args.db)?;
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            let status = coevo_report::status::read(&store, now)?;
            if args.json {
                print_json(&status.to_json())
            } else {
                print!("{}", status.to_text());
                Ok(())
            }
        }
        Command::Run(args) => {
            let overrides = |c: &mut ExperimentConfig| {
                if let Some(q) = args.query {
                    c.query = q;
                }
                if let Some(s) = args.system {
                    c.system = s;
                }
                if let Some(b) = args.body {
                    c.body = b;
                }
            };
            experiment_command("run", &args.config, &args.execution, &args.db, |base| {
                let mut c = base;
                overrides(&mut c);
                c.validate()?;
                Ok(vec![(0, c)])
            })
        }
        Command::Study(args) => {
            let runs = args.runs;
            experiment_command("study", &args.config, &args.execution, &args.db, |base| {
                let seed = base.seed;
                Ok(study_plan(&base, runs, seed))
            })
        }
        Command::Export(ExportCommand::Individuals { db, format }) => {
            let store = Store::open_for_reading(&db)?;
            let mut out = std::io::BufWriter::new(std::io::stdout().lock());
            export::individuals(&store, format, &mut out)?;
            Ok(())
        }
        Command::Export(ExportCommand::Populations { db }) => {
            let store = Store::open_for_reading(&db)?;
            let mut out = std::io::BufWriter::new(std::io::stdout().lock());
            export::populations(&store, &mut out)?;
            Ok(())
        }
        Command::Report {
            db,
            out,
            efficiency_threshold,
            best,
            fidelity_sample,
            fidelity_runs,
            fidelity_top,
            fidelity_reference_error_robots,
            fidelity_reference,
        } => {
            let sample = match (fidelity_sample.as_str(), fidelity_top) {
                ("top", top) => Some(coevo_report::fidelity::Sample::Top(top.unwrap_or(5))),
                (_, Some(_)) => anyhow::bail!(
                    "--fidelity-top applies to --fidelity-sample top (the default sample is final)"
                ),
                ("none", None) => None,
                _ => Some(coevo_report::fidelity::Sample::Final),
            };
            let fidelity = sample.map(|sample| coevo_report::fidelity::FidelityPlan {
                sample,
                runs_per_condition: fidelity_runs,
                reference: fidelity_reference.to_reference(),
                reference_error_robots: fidelity_reference_error_robots,
            });
            let store = Store::open_for_reading(&db)?;
            let written = coevo_report::report::write(
                &store,
                &out,
                &coevo_report::report::analysis::Options {
                    efficiency_threshold,
                    best,
                    fidelity,
                },
            )?;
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
        Command::Fidelity {
            db,
            run,
            sample,
            top,
            reference_error_robots,
            threads,
            reference,
            json,
        } => {
            let report = coevo_report::fidelity::run(&coevo_report::fidelity::FidelityOptions {
                db,
                run,
                sample: match (sample.as_str(), top) {
                    ("top", top) => coevo_report::fidelity::Sample::Top(top.unwrap_or(10)),
                    (_, None) => coevo_report::fidelity::Sample::Final,
                    (_, Some(_)) => {
                        anyhow::bail!("--top applies to --sample top (the default sample is final)")
                    }
                },
                reference: reference.to_reference(),
                reference_error_robots,
                threads: threads
                    .map_or_else(coevo_coordinator::evaluator::available_threads, |n| {
                        n as usize
                    }),
            })?;
            if json {
                print_json(&report.json())
            } else {
                print!("{}", report.table());
                Ok(())
            }
        }
        Command::Replay {
            db,
            run,
            individual,
            trajectory,
            mjcf,
            targets,
            html,
        } => print_json(&coevo_report::replay::run(
            &coevo_report::replay::ReplayOptions {
                db,
                run,
                individual,
                trajectory,
                mjcf,
                targets,
                html,
            },
        )?),
        Command::BenchDispatch {
            workers,
            slots,
            jobs,
            heartbeat_interval_ms,
            json,
        } => {
            use coevo_coordinator::bench_dispatch::{self, BenchDispatchOptions};
            let dispatch = coevo_coordinator::dispatch::DispatchConfig::with_heartbeat(
                std::time::Duration::from_millis(heartbeat_interval_ms),
            );
            dispatch.validate().map_err(anyhow::Error::msg)?;
            let mut workers_command = std::process::Command::new(std::env::current_exe()?);
            workers_command.arg("bench-dispatch-workers");
            let report = bench_dispatch::run(
                &BenchDispatchOptions {
                    workers,
                    slots,
                    jobs,
                    dispatch,
                },
                workers_command,
            )?;
            if json {
                print_json(&report)
            } else {
                let f = |k: &str| report[k].as_f64().unwrap_or(f64::NAN);
                println!(
                    "{} jobs through {} workers x {} slots in {:.2} s: {:.0} jobs/s (checking a result against its job: {:.0} us); lease latency p50 {:.2} ms, p99 {:.2} ms; {:.0} heartbeats/s; coordinator memory {:.0} MB before the batch, peak {:.0} MB",
                    report["jobs"],
                    report["workers_connected"],
                    slots,
                    f("seconds"),
                    f("jobs_per_second"),
                    f("check_result_us_per_job"),
                    f("lease_latency_p50_ms"),
                    f("lease_latency_p99_ms"),
                    f("heartbeats_per_second"),
                    f("rss_before_batch_mb"),
                    f("peak_rss_mb")
                );
                Ok(())
            }
        }
        Command::BenchDispatchWorkers {
            coordinator,
            workers,
            slots,
        } => {
            let token = std::env::var("COEVO_BENCH_TOKEN").unwrap_or_default();
            let line = coevo_coordinator::bench_dispatch::fake_workers::run(
                &coordinator,
                &token,
                workers,
                slots,
            )?;
            println!("{line}");
            Ok(())
        }
        Command::Bench(args) => {
            let report = bench::run(&bench::BenchOptions {
                robots: args.robots,
                runs: args.runs,
                learning_job: !args.no_learning_job,
                evolved: !args.no_evolved,
                config: args.physics.to_config(),
            })?;
            if args.json {
                print_json(&report)
            } else {
                print_bench(&report);
                Ok(())
            }
        }
    }
}

/// Sets up the experiment, runs it until done or the first SIGTERM/SIGINT, says how it ended.
fn experiment_command(
    command: &str,
    config: &ConfigArgs,
    execution: &ExecutionArgs,
    db: &Path,
    plan: impl FnOnce(ExperimentConfig) -> Result<Vec<(u32, ExperimentConfig)>, ConfigError>,
) -> Result<()> {
    let mut flags = execution.flags();
    let mut keys = None;
    if let Some(path) = &config.config {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let (dispatch, rest) =
            DispatchFile::split(&text).with_context(|| format!("{}", path.display()))?;
        dispatch.fill(&mut flags);
        keys = rest;
    }
    let settings = ExecutionConfig::try_from(&flags)?;
    let source = ExperimentSource {
        preset: config.preset,
        keys,
        seed: config.seed,
    };
    let store =
        execution::open_experiment(&source, execution.resume, db, settings.journal_mode, plan)
            .with_context(|| match &config.config {
                Some(p) => p.display().to_string(),
                None => db.display().to_string(),
            })?;
    let (total, stored) = driver::job_counts(&store)?;
    let json_logs = JSON_LOGS.load(std::sync::atomic::Ordering::Relaxed);
    let mode = match ProgressMode::detect(execution.quiet) {
        ProgressMode::Quiet => ProgressMode::Quiet,
        _ if json_logs => ProgressMode::Events,
        other => other,
    };
    let mut progress = Progress::new(mode, total, stored);
    tracing::info!(db = %db.display(), threads = settings.local_threads, total, stored, "starting");
    let executed = execution::run(
        &settings,
        &store,
        &mut progress,
        coevo_threads::eval_fn::science(settings.local_threads),
        first_signal_then_exit_on_second(),
    )?;
    let summary = &executed.summary;
    drop(store);
    if summary.interrupted {
        let mut resume = format!("coevo {command} --resume --db {}", db.display());
        if let Some(listen) = &execution.listen {
            resume.push_str(&format!(" --listen {listen}"));
        }
        let text = format!(
            "stopped: {} individuals stored by this session ({} failed; {} of them in flight at the stop, {} abandoned past the drain timeout), the database is closed and consistent; continue with: {resume} (plus your other flags)",
            summary.evaluated, summary.failed, summary.drained, summary.abandoned
        );
        if json_logs {
            tracing::warn!(resume = %resume, "{text}");
        } else {
            eprintln!("{text}");
        }
        if execution.exit_code_on_stop != 0 {
            std::process::exit(i32::from(execution.exit_code_on_stop));
        }
        return Ok(());
    }
    if !execution.quiet {
        println!(
            "done: {} run(s), {} individuals evaluated now ({} stored before, {} failed), {} simulations; results in {}",
            summary.runs,
            summary.evaluated,
            stored,
            summary.failed,
            summary.simulations,
            db.display()
        );
        println!(
            "wall time {:.1} s, of which {:.3} s ({:.2}%) outside evaluation (candidates, storage, selection, progress)",
            summary.wall_seconds,
            summary.overhead_seconds,
            100.0 * summary.overhead_seconds / summary.wall_seconds.max(1e-9)
        );
        println!(
            "export them with: coevo export individuals --db {} --format csv",
            db.display()
        );
    }
    Ok(())
}

/// Resolves on the first SIGTERM or SIGINT; the second exits the process at once (status
/// 130). Every stored row is complete either way: rows are written in transactions.
async fn first_signal_then_exit_on_second() {
    coevo_coordinator::shutdown::signal().await;
    tokio::spawn(async {
        coevo_coordinator::shutdown::signal().await;
        let text =
            "second signal: exiting now (every stored row is complete; continue with --resume)";
        if JSON_LOGS.load(std::sync::atomic::Ordering::Relaxed) {
            tracing::warn!("{text}");
        } else {
            eprintln!("{text}");
        }
        std::process::exit(130);
    });
}

fn print_eval(r: &serde_json::Value) {
    let s = &r["sanity"];
    println!("fitness          {}", r["fitness"]);
    if r["learned"] == true {
        println!("pre-learning     {}", r["pre_fitness"]);
    }
    println!("final position   {} m", r["final_position"]);
    if r["open_loop"] == true {
        println!("displacement     {} m (open loop)", r["displacement"]);
    }
    println!("invalid          {}", r["invalid"]);
    println!(
        "sanity           joint gap {:.2e} m, penetration {:.2e} m, speed {:.3} m/s",
        s["max_joint_gap_m"].as_f64().unwrap_or(f64::NAN),
        s["max_penetration_m"].as_f64().unwrap_or(f64::NAN),
        s["max_body_speed_mps"].as_f64().unwrap_or(f64::NAN)
    );
    println!("simulations      {}", r["simulations"]);
    println!("physics steps    {}", r["steps"]);
    println!(
        "CPU seconds      {:.3}",
        r["cpu_seconds"].as_f64().unwrap_or(f64::NAN)
    );
}

fn print_bench(r: &serde_json::Value) {
    println!(
        "{:<10} {:>4} {:>6} {:>10} {:>10} {:>9} {:>10} {:>10} {:>8}",
        "robot", "hng", "model", "cpu s/run", "realtime", "us/step", "gap mm", "pen mm", "v m/s"
    );
    for b in r["bodies"].as_array().into_iter().flatten() {
        let s = &b["sanity"];
        let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        println!(
            "{:<10} {:>4} {:>6} {:>10.4} {:>9.0}x {:>9.1} {:>10.4} {:>10.3} {:>8.3}",
            b["robot"].as_str().unwrap_or("?"),
            b["hinges"].as_u64().unwrap_or(0),
            b["collision_shapes"].as_str().unwrap_or("?"),
            f(&b["cpu_seconds_median"]),
            f(&b["realtime_factor_median"]),
            f(&b["us_per_step_median"]),
            f(&s["max_joint_gap_m"]) * 1e3,
            f(&s["max_penetration_m"]) * 1e3,
            f(&s["max_body_speed_mps"]),
        );
    }
    let l = &r["learning_job"];
    if !l.is_null() {
        println!(
            "learning job ({}): {} simulations in {:.2} CPU s, {:.0}x real time",
            l["robot"].as_str().unwrap_or("?"),
            l["simulations"],
            l["cpu_seconds"].as_f64().unwrap_or(f64::NAN),
            l["realtime_factor"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let e = &r["evolved"];
    if !e.is_null() {
        let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        println!(
            "evolved set ({} bodies of a study's final populations): median {:.0}x real time",
            e["bodies"].as_array().map_or(0, Vec::len),
            f(&e["realtime_factor_median"])
        );
        println!(
            "{:>6} {:>6} {:>10} {:>14} {:>7}",
            "hinges", "bodies", "realtime", "cpu s/episode", "share"
        );
        for h in e["per_hinges"].as_array().into_iter().flatten() {
            println!(
                "{:>6} {:>6} {:>9.0}x {:>14.3} {:>6.1}%",
                h["hinges"].as_u64().unwrap_or(0),
                h["bodies"].as_u64().unwrap_or(0),
                f(&h["realtime_factor_median"]),
                f(&h["cpu_seconds_per_paper_episode"]),
                100.0 * f(&h["share_of_evaluations"])
            );
        }
        let p = &r["paper_run"];
        println!(
            "projected paper run: {} robots x {} simulations x {} s = {:.1} CPU hours (one core)",
            p["robots"],
            p["simulations_per_robot"],
            p["sim_seconds"],
            f(&r["paper_run_core_hours"])
        );
        if p["paper_settings"] != serde_json::Value::Bool(true) {
            println!(
                "  (timed with this bench's settings, not the paper's: {})",
                p["timed_with"]
            );
        }
    }
}

/// `--log-format json`: every line on stderr is a JSON log event.
static JSON_LOGS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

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
        if JSON_LOGS.load(std::sync::atomic::Ordering::Relaxed) {
            tracing::error!("{e:#}");
        } else {
            eprintln!("error: {e:#}");
        }
        std::process::exit(1);
    }
}
