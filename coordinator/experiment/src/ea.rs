//! The evolutionary algorithm's state and steps (docs/science.md section 7), pure: the candidates of the
//! initial population and of each generation's offspring, and the next population. Every
//! random draw comes from a stream of the run seed keyed by (purpose, generation, index), so
//! a generation can be remade exactly on resume; nothing here touches storage or threads.

use crate::config::ExperimentConfig;
use coevo_common::evaluate::{Job, JobResult};
use coevo_common::evolve::{
    OffspringStreams, Parent, System, offspring, select_parents, survivors,
};
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::brain::BrainGenotype;
use coevo_common::genotype::cppn::InnovationTracker;
use coevo_common::rng::{Purpose, Seed, StreamId, derive_seed, stream};

/// An individual's id within its run: generation 0 holds 0..mu, generation g >= 1 holds
/// mu + (g - 1) lambda + i.
pub type IndividualId = u64;

/// An individual waiting to be evaluated.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Its id.
    pub id: IndividualId,
    /// The generation it is born in.
    pub generation: u32,
    /// Its parents (None in generation 0).
    pub parents: Option<(IndividualId, IndividualId)>,
    /// The job that evaluates it (its body and inherited brain included).
    pub job: Job,
}

/// An evaluated individual.
#[derive(Debug, Clone, PartialEq)]
pub struct Individual {
    /// Its id.
    pub id: IndividualId,
    /// The generation it was born in.
    pub generation: u32,
    /// Its parents.
    pub parents: Option<(IndividualId, IndividualId)>,
    /// Its body genotype.
    pub body: BodyGenotype,
    /// Its inherited (pre-learning) brain.
    pub brain: BrainGenotype,
    /// What its evaluation produced.
    pub result: JobResult,
    /// Why its evaluation failed, if it did (then `result` is a zero-fitness placeholder).
    pub error: Option<coevo_common::outcome::JobFailure>,
    /// CPU seconds its evaluation took (None where not recorded: a failed job, or a database
    /// written before coevo recorded it). Bookkeeping, never part of the science.
    pub cpu_seconds: Option<f64>,
}

impl Individual {
    /// The brain it passes on: learned (Lamarckian) or inherited (Darwinian).
    pub fn brain_passed_on(&self, system: System) -> &BrainGenotype {
        match system {
            System::Lamarckian => &self.result.learned_brain,
            System::Darwinian => &self.brain,
        }
    }
}

fn id(purpose: Purpose, generation: u32, individual: u64) -> StreamId {
    StreamId {
        purpose,
        generation: u64::from(generation),
        individual,
    }
}

/// The id of offspring `i` of generation `g >= 1`.
pub fn offspring_id(config: &ExperimentConfig, generation: u32, i: usize) -> IndividualId {
    (config.population + (generation as usize - 1) * config.offspring + i) as IndividualId
}

fn job(
    config: &ExperimentConfig,
    generation: u32,
    index: u64,
    body: BodyGenotype,
    brain: BrainGenotype,
) -> Job {
    Job {
        body,
        brain,
        query: config.query,
        config: config.eval(),
        seed: derive_seed(Seed(config.seed), id(Purpose::Learning, generation, index)),
        learn: true,
    }
}

/// The initial population: `population` random genotypes; returns them and the innovation
/// tracker after creating them.
pub fn initial(config: &ExperimentConfig) -> (Vec<Candidate>, InnovationTracker) {
    let seed = Seed(config.seed);
    let mut tracker = InnovationTracker::new();
    let candidates = (0..config.population as u64)
        .map(|i| {
            let body = BodyGenotype::random(
                &mut tracker,
                &config.variation.cppn,
                &mut stream(seed, id(Purpose::InitialBody, 0, i)),
            );
            let brain = BrainGenotype::random(&mut stream(seed, id(Purpose::InitialBrain, 0, i)));
            Candidate {
                id: i,
                generation: 0,
                parents: None,
                job: job(config, 0, i, body, brain),
            }
        })
        .collect();
    (candidates, tracker)
}

