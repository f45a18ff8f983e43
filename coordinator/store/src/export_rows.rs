//! `coevo export individuals`' read: every individual of every run with its run's
//! condition, in order.

use crate::{Store, StoreError};
use coevo_common::develop::QueryMechanism;
use coevo_common::evolve::{BodyMode, System};
use coevo_common::measures::Measures;

/// One individual as `coevo export individuals` writes it.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportRow {
    /// Run id.
    pub run: i64,
    /// Query mechanism.
    pub query: QueryMechanism,
    /// Evolution system.
    pub system: System,
    /// Body mode.
    pub body: BodyMode,
    /// Repetition of the condition.
    pub repetition: u32,
    /// The run seed.
    pub seed: u64,
    /// Generation born.
    pub generation: u32,
    /// Id within the run.
    pub id: u64,
    /// First parent.
    pub parent1: Option<u64>,
    /// Second parent.
    pub parent2: Option<u64>,
    /// Fitness before learning.
    pub pre_fitness: f64,
    /// Fitness after learning.
    pub post_fitness: f64,
    /// Invalid flag.
    pub invalid: bool,
    /// Simulations run.
    pub simulations: u64,
    /// Measures.
    pub measures: Measures,
}

impl Store {
    /// Every individual of every run as export rows, ordered by run and id.
    pub fn export_rows(&self) -> Result<Vec<ExportRow>, StoreError> {
        let mut stmt = self
            .conn
            .prepare(
                "SELECT r.run_id, r.query, r.system, r.body, r.repetition, r.seed, i.generation, i.id,
                        i.parent1, i.parent2, i.pre_fitness, i.post_fitness, i.invalid, i.simulations, i.measures
                 FROM individuals i JOIN runs r ON r.run_id = i.run_id ORDER BY r.run_id, i.id",
            )
            .map_err(self.err())?;
        let rows = stmt
            .query_map([], |r| {
                Ok(RawExportRow {
                    run: r.get(0)?,
                    query: r.get(1)?,
                    system: r.get(2)?,
                    body: r.get(3)?,
                    repetition: r.get(4)?,
                    seed: r.get::<_, i64>(5)? as u64,
                    generation: r.get(6)?,
                    id: r.get::<_, i64>(7)? as u64,
                    parent1: r.get::<_, Option<i64>>(8)?.map(|v| v as u64),
                    parent2: r.get::<_, Option<i64>>(9)?.map(|v| v as u64),
                    pre_fitness: r.get(10)?,
                    post_fitness: r.get(11)?,
                    invalid: r.get(12)?,
                    simulations: r.get::<_, i64>(13)? as u64,
                    measures: r.get(14)?,
                })
            })
            .map_err(self.err())?;
        let mut out = Vec::new();
        for row in rows {
            let raw = row.map_err(self.err())?;
            out.push(ExportRow {
                run: raw.run,
                query: raw
                    .query
                    .parse()
                    .map_err(|e| self.corrupt("run query", e))?,
                system: raw
                    .system
                    .parse()
                    .map_err(|e| self.corrupt("run system", e))?,
                body: raw
                    .body
                    .parse()
                    .map_err(|e| self.corrupt("run body mode", e))?,
                repetition: raw.repetition,
                seed: raw.seed,
                generation: raw.generation,
                id: raw.id,
                parent1: raw.parent1,
                parent2: raw.parent2,
                pre_fitness: raw.pre_fitness,
                post_fitness: raw.post_fitness,
                invalid: raw.invalid,
                simulations: raw.simulations,
                measures: serde_json::from_str(&raw.measures)
                    .map_err(|e| self.corrupt("measures", e))?,
            });
        }
        Ok(out)
    }
}

/// An export row as SQLite gives it, before its text columns are decoded.
struct RawExportRow {
    run: i64,
    query: String,
    system: String,
    body: String,
    repetition: u32,
    seed: u64,
    generation: u32,
    id: u64,
    parent1: Option<u64>,
    parent2: Option<u64>,
    pre_fitness: f64,
    post_fitness: f64,
    invalid: bool,
    simulations: u64,
    measures: String,
}
