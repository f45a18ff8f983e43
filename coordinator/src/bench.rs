//! `coevo bench`: how fast one robot is simulated (simulated seconds per CPU second), with its
//! sanity figures, for the reference "+" robots and a few developed bodies, and what one full
//! 280-simulation learning job costs; then what a study pays: the `evolved` set, bodies taken
//! from the final populations of a real study (`data/evolved-bodies.json`, made by
//! `tools/evolved_bodies.py`; `data/README.md` says from what), timed the same way, with the
//! cost per hinge count and, from the hinge distribution of everything that study's evolving
//! runs evaluated, the projected CPU hours of one `paper`-preset run.

use crate::json_output::{finite_or_nan, json_text};
use crate::robot_eval::SanityReport;
use crate::robots::{by_name, random_brain};
use coevo_common::body::BodyTree;
use coevo_common::config::{CollisionShapes, EvalConfig};
use coevo_common::evaluate::evaluate_tree;
use coevo_common::genotype::brain::LayoutError;
use coevo_common::simulate::{Probe, Robot, resimulate};
use coevo_threads::thread_cpu_seconds;
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt;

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

/// The physics settings a body was timed with (JSON keys in field order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BenchPhysics {
    /// Physics steps per simulated second.
    pub physics_hz: u32,
    /// The solver's iterations per step.
    pub solver_iterations: u32,
    /// Its PGS iterations.
    pub pgs_iterations: u32,
    /// The contact prediction distance (m).
    pub contact_prediction_m: f64,
    /// Which boxes are colliders.
    pub collision_shapes: CollisionShapes,
}

impl BenchPhysics {
    /// The settings of `config`.
    pub fn of(config: &EvalConfig) -> BenchPhysics {
        BenchPhysics {
            physics_hz: config.physics.physics_hz,
            solver_iterations: config.physics.solver_iterations,
            pgs_iterations: config.physics.pgs_iterations,
            contact_prediction_m: config.physics.contact_prediction_m,
            collision_shapes: config.physics.collision_shapes,
        }
    }
}

/// One body of the benchmark: timed, or (without hinges) never simulated.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum BodyBench {
    /// A body with hinges, timed.
    Timed(TimedBody),
    /// A body without hinges: never simulated (fitness 0 by the evaluation's rules).
    Unsimulated(UnsimulatedBody),
}

impl BodyBench {
    /// The robot's name.
    pub fn robot(&self) -> &str {
        match self {
            BodyBench::Timed(b) => &b.robot,
            BodyBench::Unsimulated(b) => &b.robot,
        }
    }
}

/// A body timed with fixed random CPG weights (JSON keys in field order, the physics
/// settings' after `sim_seconds`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimedBody {
    /// The robot's name.
    pub robot: String,
    /// Its modules, the core included.
    pub modules: usize,
    /// Its hinges.
    pub hinges: usize,
    /// The episode length (simulated s).
    pub sim_seconds: f64,
    /// The physics it was timed with.
    #[serde(flatten)]
    pub physics: BenchPhysics,
    /// Timed simulations.
    pub runs: usize,
    /// Physics steps of one simulation.
    pub steps: u64,
    /// The median CPU seconds of one simulation.
    pub cpu_seconds_median: f64,
    /// Simulated seconds per CPU second, at that median.
    pub realtime_factor_median: f64,
    /// Microseconds per physics step, at that median.
    pub us_per_step_median: f64,
    /// The fitness of those weights (m).
    pub fitness: f64,
    /// True when the state became non-finite.
    pub invalid: bool,
    /// The sanity figures of one more simulation, probed.
    pub sanity: SanityReport,
}

/// A body without hinges in the benchmark (JSON keys in field order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnsimulatedBody {
    /// The robot's name.
    pub robot: String,
    /// Its modules, the core included.
    pub modules: usize,
    /// Its hinges: 0.
    pub hinges: usize,
    /// Its fitness by the evaluation's rules: 0.
    pub fitness: f64,
    /// Why it has no timings.
    pub note: &'static str,
}

/// The timed learning job of the first robot (JSON keys in field order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LearningJobBench {
    /// The robot's name.
    pub robot: String,
    /// Simulations the job ran.
    pub simulations: u64,
    /// Physics steps over all of them.
    pub steps: u64,
    /// The job's CPU seconds.
    pub cpu_seconds: f64,
    /// Simulated seconds per CPU second.
    pub realtime_factor: f64,
    /// Microseconds per physics step.
    pub us_per_step: f64,
    /// The fitness before learning (m).
    pub pre_fitness: f64,
    /// The best fitness learning found (m).
    pub post_fitness: f64,
}

