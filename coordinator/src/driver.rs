//! The driver: advances every unfinished run of a database one generation per round, hands
//! the round's jobs (of all runs together, so they interleave on the pool) to an evaluator,
//! stores each result as it arrives, then selects each run's survivors and records the
//! completed generation. A run killed at any point resumes from what is stored and ends
//! bit-identical to an uninterrupted one: a generation's candidates are remade from the stored
//! population and innovation tracker, and only those not yet stored are evaluated.

use crate::dispatch::BatchJob;
use crate::evaluator::{BatchEnd, Evaluator};
use crate::progress::Progress;
use coevo_common::evaluate::placeholder;
use coevo_common::genotype::cppn::InnovationTracker;
use coevo_experiment::config::ExperimentConfig;
use coevo_experiment::ea::{self, Candidate, Individual};
use coevo_store::{GenerationRecord, RunRecord, Store, StoreError};
use std::time::{Duration, Instant};

struct RunState {
    record: RunRecord,
    /// The current population, best first (empty before generation 0).
    population: Vec<Individual>,
    tracker: InnovationTracker,
    next: u32,
}

impl RunState {
    fn config(&self) -> &ExperimentConfig {
        &self.record.config
    }

    fn finished(&self) -> bool {
        self.next as usize >= self.config().generations
    }
}

struct RoundRun {
    state: usize,
    candidates: Vec<Candidate>,
    tracker_after: InnovationTracker,
    /// Evaluated candidates, by candidate index.
    done: Vec<Option<Individual>>,
}

/// What a finished drive did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DriveSummary {
    /// Runs in the database.
    pub runs: usize,
    /// Jobs evaluated by this drive (not counting those stored before it).
    pub evaluated: u64,
    /// Simulations those jobs ran.
    pub simulations: u64,
    /// Jobs of this drive that failed (stored as failed, with fitness 0, and selected like
    /// any other: the science refused them, or they were poison on the cluster).
    pub failed: u64,
    /// Whether the drive stopped early (a stop was asked for): resume it with `--resume`.
    pub interrupted: bool,
    /// On a stop: the results of jobs in flight that the drain waited for and stored.
    pub drained: usize,
    /// On a stop: jobs still running when the drain timeout ended it (recomputed on resume).
    pub abandoned: usize,
    /// Wall seconds the driver spent outside evaluation: making candidates, storing results,
    /// selecting survivors, showing progress.
    pub overhead_seconds: f64,
    /// Wall seconds of the whole drive.
    pub wall_seconds: f64,
}

/// Jobs a database's runs need in all, and how many are stored.
pub fn job_counts(store: &Store) -> Result<(u64, u64), StoreError> {
    let mut total = 0;
    let mut stored = 0;
    for run in store.runs()? {
        let c = &run.config;
        let n = c.population + c.offspring * (c.generations - 1);
        total += n as u64;
        let ids: Vec<u64> = (0..n as u64).collect();
        stored += store.stored_ids(run.run_id, &ids)?.len() as u64;
    }
    Ok((total, stored))
}

