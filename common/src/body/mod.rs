//! The robot body: its modules ([`module`]), their layout on the integer grid ([`grid`]), and
//! the checked tree of them ([`tree`]).

pub mod grid;
pub mod module;
pub mod tree;

pub use grid::{Cell, Placed, place};
pub use module::{Face, Module, ModuleType, TreeError};
pub use tree::BodyTree;
