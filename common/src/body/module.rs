//! The parts of a body: module types, faces in canonical order, rotations, a module with its
//! children, and the paths that name a module in errors. [`super::tree`] checks and wraps a
//! whole tree of them; [`super::grid`] lays them out on the grid.

use serde_json::{Map, Value};
use std::fmt;

/// The three RoboGen module types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ModuleType {
    /// The root of every robot; four faces.
    Core,
    /// A passive block; three free faces.
    Brick,
    /// An active hinge: one revolute joint, one face at its far end.
    Hinge,
}

impl ModuleType {
    /// All module types.
    pub const ALL: [ModuleType; 3] = [ModuleType::Core, ModuleType::Brick, ModuleType::Hinge];

    /// The faces a child can attach to, in canonical order.
    pub fn faces(self) -> &'static [Face] {
        match self {
            ModuleType::Core => &[Face::Front, Face::Right, Face::Back, Face::Left],
            ModuleType::Brick => &[Face::Front, Face::Right, Face::Left],
            ModuleType::Hinge => &[Face::Attachment],
        }
    }

    /// The name used in the JSON format.
    pub fn name(self) -> &'static str {
        match self {
            ModuleType::Core => "core",
            ModuleType::Brick => "brick",
            ModuleType::Hinge => "hinge",
        }
    }

    /// The module type named `name` in the JSON format.
    pub fn from_name(name: &str) -> Option<ModuleType> {
        ModuleType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The one-letter label of the tree-edit distance (C, B, H).
    pub fn letter(self) -> char {
        match self {
            ModuleType::Core => 'C',
            ModuleType::Brick => 'B',
            ModuleType::Hinge => 'H',
        }
    }
}

impl fmt::Display for ModuleType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A face of a module, where a child attaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Face {
    /// Straight ahead of the module.
    Front,
    /// To the module's right (-90 degrees about its up vector).
    Right,
    /// Behind (only the core has it).
    Back,
    /// To the module's left (+90 degrees).
    Left,
    /// The far end of a hinge.
    Attachment,
}

impl Face {
    /// All face names.
    pub const ALL: [Face; 5] = [
        Face::Front,
        Face::Right,
        Face::Back,
        Face::Left,
        Face::Attachment,
    ];

    /// The name used in the JSON format and in module paths.
    pub fn name(self) -> &'static str {
        match self {
            Face::Front => "front",
            Face::Right => "right",
            Face::Back => "back",
            Face::Left => "left",
            Face::Attachment => "attachment",
        }
    }

    /// The face named `name`.
    pub fn from_name(name: &str) -> Option<Face> {
        Face::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The face's angle about the parent's up vector, in quarter turns (counter-clockwise
    /// seen from above): front 0, right -90, back 180, left +90 degrees.
    pub fn quarter_turns(self) -> i32 {
        match self {
            Face::Front | Face::Attachment => 0,
            Face::Right => -1,
            Face::Back => 2,
            Face::Left => 1,
        }
    }
}

impl fmt::Display for Face {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One module and the subtree below it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Module {
    /// The module's type.
    pub kind: ModuleType,
    /// Quarter turns (0..=3) about the axis from its parent to it.
    pub rotation: u8,
    /// Children in attachment order; at most one per face.
    pub children: Vec<(Face, Module)>,
}

impl Module {
    /// A module without children.
    pub fn new(kind: ModuleType, rotation: u8) -> Module {
        Module {
            kind,
            rotation,
            children: Vec::new(),
        }
    }

    /// The child on `face`, if any.
    pub fn child(&self, face: Face) -> Option<&Module> {
        self.children
            .iter()
            .find(|(f, _)| *f == face)
            .map(|(_, m)| m)
    }

    /// The occupied faces with their children, in canonical face order.
    pub fn children_in_face_order(&self) -> impl Iterator<Item = (Face, &Module)> + '_ {
        self.kind
            .faces()
            .iter()
            .filter_map(move |&f| self.child(f).map(|m| (f, m)))
    }

    /// Attaches `child` on `face` (builder style; panics if the face is taken or absent,
    /// which is a programming error: use JSON parsing for untrusted trees).
    pub fn with(mut self, face: Face, child: Module) -> Module {
        assert!(
            self.kind.faces().contains(&face),
            "{} has no face {face}",
            self.kind
        );
        assert!(self.child(face).is_none(), "face {face} is taken");
        self.children.push((face, child));
        self
    }

    /// The number of modules in this subtree.
    pub fn count(&self) -> usize {
        1 + self.children.iter().map(|(_, c)| c.count()).sum::<usize>()
    }

    pub(crate) fn canonical(&self) -> Module {
        Module {
            kind: self.kind,
            rotation: self.rotation,
            children: self
                .children_in_face_order()
                .map(|(f, c)| (f, c.canonical()))
                .collect(),
        }
    }

    pub(crate) fn to_json(&self) -> Value {
        let mut obj = Map::new();
        obj.insert("type".into(), Value::from(self.kind.name()));
        obj.insert("rotation".into(), Value::from(self.rotation));
        if !self.children.is_empty() {
            let mut ch = Map::new();
            for (face, child) in &self.children {
                ch.insert(face.name().into(), child.to_json());
            }
            obj.insert("children".into(), Value::Object(ch));
        }
        Value::Object(obj)
    }
}

/// Why a body tree is not valid; `path` names the module (faces joined by `/`, empty for the
/// core).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid body tree at {}: {problem}", display_path(path))]
pub struct TreeError {
    /// The path of the offending module.
    pub path: String,
    /// What is wrong there.
    pub problem: String,
}

/// Formats a module path for messages: `front/attachment` as `` `front/attachment` ``, the core
/// as "the core".
pub fn display_path(path: &str) -> String {
    if path.is_empty() {
        "the core".to_string()
    } else {
        format!("`{path}`")
    }
}

/// Joins a parent path and a face into a child path.
pub fn child_path(parent: &str, face: Face) -> String {
    if parent.is_empty() {
        face.name().to_string()
    } else {
        format!("{parent}/{}", face.name())
    }
}
