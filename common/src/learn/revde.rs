//! RevDE (docs/science.md section 6) as a pure ask/tell state machine over any objective (maximised).
//!
//! [`RevDe::ask`] hands out the next batch of candidates (first the 10 initial rows, then 30
//! per iteration); [`RevDe::tell`] takes their fitnesses in the same order. The machine owns
//! its injected random stream and never looks at a clock; [`learn`] drives it with a closure.
//! Non-finite fitnesses rank below every finite one.

use crate::rng::{chance, gaussian, permutation};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// RevDE's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RevDeConfig {
    /// Population size (`revde_population`).
    pub population: usize,
    /// Differential weight F.
    pub f: f64,
    /// Crossover rate CR.
    pub cr: f64,
    /// Standard deviation of the noise added to rows 1.. of the initial population.
    pub init_sigma: f64,
    /// Iterations after the initial population (`revde_iterations`).
    pub iterations: usize,
}

impl Default for RevDeConfig {
    fn default() -> Self {
        RevDeConfig {
            population: 10,
            f: 0.5,
            cr: 0.9,
            init_sigma: 0.5,
            iterations: 9,
        }
    }
}

impl RevDeConfig {
    /// The evaluation budget: population * (1 + 3 * iterations).
    pub fn budget(&self) -> usize {
        self.population * (1 + 3 * self.iterations)
    }

