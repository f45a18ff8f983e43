//! `coevo fidelity`: how much a stored fitness owes to the simulation's settings. The N best
//! robots of each run (valid, with hinges) are simulated again with their learned brains,
//! first under the run's own physics, which must reproduce the stored fitness bit for bit (an
//! error otherwise: the database and this binary disagree), then under a finer setting
//! (a higher physics rate, more solver iterations, every box a collider by default). It
//! prints per robot the stored, replayed and fine fitness and displacement, and the median
//! ratio of fine to stored fitness over the robots whose stored fitness is positive
//! (docs/science.md section 11).

use crate::storage::{Store, StoreError};
use coevo_common::config::EvalConfig;
use coevo_common::scene::CollisionShapes;
use coevo_common::simulate::{Probe, resimulate};
use serde_json::{Value, json};
use std::path::PathBuf;

/// Why a fidelity check failed.
#[derive(Debug, thiserror::Error)]
pub enum FidelityError {
    /// The database refused.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// No such run.
    #[error("the database has no run {0}")]
    NoRun(i64),
    /// The finer setting is not a valid configuration.
    #[error("the finer physics setting is invalid: {0}")]
    Settings(String),
    /// A stored body does not build.
    #[error("run {run} individual {id}: {message}")]
    Body {
        /// The run.
        run: i64,
        /// The individual.
        id: u64,
        /// What is wrong.
        message: String,
    },
    /// The run's own physics did not reproduce the stored fitness.
    #[error(
        "run {run} individual {id}: replayed fitness {replayed}, the database holds {stored}: not reproduced (a database of another science version or build?)"
    )]
    Mismatch {
        /// The run.
        run: i64,
        /// The individual.
        id: u64,
        /// The stored fitness.
        stored: f64,
        /// The replayed fitness.
        replayed: f64,
    },
}

/// What to check.
#[derive(Debug, Clone)]
pub struct FidelityOptions {
    /// The database.
    pub db: PathBuf,
    /// One run (None: every run).
    pub run: Option<i64>,
    /// The best robots of each run.
    pub top: usize,
    /// The finer setting's physics rate (Hz).
    pub physics_hz: u32,
    /// Its solver iterations.
    pub solver_iterations: u32,
    /// Its collision shapes.
    pub collision: CollisionShapes,
}

/// The finer setting of `config`.
pub fn finer(config: &EvalConfig, options: &FidelityOptions) -> Result<EvalConfig, FidelityError> {
    let mut fine = config.clone();
    fine.physics.physics_hz = options.physics_hz;
    fine.physics.solver_iterations = options.solver_iterations;
    fine.physics.collision_shapes = options.collision;
    fine.validate().map_err(FidelityError::Settings)?;
    Ok(fine)
}

