//! The physical robot: its layout of boxes, links and joints ([`layout`], pure geometry), and
//! the rapier3d world built from it ([`world`], the only module that names rapier types).

pub mod layout;
pub mod world;

pub use crate::config::CollisionShapes;
pub use layout::Layout;
pub use world::{Sanity, Scene};
