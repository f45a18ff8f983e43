//! # coevo-common: the science of coevo
//!
//! Pure, deterministic and synchronous: everything here is a function of its inputs (random
//! streams are injected, derived from seeds), with no I/O, threads, clocks or OS randomness.
//! The same inputs give bit-identical outputs on any thread, process or machine of the same
//! target.
//!
//! ## Layout
//!
//! * [`rng`]: the named random generator and the derivation of streams from seeds.
//! * [`body`]: body trees (modules, faces, rotations, JSON) and their grid layout.
//! * [`genotype`]: the CPPN body genome with NEAT operators, the body genotype, the brain.
//! * [`develop`]: the query mechanisms (breadth-first search, random query).
//! * [`controller`]: the CPG network.
//! * [`learn`]: RevDE as an ask/tell state machine.
//! * [`measures`]: the morphological traits and the tree-edit distance.
//! * [`names`]: one table per enum for its names (`Display`, `FromStr`).

pub mod body;
pub mod config;
pub mod controller;
pub mod develop;
pub mod evaluate;
pub mod evolve;
pub mod genotype;
pub mod learn;
pub mod measures;
pub mod mjcf;
pub mod names;
pub mod rng;
pub mod scene;
pub mod simulate;
pub mod task;

/// The version of the science: every stored result carries it. Bump it whenever a change
/// alters any computed value (golden tests catch accidental changes).
pub const SCIENCE_VERSION: u32 = 5;