/// The median of `v` (NaN when empty).
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Runs the check; returns the report (`robots`, `median_fitness_ratio`, the settings).
pub fn run(options: &FidelityOptions) -> Result<Value, FidelityError> {
    let store = Store::open_read_only(&options.db)?;
    let runs = store.runs()?;
    let runs: Vec<_> = match options.run {
        Some(r) => vec![
            runs.into_iter()
                .find(|x| x.run_id == r)
                .ok_or(FidelityError::NoRun(r))?,
        ],
        None => runs,
    };
    let mut robots = Vec::new();
    let mut ratios = Vec::new();
    for record in &runs {
        let config = record.config.eval();
        let fine = finer(&config, options)?;
        // Best first among the valid robots with hinges; ties by id, so the choice is the
        // same every time.
        let mut rows: Vec<_> = store
            .report_rows(record.run_id)?
            .into_iter()
            .filter(|r| !r.failed && !r.invalid && r.measures.h > 0)
            .collect();
        rows.sort_by(|a, b| {
            b.post_fitness
                .total_cmp(&a.post_fitness)
                .then(a.id.cmp(&b.id))
        });
        let ids: Vec<u64> = rows.iter().take(options.top).map(|r| r.id).collect();
        let mut candidates = store.individuals(record.run_id, &ids)?;
        candidates.sort_by_key(|i| ids.iter().position(|&x| x == i.id));
        for ind in candidates.into_iter().take(options.top) {
            let body = |e: coevo_common::genotype::brain::LayoutError| FidelityError::Body {
                run: record.run_id,
                id: ind.id,
                message: e.to_string(),
            };
            let weights = &ind.result.learned_weights;
            let replayed =
                resimulate(&ind.result.tree, weights, &config, Probe::default()).map_err(body)?;
            let stored = ind.result.post_fitness;
            if replayed.fitness.to_bits() != stored.to_bits() {
                return Err(FidelityError::Mismatch {
                    run: record.run_id,
                    id: ind.id,
                    stored,
                    replayed: replayed.fitness,
                });
            }
            let fine_run =
                resimulate(&ind.result.tree, weights, &fine, Probe::default()).map_err(body)?;
            // A ratio means something for a robot that made progress (fitness > 0) only.
            if stored > 0.0 {
                ratios.push(fine_run.fitness / stored);
            }
            robots.push(json!({
                "run": record.run_id,
                "id": ind.id,
                "generation": ind.generation,
                "stored_fitness": stored,
                "replayed_fitness": replayed.fitness,
                "fine_fitness": fine_run.fitness,
                "stored_displacement": replayed.displacement,
                "fine_displacement": fine_run.displacement,
                "fine_invalid": fine_run.episode.as_ref().is_some_and(|e| e.invalid),
            }));
        }
    }
    Ok(json!({
        "fine": {
            "physics_hz": options.physics_hz,
            "solver_iterations": options.solver_iterations,
            "collision_shapes": options.collision.to_string(),
        },
        "robots": robots,
        "median_fitness_ratio": median(ratios),
    }))
}

/// The report as a table.
pub fn table(report: &Value) -> String {
    let mut out = format!(
        "{:>4} {:>6} {:>4}  {:>10} {:>10} {:>10}  {:>8} {:>8}\n",
        "run", "id", "gen", "stored", "replayed", "fine", "disp", "fine disp"
    );
    for r in report["robots"].as_array().into_iter().flatten() {
        out.push_str(&format!(
            "{:>4} {:>6} {:>4}  {:>10.4} {:>10.4} {:>10.4}  {:>8.3} {:>8.3}\n",
            r["run"].as_i64().unwrap_or(0),
            r["id"].as_u64().unwrap_or(0),
            r["generation"].as_u64().unwrap_or(0),
            r["stored_fitness"].as_f64().unwrap_or(f64::NAN),
            r["replayed_fitness"].as_f64().unwrap_or(f64::NAN),
            r["fine_fitness"].as_f64().unwrap_or(f64::NAN),
            r["stored_displacement"].as_f64().unwrap_or(f64::NAN),
            r["fine_displacement"].as_f64().unwrap_or(f64::NAN),
        ));
    }
    let f = &report["fine"];
    out.push_str(&format!(
        "median fine / stored fitness: {:.3} (fine: {} Hz, {} solver iterations, {} collision shapes; every stored fitness reproduced bit for bit)\n",
        report["median_fitness_ratio"].as_f64().unwrap_or(f64::NAN),
        f["physics_hz"],
        f["solver_iterations"],
        f["collision_shapes"].as_str().unwrap_or("")
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_odd_and_even_samples() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
    }

    #[test]
    fn a_finer_setting_that_the_control_rate_does_not_divide_is_refused() {
        let config = crate::experiment::config::Preset::Quick.config().eval();
        let mut o = FidelityOptions {
            db: PathBuf::new(),
            run: None,
            top: 1,
            physics_hz: 240,
            solver_iterations: 4,
            collision: CollisionShapes::Full,
        };
        let fine = finer(&config, &o).unwrap();
        assert_eq!(fine.physics.physics_hz, 240);
        assert_eq!(fine.physics.collision_shapes, CollisionShapes::Full);
        o.physics_hz = 241;
        let e = finer(&config, &o).unwrap_err().to_string();
        assert!(e.contains("control_hz"), "{e}");
    }
}
