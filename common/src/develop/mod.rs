//! Development: the query mechanisms that turn a body genotype into a body tree
//! (docs/science.md section 3).
//!
//! A mechanism decides *which* cells to ask the CPPN about and in what order; the CPPN decides
//! what goes there. Both mechanisms share the [`Growth`] arena (cells, frames, occupancy, the
//! module limit) and differ only in how they pick the next face. A new mechanism is one new
//! [`QueryMechanism`] variant and one function over [`Growth`].

mod bfs;
mod random;

use crate::body::grid::{Axis, Cell, child_frame, step};
use crate::body::{BodyTree, Face, Module, ModuleType};
use crate::genotype::body::BodyGenotype;
use crate::genotype::cppn::CompiledCppn;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// How the CPPN is queried.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QueryMechanism {
    /// Breadth-first search from the core, faces in canonical order.
    Bfs,
    /// `random_queries` queries of sockets drawn uniformly among all open ones.
    Random,
}

crate::named_enum!(QueryMechanism, "query mechanism", { Bfs => "bfs", Random => "random" });

/// How the CPPN's outputs are turned into a decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decode {
    /// The largest output wins (the paper).
    Argmax,
    /// The smallest output wins (the original code).
    Argmin,
}

/// The limits of development.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DevelopConfig {
    /// At most this many modules, the core included.
    pub max_modules: usize,
    /// Queries made by the random mechanism.
    pub random_queries: usize,
    /// How outputs are decoded.
    pub decode: Decode,
}

impl Default for DevelopConfig {
    fn default() -> Self {
        DevelopConfig {
            max_modules: 10,
            random_queries: 9,
            decode: Decode::Argmax,
        }
    }
}

impl DevelopConfig {
    /// Checks the ranges, naming the offending key.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=1000).contains(&self.max_modules) {
            return Err(format!(
                "max_modules = {} must be from 1 to 1000",
                self.max_modules
            ));
        }
        if self.random_queries > 100_000 {
            return Err(format!(
                "random_queries = {} must be from 0 to 100000",
                self.random_queries
            ));
        }
        Ok(())
    }
}

/// Develops `genotype` into a body with `mechanism`. Pure: the same genotype, mechanism and
/// limits always give the same tree. The tree's children are in canonical face order.
pub fn develop(
    genotype: &BodyGenotype,
    mechanism: QueryMechanism,
    config: &DevelopConfig,
) -> BodyTree {
    let cppn = genotype.cppn.compile();
    let mut growth = Growth::new(&cppn, config);
    match mechanism {
        QueryMechanism::Bfs => bfs::grow(&mut growth),
        QueryMechanism::Random => {
            random::grow(&mut growth, genotype.query_seed, config.random_queries)
        }
    }
    growth.into_tree()
}

/// What the CPPN says about one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Leave the face empty.
    Empty,
    /// Place a module of this type with this rotation.
    Place(ModuleType, u8),
}

/// Decodes CPPN outputs (brick, hinge, empty, rotate-0, rotate-90); ties go to the lower
/// index.
pub fn decide(outputs: [f64; 5], decode: Decode) -> Decision {
    let pick = |values: &[f64]| {
        let mut best = 0;
        for (i, &v) in values.iter().enumerate().skip(1) {
            let better = match decode {
                Decode::Argmax => v > values[best],
                Decode::Argmin => v < values[best],
            };
            if better {
                best = i;
            }
        }
        best
    };
    let rotation = pick(&outputs[3..5]) as u8;
    match pick(&outputs[0..3]) {
        0 => Decision::Place(ModuleType::Brick, rotation),
        1 => Decision::Place(ModuleType::Hinge, rotation),
        _ => Decision::Empty,
    }
}

struct GrowNode {
    kind: ModuleType,
    rotation: u8,
    cell: Cell,
    forward: Axis,
    up: Axis,
    depth: u32,
    children: Vec<(Face, usize)>,
}

