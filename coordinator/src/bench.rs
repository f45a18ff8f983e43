//! `coevo bench`: how fast one robot is simulated (simulated seconds per CPU second), with its
//! sanity figures, for the reference "+" robots and a few developed bodies, and what one full
//! 280-simulation learning job costs.

use crate::evaluator::thread_cpu_seconds;
use crate::robot_eval::sanity_json;
use crate::robots::{by_name, random_brain};
use coevo_common::config::EvalConfig;
use coevo_common::evaluate::evaluate_tree;
use coevo_common::genotype::brain::LayoutError;
use coevo_common::simulate::{Probe, Robot, resimulate};
use serde_json::{Value, json};

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Robot names (see [`crate::robots::by_name`]); the first is the headline robot.
    pub robots: Vec<String>,
    /// Timed simulations per robot.
    pub runs: usize,
    /// Also time one full learning job of the first robot.
    pub learning_job: bool,
    /// The evaluation parameters.
    pub config: EvalConfig,
}

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// An unknown robot name.
    #[error("unknown robot `{0}` (expected plus10, plus8 or random-N)")]
    UnknownRobot(String),
    /// A robot cannot be laid out.
    #[error(transparent)]
    Layout(#[from] LayoutError),
    /// The configuration is out of range.
    #[error("invalid config: {0}")]
    Config(String),
}

/// Runs the benchmark; returns the JSON report.
pub fn run(options: &BenchOptions) -> Result<Value, BenchError> {
    let config = &options.config;
    let sim_seconds = config.task.sim_seconds;
    let mut bodies = Vec::new();
    for name in &options.robots {
        let tree = by_name(name).ok_or_else(|| BenchError::UnknownRobot(name.clone()))?;
        let mut c = config.clone();
        c.develop.max_modules = c.develop.max_modules.max(tree.module_count());
        c.validate().map_err(BenchError::Config)?;
        let robot = Robot::new(&tree, &c)?;
        let weights = robot.brain.extract(&random_brain(1));
        // Through `resimulate`, the one way every command simulates a robot again (the same
        // rules as the evaluation: a body without hinges is not simulated and has fitness 0).
        let probed = resimulate(
            &tree,
            &weights,
            &c,
            Probe {
                sanity: true,
                ..Probe::default()
            },
        )?;
        let Some(probed_episode) = probed.episode else {
            bodies.push(json!({
                "robot": name,
                "modules": tree.module_count(),
                "hinges": 0,
                "fitness": probed.fitness,
                "note": "no hinges: never simulated (fitness 0 by the evaluation's rules)",
            }));
            continue;
        };
        let mut cpu = Vec::new();
        let mut steps = 0;
        for _ in 0..options.runs.max(1) {
            let start = thread_cpu_seconds();
            let e = resimulate(&tree, &weights, &c, Probe::default())?;
            cpu.push(thread_cpu_seconds() - start);
            steps = e.episode.map_or(0, |e| e.steps);
        }
        let cpu_median = crate::report::stats::median(&cpu).unwrap_or(0.0);
        bodies.push(json!({
            "robot": name,
            "modules": tree.module_count(),
            "hinges": robot.hinges(),
            "sim_seconds": sim_seconds,
            "physics_hz": c.physics.physics_hz,
            "solver_iterations": c.physics.solver_iterations,
            "pgs_iterations": c.physics.pgs_iterations,
            "collision_shapes": c.physics.collision_shapes.name(),
            "runs": options.runs.max(1),
            "steps": steps,
            "cpu_seconds_median": cpu_median,
            "realtime_factor_median": sim_seconds / cpu_median,
            "us_per_step_median": cpu_median / steps.max(1) as f64 * 1e6,
            "fitness": probed.fitness,
            "invalid": probed_episode.invalid,
            "sanity": sanity_json(&probed_episode.sanity.unwrap_or_default()),
        }));
    }
    let mut report = bodies.first().cloned().unwrap_or_else(|| json!({}));
    if options.learning_job
        && let Some(name) = options.robots.first()
    {
        let tree = by_name(name).ok_or_else(|| BenchError::UnknownRobot(name.clone()))?;
        let start = thread_cpu_seconds();
        let r = evaluate_tree(&tree, &random_brain(1), config, 1, true)
            .map_err(|e| BenchError::Config(e.to_string()))?;
        let cpu = thread_cpu_seconds() - start;
        let simulated = r.simulations as f64 * sim_seconds;
        report["learning_job"] = json!({
            "robot": name,
            "simulations": r.simulations,
            "steps": r.physics_steps,
            "cpu_seconds": cpu,
            "realtime_factor": simulated / cpu,
            "us_per_step": cpu / r.physics_steps.max(1) as f64 * 1e6,
            "pre_fitness": r.pre_fitness,
            "post_fitness": r.post_fitness,
        });
    }
    report["bodies"] = Value::Array(bodies);
    Ok(report)
}
