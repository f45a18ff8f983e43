//! Controllers: the CPG network that drives the hinges ([`cpg`]).

pub mod cpg;

pub use cpg::Cpg;
