//! Morphological measures ([`traits`]) and the tree-edit distance between bodies ([`ted`]).

pub mod ted;
pub mod traits;

pub use ted::tree_edit_distance;
pub use traits::{Measures, TRAITS, measure};
