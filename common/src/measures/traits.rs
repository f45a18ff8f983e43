//! The morphological measures of docs/science.md section 9: the 8 traits of the paper and the counts behind
//! them, all pure functions of the tree and its grid cells.

use crate::body::grid::{Cell, Placed, place};
use crate::body::{BodyTree, ModuleType, TreeError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Every measure of one body. Field order is the order of the CLI's JSON output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measures {
    /// Modules, the core included.
    pub m: usize,
    /// Bricks.
    pub b: usize,
    /// Active hinges.
    pub h: usize,
    /// Non-core modules without children.
    pub leaves: usize,
    /// Extent of the occupied cells along x (D).
    pub depth: i32,
    /// Extent along y (W).
    pub width: i32,
    /// Extent along z (H).
    pub height: i32,
    /// m / max_modules.
    pub rel_size: f64,
    /// min(D, W) / max(D, W).
    pub proportion: f64,
    /// leaves / l_max.
    pub rel_num_limbs: f64,
    /// The best mirror symmetry over the three planes through the core.
    pub symmetry: f64,
    /// Fully branched bricks (and core) over the possible number.
    pub branching: f64,
    /// m / (D * W * H).
    pub coverage: f64,
    /// b / m.
    pub rel_num_bricks: f64,
    /// h / m.
    pub rel_num_hinges: f64,
    /// Non-core modules with exactly one child, over m - 2.
    pub length_of_limbs: f64,
    /// Hinges with a child, over m - 2.
    pub joints: f64,
}

/// The names of the 8 traits the paper analyses, in its order.
pub const TRAITS: [&str; 8] = [
    "rel_size",
    "proportion",
    "rel_num_limbs",
    "symmetry",
    "branching",
    "coverage",
    "rel_num_bricks",
    "rel_num_hinges",
];

impl Measures {
    /// The 8 traits in the order of [`TRAITS`].
    pub fn traits(&self) -> [f64; 8] {
        [
            self.rel_size,
            self.proportion,
            self.rel_num_limbs,
            self.symmetry,
            self.branching,
            self.coverage,
            self.rel_num_bricks,
            self.rel_num_hinges,
        ]
    }
}

/// The largest number of limbs (leaves) a body of m modules can have.
pub fn max_limbs(m: usize) -> usize {
    if m < 6 {
        m.saturating_sub(1)
    } else {
        2 * ((m - 6) / 3) + (m - 6) % 3 + 4
    }
}

fn ratio(num: usize, den: usize) -> f64 {
    if den == 0 {
        0.0
    } else {
        num as f64 / den as f64
    }
}

/// The measures of `tree`, with `max_modules` for the relative size.
pub fn measure(tree: &BodyTree, max_modules: usize) -> Result<Measures, TreeError> {
    Ok(measure_placed(&place(tree.root())?, max_modules))
}

/// The measures of a placed body.
pub fn measure_placed(placed: &[Placed], max_modules: usize) -> Measures {
    let m = placed.len();
    let count = |k: ModuleType| placed.iter().filter(|p| p.kind == k).count();
    let b = count(ModuleType::Brick);
    let h = count(ModuleType::Hinge);
    let non_core = || placed.iter().filter(|p| p.kind != ModuleType::Core);
    let leaves = non_core().filter(|p| p.child_count == 0).count();
    let extent = |axis: usize| {
        let lo = placed.iter().map(|p| p.cell[axis]).min().unwrap_or(0);
        let hi = placed.iter().map(|p| p.cell[axis]).max().unwrap_or(0);
        hi - lo + 1
    };
    let (d, w, ht) = (extent(0), extent(1), extent(2));
    let filled_bricks = placed
        .iter()
        .filter(|p| p.kind == ModuleType::Brick && p.child_count == 3)
        .count();
    let filled_core = placed
        .iter()
        .filter(|p| p.kind == ModuleType::Core && p.child_count == 4)
        .count();
    let branching_den = ((m as i64 - 2).div_euclid(3)).min(1 + b as i64);
    let branching = if branching_den <= 0 {
        0.0
    } else {
        (filled_bricks + filled_core) as f64 / branching_den as f64
    };
    let one_child = non_core().filter(|p| p.child_count == 1).count();
    let hinges_with_child = placed
        .iter()
        .filter(|p| p.kind == ModuleType::Hinge && p.child_count > 0)
        .count();
    let span = if m < 3 { 0 } else { m - 2 };
    Measures {
        m,
        b,
        h,
        leaves,
        depth: d,
        width: w,
        height: ht,
        rel_size: ratio(m, max_modules),
        proportion: f64::from(d.min(w)) / f64::from(d.max(w)),
        rel_num_limbs: ratio(leaves, max_limbs(m)),
        symmetry: symmetry(placed),
        branching,
        coverage: m as f64 / f64::from(d * w * ht),
        rel_num_bricks: ratio(b, m),
        rel_num_hinges: ratio(h, m),
        length_of_limbs: ratio(one_child, span),
        joints: ratio(hinges_with_child, span),
    }
}

/// The maximum over the planes x = 0, y = 0, z = 0 of the share of off-plane modules whose
/// mirror cell holds a module of the same type (0 when no module is off a plane).
pub fn symmetry(placed: &[Placed]) -> f64 {
    let by_cell: BTreeMap<Cell, ModuleType> = placed.iter().map(|p| (p.cell, p.kind)).collect();
    (0..3)
        .map(|axis| {
            let off: Vec<&Placed> = placed.iter().filter(|p| p.cell[axis] != 0).collect();
            let matched = off
                .iter()
                .filter(|p| {
                    let mut mirror = p.cell;
                    mirror[axis] = -mirror[axis];
                    by_cell.get(&mirror) == Some(&p.kind)
                })
                .count();
            ratio(matched, off.len())
        })
        .fold(0.0, f64::max)
}

/// Module path to grid cell, in canonical module order.
pub fn cells(placed: &[Placed]) -> Vec<(String, Cell)> {
    placed.iter().map(|p| (p.path.clone(), p.cell)).collect()
}
