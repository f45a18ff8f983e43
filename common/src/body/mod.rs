//! The robot body: the tree of modules ([`tree`]) and its layout on the integer grid ([`grid`]).

pub mod grid;
pub mod tree;

pub use grid::{Cell, Placed, place};
pub use tree::{BodyTree, Face, Module, ModuleType, TreeError};