/// Runs every unfinished run of `store` to its end.
pub fn drive<V: Evaluator>(
    store: &Store,
    evaluator: &V,
    progress: &mut Progress,
) -> Result<DriveSummary, StoreError> {
    let mut states = Vec::new();
    for record in store.runs()? {
        let (population, tracker, next) = match store.last_generation(record.run_id)? {
            None => (Vec::new(), InnovationTracker::new(), 0),
            Some(g) => (
                store.individuals(record.run_id, &g.population)?,
                g.tracker,
                g.generation + 1,
            ),
        };
        states.push(RunState {
            record,
            population,
            tracker,
            next,
        });
    }
    let mut summary = DriveSummary {
        runs: states.len(),
        ..DriveSummary::default()
    };
    let start = Instant::now();
    let mut overhead = Duration::ZERO;
    loop {
        let setup = Instant::now();
        let mut round = Vec::new();
        for (i, s) in states.iter().enumerate().filter(|(_, s)| !s.finished()) {
            let (candidates, tracker_after) = if s.next == 0 {
                ea::initial(s.config())
            } else {
                let refs: Vec<&Individual> = s.population.iter().collect();
                ea::offspring_of(s.config(), s.next, &refs, &s.tracker)
            };
            let ids: Vec<u64> = candidates.iter().map(|c| c.id).collect();
            let stored = store.individuals(s.record.run_id, &ids)?;
            let done = candidates
                .iter()
                .map(|c| stored.iter().find(|ind| ind.id == c.id).cloned())
                .collect();
            round.push(RoundRun {
                state: i,
                candidates,
                tracker_after,
                done,
            });
        }
        if round.is_empty() {
            break;
        }
        let generations: Vec<u32> = round.iter().map(|r| states[r.state].next).collect();
        progress.stage(format!(
            "generation {}",
            generations.iter().min().copied().unwrap_or(0)
        ));
        // The round's pending jobs, all runs together.
        let mut pending = Vec::new();
        let mut jobs = Vec::new();
        for (r, rr) in round.iter().enumerate() {
            for (k, c) in rr.candidates.iter().enumerate() {
                if rr.done[k].is_none() {
                    pending.push((r, k));
                    jobs.push(BatchJob {
                        run: states[rr.state].record.run_id,
                        individual: c.id,
                        job: &c.job,
                    });
                }
            }
        }
        overhead += setup.elapsed();
        // The batch borrows the candidates' jobs; what is stored comes back here and goes
        // into the round after the batch.
        let mut finished: Vec<Option<Individual>> = vec![None; pending.len()];
        let end = evaluator.evaluate(&jobs, &mut |group| {
            let stored_at = Instant::now();
            let mut individuals = Vec::with_capacity(group.len());
            for (j, outcome) in group {
                let (r, k) = pending[j];
                let rr = &round[r];
                let c = &rr.candidates[k];
                let (result, error, cpu_seconds) = match outcome {
                    Ok(e) => (e.result, None, Some(e.cpu_seconds)),
                    Err(e) => (placeholder(&c.job), Some(e), None),
                };
                let ind = Individual {
                    id: c.id,
                    generation: c.generation,
                    parents: c.parents,
                    body: c.job.body.clone(),
                    brain: c.job.brain.clone(),
                    result,
                    error,
                    cpu_seconds,
                };
                individuals.push((j, states[rr.state].record.run_id, ind));
            }
            // The group that arrived together, in one transaction (coevo_store::Store::insert_individuals).
            let rows: Vec<(i64, &Individual)> = individuals
                .iter()
                .map(|(_, run, ind)| (*run, ind))
                .collect();
            store.insert_individuals(&rows)?;
            for (j, _, ind) in individuals {
                let (r, k) = pending[j];
                summary.evaluated += 1;
                summary.failed += u64::from(ind.error.is_some());
                summary.simulations += ind.result.simulations;
                progress.job_done(
                    ind.error.is_some(),
                    ind.result.post_fitness,
                    ind.result.simulations,
                    ind.result.simulations as f64
                        * round[r].candidates[k].job.config.task.sim_seconds,
                );
                finished[j] = Some(ind);
            }
            overhead += stored_at.elapsed();
            Ok(())
        })?;
        drop(jobs);
        for (j, ind) in finished.into_iter().enumerate() {
            if let Some(ind) = ind {
                let (r, k) = pending[j];
                round[r].done[k] = Some(ind);
            }
        }
        if let BatchEnd::Stopped { drained, abandoned } = end {
            // The round is incomplete: what was stored stays, selection waits for --resume.
            tracing::warn!(
                drained,
                abandoned,
                "stopped before the generation completed"
            );
            summary.interrupted = true;
            summary.drained = drained;
            summary.abandoned = abandoned;
            break;
        }
        let selection = Instant::now();
        for rr in round {
            let s = &mut states[rr.state];
            let new: Vec<Individual> = rr.done.into_iter().flatten().collect();
            let new_refs: Vec<&Individual> = new.iter().collect();
            let old_refs: Vec<&Individual> = s.population.iter().collect();
            let ids = if s.next == 0 {
                ea::first_population(s.config(), &new_refs)
            } else {
                ea::next_population(s.config(), &old_refs, &new_refs)
            };
            let population: Vec<Individual> = ids
                .iter()
                .filter_map(|id| {
                    s.population
                        .iter()
                        .chain(new.iter())
                        .find(|i| i.id == *id)
                        .cloned()
                })
                .collect();
            store.complete_generation(
                s.record.run_id,
                &GenerationRecord {
                    generation: s.next,
                    population: ids,
                    tracker: rr.tracker_after.clone(),
                },
            )?;
            s.population = population;
            s.tracker = rr.tracker_after;
            s.next += 1;
        }
        overhead += selection.elapsed();
    }
    progress.finish();
    summary.overhead_seconds = overhead.as_secs_f64();
    summary.wall_seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}
