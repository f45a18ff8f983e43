//! `coevo replay`: re-simulates a stored individual with its learned brain, checks that the
//! stored post-learning fitness is reproduced bit for bit, and writes its trajectory and MJCF.

use crate::robot_eval::{EvalCommandError, write_trajectory};
use crate::storage::{Store, StoreError};
use coevo_common::mjcf::to_mjcf;
use coevo_common::simulate::{Probe, Robot, simulate};
use serde_json::{Value, json};
use std::path::PathBuf;

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The database refused.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// No such run or individual.
    #[error("run {run} has no individual {id}")]
    NotFound {
        /// The run.
        run: i64,
        /// The individual.
        id: u64,
    },
    /// The body could not be simulated or a file written.
    #[error(transparent)]
    Eval(#[from] EvalCommandError),
    /// The replay did not reproduce the stored fitness.
    #[error("replay gave fitness {replayed}, the database holds {stored}: not reproduced")]
    Mismatch {
        /// The stored fitness.
        stored: f64,
        /// The replayed fitness.
        replayed: f64,
    },
}

/// What to replay and where to write.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The database.
    pub db: PathBuf,
    /// The run id (1 for a single run).
    pub run: i64,
    /// The individual's id within the run.
    pub individual: u64,
    /// Write the 5 Hz samples here.
    pub trajectory: Option<PathBuf>,
    /// Write the MJCF model here.
    pub mjcf: Option<PathBuf>,
}

/// Replays an individual; returns the report.
pub fn run(options: &ReplayOptions) -> Result<Value, ReplayError> {
    let store = Store::open(&options.db)?;
    let record = store
        .runs()?
        .into_iter()
        .find(|r| r.run_id == options.run)
        .ok_or(ReplayError::NotFound {
            run: options.run,
            id: options.individual,
        })?;
    let ind = store
        .individuals(options.run, &[options.individual])?
        .into_iter()
        .next()
        .ok_or(ReplayError::NotFound {
            run: options.run,
            id: options.individual,
        })?;
    let config = record.config.eval();
    let tree = &ind.result.tree;
    let robot = Robot::new(tree, &config).map_err(EvalCommandError::from)?;
    let episode = simulate(
        &robot,
        &ind.result.learned_weights,
        &config,
        Probe { sanity: true },
    );
    let hinges = robot.hinges();
    // A body without hinges is never simulated: its fitness is 0 by definition.
    let replayed = if hinges == 0 { 0.0 } else { episode.fitness };
    if let Some(path) = &options.trajectory {
        write_trajectory(path, &episode)?;
    }
    if let Some(path) = &options.mjcf {
        let xml = to_mjcf(tree, config.physics.collision_shapes, &config.physics).map_err(|e| {
            EvalCommandError::from(coevo_common::genotype::brain::LayoutError::from(e))
        })?;
        std::fs::write(path, xml).map_err(|source| EvalCommandError::Write {
            path: path.clone(),
            source,
        })?;
    }
    let stored = ind.result.post_fitness;
    if !ind.result.invalid && ind.error.is_none() && replayed.to_bits() != stored.to_bits() {
        return Err(ReplayError::Mismatch { stored, replayed });
    }
    Ok(json!({
        "run": options.run,
        "individual": options.individual,
        "generation": ind.generation,
        "stored_fitness": stored,
        "replayed_fitness": replayed,
        "reproduced": replayed.to_bits() == stored.to_bits(),
        "final_position": episode.samples.last().map_or([0.0; 3], |s| s.position),
        "hinges": hinges,
    }))
}
