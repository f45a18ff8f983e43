//! `coevo run` and `coevo study`: the configuration from the preset, the TOML file and the
//! flags; the database (new, or resumed); the run on this machine's threads and remote
//! workers until done or the first SIGTERM/SIGINT (the second exits at once); and a few lines
//! saying how it ended and how to go on.

use crate::args::{ConfigArgs, ExecutionArgs, RunArgs, StudyArgs};
use anyhow::{Context, Result};
use coevo_coordinator::driver;
use coevo_coordinator::execution::{self, DispatchFile, ExecutionConfig, ExperimentSource};
use coevo_coordinator::progress::{Progress, ProgressMode};
use coevo_experiment::config::{ConfigError, ExperimentConfig};
use coevo_experiment::study_plan;
use std::path::Path;

/// `coevo run`: one experiment, the flags laid over its configuration.
pub fn run(args: &RunArgs) -> Result<()> {
    experiment("run", &args.config, &args.execution, &args.db, |mut c| {
        if let Some(q) = args.query {
            c.query = q;
        }
        if let Some(s) = args.system {
            c.system = s;
        }
        if let Some(b) = args.body {
            c.body = b;
        }
        c.validate()?;
        Ok(vec![(0, c)])
    })
}

/// `coevo study`: the paper's design, `--runs` repetitions of each condition.
pub fn study(args: &StudyArgs) -> Result<()> {
    let runs = args.runs;
    experiment("study", &args.config, &args.execution, &args.db, |base| {
        let seed = base.seed;
        Ok(study_plan(&base, runs, seed))
    })
}

/// Sets up the experiment, runs it until done or the first SIGTERM/SIGINT, says how it ended.
fn experiment(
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
    let mode = match ProgressMode::detect(execution.quiet) {
        ProgressMode::Quiet => ProgressMode::Quiet,
        _ if crate::json_logs() => ProgressMode::Events,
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
        if crate::json_logs() {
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
        if crate::json_logs() {
            tracing::warn!("{text}");
        } else {
            eprintln!("{text}");
        }
        std::process::exit(130);
    });
}
