//! `coevo status`'s reads, cheap while a study runs: what each run has stored, and when the
//! last rows were stored.

use crate::{Store, StoreError};
use rusqlite::params;

/// What one run has stored.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunTotals {
    /// Individuals stored.
    pub individuals: u64,
    /// Of which failed (placeholders with an error).
    pub failed: u64,
    /// Simulations they took.
    pub simulations: u64,
    /// CPU seconds they took (where recorded).
    pub cpu_seconds: f64,
}

impl Store {
    /// What run `run_id` has stored so far (for `coevo status`).
    pub fn run_totals(&self, run_id: i64) -> Result<RunTotals, StoreError> {
        self.conn
            .query_row(
                "SELECT COUNT(*), COALESCE(SUM(error IS NOT NULL), 0), COALESCE(SUM(simulations), 0),
                        COALESCE(SUM(cpu_seconds), 0.0)
                 FROM individuals INDEXED BY individuals_progress WHERE run_id = ?1",
                params![run_id],
                |r| {
                    Ok(RunTotals {
                        individuals: r.get::<_, i64>(0)? as u64,
                        failed: r.get::<_, i64>(1)? as u64,
                        simulations: r.get::<_, i64>(2)? as u64,
                        cpu_seconds: r.get(3)?,
                    })
                },
            )
            .map_err(self.err())
    }

    /// When the last `n` individuals (of all runs) were stored, oldest first (Unix seconds;
    /// rows stored before the column existed are left out).
    pub fn recent_store_times(&self, n: usize) -> Result<Vec<f64>, StoreError> {
        let mut stmt = self
            .conn
            .prepare(
                "SELECT stored_at FROM individuals INDEXED BY individuals_stored_at
                 WHERE stored_at IS NOT NULL ORDER BY stored_at DESC LIMIT ?1",
            )
            .map_err(self.err())?;
        let mut times = stmt
            .query_map(params![n as i64], |r| r.get::<_, f64>(0))
            .map_err(self.err())?
            .collect::<Result<Vec<f64>, _>>()
            .map_err(self.err())?;
        times.reverse();
        Ok(times)
    }
}