/// A body being grown: an arena of placed modules and the occupied cells.
pub struct Growth<'a> {
    cppn: &'a CompiledCppn,
    config: &'a DevelopConfig,
    nodes: Vec<GrowNode>,
    occupied: BTreeSet<Cell>,
}

impl<'a> Growth<'a> {
    fn new(cppn: &'a CompiledCppn, config: &'a DevelopConfig) -> Growth<'a> {
        Growth {
            cppn,
            config,
            nodes: vec![GrowNode {
                kind: ModuleType::Core,
                rotation: 0,
                cell: [0, 0, 0],
                forward: [1, 0, 0],
                up: [0, 0, 1],
                depth: 0,
                children: Vec::new(),
            }],
            occupied: BTreeSet::from([[0, 0, 0]]),
        }
    }

    /// True when the body has reached the module limit.
    fn is_full(&self) -> bool {
        self.nodes.len() >= self.config.max_modules
    }

    /// The faces of module `index`, in canonical order.
    fn faces(&self, index: usize) -> &'static [Face] {
        self.nodes[index].kind.faces()
    }

    /// Queries face `face` of module `index`: if its cell is free and the CPPN places a module
    /// there, attaches it and returns its index.
    fn query(&mut self, index: usize, face: Face) -> Option<usize> {
        let parent = &self.nodes[index];
        // The cell only depends on the face's direction, not on the child's rotation.
        let (forward, _) = child_frame(parent.forward, parent.up, face, 0);
        let cell = step(parent.cell, forward);
        if self.occupied.contains(&cell) {
            return None;
        }
        let depth = parent.depth + 1;
        let inputs = [
            f64::from(cell[0]),
            f64::from(cell[1]),
            f64::from(cell[2]),
            f64::from(depth),
            1.0,
        ];
        let Decision::Place(kind, rotation) =
            decide(self.cppn.evaluate(inputs), self.config.decode)
        else {
            return None;
        };
        let (forward, up) = child_frame(parent.forward, parent.up, face, rotation);
        let child = self.nodes.len();
        self.nodes.push(GrowNode {
            kind,
            rotation,
            cell,
            forward,
            up,
            depth,
            children: Vec::new(),
        });
        self.nodes[index].children.push((face, child));
        self.occupied.insert(cell);
        Some(child)
    }

    fn into_tree(self) -> BodyTree {
        fn build(nodes: &[GrowNode], i: usize) -> Module {
            let n = &nodes[i];
            let mut m = Module::new(n.kind, n.rotation);
            for &face in n.kind.faces() {
                if let Some(&(_, c)) = n.children.iter().find(|(f, _)| *f == face) {
                    m.children.push((face, build(nodes, c)));
                }
            }
            m
        }
        BodyTree::new(build(&self.nodes, 0))
            .expect("development only places modules in free cells on existing faces")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoding_picks_the_extreme_output_and_ties_go_low() {
        let out = [0.1, 0.7, 0.3, -0.2, 0.4];
        assert_eq!(
            decide(out, Decode::Argmax),
            Decision::Place(ModuleType::Hinge, 1)
        );
        assert_eq!(
            decide(out, Decode::Argmin),
            Decision::Place(ModuleType::Brick, 0)
        );
        assert_eq!(
            decide([0.0, 0.0, 0.9, 0.0, 0.0], Decode::Argmax),
            Decision::Empty
        );
        // Ties: the lower index (brick before hinge, rotate-0 before rotate-90).
        assert_eq!(
            decide([0.5, 0.5, 0.1, 0.2, 0.2], Decode::Argmax),
            Decision::Place(ModuleType::Brick, 0)
        );
        assert_eq!(
            decide([0.0; 5], Decode::Argmin),
            Decision::Place(ModuleType::Brick, 0)
        );
    }

    #[test]
    fn mechanisms_parse_by_name() {
        for m in QueryMechanism::ALL {
            assert_eq!(m.name().parse::<QueryMechanism>(), Ok(m));
        }
        assert!("dfs".parse::<QueryMechanism>().unwrap_err().contains("dfs"));
    }
}
