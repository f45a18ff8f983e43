//! `coevo eval`: simulate one robot on the task (or run its whole learning job) and report its
//! fitness, where it ended, the physical sanity figures and what it cost.

use crate::body_inspect::{InspectError, read_tree};
use crate::robots::random_brain;
use coevo_common::body::BodyTree;
use coevo_common::config::EvalConfig;
use coevo_common::evaluate::{EvalError, evaluate_tree_with};
use coevo_common::genotype::brain::{BrainGenotype, LayoutError};
use coevo_common::rng::{Purpose, Seed, StreamId, derive_seed};
use coevo_common::scene::Sanity;
use coevo_common::simulate::{Episode, Probe, Robot, resimulate, simulate, simulate_open_loop};
use coevo_threads::spare_threads::SpareThreads;
use coevo_threads::thread_cpu_seconds;
use serde_json::{Value, json};

use std::path::{Path, PathBuf};

/// Why `coevo eval` failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalCommandError {
    /// The tree or brain file is unreadable or invalid.
    #[error(transparent)]
    Input(#[from] InspectError),
    /// The evaluation refused the robot.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The body cannot be laid out.
    #[error(transparent)]
    Layout(#[from] LayoutError),
    /// The replay page could not be made.
    #[error(transparent)]
    Page(#[from] coevo_report::replay_page::PageError),
    /// The trajectory file could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// The body.
    pub tree: PathBuf,
    /// A brain genotype file; without one, a random brain from `seed`.
    pub brain: Option<PathBuf>,
    /// Seeds the random brain and the learner.
    pub seed: u64,
    /// Run the full RevDE job.
    pub learn: bool,
    /// With `learn`: threads available to each RevDE batch's episodes (same bits for any
    /// number).
    pub threads: usize,
    /// Write the 5 Hz samples here.
    pub trajectory: Option<PathBuf>,
    /// Write the 3-D replay page here.
    pub html: Option<PathBuf>,
    /// Drive the body open loop with the servo targets of this CSV instead of a brain.
    pub targets: Option<PathBuf>,
    /// The evaluation parameters.
    pub config: EvalConfig,
}

/// Reads a brain genotype file.
pub fn read_brain(path: &Path) -> Result<BrainGenotype, InspectError> {
    let text = std::fs::read_to_string(path).map_err(|source| InspectError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| InspectError::Invalid {
        path: path.to_path_buf(),
        message: format!("not a valid brain genotype: {e}"),
    })
}

/// The sanity figures as the JSON object of `coevo eval` and `coevo bench`.
pub fn sanity_json(s: &Sanity) -> Value {
    json!({
        "max_joint_gap_m": s.joint_gap,
        "max_penetration_m": s.penetration,
        "max_body_speed_mps": s.speed,
        "max_range_excess_rad": s.range_excess,
    })
}

/// Writes samples as CSV: t, x, y, z, yaw.
pub fn write_trajectory(path: &Path, episode: &Episode) -> Result<(), EvalCommandError> {
    coevo_report::replay::write_trajectory(path, episode).map_err(|source| {
        EvalCommandError::Write {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// Reads a servo-target CSV as `coevo replay --targets` writes it: `#` lines are comments,
/// then a header `t,hinge0,...`, then one row per control step (its time, then each hinge's
/// target in rad, brain order). Every row must have `hinges` finite targets.
pub fn read_targets(path: &Path, hinges: usize) -> Result<Vec<Vec<f64>>, InspectError> {
    let invalid = |message: String| InspectError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|source| InspectError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let Some((_, header)) = lines.next() else {
        return Err(invalid("no header line (t,hinge0,...)".into()));
    };
    let columns = header.split(',').count();
    if columns != hinges + 1 {
        return Err(invalid(format!(
            "the header has {} hinge column(s), the body has {hinges} hinge(s)",
            columns.saturating_sub(1)
        )));
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        let values: Result<Vec<f64>, _> = line.split(',').skip(1).map(str::parse::<f64>).collect();
        match values {
            Ok(v) if v.len() == hinges && v.iter().all(|x| x.is_finite()) => rows.push(v),
            _ => {
                return Err(invalid(format!(
                    "line {}: expected a time and {hinges} finite target(s)",
                    i + 1
                )));
            }
        }
    }
    if rows.is_empty() {
        return Err(invalid("no target rows".into()));
    }
    Ok(rows)
}

/// `coevo eval --targets`: the body driven open loop; returns the JSON report.
fn run_open_loop(
    options: &EvalOptions,
    path: &Path,
    tree: &BodyTree,
    config: &EvalConfig,
) -> Result<Value, EvalCommandError> {
    let robot = Robot::new(tree, config)?;
    let targets = read_targets(path, robot.hinges())?;
    let probe = Probe {
        sanity: true,
        ..Probe::default()
    };
    let start = thread_cpu_seconds();
    let episode = simulate_open_loop(&robot, &targets, config, probe);
    let cpu_seconds = thread_cpu_seconds() - start;
    if let Some(p) = &options.trajectory {
        write_trajectory(p, &episode)?;
    }
    let first = episode.samples.first().map_or([0.0; 3], |s| s.position);
    let last = episode.samples.last().map_or([0.0; 3], |s| s.position);
    Ok(json!({
        "open_loop": true,
        "target_rows": targets.len(),
        "fitness": episode.fitness,
        "invalid": episode.invalid,
        "final_position": last,
        "displacement": (last[0] - first[0]).hypot(last[1] - first[1]),
        "delta": [last[0] - first[0], last[1] - first[1]],
        "sanity": sanity_json(&episode.sanity.unwrap_or_default()),
        "simulations": 1,
        "steps": episode.steps,
        "cpu_seconds": cpu_seconds,
        "hinges": robot.hinges(),
    }))
}

/// Runs `coevo eval`; returns the JSON report.
pub fn run(options: &EvalOptions) -> Result<Value, EvalCommandError> {
    let tree: BodyTree = read_tree(&options.tree)?;
    let brain = match &options.brain {
        Some(p) => read_brain(p)?,
        None => random_brain(options.seed),
    };
    let mut config = options.config.clone();
    // The module limit binds development only: any valid tree can be simulated.
    config.develop.max_modules = config.develop.max_modules.max(tree.module_count());
    config.validate().map_err(EvalError::Config)?;
    if let Some(path) = &options.targets {
        return run_open_loop(options, path, &tree, &config);
    }
    let robot = Robot::new(&tree, &config)?;

    let thread_count = options.threads.max(1);
    let start = thread_cpu_seconds();
    let (weights, pre_fitness, simulations, steps, helper_cpu_seconds) = if options.learn {
        let learn_seed = derive_seed(
            Seed(options.seed),
            StreamId {
                purpose: Purpose::Learning,
                generation: 0,
                individual: 0,
            },
        );
        // The learning job's batches run on this thread and the pool's others, whose CPU time
        // is added to the cost.
        let threads = SpareThreads::new(thread_count).job();
        let r = evaluate_tree_with(&tree, &brain, &config, learn_seed, true, &threads)?;
        (
            r.learned_weights,
            r.pre_fitness,
            r.simulations,
            r.physics_steps,
            threads.helper_cpu_seconds(),
        )
    } else {
        let w = robot.brain.extract(&brain);
        let e = simulate(&robot, &w, &config, Probe::default());
        let f = e.fitness;
        (w, f, u64::from(robot.hinges() > 0), e.steps, 0.0)
    };
    let learned = options.learn;
    let cpu_seconds = thread_cpu_seconds() - start + helper_cpu_seconds;
    // Replay the (learned) weights with the sanity probe on, outside the timing, by the
    // evaluation's rules (a body without hinges has fitness 0: docs/science.md section 4); such
    // a body is simulated standing still only for its trajectory and sanity figures.
    let probe = Probe {
        sanity: true,
        ..Probe::default()
    };
    let again = resimulate(&tree, &weights, &config, probe)?;
    let fitness = again.fitness;
    let episode = match again.episode {
        Some(e) => e,
        None => simulate(&robot, &weights, &config, probe),
    };
    if let Some(path) = &options.trajectory {
        write_trajectory(path, &episode)?;
    }
    let html_bytes = match &options.html {
        Some(path) => {
            let title = format!(
                "{}, {} brain, fitness {fitness:.3} m",
                options.tree.display(),
                if learned { "learned" } else { "random" }
            );
            Some(coevo_report::replay_page::write_page(
                path, &tree, &weights, &config, &title,
            )?)
        }
        None => None,
    };
    let last = episode.samples.last().map_or([0.0; 3], |s| s.position);
    Ok(json!({
        "fitness": fitness,
        "pre_fitness": pre_fitness,
        "learned": learned,
        "invalid": episode.invalid,
        "final_position": last,
        "sanity": sanity_json(&episode.sanity.unwrap_or_default()),
        "simulations": simulations,
        "steps": steps,
        "cpu_seconds": cpu_seconds,
        // With --learn: the threads available to each batch, and the CPU seconds of those
        // besides this one (included in cpu_seconds).
        "threads": learned.then_some(thread_count),
        "helper_cpu_seconds": helper_cpu_seconds,
        "hinges": robot.hinges(),
        "weights": weights,
        "html_bytes": html_bytes,
    }))
}