/// The bodies of one hinge count in the evolved set (JSON keys in field order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HingeCountBench {
    /// The hinge count.
    pub hinges: usize,
    /// Timed bodies with that many hinges.
    pub bodies: usize,
    /// Their median real-time factor.
    pub realtime_factor_median: f64,
    /// The CPU seconds of one episode of the paper's length at that speed.
    pub cpu_seconds_per_paper_episode: f64,
    /// The study's individuals with that many hinges, over all it evaluated.
    pub share_of_evaluations: f64,
}

/// The evolved set timed (JSON keys in field order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvolvedTiming {
    /// Each body, timed.
    pub bodies: Vec<BodyBench>,
    /// The median real-time factor of the timed bodies.
    pub realtime_factor_median: f64,
    /// The timed bodies by hinge count, ascending.
    pub per_hinges: Vec<HingeCountBench>,
    /// Individuals the study's evolving runs evaluated, by hinge count.
    pub hinge_distribution: BTreeMap<usize, u64>,
}

/// The projected cost of one `paper`-preset run (JSON keys in field order).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperRunProjection {
    /// Robots one run evaluates: population + offspring x (generations - 1).
    pub robots: usize,
    /// Simulations of each robot's learning.
    pub simulations_per_robot: usize,
    /// The paper's episode length (simulated s).
    pub sim_seconds: f64,
    /// The mean CPU seconds of one robot's learning.
    pub cpu_seconds_per_robot: f64,
    /// The settings the set was timed with: the projection is for a paper run under them
    /// (the bench's physics flags), at the speed of episodes of their length.
    pub timed_with: TimedWith,
    /// Whether those are the paper's physics and episode length.
    pub paper_settings: bool,
}

/// The settings the evolved set was timed with (JSON keys in field order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimedWith {
    /// The physics.
    #[serde(flatten)]
    pub physics: BenchPhysics,
    /// The episode length (simulated s).
    pub sim_seconds: f64,
}

/// The evolved part of the benchmark: its keys sit at the top level of the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvolvedBench {
    /// The set timed.
    pub evolved: EvolvedTiming,
    /// The projected paper run.
    pub paper_run: PaperRunProjection,
    /// Its projected CPU hours on one core.
    pub paper_run_core_hours: f64,
}

/// What `coevo bench` reports: its JSON form (`--json`) is the serialised value, its text form
/// the [`Display`](fmt::Display). The JSON holds the first body's keys at the top level (the
/// headline robot), then `learning_job` (when timed), `bodies` (every robot, the first
/// again), and `evolved`, `paper_run` and `paper_run_core_hours` (when timed).
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    /// Every robot asked for, in order; the first is the headline robot.
    pub bodies: Vec<BodyBench>,
    /// The first robot's learning job, when timed.
    pub learning_job: Option<LearningJobBench>,
    /// The evolved set and the projected paper run, when timed.
    pub evolved: Option<EvolvedBench>,
}

impl BenchReport {
    /// The headline robot: the first body.
    pub fn headline(&self) -> Option<&BodyBench> {
        self.bodies.first()
    }
}

impl Serialize for BenchReport {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Wire<'a> {
            #[serde(flatten)]
            headline: Option<&'a BodyBench>,
            #[serde(skip_serializing_if = "Option::is_none")]
            learning_job: Option<&'a LearningJobBench>,
            bodies: &'a [BodyBench],
            #[serde(flatten)]
            evolved: Option<&'a EvolvedBench>,
        }
        Wire {
            headline: self.headline(),
            learning_job: self.learning_job.as_ref(),
            bodies: &self.bodies,
            evolved: self.evolved.as_ref(),
        }
        .serialize(serializer)
    }
}

