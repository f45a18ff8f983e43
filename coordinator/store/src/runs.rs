//! What the driver reads back to continue a run: the runs and their configurations, the
//! completed generations (population and innovation tracker) and the stored individuals,
//! whole.

use crate::{Store, StoreError};
use coevo_common::body::BodyTree;
use coevo_common::evaluate::JobResult;
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::brain::BrainGenotype;
use coevo_common::genotype::cppn::InnovationTracker;
use coevo_common::measures::Measures;
use coevo_common::outcome::{FailureKind, JobFailure};
use coevo_experiment::config::ExperimentConfig;
use coevo_experiment::ea::{Individual, IndividualId};
use rusqlite::{OptionalExtension, params};

/// One run of the experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// Its id in the database.
    pub run_id: i64,
    /// Which repetition of its condition it is.
    pub repetition: u32,
    /// Its full configuration (query, system, body mode and seed included).
    pub config: ExperimentConfig,
}

/// A completed generation.
#[derive(Debug, Clone, PartialEq)]
pub struct GenerationRecord {
    /// The generation.
    pub generation: u32,
    /// The population after survivor selection, best first.
    pub population: Vec<IndividualId>,
    /// The innovation tracker after the generation's genotypes were made.
    pub tracker: InnovationTracker,
}

impl Store {
    /// Every run, by id.
    pub fn runs(&self) -> Result<Vec<RunRecord>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT run_id, repetition, config FROM runs ORDER BY run_id")
            .map_err(self.err())?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, u32>(1)?,
                    r.get::<_, String>(2)?,
                ))
            })
            .map_err(self.err())?;
        let mut out = Vec::new();
        for row in rows {
            let (run_id, repetition, text) = row.map_err(self.err())?;
            let config = toml::from_str(&text).map_err(|e| self.corrupt("run config", e))?;
            out.push(RunRecord {
                run_id,
                repetition,
                config,
            });
        }
        Ok(out)
    }

    /// The last completed generation of a run.
    pub fn last_generation(&self, run_id: i64) -> Result<Option<GenerationRecord>, StoreError> {
        let row: Option<(u32, String, String)> = self
            .conn
            .query_row(
                "SELECT generation, population, tracker FROM generations WHERE run_id = ?1 ORDER BY generation DESC LIMIT 1",
                params![run_id],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .optional()
            .map_err(self.err())?;
        row.map(|(generation, p, t)| {
            Ok(GenerationRecord {
                generation,
                population: serde_json::from_str(&p).map_err(|e| self.corrupt("population", e))?,
                tracker: serde_json::from_str(&t)
                    .map_err(|e| self.corrupt("innovation tracker", e))?,
            })
        })
        .transpose()
    }

    /// The populations of every completed generation of a run, in order.
    pub fn populations(&self, run_id: i64) -> Result<Vec<(u32, Vec<IndividualId>)>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT generation, population FROM generations WHERE run_id = ?1 ORDER BY generation")
            .map_err(self.err())?;
        let rows = stmt
            .query_map(params![run_id], |r| {
                Ok((r.get::<_, u32>(0)?, r.get::<_, String>(1)?))
            })
            .map_err(self.err())?;
        let mut out = Vec::new();
        for row in rows {
            let (g, p) = row.map_err(self.err())?;
            out.push((
                g,
                serde_json::from_str(&p).map_err(|e| self.corrupt("population", e))?,
            ));
        }
        Ok(out)
    }

    /// The stored individuals of a run with the given ids (missing ids are skipped).
    pub fn individuals(
        &self,
        run_id: i64,
        ids: &[IndividualId],
    ) -> Result<Vec<Individual>, StoreError> {
        let mut stmt = self
            .conn
            .prepare(
                "SELECT id, generation, parent1, parent2, body, tree, brain, learned_weights, pre_fitness,
                        post_fitness, learning_curve, measures, invalid, invalid_simulations, simulations,
                        physics_steps, science_version, error, cpu_seconds
                 FROM individuals WHERE run_id = ?1 AND id = ?2",
            )
            .map_err(self.err())?;
        let mut out = Vec::new();
        for &id in ids {
            let row = stmt
                .query_row(params![run_id, id as i64], |r| {
                    Ok(RawIndividual {
                        id: r.get::<_, i64>(0)? as u64,
                        generation: r.get(1)?,
                        parent1: r.get(2)?,
                        parent2: r.get(3)?,
                        body: r.get(4)?,
                        tree: r.get(5)?,
                        brain: r.get(6)?,
                        learned_weights: r.get(7)?,
                        pre_fitness: r.get(8)?,
                        post_fitness: r.get(9)?,
                        learning_curve: r.get(10)?,
                        measures: r.get(11)?,
                        invalid: r.get(12)?,
                        invalid_simulations: r.get::<_, i64>(13)? as u64,
                        simulations: r.get::<_, i64>(14)? as u64,
                        physics_steps: r.get::<_, i64>(15)? as u64,
                        science_version: r.get(16)?,
                        error: r.get(17)?,
                        cpu_seconds: r.get(18)?,
                    })
                })
                .optional()
                .map_err(self.err())?;
            if let Some(raw) = row {
                out.push(self.decode(raw)?);
            }
        }
        Ok(out)
    }

    /// Ids of a run's stored individuals among `ids`.
    pub fn stored_ids(
        &self,
        run_id: i64,
        ids: &[IndividualId],
    ) -> Result<Vec<IndividualId>, StoreError> {
        let mut stmt = self
            .conn
            .prepare("SELECT 1 FROM individuals WHERE run_id = ?1 AND id = ?2")
            .map_err(self.err())?;
        let mut out = Vec::new();
        for &id in ids {
            if stmt
                .exists(params![run_id, id as i64])
                .map_err(self.err())?
            {
                out.push(id);
            }
        }
        Ok(out)
    }

    fn decode(&self, raw: RawIndividual) -> Result<Individual, StoreError> {
        let body: BodyGenotype =
            serde_json::from_str(&raw.body).map_err(|e| self.corrupt("body genotype", e))?;
        let tree: BodyTree =
            serde_json::from_str(&raw.tree).map_err(|e| self.corrupt("body tree", e))?;
        let brain =
            BrainGenotype::from_le_bytes(&raw.brain).map_err(|e| self.corrupt("brain", e))?;
        let learned_weights: Vec<f64> = serde_json::from_str(&raw.learned_weights)
            .map_err(|e| self.corrupt("learned weights", e))?;
        let measures: Measures =
            serde_json::from_str(&raw.measures).map_err(|e| self.corrupt("measures", e))?;
        let learning_curve: Vec<f64> = serde_json::from_str(&raw.learning_curve)
            .map_err(|e| self.corrupt("learning curve", e))?;
        let mut individual = Individual {
            id: raw.id,
            generation: raw.generation,
            parents: raw
                .parent1
                .zip(raw.parent2)
                .map(|(a, b)| (a as u64, b as u64)),
            body,
            brain,
            result: JobResult {
                tree,
                measures,
                pre_fitness: raw.pre_fitness,
                post_fitness: raw.post_fitness,
                learned_weights,
                learned_brain: BrainGenotype::zeros(),
                learning_curve,
                simulations: raw.simulations,
                physics_steps: raw.physics_steps,
                invalid: raw.invalid,
                invalid_simulations: raw.invalid_simulations,
                science_version: raw.science_version,
            },
            // Stored in its Display form; text without a known kind (older databases) reads
            // as an evaluation failure.
            error: raw.error.map(|e| {
                e.parse()
                    .unwrap_or_else(|_| JobFailure::new(FailureKind::Evaluation, e))
            }),
            cpu_seconds: raw.cpu_seconds,
        };
        individual.result.restore_learned_brain(&individual.brain);
        Ok(individual)
    }
}

struct RawIndividual {
    id: u64,
    generation: u32,
    parent1: Option<i64>,
    parent2: Option<i64>,
    body: String,
    tree: String,
    brain: Vec<u8>,
    learned_weights: String,
    pre_fitness: f64,
    post_fitness: f64,
    learning_curve: String,
    measures: String,
    invalid: bool,
    invalid_simulations: u64,
    simulations: u64,
    physics_steps: u64,
    science_version: u32,
    error: Option<String>,
    cpu_seconds: Option<f64>,
}
