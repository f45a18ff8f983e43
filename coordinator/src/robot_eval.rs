//! `coevo eval`: simulate one robot on the task (or run its whole learning job) and report its
//! fitness, where it ended, the physical sanity figures and what it cost.

use crate::body_inspect::{InspectError, read_tree_within};
use crate::json_output::{finite_or_nan, json_text};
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
use serde::Serialize;
use std::fmt;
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

/// The sanity figures as `coevo eval` and `coevo bench` report them: the worst over every
/// step of the episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SanityReport {
    /// The largest distance between a joint's anchor as seen from its two links (m).
    pub max_joint_gap_m: f64,
    /// The deepest corner of a collider below the ground (m).
    pub max_penetration_m: f64,
    /// The fastest link (m/s).
    pub max_body_speed_mps: f64,
    /// The largest amount by which a hinge angle leaves its range (rad).
    pub max_range_excess_rad: f64,
}

impl From<&Sanity> for SanityReport {
    fn from(s: &Sanity) -> SanityReport {
        SanityReport {
            max_joint_gap_m: s.joint_gap,
            max_penetration_m: s.penetration,
            max_body_speed_mps: s.speed,
            max_range_excess_rad: s.range_excess,
        }
    }
}

/// What `coevo eval` reports: its JSON form (`--json`) is the serialised value, its text form
/// the [`Display`](fmt::Display).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum EvalReport {
    /// A brain drove the body: from a file or random, learned with `--learn`.
    Brain(BrainEvalReport),
    /// Servo targets drove the body open loop (`--targets`).
    OpenLoop(OpenLoopReport),
}

/// `coevo eval` of a brain (JSON keys in field order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BrainEvalReport {
    /// The fitness of the replayed (learned) weights, by the evaluation's rules (m).
    pub fitness: f64,
    /// The fitness of the brain before learning (the fitness without `--learn`).
    pub pre_fitness: f64,
    /// Whether the learning job ran (`--learn`).
    pub learned: bool,
    /// True when the replay's state became non-finite.
    pub invalid: bool,
    /// Where the core ended (m).
    pub final_position: [f64; 3],
    /// The replay's sanity figures.
    pub sanity: SanityReport,
    /// Simulations run (the learning job's, or 1; 0 for a body without hinges).
    pub simulations: u64,
    /// Physics steps taken by those simulations.
    pub steps: u64,
    /// CPU seconds of those simulations, the helper threads' included.
    pub cpu_seconds: f64,
    /// With `--learn`: the threads available to each RevDE batch (`null` without).
    pub threads: Option<usize>,
    /// The CPU seconds of the threads besides this one (included in `cpu_seconds`).
    pub helper_cpu_seconds: f64,
    /// The body's hinges.
    pub hinges: usize,
    /// The (learned) weight vector, in the body's brain layout's order.
    pub weights: Vec<f64>,
    /// With `--html`: the size of the replay page written (`null` without).
    pub html_bytes: Option<usize>,
}

/// `coevo eval --targets`: the body driven open loop (JSON keys in field order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OpenLoopReport {
    /// Always true: marks the open-loop form of the report.
    pub open_loop: bool,
    /// Rows of servo targets read (one per control step).
    pub target_rows: usize,
    /// The episode's fitness (m).
    pub fitness: f64,
    /// True when the state became non-finite.
    pub invalid: bool,
    /// Where the core ended (m).
    pub final_position: [f64; 3],
    /// The core's displacement in the floor plane from the first sample to the last (m).
    pub displacement: f64,
    /// That displacement's x and y (m).
    pub delta: [f64; 2],
    /// The episode's sanity figures.
    pub sanity: SanityReport,
    /// Simulations run: 1.
    pub simulations: u64,
    /// Physics steps taken.
    pub steps: u64,
    /// CPU seconds of the simulation.
    pub cpu_seconds: f64,
    /// The body's hinges.
    pub hinges: usize,
}

impl fmt::Display for EvalReport {
    /// The text form: fitness, where the robot ended, the sanity figures and the cost, one
    /// labelled line each.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (fitness, final_position, invalid, sanity, simulations, steps, cpu_seconds) = match self
        {
            EvalReport::Brain(r) => (
                r.fitness,
                &r.final_position,
                r.invalid,
                &r.sanity,
                r.simulations,
                r.steps,
                r.cpu_seconds,
            ),
            EvalReport::OpenLoop(r) => (
                r.fitness,
                &r.final_position,
                r.invalid,
                &r.sanity,
                r.simulations,
                r.steps,
                r.cpu_seconds,
            ),
        };
        writeln!(f, "fitness          {}", json_text(&fitness))?;
        if let EvalReport::Brain(r) = self
            && r.learned
        {
            writeln!(f, "pre-learning     {}", json_text(&r.pre_fitness))?;
        }
        writeln!(f, "final position   {} m", json_text(final_position))?;
        if let EvalReport::OpenLoop(r) = self
            && r.open_loop
        {
            writeln!(
                f,
                "displacement     {} m (open loop)",
                json_text(&r.displacement)
            )?;
        }
        writeln!(f, "invalid          {invalid}")?;
        writeln!(
            f,
            "sanity           joint gap {:.2e} m, penetration {:.2e} m, speed {:.3} m/s",
            finite_or_nan(sanity.max_joint_gap_m),
            finite_or_nan(sanity.max_penetration_m),
            finite_or_nan(sanity.max_body_speed_mps)
        )?;
        writeln!(f, "simulations      {simulations}")?;
        writeln!(f, "physics steps    {steps}")?;
        writeln!(f, "CPU seconds      {:.3}", finite_or_nan(cpu_seconds))
    }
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

