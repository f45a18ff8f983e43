//! `coevo bench`: how fast one robot is simulated (simulated seconds per CPU second), with its
//! sanity figures, for the reference "+" robots and a few developed bodies, and what one full
//! 280-simulation learning job costs; then what a study pays: the `evolved` set, bodies taken
//! from the final populations of a real study (`data/evolved-bodies.json`, made by
//! `tools/evolved_bodies.py`; `data/README.md` says from what), timed the same way, with the
//! cost per hinge count and, from the hinge distribution of everything that study's evolving
//! runs evaluated, the projected CPU hours of one `paper`-preset run.

use crate::robot_eval::sanity_json;
use crate::robots::{by_name, random_brain};
use coevo_common::body::BodyTree;
use coevo_common::config::EvalConfig;
use coevo_common::evaluate::evaluate_tree;
use coevo_common::genotype::brain::LayoutError;
use coevo_common::simulate::{Probe, Robot, resimulate};
use coevo_threads::thread_cpu_seconds;
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// The evolved set, embedded (see `data/README.md`).
pub const EVOLVED_BODIES: &str = include_str!("../data/evolved-bodies.json");

/// The evolved set: its bodies (name, hinges, tree) and the hinge distribution of every
/// individual the study's evolving runs evaluated.
#[derive(Debug, Clone)]
pub struct EvolvedSet {
    /// Name, hinge count and tree of each body.
    pub bodies: Vec<(String, usize, BodyTree)>,
    /// Individuals evaluated, by hinge count.
    pub hinge_distribution: BTreeMap<usize, u64>,
}

impl EvolvedSet {
    /// The embedded set.
    pub fn embedded() -> Result<EvolvedSet, BenchError> {
        EvolvedSet::parse(EVOLVED_BODIES)
    }

    /// A set from its JSON (the form `tools/evolved_bodies.py` writes).
    pub fn parse(text: &str) -> Result<EvolvedSet, BenchError> {
        let bad = |what: String| BenchError::EvolvedSet(what);
        let v: Value = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let mut bodies = Vec::new();
        for b in v["bodies"]
            .as_array()
            .ok_or_else(|| bad("no `bodies` list".into()))?
        {
            let name = b["name"]
                .as_str()
                .ok_or_else(|| bad("a body without a name".into()))?;
            let tree = BodyTree::from_json(&b["tree"]).map_err(|e| bad(format!("{name}: {e}")))?;
            // Its hinges as the brain lays them out (a body that cannot be laid out is refused).
            let hinges = coevo_common::genotype::brain::BrainLayout::of(&tree)
                .map_err(|e| bad(format!("{name}: {e}")))?
                .hinges()
                .len();
            if b["hinges"].as_u64() != Some(hinges as u64) {
                return Err(bad(format!(
                    "{name}: says {} hinges, its tree has {hinges}",
                    b["hinges"]
                )));
            }
            bodies.push((name.to_string(), hinges, tree));
        }
        let mut hinge_distribution = BTreeMap::new();
        for (h, n) in v["hinge_distribution"]
            .as_object()
            .ok_or_else(|| bad("no `hinge_distribution`".into()))?
        {
            let h: usize = h.parse().map_err(|_| bad(format!("hinge count `{h}`")))?;
            let n = n
                .as_u64()
                .ok_or_else(|| bad(format!("count of {h} hinges")))?;
            hinge_distribution.insert(h, n);
        }
        if bodies.is_empty() || hinge_distribution.values().sum::<u64>() == 0 {
            return Err(bad("no bodies or an empty hinge distribution".into()));
        }
        Ok(EvolvedSet {
            bodies,
            hinge_distribution,
        })
    }
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Robot names (see [`crate::robots::by_name`]); the first is the headline robot.
    pub robots: Vec<String>,
    /// Timed simulations per robot.
    pub runs: usize,
    /// Also time one full learning job of the first robot.
    pub learning_job: bool,
    /// Also time the evolved set (and project a paper run's cost from it).
    pub evolved: bool,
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
    /// The evolved set does not parse.
    #[error("the evolved set (data/evolved-bodies.json): {0}")]
    EvolvedSet(String),
}

