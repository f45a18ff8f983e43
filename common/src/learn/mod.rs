//! Lifetime learning: RevDE ([`revde`]).

pub mod revde;

pub use revde::{LearnOutcome, RevDe, RevDeConfig, learn};
