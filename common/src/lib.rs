//! # coevo-common: the science of coevo
//!
//! Pure, deterministic and synchronous: everything here is a function of its inputs (random
//! streams are injected, derived from seeds), with no I/O, threads, clocks or OS randomness.
//! The same inputs give bit-identical outputs on any thread, process or machine of the same
//! target.
//!
//! ## Layout
//!
//! * [`evaluate`]: the crate's one entry point: a job (genotypes, configuration, seed) in, its
//!   result (body, learned brain, fitnesses, measures) out.
//! * [`outcome`]: what a job ended as, typed the same on every side: evaluated, or a failure
//!   naming its kind.
//! * [`config`]: the evaluation parameters, every key of docs/science.md with its default.
//! * [`rng`]: the named random generator and the derivation of streams from seeds.
//! * [`body`]: the modules, their grid layout and the checked body tree (JSON).
//! * [`genotype`]: the CPPN body genome with NEAT operators, the body genotype, the brain.
//! * [`develop`]: the query mechanisms (breadth-first search, random query).
//! * [`controller`]: the CPG network.
//! * [`scene`]: the physical robot: its boxes, links and joints, and the rapier3d world (the
//!   only module that names rapier types).
//! * [`simulate`]: one episode, closed loop or open loop, counted in steps.
//! * [`task`]: point navigation: targets, steering, the fitness of a trajectory.
//! * [`learn`]: RevDE as an ask/tell state machine.
//! * [`evolve`]: the evolution operators: tournaments, survivors, one offspring.
//! * [`measures`]: the morphological traits and the tree-edit distance.
//! * [`mjcf`]: the robot as a MuJoCo MJCF model.
//! * [`names`]: one table per enum for its names (`Display`, `FromStr`).
//!
//! No module is in a circle with another (`tests/tests/module_graph.rs` checks every crate).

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
pub mod outcome;
pub mod rng;
pub mod scene;
pub mod simulate;
pub mod task;

/// The version of the science: every stored result carries it. Bump it whenever a change
/// alters any computed value (golden tests catch accidental changes).
pub const SCIENCE_VERSION: u32 = 5;