impl fmt::Display for BenchReport {
    /// The text form: a table of the bodies (speed and sanity), the learning job's line, the
    /// evolved set's table by hinge count and the projected paper run.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<10} {:>4} {:>6} {:>10} {:>10} {:>9} {:>10} {:>10} {:>8}",
            "robot",
            "hng",
            "model",
            "cpu s/run",
            "realtime",
            "us/step",
            "gap mm",
            "pen mm",
            "v m/s"
        )?;
        for b in &self.bodies {
            let nan = f64::NAN;
            let (model, cpu, rtf, us, gap, pen, speed) = match b {
                BodyBench::Timed(t) => (
                    t.physics.collision_shapes.name(),
                    t.cpu_seconds_median,
                    t.realtime_factor_median,
                    t.us_per_step_median,
                    t.sanity.max_joint_gap_m,
                    t.sanity.max_penetration_m,
                    t.sanity.max_body_speed_mps,
                ),
                BodyBench::Unsimulated(_) => ("?", nan, nan, nan, nan, nan, nan),
            };
            let hinges = match b {
                BodyBench::Timed(t) => t.hinges,
                BodyBench::Unsimulated(u) => u.hinges,
            };
            writeln!(
                f,
                "{:<10} {:>4} {:>6} {:>10.4} {:>9.0}x {:>9.1} {:>10.4} {:>10.3} {:>8.3}",
                b.robot(),
                hinges,
                model,
                finite_or_nan(cpu),
                finite_or_nan(rtf),
                finite_or_nan(us),
                finite_or_nan(gap) * 1e3,
                finite_or_nan(pen) * 1e3,
                finite_or_nan(speed),
            )?;
        }
        if let Some(l) = &self.learning_job {
            writeln!(
                f,
                "learning job ({}): {} simulations in {:.2} CPU s, {:.0}x real time",
                l.robot,
                l.simulations,
                finite_or_nan(l.cpu_seconds),
                finite_or_nan(l.realtime_factor)
            )?;
        }
        if let Some(EvolvedBench {
            evolved: e,
            paper_run: p,
            paper_run_core_hours,
        }) = &self.evolved
        {
            writeln!(
                f,
                "evolved set ({} bodies of a study's final populations): median {:.0}x real time",
                e.bodies.len(),
                finite_or_nan(e.realtime_factor_median)
            )?;
            writeln!(
                f,
                "{:>6} {:>6} {:>10} {:>14} {:>7}",
                "hinges", "bodies", "realtime", "cpu s/episode", "share"
            )?;
            for h in &e.per_hinges {
                writeln!(
                    f,
                    "{:>6} {:>6} {:>9.0}x {:>14.3} {:>6.1}%",
                    h.hinges,
                    h.bodies,
                    finite_or_nan(h.realtime_factor_median),
                    finite_or_nan(h.cpu_seconds_per_paper_episode),
                    100.0 * finite_or_nan(h.share_of_evaluations)
                )?;
            }
            writeln!(
                f,
                "projected paper run: {} robots x {} simulations x {} s = {:.1} CPU hours (one core)",
                p.robots,
                p.simulations_per_robot,
                json_text(&p.sim_seconds),
                finite_or_nan(*paper_run_core_hours)
            )?;
            if !p.paper_settings {
                writeln!(
                    f,
                    "  (timed with this bench's settings, not the paper's: {})",
                    json_text(&p.timed_with)
                )?;
            }
        }
        Ok(())
    }
}

