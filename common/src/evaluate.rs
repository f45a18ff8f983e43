//! The one entry point that evaluates a job: [`evaluate_with`] (or [`evaluate`], on the
//! calling thread) a [`Job`] (develop the body, learn its brain with RevDE in simulation,
//! measure it) into a [`JobResult`]. Pure: the same job gives bit-identical results in any
//! thread, process or order.
//!
//! A job's simulations within one RevDE batch are independent of each other, so
//! [`evaluate_with`] hands each batch to an [`EpisodeRunner`], which may run them on any
//! threads it has; it returns them in candidate order, and the result is the same bits
//! whichever runner ran them ([`OneThread`] here; `coevo_threads::spare_threads` lends a
//! machine's idle threads).

use crate::SCIENCE_VERSION;
use crate::body::BodyTree;
use crate::config::EvalConfig;
use crate::develop::{QueryMechanism, develop};
use crate::genotype::body::BodyGenotype;
use crate::genotype::brain::{BrainGenotype, LayoutError};
use crate::learn::revde::learn_batched;
use crate::measures::traits::{Measures, measure};
use crate::rng::from_u64;
use crate::simulate::{Episode, Probe, Robot, simulate};
use serde::{Deserialize, Serialize};

/// One evaluation: a robot's genotypes and everything that decides its result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    /// The body genotype.
    pub body: BodyGenotype,
    /// The inherited brain genotype.
    pub brain: BrainGenotype,
    /// The query mechanism that develops the body.
    pub query: QueryMechanism,
    /// Development, physics, controller, task and learning parameters.
    pub config: EvalConfig,
    /// Seeds the learner's random stream (derived by the coordinator from the run seed).
    pub seed: u64,
    /// Learn (the full RevDE job) or only simulate the inherited brain once.
    pub learn: bool,
}

/// What an evaluation produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    /// The developed body.
    pub tree: BodyTree,
    /// Its morphological measures.
    pub measures: Measures,
    /// The fitness of the inherited brain.
    pub pre_fitness: f64,
    /// The best fitness found by learning (the pre-learning fitness without learning).
    pub post_fitness: f64,
    /// The learned weight vector (the body's brain layout's order).
    pub learned_weights: Vec<f64>,
    /// The inherited brain with the learned weights written back (Lamarckian). Not part of
    /// the serialised form (it is the job's brain plus `learned_weights`, see
    /// [`JobResult::restore_learned_brain`]): results stay small on the wire.
    #[serde(skip, default = "BrainGenotype::zeros")]
    pub learned_brain: BrainGenotype,
    /// Best fitness after the initial population and after each RevDE iteration.
    pub learning_curve: Vec<f64>,
    /// Simulations run.
    pub simulations: u64,
    /// Physics steps taken over all simulations.
    pub physics_steps: u64,
    /// True when the inherited brain's simulation became non-finite (its fitness is then 0).
    pub invalid: bool,
    /// Simulations (of any candidate) that became non-finite; learning ranks them last.
    pub invalid_simulations: u64,
    /// The version of the science that computed this.
    pub science_version: u32,
}

impl JobResult {
    /// Rebuilds `learned_brain` from the job's inherited brain and `learned_weights` (after
    /// the result was read from its serialised form).
    pub fn restore_learned_brain(&mut self, inherited: &BrainGenotype) {
        let mut brain = inherited.clone();
        if let Ok(layout) = crate::genotype::brain::BrainLayout::of(&self.tree)
            && layout.len() == self.learned_weights.len()
        {
            layout.write_back(&mut brain, &self.learned_weights);
        }
        self.learned_brain = brain;
    }
}

/// How a result differs from what its job must give (see [`check_result`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ResultMismatch {
    /// The body is not the one the job's genotype develops into.
    #[error(
        "its body ({found} modules) is not the one the job's genotype develops into ({expected} modules, or the same count arranged otherwise)"
    )]
    Tree {
        /// Modules of the body the job develops.
        expected: usize,
        /// Modules of the body in the result.
        found: usize,
    },
    /// The measures are not those of the body.
    #[error("its morphological measures are not those of its body")]
    Measures,
    /// The learned weight vector does not fit the body's brain layout.
    #[error("it has {found} learned weights, the body's brain reads {expected}")]
    Weights {
        /// The body's brain layout's length.
        expected: usize,
        /// The result's.
        found: usize,
    },
    /// The body cannot be laid out at all.
    #[error("its body cannot be laid out: {0}")]
    Layout(String),
}

