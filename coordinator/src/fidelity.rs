//! `coevo fidelity`: how much a stored fitness owes to the simulation's settings. The N best
//! robots of each run (valid, with hinges) are simulated again with their learned brains,
//! first under the run's own physics, which must reproduce the stored fitness bit for bit (an
//! error otherwise: the database and this binary disagree), then under a finer setting
//! (a higher physics rate, more solver iterations, every box a collider by default). It
//! prints per robot the stored, replayed and fine fitness and displacement, and the median
//! ratio of fine to stored fitness over the robots whose stored fitness is positive
//! (docs/science.md section 11).

use crate::experiment::ea::Individual;
use crate::report::stats::median;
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

/// The finer physics setting a fidelity check compares against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FineSetting {
    /// Physics rate (Hz; the control rate must divide it).
    pub physics_hz: u32,
    /// Solver iterations.
    pub solver_iterations: u32,
    /// Which boxes are colliders.
    pub collision: CollisionShapes,
}

impl Default for FineSetting {
    /// 240 Hz, 4 solver iterations, every box a collider (docs/science.md section 11).
    fn default() -> FineSetting {
        FineSetting {
            physics_hz: 240,
            solver_iterations: 4,
            collision: CollisionShapes::Full,
        }
    }
}

impl FineSetting {
    /// `config` with this setting's physics.
    pub fn apply(&self, config: &EvalConfig) -> Result<EvalConfig, FidelityError> {
        let mut fine = config.clone();
        fine.physics.physics_hz = self.physics_hz;
        fine.physics.solver_iterations = self.solver_iterations;
        fine.physics.collision_shapes = self.collision;
        fine.validate().map_err(FidelityError::Settings)?;
        Ok(fine)
    }

    /// The setting as JSON (`physics_hz`, `solver_iterations`, `collision_shapes`).
    pub fn json(&self) -> Value {
        json!({
            "physics_hz": self.physics_hz,
            "solver_iterations": self.solver_iterations,
            "collision_shapes": self.collision.to_string(),
        })
    }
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
    /// The finer setting.
    pub fine: FineSetting,
}

/// One robot simulated again under its run's physics and under the finer setting.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotCheck {
    /// Its run.
    pub run: i64,
    /// Its id.
    pub id: u64,
    /// The generation it was born in.
    pub generation: u32,
    /// The stored post-learning fitness.
    pub stored_fitness: f64,
    /// The fitness under the run's own physics (equal to the stored one, bit for bit, when
    /// this build reproduces the database).
    pub replayed_fitness: f64,
    /// The fitness under the finer setting.
    pub fine_fitness: f64,
    /// The displacement under the run's own physics (m).
    pub stored_displacement: f64,
    /// The displacement under the finer setting (m).
    pub fine_displacement: f64,
    /// The finer setting's episode was invalid (the body flew off, a NaN).
    pub fine_invalid: bool,
}

impl RobotCheck {
    /// The run's own physics reproduced the stored fitness bit for bit.
    pub fn reproduced(&self) -> bool {
        self.replayed_fitness.to_bits() == self.stored_fitness.to_bits()
    }

    /// Fine / stored fitness, for a robot that made progress (stored fitness > 0) only.
    pub fn ratio(&self) -> Option<f64> {
        (self.stored_fitness > 0.0).then(|| self.fine_fitness / self.stored_fitness)
    }

    /// The check as a JSON object (the `robots` entries of `coevo fidelity --json`).
    pub fn json(&self) -> Value {
        json!({
            "run": self.run,
            "id": self.id,
            "generation": self.generation,
            "stored_fitness": self.stored_fitness,
            "replayed_fitness": self.replayed_fitness,
            "fine_fitness": self.fine_fitness,
            "stored_displacement": self.stored_displacement,
            "fine_displacement": self.fine_displacement,
            "fine_invalid": self.fine_invalid,
        })
    }
}

/// Simulates `ind` of run `run` again with its learned brain under `config` (the run's own
/// physics) and under `fine`. A mismatch with the stored fitness is not an error here:
/// [`RobotCheck::reproduced`] says.
pub fn check(
    run: i64,
    ind: &Individual,
    config: &EvalConfig,
    fine: &EvalConfig,
) -> Result<RobotCheck, FidelityError> {
    let body = |e: coevo_common::genotype::brain::LayoutError| FidelityError::Body {
        run,
        id: ind.id,
        message: e.to_string(),
    };
    let weights = &ind.result.learned_weights;
    let replayed = resimulate(&ind.result.tree, weights, config, Probe::default()).map_err(body)?;
    let fine_run = resimulate(&ind.result.tree, weights, fine, Probe::default()).map_err(body)?;
    Ok(RobotCheck {
        run,
        id: ind.id,
        generation: ind.generation,
        stored_fitness: ind.result.post_fitness,
        replayed_fitness: replayed.fitness,
        fine_fitness: fine_run.fitness,
        stored_displacement: replayed.displacement,
        fine_displacement: fine_run.displacement,
        fine_invalid: fine_run.episode.as_ref().is_some_and(|e| e.invalid),
    })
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
        let fine = options.fine.apply(&config)?;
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
            let c = check(record.run_id, &ind, &config, &fine)?;
            if !c.reproduced() {
                return Err(FidelityError::Mismatch {
                    run: record.run_id,
                    id: ind.id,
                    stored: c.stored_fitness,
                    replayed: c.replayed_fitness,
                });
            }
            ratios.extend(c.ratio());
            robots.push(c.json());
        }
    }
    Ok(json!({
        "fine": options.fine.json(),
        "robots": robots,
        "median_fitness_ratio": median(&ratios).unwrap_or(f64::NAN),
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
    fn a_finer_setting_that_the_control_rate_does_not_divide_is_refused() {
        let config = crate::experiment::config::Preset::Quick.config().eval();
        let mut setting = FineSetting::default();
        let fine = setting.apply(&config).unwrap();
        assert_eq!(fine.physics.physics_hz, 240);
        assert_eq!(fine.physics.solver_iterations, 4);
        assert_eq!(fine.physics.collision_shapes, CollisionShapes::Full);
        setting.physics_hz = 241;
        let e = setting.apply(&config).unwrap_err().to_string();
        assert!(e.contains("control_hz"), "{e}");
    }

    #[test]
    fn a_ratio_only_for_progress_and_reproduction_by_the_bits() {
        let mut c = RobotCheck {
            run: 1,
            id: 2,
            generation: 0,
            stored_fitness: 0.5,
            replayed_fitness: 0.5,
            fine_fitness: 0.6,
            stored_displacement: 1.0,
            fine_displacement: 1.1,
            fine_invalid: false,
        };
        assert!(c.reproduced());
        assert!((c.ratio().unwrap() - 1.2).abs() < 1e-12);
        c.replayed_fitness = f64::from_bits(0.5f64.to_bits() + 1);
        assert!(!c.reproduced());
        c.stored_fitness = 0.0;
        assert_eq!(c.ratio(), None);
        c.stored_fitness = -0.1;
        assert_eq!(c.ratio(), None);
    }
}