/// Times `tree` (named `name`) with fixed random CPG weights: `runs` simulations, their median
/// CPU time, and the sanity figures of one more.
fn time_body(
    name: &str,
    tree: &BodyTree,
    config: &EvalConfig,
    runs: usize,
) -> Result<Value, BenchError> {
    let sim_seconds = config.task.sim_seconds;
    let mut c = config.clone();
    c.develop.max_modules = c.develop.max_modules.max(tree.module_count());
    c.validate().map_err(BenchError::Config)?;
    let robot = Robot::new(tree, &c)?;
    let weights = robot.brain.extract(&random_brain(1));
    // Through `resimulate`, the one way every command simulates a robot again (the same
    // rules as the evaluation: a body without hinges is not simulated and has fitness 0).
    let probed = resimulate(
        tree,
        &weights,
        &c,
        Probe {
            sanity: true,
            ..Probe::default()
        },
    )?;
    let Some(probed_episode) = probed.episode else {
        return Ok(json!({
            "robot": name,
            "modules": tree.module_count(),
            "hinges": 0,
            "fitness": probed.fitness,
            "note": "no hinges: never simulated (fitness 0 by the evaluation's rules)",
        }));
    };
    let mut cpu = Vec::new();
    let mut steps = 0;
    for _ in 0..runs.max(1) {
        let start = thread_cpu_seconds();
        let e = resimulate(tree, &weights, &c, Probe::default())?;
        cpu.push(thread_cpu_seconds() - start);
        steps = e.episode.map_or(0, |e| e.steps);
    }
    let cpu_median = coevo_report::stats::median(&cpu).unwrap_or(0.0);
    Ok(json!({
        "robot": name,
        "modules": tree.module_count(),
        "hinges": robot.hinges(),
        "sim_seconds": sim_seconds,
        "physics_hz": c.physics.physics_hz,
        "solver_iterations": c.physics.solver_iterations,
        "pgs_iterations": c.physics.pgs_iterations,
        "contact_prediction_m": c.physics.contact_prediction_m,
        "collision_shapes": c.physics.collision_shapes.name(),
        "runs": runs.max(1),
        "steps": steps,
        "cpu_seconds_median": cpu_median,
        "realtime_factor_median": sim_seconds / cpu_median,
        "us_per_step_median": cpu_median / steps.max(1) as f64 * 1e6,
        "fitness": probed.fitness,
        "invalid": probed_episode.invalid,
        "sanity": sanity_json(&probed_episode.sanity.unwrap_or_default()),
    }))
}

/// The evolved set timed, per hinge count, and the projected CPU hours of one `paper` run
/// (under the physics it was timed with: `paper_run.paper_settings` says whether those are the
/// paper's):
/// its robots (population + offspring x (generations - 1)) x its simulations per robot x its
/// episode length, each simulated second costing 1 / (the median real-time factor of the set's
/// bodies with that many hinges) CPU seconds, weighted by the study's hinge distribution (a
/// body without hinges costs nothing; a hinge count the set lacks takes the nearest one it
/// has, the larger on a tie).
fn evolved(set: &EvolvedSet, config: &EvalConfig, runs: usize) -> Result<Value, BenchError> {
    let mut bodies = Vec::new();
    let mut by_hinges: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for (name, hinges, tree) in &set.bodies {
        let timed = time_body(name, tree, config, runs)?;
        if let Some(rtf) = timed["realtime_factor_median"].as_f64() {
            by_hinges.entry(*hinges).or_default().push(rtf);
        }
        bodies.push(timed);
    }
    let all: Vec<f64> = by_hinges.values().flatten().copied().collect();
    let median = |xs: &[f64]| coevo_report::stats::median(xs).unwrap_or(f64::NAN);
    let rtf_of: BTreeMap<usize, f64> = by_hinges.iter().map(|(h, v)| (*h, median(v))).collect();
    let paper = coevo_experiment::config::Preset::Paper.config();
    let robots = paper.population + paper.offspring * (paper.generations - 1);
    let simulations = paper.learning.budget();
    let episode = paper.task.sim_seconds;
    let total: u64 = set.hinge_distribution.values().sum();
    let cpu_per_robot =
        cpu_seconds_per_robot(&rtf_of, &set.hinge_distribution, simulations, episode)
            .ok_or_else(|| BenchError::EvolvedSet("no body timed".into()))?;
    let per_hinges: Vec<Value> = by_hinges
        .iter()
        .map(|(h, v)| {
            json!({
                "hinges": h,
                "bodies": v.len(),
                "realtime_factor_median": median(v),
                "cpu_seconds_per_paper_episode": episode / median(v),
                "share_of_evaluations": set.hinge_distribution.get(h).copied().unwrap_or(0) as f64 / total as f64,
            })
        })
        .collect();
    Ok(json!({
        "evolved": {
            "bodies": bodies,
            "realtime_factor_median": median(&all),
            "per_hinges": per_hinges,
            "hinge_distribution": set.hinge_distribution,
        },
        "paper_run": {
            "robots": robots,
            "simulations_per_robot": simulations,
            "sim_seconds": episode,
            "cpu_seconds_per_robot": cpu_per_robot,
            // The settings the set was timed with: the projection is for a paper run under
            // them (the bench's physics flags), at the speed of episodes of their length.
            "timed_with": {
                "physics_hz": config.physics.physics_hz,
                "solver_iterations": config.physics.solver_iterations,
                "pgs_iterations": config.physics.pgs_iterations,
                "contact_prediction_m": config.physics.contact_prediction_m,
                "collision_shapes": config.physics.collision_shapes.name(),
                "sim_seconds": config.task.sim_seconds,
            },
            "paper_settings": config.physics == paper.physics
                && config.task.sim_seconds == paper.task.sim_seconds,
        },
        "paper_run_core_hours": robots as f64 * cpu_per_robot / 3600.0,
    }))
}

