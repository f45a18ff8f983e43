//! # coevo-report: reading results
//!
//! Everything that reads a study's database or simulates a stored robot again, with no async
//! runtime, RPC or network: it can run beside a running study, on a laptop with a copy of the
//! database, or (later) inside a service. The coordinator's `coevo` commands `report`,
//! `fidelity`, `replay`, `export` and `status` are glue over it.
//!
//! The results of `fidelity`, `replay` and `status` are typed reports
//! ([`fidelity::FidelityReport`], [`replay::ReplayReport`], [`status::StudyStatus`]): each
//! implements `serde::Serialize`, whose form (`serde_json::to_value(&report)`) is the command's
//! JSON, and `std::fmt::Display`, its text.
//!
//! ## Layout
//!
//! * [`report`]: `coevo report`: the study's analysis (docs/science.md section 8) as tables,
//!   figures, `report.html` and `report.md`, with the best robots' replay pages and the
//!   Fidelity section.
//! * [`fidelity`]: stored robots simulated again under a converged reference, in fitness
//!   units: per robot the difference, over a sample its median, 90th percentile and rank
//!   correlation, the reference's own error and the chaos floor.
//! * [`stats`]: the statistics (means with confidence intervals, Welch and Mann-Whitney
//!   tests, effect sizes, medians, quantiles, Spearman, PCA).
//! * [`replay`]: `coevo replay`: a stored individual simulated again, checked bit for bit,
//!   with its trajectory, servo targets and MJCF.
//! * [`replay_page`]: a robot's self-contained 3-D replay page (three.js, embedded from
//!   `assets/three/`).
//! * [`body_drawing`]: schematic drawings of bodies.
//! * [`figure_style`]: the embedded font (`assets/fonts/`), the condition colours, SVG and
//!   PNG output.
//! * [`export`]: `coevo export individuals` and `populations`.
//! * [`status`]: `coevo status`: a study's standing, read-only, while it runs.

pub mod body_drawing;
pub mod export;
pub mod fidelity;
pub mod figure_style;
pub mod replay;
pub mod replay_page;
pub mod report;
pub mod stats;
pub mod status;
