//! `coevo body ...`: measure, compare, develop and sample bodies from JSON files.
//!
//! Every command's function returns a typed report, or an [`InspectError`] that names the
//! file and what is wrong with it. A report serialises to the JSON the command prints (indented
//! by [`crate::json_output::pretty`]; these commands have no text form).

use coevo_common::body::{BodyTree, Cell, place};
use coevo_common::develop::{DevelopConfig, QueryMechanism, develop};
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
use coevo_common::measures::Measures;
use coevo_common::measures::traits::{cells, measure_placed};
use coevo_common::measures::tree_edit_distance;
use coevo_common::rng::{Purpose, Seed, StreamId, stream};
use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Why a body command failed.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// A file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file is not JSON.
    #[error("{} is not valid JSON", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parse error.
        source: serde_json::Error,
    },
    /// A file holds JSON that is not a valid tree or genome.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

fn read_json(path: &Path) -> Result<Value, InspectError> {
    let text = std::fs::read_to_string(path).map_err(|source| InspectError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| InspectError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Unwraps `{"<key>": inner, ...}` when the object has `key` and is not itself the thing.
fn unwrap_key<'a>(value: &'a Value, key: &str, own_key: &str) -> &'a Value {
    match value.as_object() {
        Some(obj) if !obj.contains_key(own_key) => obj.get(key).unwrap_or(value),
        _ => value,
    }
}

/// Reads a body tree file (a tree, or an object with a `tree` key).
pub fn read_tree(path: &Path) -> Result<BodyTree, InspectError> {
    let value = read_json(path)?;
    BodyTree::from_json(unwrap_key(&value, "tree", "type")).map_err(|e| InspectError::Invalid {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads a body tree file and refuses a body of more than `max_modules` modules, naming the
/// limit: the measures (a relative size over 1, for one) and the task are defined for the
/// bodies development can make.
pub fn read_tree_within(path: &Path, max_modules: usize) -> Result<BodyTree, InspectError> {
    let tree = read_tree(path)?;
    let modules = tree.module_count();
    if modules > max_modules {
        return Err(InspectError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "the body has {modules} modules, more than the limit of {max_modules} (--max-modules)"
            ),
        });
    }
    Ok(tree)
}

/// Reads a body genotype file (a genotype, or an object with a `genome` key).
pub fn read_genome(path: &Path) -> Result<BodyGenotype, InspectError> {
    let value = read_json(path)?;
    serde_json::from_value(unwrap_key(&value, "genome", "cppn").clone()).map_err(|e| {
        InspectError::Invalid {
            path: path.to_path_buf(),
            message: format!("not a valid body genotype: {e}"),
        }
    })
}

/// Every module's grid cell by its path, in placement order: a JSON object.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cells(pub Vec<(String, Cell)>);

impl Serialize for Cells {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(self.0.len()))?;
        for (path, cell) in &self.0 {
            map.serialize_entry(path, cell)?;
        }
        map.end()
    }
}

/// `coevo body measures`: every measure (JSON keys in [`Measures`]' field order), then
/// `cells`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeasuresReport {
    /// The measures.
    #[serde(flatten)]
    pub measures: Measures,
    /// Every module's cell.
    pub cells: Cells,
}

impl MeasuresReport {
    /// The measures of `tree` (`max_modules` scales its relative size) with its cells.
    pub fn of(tree: &BodyTree, max_modules: usize) -> MeasuresReport {
        let placed = place(tree.root()).expect("a BodyTree is placeable by construction");
        MeasuresReport {
            measures: measure_placed(&placed, max_modules),
            cells: Cells(cells(&placed)),
        }
    }
}

/// `coevo body ted`: the tree-edit distance of two bodies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct TedReport {
    /// The distance.
    pub ted: usize,
}

/// `coevo body random`: a random genotype and the body it develops into.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RandomBody {
    /// The genotype.
    pub genome: BodyGenotype,
    /// Its body.
    pub tree: BodyTree,
}

/// `coevo body develop`: the developed body, serialised as the JSON tree format.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct DevelopedBody {
    /// The body.
    pub tree: BodyTree,
}

/// `coevo body measures`.
pub fn measures(path: &Path, max_modules: usize) -> Result<MeasuresReport, InspectError> {
    Ok(MeasuresReport::of(
        &read_tree_within(path, max_modules)?,
        max_modules,
    ))
}

/// `coevo body ted`.
pub fn ted(a: &Path, b: &Path) -> Result<TedReport, InspectError> {
    let (a, b) = (read_tree(a)?, read_tree(b)?);
    Ok(TedReport {
        ted: tree_edit_distance(&a, &b),
    })
}

fn develop_config(max_modules: usize) -> DevelopConfig {
    DevelopConfig {
        max_modules,
        ..DevelopConfig::default()
    }
}

/// `coevo body random`: the genotype of seed `seed` (the initial-body stream of a run with
/// that seed, individual 0, with a fresh innovation tracker) and its body.
pub fn random(mechanism: QueryMechanism, seed: u64, max_modules: usize) -> RandomBody {
    let mut rng = stream(
        Seed(seed),
        StreamId {
            purpose: Purpose::InitialBody,
            generation: 0,
            individual: 0,
        },
    );
    let mut tracker = InnovationTracker::new();
    let genome = BodyGenotype::random(&mut tracker, &CppnMutationConfig::default(), &mut rng);
    let tree = develop(&genome, mechanism, &develop_config(max_modules));
    RandomBody { genome, tree }
}

/// `coevo body develop`.
pub fn develop_file(
    path: &Path,
    mechanism: QueryMechanism,
    max_modules: usize,
) -> Result<DevelopedBody, InspectError> {
    let genome = read_genome(path)?;
    Ok(DevelopedBody {
        tree: develop(&genome, mechanism, &develop_config(max_modules)),
    })
}