/// The mean CPU seconds of one robot's learning (`simulations` episodes of `episode` simulated
/// seconds) over `distribution` (individuals by hinge count), a simulated second of a body
/// with h hinges costing 1 / `realtime_factor[h]`: none for a body without hinges (never
/// simulated), and a hinge count missing from `realtime_factor` takes the nearest one there
/// (the larger on a tie). None when `realtime_factor` is empty.
pub fn cpu_seconds_per_robot(
    realtime_factor: &BTreeMap<usize, f64>,
    distribution: &BTreeMap<usize, u64>,
    simulations: usize,
    episode: f64,
) -> Option<f64> {
    let total: u64 = distribution.values().sum();
    let mut cpu = 0.0;
    for (&h, &n) in distribution {
        if h == 0 || n == 0 {
            continue;
        }
        let nearest = realtime_factor
            .keys()
            .min_by_key(|&&k| (k.abs_diff(h), std::cmp::Reverse(k)))?;
        cpu += n as f64 / total as f64 * simulations as f64 * episode / realtime_factor[nearest];
    }
    (!realtime_factor.is_empty()).then_some(cpu)
}

/// Runs the benchmark; returns the JSON report.
pub fn run(options: &BenchOptions) -> Result<Value, BenchError> {
    let config = &options.config;
    let sim_seconds = config.task.sim_seconds;
    let mut bodies = Vec::new();
    for name in &options.robots {
        let tree = by_name(name).ok_or_else(|| BenchError::UnknownRobot(name.clone()))?;
        bodies.push(time_body(name, &tree, config, options.runs)?);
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
    if options.evolved {
        let timed = evolved(&EvolvedSet::embedded()?, config, options.runs)?;
        for key in ["evolved", "paper_run", "paper_run_core_hours"] {
            report[key] = timed[key].clone();
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_paper_run_costs_its_hinge_mix_at_each_hinge_counts_speed() {
        let rtf = BTreeMap::from([(1, 400.0), (9, 100.0)]);
        // 10% without hinges (free), 30% with one (400x), 60% with five: as far from 1 as from
        // 9, so at 9's speed (the larger on a tie).
        let mix = BTreeMap::from([(0, 10), (1, 30), (5, 60)]);
        let cpu = cpu_seconds_per_robot(&rtf, &mix, 280, 40.0).unwrap();
        let expected = 0.3 * 280.0 * 40.0 / 400.0 + 0.6 * 280.0 * 40.0 / 100.0;
        assert!((cpu - expected).abs() < 1e-9, "{cpu} != {expected}");
        let six = BTreeMap::from([(6, 1)]);
        assert_eq!(
            cpu_seconds_per_robot(&rtf, &six, 1, 100.0),
            Some(1.0),
            "6 is nearer 9"
        );
        assert_eq!(
            cpu_seconds_per_robot(&BTreeMap::new(), &mix, 280, 40.0),
            None
        );
    }

    #[test]
    fn the_embedded_evolved_set_parses_and_a_corrupt_one_is_refused() {
        let set = EvolvedSet::embedded().unwrap();
        assert!(!set.bodies.is_empty());
        assert!(set.bodies.iter().all(|b| b.1 > 0), "every body has hinges");
        let mut v: Value = serde_json::from_str(EVOLVED_BODIES).unwrap();
        v["bodies"][0]["hinges"] = json!(99);
        let e = EvolvedSet::parse(&v.to_string()).unwrap_err().to_string();
        assert!(e.contains("says 99 hinges"), "{e}");
        assert!(EvolvedSet::parse("{}").is_err());
    }
}