/// The offspring of `generation` (>= 1) from `population` (the survivors of the generation
/// before, best first) and the tracker as it was after that generation; returns them and the
/// tracker after creating them.
pub fn offspring_of(
    config: &ExperimentConfig,
    generation: u32,
    population: &[&Individual],
    tracker: &InnovationTracker,
) -> (Vec<Candidate>, InnovationTracker) {
    let seed = Seed(config.seed);
    let mut tracker = tracker.clone();
    let fitness: Vec<f64> = population.iter().map(|i| i.result.post_fitness).collect();
    let pairs = select_parents(
        &fitness,
        config.offspring,
        config.tournament_size,
        &mut stream(seed, id(Purpose::ParentSelection, generation, 0)),
    );
    fn parent(i: &Individual, system: System) -> Parent<'_> {
        Parent {
            body: &i.body,
            brain: i.brain_passed_on(system),
            pre_fitness: i.result.pre_fitness,
            post_fitness: i.result.post_fitness,
        }
    }
    let candidates = pairs
        .iter()
        .enumerate()
        .map(|(k, &(a, b))| {
            let k64 = k as u64;
            let (body, brain) = offspring(
                parent(population[a], config.system),
                parent(population[b], config.system),
                config.body,
                &config.variation,
                &mut tracker,
                OffspringStreams {
                    crossover: &mut stream(seed, id(Purpose::BodyCrossover, generation, k64)),
                    body_mutation: &mut stream(seed, id(Purpose::BodyMutation, generation, k64)),
                    brain_mutation: &mut stream(seed, id(Purpose::BrainMutation, generation, k64)),
                },
            );
            Candidate {
                id: offspring_id(config, generation, k),
                generation,
                parents: Some((population[a].id, population[b].id)),
                job: job(config, generation, k64, body, brain),
            }
        })
        .collect();
    (candidates, tracker)
}

/// The next population's ids, best first.
pub fn next_population(
    config: &ExperimentConfig,
    old: &[&Individual],
    new: &[&Individual],
) -> Vec<IndividualId> {
    let f = |v: &[&Individual]| v.iter().map(|i| i.result.post_fitness).collect::<Vec<_>>();
    survivors(&f(old), &f(new), config.population, config.survivors)
        .into_iter()
        .map(|k| {
            if k < old.len() {
                old[k].id
            } else {
                new[k - old.len()].id
            }
        })
        .collect()
}

