//! # coevo-experiment: what an experiment is, pure
//!
//! An experiment's configuration and presets, the evolutionary algorithm's steps and the runs
//! of the paper's study: the types the store persists and the driver advances, with nothing of
//! storage, threads, the network or clocks (the driver, which runs them against an evaluator
//! and the store, is the coordinator's `driver`). A single run and the paper's whole study are
//! both a list of runs in one database.
//!
//! ## Layout
//!
//! * [`config`]: [`config::ExperimentConfig`], every key of docs/science.md in TOML, the presets
//!   `paper`, `quick` and `smoke`, validation naming the key;
//! * [`toml_error`]: a TOML file's error said for a person: line, key, the problem in words,
//!   "did you mean".
//! * [`ea`]: the evolutionary algorithm's state and steps (docs/science.md section 7):
//!   candidates, evaluated individuals, the next population;
//! * this file: [`study_plan`], the runs of the paper's design.

pub mod config;
pub mod ea;
pub mod toml_error;

use coevo_common::develop::QueryMechanism;
use coevo_common::evolve::{BodyMode, System};
use coevo_common::rng::{Purpose, Seed, StreamId, derive_seed};
use config::ExperimentConfig;

/// The runs of the paper's design: query {bfs, random} x system {lamarckian, darwinian} x
/// `runs` repetitions, each with its frozen-body control. Repetition r of every condition (and
/// its control) shares one seed, derived from the study seed: the conditions start from the
/// same genotypes, and each control from exactly its run's initial robots.
pub fn study_plan(base: &ExperimentConfig, runs: u32, seed: u64) -> Vec<(u32, ExperimentConfig)> {
    let mut out = Vec::new();
    for query in QueryMechanism::ALL {
        for system in [System::Lamarckian, System::Darwinian] {
            for body in [BodyMode::Evolving, BodyMode::Frozen] {
                for r in 0..runs {
                    let mut c = base.clone();
                    c.query = query;
                    c.system = system;
                    c.body = body;
                    c.seed = derive_seed(
                        Seed(seed),
                        StreamId {
                            purpose: Purpose::RunSeed,
                            generation: 0,
                            individual: u64::from(r),
                        },
                    );
                    out.push((r, c));
                }
            }
        }
    }
    out
}
