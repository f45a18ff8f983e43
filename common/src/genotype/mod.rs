//! Genotypes: the CPPN body genome with NEAT operators ([`cppn`]), the body genotype that
//! wraps it with its query seed ([`body`]), and the direct-encoded brain ([`brain`]).

pub mod body;
pub mod brain;
pub mod cppn;

pub use body::BodyGenotype;
pub use brain::{BrainGenotype, BrainLayout};
pub use cppn::{CppnGenome, InnovationTracker};