/// `coevo eval --targets`: the body driven open loop.
fn run_open_loop(
    options: &EvalOptions,
    path: &Path,
    tree: &BodyTree,
    config: &EvalConfig,
) -> Result<OpenLoopReport, EvalCommandError> {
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
    Ok(OpenLoopReport {
        open_loop: true,
        target_rows: targets.len(),
        fitness: episode.fitness,
        invalid: episode.invalid,
        final_position: last,
        displacement: (last[0] - first[0]).hypot(last[1] - first[1]),
        delta: [last[0] - first[0], last[1] - first[1]],
        sanity: SanityReport::from(&episode.sanity.unwrap_or_default()),
        simulations: 1,
        steps: episode.steps,
        cpu_seconds,
        hinges: robot.hinges(),
    })
}

/// Runs `coevo eval`; returns its report.
pub fn run(options: &EvalOptions) -> Result<EvalReport, EvalCommandError> {
    let tree: BodyTree = read_tree_within(&options.tree, options.config.develop.max_modules)?;
    let brain = match &options.brain {
        Some(p) => read_brain(p)?,
        None => random_brain(options.seed),
    };
    let mut config = options.config.clone();
    // The module limit binds development only: any valid tree can be simulated.
    config.develop.max_modules = config.develop.max_modules.max(tree.module_count());
    config.validate().map_err(EvalError::Config)?;
    if let Some(path) = &options.targets {
        return run_open_loop(options, path, &tree, &config).map(EvalReport::OpenLoop);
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
    Ok(EvalReport::Brain(BrainEvalReport {
        fitness,
        pre_fitness,
        learned,
        invalid: episode.invalid,
        final_position: last,
        sanity: SanityReport::from(&episode.sanity.unwrap_or_default()),
        simulations,
        steps,
        cpu_seconds,
        threads: learned.then_some(thread_count),
        helper_cpu_seconds,
        hinges: robot.hinges(),
        weights,
        html_bytes,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(v: &serde_json::Value) -> Vec<&str> {
        v.as_object().unwrap().keys().map(String::as_str).collect()
    }

    #[test]
    fn the_reports_keep_their_json_keys_order_and_nulls() {
        let sanity = SanityReport {
            max_joint_gap_m: f64::NAN,
            ..SanityReport::default()
        };
        let brain = EvalReport::Brain(BrainEvalReport {
            fitness: 0.5,
            pre_fitness: 0.25,
            learned: false,
            invalid: false,
            final_position: [1.0, 2.0, 0.5],
            sanity,
            simulations: 1,
            steps: 240,
            cpu_seconds: 0.01,
            threads: None,
            helper_cpu_seconds: 0.0,
            hinges: 1,
            weights: vec![0.5],
            html_bytes: None,
        });
        let v = serde_json::to_value(&brain).unwrap();
        assert_eq!(
            keys(&v),
            [
                "fitness",
                "pre_fitness",
                "learned",
                "invalid",
                "final_position",
                "sanity",
                "simulations",
                "steps",
                "cpu_seconds",
                "threads",
                "helper_cpu_seconds",
                "hinges",
                "weights",
                "html_bytes"
            ]
        );
        assert!(v["threads"].is_null() && v["html_bytes"].is_null());
        assert!(v["sanity"]["max_joint_gap_m"].is_null(), "NaN is null");
        assert_eq!(
            brain.to_string(),
            "fitness          0.5\n\
             final position   [1.0,2.0,0.5] m\n\
             invalid          false\n\
             sanity           joint gap NaN m, penetration 0.00e0 m, speed 0.000 m/s\n\
             simulations      1\n\
             physics steps    240\n\
             CPU seconds      0.010\n"
        );
        let open = EvalReport::OpenLoop(OpenLoopReport {
            open_loop: true,
            target_rows: 3,
            fitness: 0.5,
            invalid: false,
            final_position: [1.0, 2.0, 0.5],
            displacement: 1.0,
            delta: [1.0, 0.0],
            sanity,
            simulations: 1,
            steps: 240,
            cpu_seconds: 0.01,
            hinges: 1,
        });
        let v = serde_json::to_value(&open).unwrap();
        assert_eq!(
            keys(&v),
            [
                "open_loop",
                "target_rows",
                "fitness",
                "invalid",
                "final_position",
                "displacement",
                "delta",
                "sanity",
                "simulations",
                "steps",
                "cpu_seconds",
                "hinges"
            ]
        );
        assert!(
            open.to_string()
                .contains("displacement     1.0 m (open loop)\n")
        );
    }
}