/// Checks `result` against `job` by what can be recomputed cheaply (a result from another
/// build, or forged, must not be stored as a success and carried on by Lamarckian
/// inheritance): the body is the one the job's genotype develops into, the measures are that
/// body's, and the learned weights fit its brain layout. The fitness cannot be checked without
/// simulating again.
pub fn check_result(job: &Job, result: &JobResult) -> Result<(), ResultMismatch> {
    let tree = develop(&job.body, job.query, &job.config.develop);
    if tree != result.tree {
        return Err(ResultMismatch::Tree {
            expected: tree.module_count(),
            found: result.tree.module_count(),
        });
    }
    let measures = measure(&tree, job.config.develop.max_modules)
        .map_err(|e| ResultMismatch::Layout(e.to_string()))?;
    if measures != result.measures {
        return Err(ResultMismatch::Measures);
    }
    let layout = crate::genotype::brain::BrainLayout::of(&tree)
        .map_err(|e| ResultMismatch::Layout(e.to_string()))?;
    if layout.len() != result.learned_weights.len() {
        return Err(ResultMismatch::Weights {
            expected: layout.len(),
            found: result.learned_weights.len(),
        });
    }
    Ok(())
}

/// Why a job could not be evaluated. The science is deterministic, so none of these is worth
/// retrying.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// The configuration is out of range.
    #[error("invalid evaluation config: {0}")]
    Config(String),
    /// The body has more modules than the limit.
    #[error("the body has {modules} modules, over the limit of {limit}")]
    TooManyModules {
        /// Modules in the body.
        modules: usize,
        /// The limit.
        limit: usize,
    },
    /// The body cannot be laid out (a hinge outside the brain grid, an invalid tree).
    #[error(transparent)]
    Layout(#[from] LayoutError),
}

impl Job {
    /// The brain rows this job's evaluation reads: those of its body's brain layout
    /// ([`crate::genotype::brain::BrainLayout::rows`]), increasing. None when the config is
    /// invalid or the body cannot be laid out: its evaluation then fails before it reads the
    /// brain. Every other row may be anything (the coordinator sends workers only these rows;
    /// the result is the same bits).
    pub fn brain_rows(&self) -> Option<Vec<usize>> {
        self.config.validate().ok()?;
        let tree = develop(&self.body, self.query, &self.config.develop);
        crate::genotype::brain::BrainLayout::of(&tree)
            .ok()
            .map(|layout| layout.rows())
    }
}

/// Runs a batch of independent episodes. `run(i)` is a pure function of `i`: an
/// implementation may call it on any threads, in any order, and must return the episodes
/// in index order; what it returns is then the same whatever it did.
pub trait EpisodeRunner {
    /// `run(i)` for every `i` in `0..n`, in index order.
    fn run_all(&self, n: usize, run: &(dyn Fn(usize) -> Episode + Sync)) -> Vec<Episode>;
}

/// The calling thread runs every episode, one after the other.
#[derive(Debug, Clone, Copy, Default)]
pub struct OneThread;

impl EpisodeRunner for OneThread {
    fn run_all(&self, n: usize, run: &(dyn Fn(usize) -> Episode + Sync)) -> Vec<Episode> {
        (0..n).map(run).collect()
    }
}

/// Evaluates a job on the calling thread: [`evaluate_with`] [`OneThread`].
pub fn evaluate(job: &Job) -> Result<JobResult, EvalError> {
    evaluate_with(job, &OneThread)
}

/// Evaluates a job: develops the body, then [`evaluate_tree_with`].
pub fn evaluate_with(job: &Job, runner: &dyn EpisodeRunner) -> Result<JobResult, EvalError> {
    job.config.validate().map_err(EvalError::Config)?;
    let tree = develop(&job.body, job.query, &job.config.develop);
    evaluate_tree_with(&tree, &job.brain, &job.config, job.seed, job.learn, runner)
}

