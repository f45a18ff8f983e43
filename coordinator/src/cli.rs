//! The command line: every command, flag and help text of `coevo`.

use clap::{Args, Parser, Subcommand, ValueEnum};
use coevo_common::develop::QueryMechanism;
use std::path::PathBuf;

/// coevo: brain-body co-evolution of modular robots, fast and bit-reproducible.
#[derive(Debug, Parser)]
#[command(name = "coevo", version)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The top-level commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect bodies: measures, tree-edit distance, development of genotypes.
    #[command(subcommand)]
    Body(BodyCommand),
}

/// A query mechanism on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum QueryArg {
    /// Breadth-first search from the core.
    Bfs,
    /// Random query of open sockets (9 queries).
    Random,
}

impl From<QueryArg> for QueryMechanism {
    fn from(q: QueryArg) -> Self {
        match q {
            QueryArg::Bfs => QueryMechanism::Bfs,
            QueryArg::Random => QueryMechanism::Random,
        }
    }
}

/// `coevo body ...`
#[derive(Debug, Subcommand)]
pub enum BodyCommand {
    /// Print the morphological measures and every module's grid cell of a body tree, as JSON.
    ///
    /// The keys are m, b, h, leaves, depth, width, height (the extents D, W, H), the 8 traits
    /// (rel_size, proportion, rel_num_limbs, symmetry, branching, coverage, rel_num_bricks,
    /// rel_num_hinges), length_of_limbs, joints, and cells: module path ("" for the core,
    /// then faces joined by "/") to [x, y, z].
    Measures {
        /// A body tree in the JSON tree format (or an object with a "tree" key, as printed by
        /// `coevo body random`).
        tree: PathBuf,
        /// Development limits.
        #[command(flatten)]
        limits: Limits,
    },
    /// Print the tree-edit distance between two body trees as {"ted": N}.
    ///
    /// Unit costs; modules labelled core/brick/hinge, every empty face an "e" leaf, children
    /// in canonical face order, rotations not labelled.
    Ted {
        /// The first body tree.
        a: PathBuf,
        /// The second body tree.
        b: PathBuf,
    },
    /// Print a random initial body genotype and the body it develops into, as
    /// {"genome": ..., "tree": ...}.
    Random {
        /// The query mechanism that develops it.
        #[arg(long, value_enum)]
        query: QueryArg,
        /// The seed of the genotype (the same seed always gives the same genotype).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Development limits.
        #[command(flatten)]
        limits: Limits,
    },
    /// Develop a body genotype into a body tree and print the tree.
    Develop {
        /// A body genotype as JSON (or an object with a "genome" key, as printed by
        /// `coevo body random`).
        genome: PathBuf,
        /// The query mechanism.
        #[arg(long, value_enum)]
        query: QueryArg,
        /// Development limits.
        #[command(flatten)]
        limits: Limits,
    },
}

/// Development limits shared by the body commands.
#[derive(Debug, Clone, Args)]
pub struct Limits {
    /// The module limit of development, core included (the relative size divides by it).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub max_modules: u32,
}
