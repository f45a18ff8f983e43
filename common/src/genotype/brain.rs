//! The brain genotype (docs/science.md section 4): a 440 x 14 array of CPG weights on the 2-D brain grid,
//! and the [`BrainLayout`] of one body: which rows and slots it uses, in the learner's order.
//!
//! Rows are the cells (x, y) of a 21 x 21 grid over [-10, 10]^2 without the core's cell:
//! row = (y + 10) * 21 + (x + 10), minus 1 past the core (a hinge in the core's column takes
//! row 220, see [`row_of`]). Slot 0 is a hinge's own weight,
//! slots 1-12 a connection to the neighbour at one of twelve (dx, dy) offsets, slot 13 a
//! connection to a hinge in the same (x, y) column.

use crate::body::grid::{Placed, place};
use crate::body::{BodyTree, ModuleType};
use crate::rng::{chance, gaussian, normal};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Rows of the brain genotype.
pub const ROWS: usize = 440;
/// Weights per row.
pub const SLOTS: usize = 14;
/// Half the side of the brain grid: x and y in [-RADIUS, RADIUS].
pub const RADIUS: i32 = 10;
/// The slot of a connection between two hinges in the same (x, y) column.
pub const SAME_COLUMN_SLOT: usize = 13;
/// The neighbour offsets of slots 1..=12.
pub const OFFSETS: [(i32, i32); 12] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (-1, 1),
    (1, -1),
    (2, 0),
    (0, 2),
    (-2, 0),
    (0, -2),
];
/// The version of the brain's serialised form.
pub const BRAIN_FORMAT: u32 = 1;

/// The row of brain-grid cell (x, y); None outside the grid. The core's cell (0, 0) has no row
/// of its own: a hinge in the core's column (above or below the core, a 3-D body) takes the
/// row the formula gives literally, k = 220 not reduced, which is the row of cell (1, 0)
/// (docs/science.md section 4; science version 2: before, such a body failed and
/// was stored with fitness 0).
pub fn row_of(x: i32, y: i32) -> Option<usize> {
    if x.abs() > RADIUS || y.abs() > RADIUS {
        return None;
    }
    let k = ((y + RADIUS) * (2 * RADIUS + 1) + (x + RADIUS)) as usize;
    let centre = (RADIUS * (2 * RADIUS + 1) + RADIUS) as usize;
    Some(if k > centre { k - 1 } else { k })
}

/// The slot of a connection from a hinge to a neighbour at offset (dx, dy): 1..=12 for the
/// listed offsets, 13 for (0, 0); None for any other offset.
pub fn slot_of(dx: i32, dy: i32) -> Option<usize> {
    if (dx, dy) == (0, 0) {
        return Some(SAME_COLUMN_SLOT);
    }
    OFFSETS.iter().position(|&o| o == (dx, dy)).map(|i| i + 1)
}

/// Brain mutation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BrainMutationConfig {
    /// Probability that a weight is mutated.
    pub rate: f64,
    /// Standard deviation of the normal noise added.
    pub sigma: f64,
}

impl Default for BrainMutationConfig {
    fn default() -> Self {
        BrainMutationConfig {
            rate: 0.8,
            sigma: 0.5,
        }
    }
}

/// The direct-encoded brain: ROWS x SLOTS weights, row-major.
///
/// The weights are shared between clones and copied on the first write
/// ([`Arc::make_mut`]): a job, its queue entry, the stored individual and a Lamarckian
/// child's starting point are the same 49 KB until one of them changes, which kept a
/// coordinator from holding several copies of every brain of a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct BrainGenotype {
    weights: Arc<Vec<f64>>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BrainForm {
    format: u32,
    rows: usize,
    slots: usize,
    weights: Vec<f64>,
}