    /// Checks the ranges, naming the offending key.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=10_000).contains(&self.population) {
            return Err(format!(
                "revde population = {} must be from 1 to 10000",
                self.population
            ));
        }
        if !(self.f.is_finite() && self.f >= 0.0 && self.f <= 2.0) {
            return Err(format!("revde f = {} must be from 0 to 2", self.f));
        }
        if !(0.0..=1.0).contains(&self.cr) {
            return Err(format!("revde cr = {} must be from 0 to 1", self.cr));
        }
        if !(self.init_sigma.is_finite() && self.init_sigma >= 0.0) {
            return Err(format!(
                "revde init_sigma = {} must be >= 0",
                self.init_sigma
            ));
        }
        if self.iterations > 100_000 {
            return Err(format!(
                "revde iterations = {} must be from 0 to 100000",
                self.iterations
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Initial,
    Iterating,
    Done,
}

/// The state of one RevDE run.
#[derive(Debug, Clone)]
pub struct RevDe<R> {
    config: RevDeConfig,
    rng: R,
    phase: Phase,
    rows: Vec<Vec<f64>>,
    fitness: Vec<f64>,
    batch: Vec<Vec<f64>>,
    iteration: usize,
    evaluations: usize,
    best: Vec<f64>,
    best_fitness: f64,
    initial_fitness: f64,
    curve: Vec<f64>,
}

/// Why `tell` refused its input.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RevDeError {
    /// The number of fitnesses does not match the batch.
    #[error("expected {expected} fitnesses, got {got}")]
    BatchSize {
        /// The batch size.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// The run is finished.
    #[error("the run is finished")]
    Finished,
}

fn rank(f: f64) -> f64 {
    if f.is_finite() { f } else { f64::NEG_INFINITY }
}

/// RevDE's three mutants of (x1, x2, x3) (docs/science.md section 6):
/// y1 = x1 + F (x2 - x3), y2 = x2 + F (x3 - y1), y3 = x3 + F (y1 - y2), a reversible map.
pub fn reversible_mutants(x1: &[f64], x2: &[f64], x3: &[f64], f: f64) -> [Vec<f64>; 3] {
    let y1: Vec<f64> = (0..x1.len()).map(|k| x1[k] + f * (x2[k] - x3[k])).collect();
    let y2: Vec<f64> = (0..x1.len()).map(|k| x2[k] + f * (x3[k] - y1[k])).collect();
    let y3: Vec<f64> = (0..x1.len()).map(|k| x3[k] + f * (y1[k] - y2[k])).collect();
    [y1, y2, y3]
}

impl<R: Rng> RevDe<R> {
    /// Starts a run from the inherited vector `initial`: row 0 is `initial`, rows 1.. add
    /// N(0, init_sigma) per element.
    pub fn new(initial: &[f64], config: RevDeConfig, mut rng: R) -> RevDe<R> {
        let mut rows = vec![initial.to_vec()];
        for _ in 1..config.population {
            rows.push(
                initial
                    .iter()
                    .map(|&v| v + gaussian(&mut rng, 0.0, config.init_sigma))
                    .collect(),
            );
        }
        RevDe {
            config,
            rng,
            phase: Phase::Initial,
            batch: rows.clone(),
            rows,
            fitness: Vec::new(),
            iteration: 0,
            evaluations: 0,
            best: initial.to_vec(),
            best_fitness: f64::NEG_INFINITY,
            initial_fitness: f64::NEG_INFINITY,
            curve: Vec::new(),
        }
    }

    /// The candidates to evaluate next, or None when the run is finished.
    pub fn ask(&self) -> Option<&[Vec<f64>]> {
        (self.phase != Phase::Done).then_some(&self.batch[..])
    }

    /// Takes the fitnesses of the batch from [`RevDe::ask`], in order.
    pub fn tell(&mut self, fitness: &[f64]) -> Result<(), RevDeError> {
        if self.phase == Phase::Done {
            return Err(RevDeError::Finished);
        }
        if fitness.len() != self.batch.len() {
            return Err(RevDeError::BatchSize {
                expected: self.batch.len(),
                got: fitness.len(),
            });
        }
        self.evaluations += fitness.len();
        let batch = std::mem::take(&mut self.batch);
        if self.phase == Phase::Initial {
            self.best = batch[0].clone();
            self.best_fitness = fitness[0];
        }
        for (x, &f) in batch.iter().zip(fitness) {
            // Strictly better only: on a tie the earlier vector (row 0 first) stays best.
            if rank(f) > rank(self.best_fitness) {
                self.best = x.clone();
                self.best_fitness = f;
            }
        }
        match self.phase {
            Phase::Initial => {
                self.initial_fitness = fitness[0];
                self.rows = batch;
                self.fitness = fitness.to_vec();
            }
            Phase::Iterating => {
                // Keep the best `population` of parents and candidates (stable: parents first).
                let mut all: Vec<(Vec<f64>, f64)> = std::mem::take(&mut self.rows)
                    .into_iter()
                    .zip(std::mem::take(&mut self.fitness))
                    .chain(batch.into_iter().zip(fitness.iter().copied()))
                    .collect();
                all.sort_by(|a, b| rank(b.1).total_cmp(&rank(a.1)));
                all.truncate(self.config.population);
                (self.rows, self.fitness) = all.into_iter().unzip();
                self.iteration += 1;
            }
            Phase::Done => unreachable!(),
        }
        self.curve.push(self.best_fitness);
        if self.iteration >= self.config.iterations {
            self.phase = Phase::Done;
        } else {
            self.phase = Phase::Iterating;
            self.batch = self.candidates();
        }
        Ok(())
    }

    /// The 3 * population candidates of the next iteration.
    fn candidates(&mut self) -> Vec<Vec<f64>> {
        let n = self.rows.len();
        let (f, cr) = (self.config.f, self.config.cr);
        let p = permutation(&mut self.rng, n);
        let q = permutation(&mut self.rng, n);
        let mut out = Vec::with_capacity(3 * n);
        for i in 0..n {
            let x1 = &self.rows[i];
            let x2 = &self.rows[p[i]];
            let x3 = &self.rows[q[i]];
            let [y1, y2, y3] = reversible_mutants(x1, x2, x3, f);
            for (y, x) in [(y1, x1), (y2, x2), (y3, x3)] {
                let child: Vec<f64> = y
                    .iter()
                    .zip(x)
                    .map(|(&yv, &xv)| if chance(&mut self.rng, cr) { yv } else { xv })
                    .collect();
                out.push(child);
            }
        }
        out
    }

    /// True when the budget is spent.
    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// Evaluations told so far.
    pub fn evaluations(&self) -> usize {
        self.evaluations
    }

    /// The best vector seen and its fitness.
    pub fn best(&self) -> (&[f64], f64) {
        (&self.best, self.best_fitness)
    }

    /// The fitness of row 0 (the inherited vector): the pre-learning fitness.
    pub fn initial_fitness(&self) -> f64 {
        self.initial_fitness
    }

    /// The best fitness after the initial population and after each iteration.
    pub fn curve(&self) -> &[f64] {
        &self.curve
    }
}

/// The outcome of one learning run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnOutcome {
    /// The best vector seen.
    pub best: Vec<f64>,
    /// Its fitness: the post-learning fitness.
    pub best_fitness: f64,
    /// The inherited vector's fitness: the pre-learning fitness.
    pub initial_fitness: f64,
    /// Best fitness after the initial population and each iteration.
    pub curve: Vec<f64>,
    /// Objective evaluations made.
    pub evaluations: usize,
}

/// Runs RevDE to the end of its budget on `objective`, one candidate at a time.
pub fn learn<R: Rng, F: FnMut(&[f64]) -> f64>(
    initial: &[f64],
    config: &RevDeConfig,
    rng: R,
    mut objective: F,
) -> LearnOutcome {
    learn_batched(initial, config, rng, |batch| {
        batch.iter().map(|x| objective(x)).collect()
    })
}

/// Runs RevDE to the end of its budget, `objective` taking a whole batch of candidates and
/// returning their fitnesses in order (the candidates of a batch are independent: it may
/// evaluate them at once). Panics when it returns another number of fitnesses than it was
/// given candidates.
pub fn learn_batched<R: Rng, F: FnMut(&[Vec<f64>]) -> Vec<f64>>(
    initial: &[f64],
    config: &RevDeConfig,
    rng: R,
    mut objective: F,
) -> LearnOutcome {
    let mut de = RevDe::new(initial, config.clone(), rng);
    while let Some(batch) = de.ask() {
        let fitness = objective(batch);
        de.tell(&fitness)
            .expect("the objective returns one fitness per candidate");
    }
    let (best, best_fitness) = de.best();
    LearnOutcome {
        best: best.to_vec(),
        best_fitness,
        initial_fitness: de.initial_fitness(),
        curve: de.curve().to_vec(),
        evaluations: de.evaluations(),
    }
}
