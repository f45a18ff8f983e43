//! Evolution operators (docs/science.md section 7): parent tournaments, survivor selection and the making
//! of one offspring. Pure: populations are slices of fitnesses, random streams are injected,
//! nothing here knows about storage, threads or jobs.

use crate::genotype::body::BodyGenotype;
use crate::genotype::brain::{BrainGenotype, BrainMutationConfig};
use crate::genotype::cppn::{CppnMutationConfig, InnovationTracker};
use crate::rng::below;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;

/// How the next population is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Survivors {
    /// The best mu - lambda of the old population plus all offspring (the original code).
    ElitistHalf,
    /// The best mu of old and new together.
    Plus,
}

/// Whether learned weights are written back into the genotype.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum System {
    /// Learned weights are inherited.
    Lamarckian,
    /// The population keeps the inherited (pre-learning) brain.
    Darwinian,
}

/// Whether bodies evolve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyMode {
    /// Bodies are crossed and mutated.
    Evolving,
    /// The control: an offspring takes its first parent's body unchanged.
    Frozen,
}

crate::named_enum!(Survivors, "survivor selection", { ElitistHalf => "elitist-half", Plus => "plus" });
crate::named_enum!(System, "evolution system", { Lamarckian => "lamarckian", Darwinian => "darwinian" });
crate::named_enum!(BodyMode, "body mode", { Evolving => "evolving", Frozen => "frozen" });

/// Orders fitnesses best first; non-finite values rank last.
fn better(a: f64, b: f64) -> Ordering {
    let key = |f: f64| if f.is_finite() { f } else { f64::NEG_INFINITY };
    key(b).total_cmp(&key(a))
}

/// One tournament: `size` contestants drawn uniformly with replacement; the fittest wins (the
/// first drawn on a tie). Returns the winner's index.
pub fn tournament<R: Rng + ?Sized>(fitness: &[f64], size: usize, rng: &mut R) -> usize {
    let mut best = below(rng, fitness.len());
    for _ in 1..size {
        let c = below(rng, fitness.len());
        if better(fitness[c], fitness[best]) == Ordering::Less {
            best = c;
        }
    }
    best
}

/// `pairs` parent pairs, each two distinct winners of tournaments of `size` (the second
/// tournament is repeated until it picks another individual). Needs at least 2 individuals.
pub fn select_parents<R: Rng + ?Sized>(
    fitness: &[f64],
    pairs: usize,
    size: usize,
    rng: &mut R,
) -> Vec<(usize, usize)> {
    assert!(fitness.len() >= 2, "parent selection needs two individuals");
    (0..pairs)
        .map(|_| {
            let a = tournament(fitness, size, rng);
            let mut b = tournament(fitness, size, rng);
            while b == a {
                b = tournament(fitness, size, rng);
            }
            (a, b)
        })
        .collect()
}

/// The survivors' indices into `old ++ new` (old first), best first, `mu` of them. Ties keep
/// the earlier index.
pub fn survivors(old: &[f64], new: &[f64], mu: usize, scheme: Survivors) -> Vec<usize> {
    let rank = |indices: Vec<usize>, all: &dyn Fn(usize) -> f64| {
        let mut v = indices;
        v.sort_by(|&a, &b| better(all(a), all(b)).then(a.cmp(&b)));
        v
    };
    let all = |i: usize| {
        if i < old.len() {
            old[i]
        } else {
            new[i - old.len()]
        }
    };
    match scheme {
        Survivors::Plus => {
            let mut v = rank((0..old.len() + new.len()).collect(), &all);
            v.truncate(mu);
            v
        }
        Survivors::ElitistHalf => {
            let keep = mu.saturating_sub(new.len());
            let mut v = rank((0..old.len()).collect(), &all);
            v.truncate(keep);
            v.extend(old.len()..old.len() + new.len());
            rank(v, &all)
        }
    }
}

/// What the parents of an offspring offer.
#[derive(Debug, Clone, Copy)]
pub struct Parent<'a> {
    /// Its body genotype.
    pub body: &'a BodyGenotype,
    /// The brain it passes on (learned under Lamarckian evolution, inherited under Darwinian).
    pub brain: &'a BrainGenotype,
    /// Its fitness before learning.
    pub pre_fitness: f64,
    /// Its fitness after learning.
    pub post_fitness: f64,
}