impl Serialize for BrainGenotype {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        BrainForm {
            format: BRAIN_FORMAT,
            rows: ROWS,
            slots: SLOTS,
            weights: self.weights.to_vec(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for BrainGenotype {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<BrainGenotype, D::Error> {
        use serde::de::Error;
        let f = BrainForm::deserialize(d)?;
        if f.format != BRAIN_FORMAT {
            return Err(D::Error::custom(format!(
                "brain format {} is not supported (this build reads format {BRAIN_FORMAT})",
                f.format
            )));
        }
        if f.rows != ROWS || f.slots != SLOTS || f.weights.len() != ROWS * SLOTS {
            return Err(D::Error::custom(format!(
                "a brain must be {ROWS} x {SLOTS} weights, found {} x {} with {} weights",
                f.rows,
                f.slots,
                f.weights.len()
            )));
        }
        if let Some(i) = f.weights.iter().position(|w| !w.is_finite()) {
            return Err(D::Error::custom(format!(
                "brain weight at row {}, slot {} is not finite",
                i / SLOTS,
                i % SLOTS
            )));
        }
        Ok(BrainGenotype {
            weights: Arc::new(f.weights),
        })
    }
}

impl BrainGenotype {
    /// All weights zero.
    pub fn zeros() -> BrainGenotype {
        BrainGenotype {
            weights: Arc::new(vec![0.0; ROWS * SLOTS]),
        }
    }

    /// Every weight drawn from N(0, 1), row by row.
    pub fn random<R: Rng + ?Sized>(rng: &mut R) -> BrainGenotype {
        BrainGenotype {
            weights: Arc::new((0..ROWS * SLOTS).map(|_| normal(rng)).collect()),
        }
    }

    /// Each weight, with probability `rate`, gets N(0, sigma) added.
    pub fn mutate<R: Rng + ?Sized>(&mut self, config: &BrainMutationConfig, rng: &mut R) {
        for w in Arc::make_mut(&mut self.weights).iter_mut() {
            if chance(rng, config.rate) {
                *w += gaussian(rng, 0.0, config.sigma);
            }
        }
    }

    /// The weight at (row, slot).
    pub fn get(&self, row: usize, slot: usize) -> f64 {
        self.weights[row * SLOTS + slot]
    }

    /// Sets the weight at (row, slot).
    pub fn set(&mut self, row: usize, slot: usize, value: f64) {
        Arc::make_mut(&mut self.weights)[row * SLOTS + slot] = value;
    }

    /// All weights, row-major.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The weights as little-endian f64 bytes, row-major (the compact binary form).
    pub fn to_le_bytes(&self) -> Vec<u8> {
        self.weights.iter().flat_map(|w| w.to_le_bytes()).collect()
    }

    /// The compact binary form ([`BrainGenotype::to_le_bytes`]) without a copy where the
    /// machine itself is little-endian (the weights' own bytes), a copy elsewhere.
    pub fn le_bytes(&self) -> std::borrow::Cow<'_, [u8]> {
        if cfg!(target_endian = "little") {
            std::borrow::Cow::Borrowed(bytemuck::cast_slice(self.weights.as_slice()))
        } else {
            std::borrow::Cow::Owned(self.to_le_bytes())
        }
    }

    /// Reads the compact binary form, refusing a wrong length or a non-finite weight.
    pub fn from_le_bytes(bytes: &[u8]) -> Result<BrainGenotype, String> {
        let expected = ROWS * SLOTS * 8;
        if bytes.len() != expected {
            return Err(format!(
                "a brain is {expected} bytes, found {}",
                bytes.len()
            ));
        }
        let weights: Vec<f64> = bytes.chunks_exact(8).map(le_f64).collect();
        if let Some(i) = weights.iter().position(|w| !w.is_finite()) {
            return Err(format!(
                "brain weight at row {}, slot {} is not finite",
                i / SLOTS,
                i % SLOTS
            ));
        }
        Ok(BrainGenotype {
            weights: Arc::new(weights),
        })
    }

    /// The weights of `rows` (in that order) as little-endian f64 bytes, SLOTS per row: the
    /// part of the brain that one body's evaluation reads (see [`BrainLayout::rows`]).
    pub fn rows_to_le_bytes(&self, rows: &[usize]) -> Vec<u8> {
        rows.iter()
            .flat_map(|&r| &self.weights[r * SLOTS..(r + 1) * SLOTS])
            .flat_map(|w| w.to_le_bytes())
            .collect()
    }

    /// The brain whose `rows` hold `bytes` (as [`BrainGenotype::rows_to_le_bytes`] wrote
    /// them) and whose every other weight is zero. Refuses rows out of range or not strictly
    /// increasing, a length that is not SLOTS weights per row, and a non-finite weight.
    pub fn from_rows_le_bytes(rows: &[usize], bytes: &[u8]) -> Result<BrainGenotype, String> {
        if let Some(&r) = rows.iter().find(|&&r| r >= ROWS) {
            return Err(format!("brain row {r} is out of range (0..{ROWS})"));
        }
        if let Some(w) = rows.windows(2).find(|w| w[0] >= w[1]) {
            return Err(format!(
                "brain rows must be strictly increasing, found {} before {}",
                w[0], w[1]
            ));
        }
        let expected = rows.len() * SLOTS * 8;
        if bytes.len() != expected {
            return Err(format!(
                "{} brain rows are {expected} bytes, found {}",
                rows.len(),
                bytes.len()
            ));
        }
        let mut brain = BrainGenotype::zeros();
        for (&row, chunk) in rows.iter().zip(bytes.chunks_exact(SLOTS * 8)) {
            for (slot, w) in chunk.chunks_exact(8).map(le_f64).enumerate() {
                if !w.is_finite() {
                    return Err(format!(
                        "brain weight at row {row}, slot {slot} is not finite"
                    ));
                }
                brain.set(row, slot, w);
            }
        }
        Ok(brain)
    }
}

/// One little-endian f64 from 8 bytes.
fn le_f64(c: &[u8]) -> f64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(c);
    f64::from_le_bytes(b)
}

/// Why a body's brain layout cannot be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    /// The tree itself is invalid.
    #[error(transparent)]
    Tree(#[from] crate::body::TreeError),
    /// A hinge lies outside the 21 x 21 brain grid.
    #[error("the hinge at `{path}` is at ({x}, {y}), outside the brain grid (x, y in [-10, 10])")]
    OutsideGrid {
        /// The hinge's path.
        path: String,
        /// Its x.
        x: i32,
        /// Its y.
        y: i32,
    },
}

/// One hinge of a body, in canonical order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HingeSlot {
    /// The hinge's module path.
    pub path: String,
    /// Its grid cell.
    pub cell: [i32; 3],
    /// Its brain row.
    pub row: usize,
    /// The index of its own weight in the weight vector.
    pub own: usize,
}

