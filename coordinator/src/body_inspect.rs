//! `coevo body ...`: measure, compare, develop and sample bodies from JSON files.
//!
//! Every function returns the JSON value the command prints, or an [`InspectError`] that
//! names the file and what is wrong with it.

use coevo_common::body::{BodyTree, place};
use coevo_common::develop::{DevelopConfig, QueryMechanism, develop};
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
use coevo_common::measures::traits::{cells, measure_placed};
use coevo_common::measures::tree_edit_distance;
use coevo_common::rng::{Purpose, Seed, StreamId, stream};
use serde_json::{Map, Value, json};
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

/// The measures of a tree with its cells, as `coevo body measures` prints them.
pub fn measures_json(tree: &BodyTree, max_modules: usize) -> Value {
    let placed = place(tree.root()).expect("a BodyTree is placeable by construction");
    let mut obj = match serde_json::to_value(measure_placed(&placed, max_modules)) {
        Ok(Value::Object(o)) => o,
        _ => Map::new(),
    };
    let mut map = Map::new();
    for (path, cell) in cells(&placed) {
        map.insert(path, json!(cell));
    }
    obj.insert("cells".into(), Value::Object(map));
    Value::Object(obj)
}

/// `coevo body measures`.
pub fn measures(path: &Path, max_modules: usize) -> Result<Value, InspectError> {
    Ok(measures_json(&read_tree(path)?, max_modules))
}

/// `coevo body ted`.
pub fn ted(a: &Path, b: &Path) -> Result<Value, InspectError> {
    let (a, b) = (read_tree(a)?, read_tree(b)?);
    Ok(json!({ "ted": tree_edit_distance(&a, &b) }))
}

fn develop_config(max_modules: usize) -> DevelopConfig {
    DevelopConfig {
        max_modules,
        ..DevelopConfig::default()
    }
}

/// `coevo body random`: the genotype of seed `seed` (the initial-body stream of a run with
/// that seed, individual 0, with a fresh innovation tracker) and its body.
pub fn random(mechanism: QueryMechanism, seed: u64, max_modules: usize) -> Value {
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
    json!({ "genome": genome, "tree": tree })
}

/// `coevo body develop`.
pub fn develop_file(
    path: &Path,
    mechanism: QueryMechanism,
    max_modules: usize,
) -> Result<Value, InspectError> {
    let genome = read_genome(path)?;
    Ok(develop(&genome, mechanism, &develop_config(max_modules)).to_json())
}