/// The variation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VariationConfig {
    /// NEAT crossover of the bodies (false: a copy of the first parent's, as the original code).
    pub body_crossover: bool,
    /// CPPN mutation.
    pub cppn: CppnMutationConfig,
    /// Brain mutation.
    pub brain: BrainMutationConfig,
}

impl Default for VariationConfig {
    fn default() -> Self {
        VariationConfig {
            body_crossover: true,
            cppn: CppnMutationConfig::default(),
            brain: BrainMutationConfig::default(),
        }
    }
}

/// The random streams one offspring draws from.
pub struct OffspringStreams<'a, R: Rng> {
    /// Body crossover.
    pub crossover: &'a mut R,
    /// Body mutation.
    pub body_mutation: &'a mut R,
    /// Brain mutation.
    pub brain_mutation: &'a mut R,
}

/// Makes one offspring of `a` and `b`: the body is the NEAT crossover of the parents' bodies
/// (by post-learning fitness) plus one mutation, or `a`'s body unchanged when bodies are
/// frozen; the brain is a copy of the brain of the parent with the higher pre-learning fitness
/// (`a` on a tie), mutated.
pub fn offspring<R: Rng>(
    a: Parent<'_>,
    b: Parent<'_>,
    body_mode: BodyMode,
    config: &VariationConfig,
    tracker: &mut InnovationTracker,
    streams: OffspringStreams<'_, R>,
) -> (BodyGenotype, BrainGenotype) {
    let body = match body_mode {
        BodyMode::Frozen => a.body.clone(),
        BodyMode::Evolving => {
            let mut body = if config.body_crossover {
                a.body
                    .crossover(a.post_fitness, b.body, b.post_fitness, streams.crossover)
            } else {
                a.body.clone()
            };
            body.mutate(tracker, &config.cppn, streams.body_mutation);
            body
        }
    };
    let source = if better(b.pre_fitness, a.pre_fitness) == Ordering::Less {
        b
    } else {
        a
    };
    let mut brain = source.brain.clone();
    brain.mutate(&config.brain, streams.brain_mutation);
    (body, brain)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::from_u64;

    #[test]
    fn tournaments_favour_the_fit() {
        let fitness = [0.0, 1.0, 2.0, 3.0];
        let mut rng = from_u64(1);
        let mut wins = [0; 4];
        for _ in 0..10_000 {
            wins[tournament(&fitness, 2, &mut rng)] += 1;
        }
        // With replacement, P(win) = (2i + 1) / 16: 1, 3, 5, 7 sixteenths.
        for (i, w) in wins.iter().enumerate() {
            let p = (2 * i + 1) as f64 / 16.0;
            assert!((*w as f64 / 10_000.0 - p).abs() < 0.02, "{i}: {w}");
        }
    }

    #[test]
    fn parent_pairs_are_distinct() {
        let mut rng = from_u64(2);
        let pairs = select_parents(&[5.0, 5.0, 1.0], 100, 2, &mut rng);
        assert_eq!(pairs.len(), 100);
        assert!(pairs.iter().all(|(a, b)| a != b));
    }

    #[test]
    fn elitist_half_keeps_the_best_old_and_every_offspring() {
        let old = [5.0, 1.0, 9.0, 3.0];
        let new = [0.0, 2.0];
        // mu 4, lambda 2: the best 2 old (indices 2 and 0) and both offspring (4 and 5).
        let s = survivors(&old, &new, 4, Survivors::ElitistHalf);
        assert_eq!(s, vec![2, 0, 5, 4]);
        let s = survivors(&old, &new, 4, Survivors::Plus);
        assert_eq!(s, vec![2, 0, 3, 5]);
        // Non-finite fitness ranks last, ties keep the order.
        let s = survivors(&[f64::NAN, 1.0, 1.0], &[], 2, Survivors::Plus);
        assert_eq!(s, vec![1, 2]);
    }
}