/// Times `tree` (named `name`) with fixed random CPG weights: `runs` simulations, their median
/// CPU time, and the sanity figures of one more.
fn time_body(
    name: &str,
    tree: &BodyTree,
    config: &EvalConfig,
    runs: usize,
) -> Result<BodyBench, BenchError> {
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
        return Ok(BodyBench::Unsimulated(UnsimulatedBody {
            robot: name.to_string(),
            modules: tree.module_count(),
            hinges: 0,
            fitness: probed.fitness,
            note: "no hinges: never simulated (fitness 0 by the evaluation's rules)",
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
    Ok(BodyBench::Timed(TimedBody {
        robot: name.to_string(),
        modules: tree.module_count(),
        hinges: robot.hinges(),
        sim_seconds,
        physics: BenchPhysics::of(&c),
        runs: runs.max(1),
        steps,
        cpu_seconds_median: cpu_median,
        realtime_factor_median: sim_seconds / cpu_median,
        us_per_step_median: cpu_median / steps.max(1) as f64 * 1e6,
        fitness: probed.fitness,
        invalid: probed_episode.invalid,
        sanity: SanityReport::from(&probed_episode.sanity.unwrap_or_default()),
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
fn evolved(set: &EvolvedSet, config: &EvalConfig, runs: usize) -> Result<EvolvedBench, BenchError> {
    let mut bodies = Vec::new();
    let mut by_hinges: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for (name, hinges, tree) in &set.bodies {
        let timed = time_body(name, tree, config, runs)?;
        // A body counts with a finite real-time factor (one the JSON report can hold).
        if let BodyBench::Timed(t) = &timed
            && t.realtime_factor_median.is_finite()
        {
            by_hinges
                .entry(*hinges)
                .or_default()
                .push(t.realtime_factor_median);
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
    let per_hinges: Vec<HingeCountBench> = by_hinges
        .iter()
        .map(|(h, v)| HingeCountBench {
            hinges: *h,
            bodies: v.len(),
            realtime_factor_median: median(v),
            cpu_seconds_per_paper_episode: episode / median(v),
            share_of_evaluations: set.hinge_distribution.get(h).copied().unwrap_or(0) as f64
                / total as f64,
        })
        .collect();
    Ok(EvolvedBench {
        evolved: EvolvedTiming {
            bodies,
            realtime_factor_median: median(&all),
            per_hinges,
            hinge_distribution: set.hinge_distribution.clone(),
        },
        paper_run: PaperRunProjection {
            robots,
            simulations_per_robot: simulations,
            sim_seconds: episode,
            cpu_seconds_per_robot: cpu_per_robot,
            timed_with: TimedWith {
                physics: BenchPhysics::of(config),
                sim_seconds: config.task.sim_seconds,
            },
            paper_settings: config.physics == paper.physics
                && config.task.sim_seconds == paper.task.sim_seconds,
        },
        paper_run_core_hours: robots as f64 * cpu_per_robot / 3600.0,
    })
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

/// Runs the benchmark; returns its report.
pub fn run(options: &BenchOptions) -> Result<BenchReport, BenchError> {
    let config = &options.config;
    let sim_seconds = config.task.sim_seconds;
    let mut bodies = Vec::new();
    for name in &options.robots {
        let tree = by_name(name).ok_or_else(|| BenchError::UnknownRobot(name.clone()))?;
        bodies.push(time_body(name, &tree, config, options.runs)?);
    }
    let learning_job = if options.learning_job
        && let Some(name) = options.robots.first()
    {
        let tree = by_name(name).ok_or_else(|| BenchError::UnknownRobot(name.clone()))?;
        let start = thread_cpu_seconds();
        let r = evaluate_tree(&tree, &random_brain(1), config, 1, true)
            .map_err(|e| BenchError::Config(e.to_string()))?;
        let cpu = thread_cpu_seconds() - start;
        let simulated = r.simulations as f64 * sim_seconds;
        Some(LearningJobBench {
            robot: name.clone(),
            simulations: r.simulations,
            steps: r.physics_steps,
            cpu_seconds: cpu,
            realtime_factor: simulated / cpu,
            us_per_step: cpu / r.physics_steps.max(1) as f64 * 1e6,
            pre_fitness: r.pre_fitness,
            post_fitness: r.post_fitness,
        })
    } else {
        None
    };
    let evolved = if options.evolved {
        Some(evolved(&EvolvedSet::embedded()?, config, options.runs)?)
    } else {
        None
    };
    Ok(BenchReport {
        bodies,
        learning_job,
        evolved,
    })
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
    fn the_report_has_the_headline_bodys_keys_first_and_the_optional_parts_only_when_timed() {
        let body = BodyBench::Unsimulated(UnsimulatedBody {
            robot: "core".into(),
            modules: 1,
            hinges: 0,
            fitness: 0.0,
            note: "never simulated",
        });
        let report = BenchReport {
            bodies: vec![body],
            learning_job: None,
            evolved: None,
        };
        let v = serde_json::to_value(&report).unwrap();
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            ["robot", "modules", "hinges", "fitness", "note", "bodies"]
        );
        assert_eq!(v["bodies"][0]["note"], "never simulated");
        let empty = serde_json::to_value(BenchReport {
            bodies: vec![],
            learning_job: None,
            evolved: None,
        })
        .unwrap();
        assert_eq!(empty, serde_json::json!({ "bodies": [] }));
        // The text form: a body without timings has `?` and NaN in its row.
        let text = report.to_string();
        assert!(
            text.lines()
                .nth(1)
                .unwrap()
                .starts_with("core          0      ?        NaN"),
            "{text}"
        );
    }

    #[test]
    fn the_embedded_evolved_set_parses_and_a_corrupt_one_is_refused() {
        let set = EvolvedSet::embedded().unwrap();
        assert!(!set.bodies.is_empty());
        assert!(set.bodies.iter().all(|b| b.1 > 0), "every body has hinges");
        let mut v: Value = serde_json::from_str(EVOLVED_BODIES).unwrap();
        v["bodies"][0]["hinges"] = serde_json::json!(99);
        let e = EvolvedSet::parse(&v.to_string()).unwrap_err().to_string();
        assert!(e.contains("says 99 hinges"), "{e}");
        assert!(EvolvedSet::parse("{}").is_err());
    }
}