/// [`evaluate_tree_with`] on the calling thread.
pub fn evaluate_tree(
    tree: &BodyTree,
    brain: &BrainGenotype,
    config: &EvalConfig,
    seed: u64,
    learn_weights: bool,
) -> Result<JobResult, EvalError> {
    evaluate_tree_with(tree, brain, config, seed, learn_weights, &OneThread)
}

/// Evaluates a given body with a brain: simulates the inherited weights and, with `learn`,
/// runs RevDE from them, each RevDE batch's episodes on `runner`.
pub fn evaluate_tree_with(
    tree: &BodyTree,
    brain: &BrainGenotype,
    config: &EvalConfig,
    seed: u64,
    learn_weights: bool,
    runner: &dyn EpisodeRunner,
) -> Result<JobResult, EvalError> {
    config.validate().map_err(EvalError::Config)?;
    let modules = tree.module_count();
    if modules > config.develop.max_modules {
        return Err(EvalError::TooManyModules {
            modules,
            limit: config.develop.max_modules,
        });
    }
    let measures = measure(tree, config.develop.max_modules).map_err(LayoutError::from)?;
    let robot = Robot::new(tree, config)?;
    let inherited = robot.brain.extract(brain);
    let mut result = JobResult {
        tree: tree.clone(),
        measures,
        pre_fitness: 0.0,
        post_fitness: 0.0,
        learned_weights: inherited.clone(),
        learned_brain: brain.clone(),
        learning_curve: Vec::new(),
        simulations: 0,
        physics_steps: 0,
        invalid: false,
        invalid_simulations: 0,
        science_version: SCIENCE_VERSION,
    };
    if robot.hinges() == 0 {
        // A body without hinges cannot move: fitness 0 without simulation.
        return Ok(result);
    }
    let mut count = |e: &Episode| {
        result.simulations += 1;
        result.physics_steps += e.steps;
        if e.invalid {
            result.invalid_simulations += 1;
        }
    };
    if !learn_weights {
        let e = simulate(&robot, &inherited, config, Probe::default());
        count(&e);
        result.pre_fitness = e.fitness;
        result.post_fitness = e.fitness;
        result.invalid = e.invalid;
        return Ok(result);
    }
    let mut first_invalid = None;
    let outcome = learn_batched(&inherited, &config.learning, from_u64(seed), |batch| {
        let robot = &robot;
        let episodes = runner.run_all(batch.len(), &|i| {
            simulate(robot, &batch[i], config, Probe::default())
        });
        assert_eq!(
            episodes.len(),
            batch.len(),
            "an episode runner returns one episode per candidate"
        );
        episodes
            .iter()
            .map(|e| {
                count(e);
                first_invalid.get_or_insert(e.invalid);
                if e.invalid {
                    f64::NEG_INFINITY
                } else {
                    e.fitness
                }
            })
            .collect()
    });
    result.invalid = first_invalid.unwrap_or(false);
    result.pre_fitness = if result.invalid {
        0.0
    } else {
        outcome.initial_fitness
    };
    result.post_fitness = if outcome.best_fitness.is_finite() {
        outcome.best_fitness
    } else {
        0.0
    };
    robot
        .brain
        .write_back(&mut result.learned_brain, &outcome.best);
    result.learned_weights = outcome.best;
    result.learning_curve = outcome
        .curve
        .into_iter()
        .map(|f| if f.is_finite() { f } else { 0.0 })
        .collect();
    Ok(result)
}

/// The result recorded for a job that could not be evaluated: the developed body and its
/// measures, fitness 0, flagged invalid, no simulation.
pub fn placeholder(job: &Job) -> JobResult {
    let tree = develop(&job.body, job.query, &job.config.develop);
    let measures = crate::measures::traits::measure_placed(
        &crate::body::grid::place(tree.root()).unwrap_or_default(),
        job.config.develop.max_modules,
    );
    JobResult {
        tree,
        measures,
        pre_fitness: 0.0,
        post_fitness: 0.0,
        learned_weights: Vec::new(),
        learned_brain: job.brain.clone(),
        learning_curve: Vec::new(),
        simulations: 0,
        physics_steps: 0,
        invalid: true,
        invalid_simulations: 0,
        science_version: SCIENCE_VERSION,
    }
}
