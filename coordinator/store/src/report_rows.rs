//! The report's read: every individual of a run without its genotypes.

use crate::{Store, StoreError};
use coevo_common::body::BodyTree;
use coevo_common::measures::Measures;
use rusqlite::params;

/// One individual as the report reads it.
#[derive(Debug, Clone)]
pub struct ReportRow {
    /// Id within the run.
    pub id: u64,
    /// Generation born.
    pub generation: u32,
    /// Its parents.
    pub parents: Option<(u64, u64)>,
    /// Its body.
    pub tree: BodyTree,
    /// Fitness before learning.
    pub pre_fitness: f64,
    /// Fitness after learning.
    pub post_fitness: f64,
    /// Its measures.
    pub measures: Measures,
    /// Invalid flag.
    pub invalid: bool,
    /// Simulations run.
    pub simulations: u64,
    /// Physics steps taken.
    pub physics_steps: u64,
    /// CPU seconds of its evaluation, where recorded.
    pub cpu_seconds: Option<f64>,
    /// Whether its evaluation failed (its result is a placeholder).
    pub failed: bool,
}

impl Store {
    /// Every stored individual of a run as the report reads it (no genotypes), by id.
    pub fn report_rows(&self, run_id: i64) -> Result<Vec<ReportRow>, StoreError> {
        let mut stmt = self
            .conn
            .prepare(
                "SELECT id, generation, parent1, parent2, tree, pre_fitness, post_fitness, measures,
                        invalid, simulations, physics_steps, cpu_seconds, error IS NOT NULL
                 FROM individuals WHERE run_id = ?1 ORDER BY id",
            )
            .map_err(self.err())?;
        let rows = stmt
            .query_map(params![run_id], |r| {
                Ok((
                    r.get::<_, i64>(0)? as u64,
                    r.get::<_, u32>(1)?,
                    r.get::<_, Option<i64>>(2)?.zip(r.get::<_, Option<i64>>(3)?),
                    r.get::<_, String>(4)?,
                    r.get::<_, f64>(5)?,
                    r.get::<_, f64>(6)?,
                    r.get::<_, String>(7)?,
                    r.get::<_, bool>(8)?,
                    r.get::<_, i64>(9)? as u64,
                    r.get::<_, i64>(10)? as u64,
                    r.get::<_, Option<f64>>(11)?,
                    r.get::<_, bool>(12)?,
                ))
            })
            .map_err(self.err())?;
        let mut out = Vec::new();
        for row in rows {
            let (
                id,
                generation,
                parents,
                tree,
                pre,
                post,
                measures,
                invalid,
                sims,
                steps,
                cpu,
                failed,
            ) = row.map_err(self.err())?;
            out.push(ReportRow {
                id,
                generation,
                parents: parents.map(|(a, b)| (a as u64, b as u64)),
                tree: serde_json::from_str(&tree).map_err(|e| self.corrupt("body tree", e))?,
                pre_fitness: pre,
                post_fitness: post,
                measures: serde_json::from_str(&measures)
                    .map_err(|e| self.corrupt("measures", e))?,
                invalid,
                simulations: sims,
                physics_steps: steps,
                cpu_seconds: cpu,
                failed,
            });
        }
        Ok(out)
    }
}
