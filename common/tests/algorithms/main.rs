//! The science checked from outside the crate, in one test binary (one link instead of nine,
//! and libtest runs all of them on every core at once): each module is one part.

mod brain;
mod development;
mod evaluation;
mod locomotion;
mod measures;
mod neat;
mod physics;
mod revde;
mod vectors;