/// A CPG connection between two hinges.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Connection {
    /// The hinge whose row stores the weight (index into the hinge list).
    pub owner: usize,
    /// The other hinge.
    pub other: usize,
    /// The index of the weight in the weight vector.
    pub weight: usize,
}

/// Which genotype entries one body uses, and in which order the learner sees them.
///
/// Hinges are in canonical order (depth-first pre-order, children in face order). Two hinges
/// are connected when at most two tree edges separate them. The weight vector lists every
/// distinct (row, slot) entry once: first the hinges' own weights, then the connections, pairs
/// in canonical order.
///
/// Where the spec is silent: two hinges in one (x, y) column share their own weight (one entry,
/// listed at the first of them), and two connections of one owner at the same offset (possible
/// in 3-D bodies) share one entry likewise, so that write-back is always well defined. Note
/// also that because the owner is the hinge with the smaller row, only the offsets (1,0), (1,1),
/// (0,1), (-1,1), (2,0) and (0,2) ever occur, and (-1,0) between a hinge in the core's column
/// and one in cell (1, 0) that comes first (both row 220); the other slots are carried along
/// unused (docs/science.md section 4).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrainLayout {
    hinges: Vec<HingeSlot>,
    connections: Vec<Connection>,
    entries: Vec<(usize, usize)>,
}

impl BrainLayout {
    /// The layout of `tree`.
    pub fn of(tree: &BodyTree) -> Result<BrainLayout, LayoutError> {
        let placed = place(tree.root())?;
        BrainLayout::from_placed(&placed)
    }