/// The first population: generation 0 ranked best first.
pub fn first_population(config: &ExperimentConfig, initial: &[&Individual]) -> Vec<IndividualId> {
    next_population(config, &[], initial)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Preset;
    use coevo_common::evaluate::placeholder;
    use coevo_common::evolve::BodyMode;
    use coevo_common::genotype::brain::BrainLayout;

    /// A hand-made evaluated population from the initial candidates: fitness by index, and a
    /// "learned" brain that differs from the inherited one exactly at the body's entries.
    fn population(config: &ExperimentConfig) -> (Vec<Individual>, InnovationTracker) {
        let (candidates, tracker) = initial(config);
        let individuals = candidates
            .into_iter()
            .map(|c| {
                let mut result = placeholder(&c.job);
                result.pre_fitness = c.id as f64;
                result.post_fitness = 10.0 - c.id as f64;
                result.invalid = false;
                let layout = BrainLayout::of(&result.tree).unwrap();
                let learned: Vec<f64> = layout
                    .extract(&c.job.brain)
                    .iter()
                    .map(|w| w + 100.0)
                    .collect();
                result.learned_weights = learned;
                result.restore_learned_brain(&c.job.brain);
                Individual {
                    id: c.id,
                    generation: 0,
                    parents: None,
                    body: c.job.body,
                    brain: c.job.brain,
                    result,
                    error: None,
                    cpu_seconds: None,
                }
            })
            .collect();
        (individuals, tracker)
    }

    fn config(system: System, body: BodyMode) -> ExperimentConfig {
        let mut c = Preset::Smoke.config();
        c.system = system;
        c.body = body;
        // No brain mutation: the child's brain is exactly the chosen parent's.
        c.variation.brain.rate = 0.0;
        c
    }

    #[test]
    fn lamarckian_children_inherit_learned_weights_darwinian_the_inherited() {
        for system in [System::Lamarckian, System::Darwinian] {
            let c = config(system, BodyMode::Evolving);
            let (pop, tracker) = population(&c);
            let refs: Vec<&Individual> = pop.iter().collect();
            let (kids, _) = offspring_of(&c, 1, &refs, &tracker);
            for kid in &kids {
                let (a, b) = kid.parents.unwrap();
                let (pa, pb) = (&pop[a as usize], &pop[b as usize]);
                // The brain comes from the parent with the higher pre-learning fitness.
                let source = if pb.result.pre_fitness > pa.result.pre_fitness {
                    pb
                } else {
                    pa
                };
                let expected = match system {
                    System::Lamarckian => &source.result.learned_brain,
                    System::Darwinian => &source.brain,
                };
                assert_eq!(&kid.job.brain, expected);
                // Learned and inherited brains differ exactly at the source body's entries.
                let layout = BrainLayout::of(&source.result.tree).unwrap();
                let used: std::collections::BTreeSet<_> =
                    layout.entries().iter().copied().collect();
                for r in 0..coevo_common::genotype::brain::ROWS {
                    for s in 0..coevo_common::genotype::brain::SLOTS {
                        let differs =
                            source.result.learned_brain.get(r, s) != source.brain.get(r, s);
                        assert_eq!(differs, used.contains(&(r, s)));
                    }
                }
            }
        }
    }

    #[test]
    fn frozen_bodies_never_change() {
        let c = config(System::Lamarckian, BodyMode::Frozen);
        let (pop, tracker) = population(&c);
        let refs: Vec<&Individual> = pop.iter().collect();
        let (kids, after) = offspring_of(&c, 1, &refs, &tracker);
        for kid in &kids {
            let (a, _) = kid.parents.unwrap();
            assert_eq!(kid.job.body, pop[a as usize].body);
        }
        assert_eq!(after, tracker, "no mutation, no new innovation");
        // Evolving bodies do change.
        let c = config(System::Lamarckian, BodyMode::Evolving);
        let (kids, _) = offspring_of(&c, 1, &refs, &tracker);
        assert!(
            kids.iter()
                .any(|k| pop.iter().all(|p| p.body != k.job.body))
        );
    }

    #[test]
    fn offspring_are_remade_identically() {
        let c = config(System::Darwinian, BodyMode::Evolving);
        let (pop, tracker) = population(&c);
        let refs: Vec<&Individual> = pop.iter().collect();
        let (a, ta) = offspring_of(&c, 1, &refs, &tracker);
        let (b, tb) = offspring_of(&c, 1, &refs, &tracker);
        assert_eq!(ta, tb);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!((x.id, x.parents), (y.id, y.parents));
            assert_eq!(x.job, y.job);
        }
        assert_eq!(a[0].id, c.population as u64);
    }

    #[test]
    fn survivors_keep_the_best_and_ids_follow() {
        let c = config(System::Lamarckian, BodyMode::Evolving);
        let (pop, _) = population(&c);
        let refs: Vec<&Individual> = pop.iter().collect();
        // post fitness 10 - id: generation 0 ranks by id.
        let first = first_population(&c, &refs);
        assert_eq!(first, (0..c.population as u64).collect::<Vec<_>>());
        let next = next_population(&c, &refs[..4], &refs[4..]);
        // elitist-half, mu 6, lambda 2 new: best 4 of old (0..4), plus 4 and 5.
        assert_eq!(next, vec![0, 1, 2, 3, 4, 5]);
    }
}
