//! The study report (SPEC section 8). So far: its statistics ([`stats`]); the figures, tables
//! and the `coevo report` page follow.

pub mod stats;