    /// The layout from an existing placement.
    pub fn from_placed(placed: &[Placed]) -> Result<BrainLayout, LayoutError> {
        let mut entries: Vec<(usize, usize)> = Vec::new();
        let mut entry = |e: (usize, usize)| match entries.iter().position(|&x| x == e) {
            Some(i) => i,
            None => {
                entries.push(e);
                entries.len() - 1
            }
        };
        let mut hinges = Vec::new();
        let mut module_of_hinge = Vec::new();
        for (i, p) in placed.iter().enumerate() {
            if p.kind != ModuleType::Hinge {
                continue;
            }
            let row = row_of(p.cell[0], p.cell[1]).ok_or_else(|| LayoutError::OutsideGrid {
                path: p.path.clone(),
                x: p.cell[0],
                y: p.cell[1],
            })?;
            hinges.push(HingeSlot {
                path: p.path.clone(),
                cell: p.cell,
                row,
                own: entry((row, 0)),
            });
            module_of_hinge.push(i);
        }
        let mut connections = Vec::new();
        for a in 0..hinges.len() {
            for b in a + 1..hinges.len() {
                if tree_distance(placed, module_of_hinge[a], module_of_hinge[b]) > 2 {
                    continue;
                }
                // The smaller row owns the connection; on equal rows (one column, or a hinge
                // in the core's column and one in cell (1, 0)) the first in canonical order.
                let (owner, other) = if hinges[b].row < hinges[a].row {
                    (b, a)
                } else {
                    (a, b)
                };
                let dx = hinges[other].cell[0] - hinges[owner].cell[0];
                let dy = hinges[other].cell[1] - hinges[owner].cell[1];
                let slot = slot_of(dx, dy)
                    .expect("hinges within two tree edges are within the twelve offsets");
                connections.push(Connection {
                    owner,
                    other,
                    weight: entry((hinges[owner].row, slot)),
                });
            }
        }
        Ok(BrainLayout {
            hinges,
            connections,
            entries,
        })
    }

    /// The hinges in canonical order.
    pub fn hinges(&self) -> &[HingeSlot] {
        &self.hinges
    }

    /// The connections, pairs in canonical order.
    pub fn connections(&self) -> &[Connection] {
        &self.connections
    }

    /// The (row, slot) of each element of the weight vector.
    pub fn entries(&self) -> &[(usize, usize)] {
        &self.entries
    }

    /// The distinct rows the weight vector reads, increasing: the only part of a brain
    /// genotype this body's evaluation depends on.
    pub fn rows(&self) -> Vec<usize> {
        let rows: std::collections::BTreeSet<usize> =
            self.entries.iter().map(|&(r, _)| r).collect();
        rows.into_iter().collect()
    }

    /// The length of the weight vector.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True for a body without hinges.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The weight vector this body uses.
    pub fn extract(&self, brain: &BrainGenotype) -> Vec<f64> {
        self.entries.iter().map(|&(r, s)| brain.get(r, s)).collect()
    }

    /// Lamarckian write-back: writes `vector` into exactly the entries it came from.
    pub fn write_back(&self, brain: &mut BrainGenotype, vector: &[f64]) {
        assert_eq!(
            vector.len(),
            self.entries.len(),
            "weight vector of the wrong length"
        );
        for (&(r, s), &w) in self.entries.iter().zip(vector) {
            brain.set(r, s, w);
        }
    }
}

/// Edges between modules `a` and `b` of a placement.
fn tree_distance(placed: &[Placed], mut a: usize, mut b: usize) -> u32 {
    let mut d = 0;
    while placed[a].depth > placed[b].depth {
        a = placed[a].parent.unwrap_or(a);
        d += 1;
    }
    while placed[b].depth > placed[a].depth {
        b = placed[b].parent.unwrap_or(b);
        d += 1;
    }
    while a != b {
        a = placed[a].parent.unwrap_or(a);
        b = placed[b].parent.unwrap_or(b);
        d += 2;
    }
    d
}
