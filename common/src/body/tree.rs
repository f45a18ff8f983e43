//! The body tree: module types, faces in canonical order, rotations, and the JSON tree format.
//!
//! A [`BodyTree`] keeps its children in the order they were attached (the key order of the
//! JSON it was read from), so reading and writing a tree round-trips exactly. Everything the
//! science computes from a tree (grid cells, measures, tree-edit distance, the hinge order of
//! the brain) walks it in canonical face order instead, through
//! [`Module::children_in_face_order`]; [`BodyTree::canonical`] returns the stored form.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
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

    fn canonical(&self) -> Module {
        Module {
            kind: self.kind,
            rotation: self.rotation,
            children: self
                .children_in_face_order()
                .map(|(f, c)| (f, c.canonical()))
                .collect(),
        }
    }

    fn to_json(&self) -> Value {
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

/// A whole robot body: a core at the root.
///
/// Constructed only through [`BodyTree::new`] or JSON parsing, both of which check the tree:
/// a core at the root and nowhere else, faces the types have, rotations in 0..=3 and no two
/// modules in one grid cell. The module limit binds development only: larger trees are valid.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct BodyTree {
    root: Module,
}

impl BodyTree {
    /// Checks and wraps a module tree.
    pub fn new(root: Module) -> Result<BodyTree, TreeError> {
        check_module(&root, "", true)?;
        let tree = BodyTree { root };
        crate::body::grid::place(&tree)?;
        Ok(tree)
    }

    /// A body of just a core.
    pub fn core_only() -> BodyTree {
        BodyTree {
            root: Module::new(ModuleType::Core, 0),
        }
    }

    /// The core.
    pub fn root(&self) -> &Module {
        &self.root
    }

    /// The number of modules, the core included.
    pub fn module_count(&self) -> usize {
        self.root.count()
    }

    /// The same tree with every module's children in canonical face order.
    pub fn canonical(&self) -> BodyTree {
        BodyTree {
            root: self.root.canonical(),
        }
    }

    /// Parses the JSON tree format.
    pub fn from_json_str(text: &str) -> Result<BodyTree, TreeError> {
        let value: Value = serde_json::from_str(text).map_err(|e| TreeError {
            path: String::new(),
            problem: format!("not valid JSON: {e}"),
        })?;
        BodyTree::from_json(&value)
    }

    /// Reads a tree from a parsed JSON value.
    pub fn from_json(value: &Value) -> Result<BodyTree, TreeError> {
        let root = module_from_json(value, "")?;
        BodyTree::new(root)
    }

    /// The JSON tree format, children in stored order.
    pub fn to_json(&self) -> Value {
        self.root.to_json()
    }
}

fn check_module(m: &Module, path: &str, is_root: bool) -> Result<(), TreeError> {
    let err = |problem: String| TreeError {
        path: path.to_string(),
        problem,
    };
    if is_root && m.kind != ModuleType::Core {
        return Err(err(format!("the root must be a core, not a {}", m.kind)));
    }
    if !is_root && m.kind == ModuleType::Core {
        return Err(err("a core can only be the root".into()));
    }
    if m.rotation > 3 {
        return Err(err(format!("rotation {} is not in 0..=3", m.rotation)));
    }
    if is_root && m.rotation != 0 {
        // The core defines the robot's frame (forward +x, up +z); it has no attachment axis.
        return Err(err(format!(
            "the core's rotation must be 0, not {}",
            m.rotation
        )));
    }
    for (i, (face, child)) in m.children.iter().enumerate() {
        let cpath = child_path(path, *face);
        if !m.kind.faces().contains(face) {
            return Err(TreeError {
                path: cpath,
                problem: format!("a {} has no face `{face}`", m.kind),
            });
        }
        if m.children[..i].iter().any(|(f, _)| f == face) {
            return Err(TreeError {
                path: cpath,
                problem: format!("face `{face}` is used twice"),
            });
        }
        check_module(child, &cpath, false)?;
    }
    Ok(())
}

fn module_from_json(value: &Value, path: &str) -> Result<Module, TreeError> {
    let err = |problem: String| TreeError {
        path: path.to_string(),
        problem,
    };
    let obj = value.as_object().ok_or_else(|| {
        err(format!(
            "expected a module object, found {}",
            json_kind(value)
        ))
    })?;
    for key in obj.keys() {
        if !matches!(key.as_str(), "type" | "rotation" | "children") {
            return Err(err(format!(
                "unknown key `{key}` (a module has `type`, `rotation`, `children`)"
            )));
        }
    }
    let type_name = obj
        .get("type")
        .ok_or_else(|| err("missing `type`".into()))?
        .as_str()
        .ok_or_else(|| err("`type` must be a string".into()))?;
    let kind = ModuleType::from_name(type_name).ok_or_else(|| {
        err(format!(
            "unknown module type `{type_name}` (expected core, brick or hinge)"
        ))
    })?;
    let rotation = match obj.get("rotation") {
        None => 0,
        Some(v) => match v.as_u64() {
            Some(k) if k <= 3 => k as u8,
            _ => {
                return Err(err(format!(
                    "rotation must be an integer in 0..=3, found {v}"
                )));
            }
        },
    };
    let mut module = Module::new(kind, rotation);
    if let Some(children) = obj.get("children") {
        let children = children
            .as_object()
            .ok_or_else(|| err("`children` must be an object keyed by face".into()))?;
        for (face_name, child) in children {
            let cpath = if path.is_empty() {
                face_name.clone()
            } else {
                format!("{path}/{face_name}")
            };
            let face = Face::from_name(face_name).ok_or_else(|| TreeError {
                path: cpath.clone(),
                problem: format!("unknown face `{face_name}`"),
            })?;
            if !kind.faces().contains(&face) {
                let names: Vec<&str> = kind.faces().iter().map(|f| f.name()).collect();
                return Err(TreeError {
                    path: cpath,
                    problem: format!(
                        "a {kind} has no face `{face}` (it has {})",
                        names.join(", ")
                    ),
                });
            }
            module
                .children
                .push((face, module_from_json(child, &cpath)?));
        }
    }
    Ok(module)
}

fn json_kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

impl Serialize for BodyTree {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_json().serialize(s)
    }
}

impl<'de> Deserialize<'de> for BodyTree {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<BodyTree, D::Error> {
        let v = Value::deserialize(d)?;
        BodyTree::from_json(&v).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trips_with_key_order() {
        let text = r#"{"type":"core","rotation":0,"children":{"left":{"type":"hinge","rotation":1,"children":{"attachment":{"type":"brick","rotation":0}}},"front":{"type":"brick","rotation":0}}}"#;
        let tree = BodyTree::from_json_str(text).unwrap();
        assert_eq!(serde_json::to_string(&tree.to_json()).unwrap(), text);
        let canon = serde_json::to_string(&tree.canonical().to_json()).unwrap();
        assert!(canon.find("front").unwrap() < canon.find("left").unwrap());
        assert_eq!(tree.module_count(), 4);
    }

    #[test]
    fn errors_name_the_path() {
        let bad_face = r#"{"type":"core","children":{"front":{"type":"hinge","children":{"attachment":{"type":"brick","children":{"back":{"type":"brick"}}}}}}}"#;
        let e = BodyTree::from_json_str(bad_face).unwrap_err();
        assert_eq!(e.path, "front/attachment/back");
        assert!(e.to_string().contains("`front/attachment/back`"), "{e}");
        assert!(e.to_string().contains("no face `back`"), "{e}");

        let bad_type = r#"{"type":"core","children":{"left":{"type":"wheel"}}}"#;
        let e = BodyTree::from_json_str(bad_type).unwrap_err();
        assert_eq!(e.path, "left");
        assert!(e.problem.contains("unknown module type `wheel`"));

        let unknown_face = r#"{"type":"core","children":{"top":{"type":"brick"}}}"#;
        let e = BodyTree::from_json_str(unknown_face).unwrap_err();
        assert_eq!(e.path, "top");
        assert!(e.problem.contains("unknown face"));

        let hinge_face = r#"{"type":"core","children":{"front":{"type":"hinge","children":{"front":{"type":"brick"}}}}}"#;
        let e = BodyTree::from_json_str(hinge_face).unwrap_err();
        assert_eq!(e.path, "front/front");

        let e = BodyTree::from_json_str(r#"{"type":"brick"}"#).unwrap_err();
        assert!(e.problem.contains("root must be a core"));
        let e = BodyTree::from_json_str("[1,2").unwrap_err();
        assert!(e.problem.contains("not valid JSON"));
        let e = BodyTree::from_json_str(
            r#"{"type":"core","children":{"front":{"type":"brick","rotation":4}}}"#,
        )
        .unwrap_err();
        assert_eq!(e.path, "front");
    }

    #[test]
    fn two_modules_in_one_cell_are_rejected() {
        // A brick in front at (1,0,0), then three left turns: (1,1,0), (0,1,0), and the
        // third lands on the core's cell (0,0,0).
        let ring = r#"{"type":"core","children":{
            "front":{"type":"brick","children":{"left":{"type":"brick","children":{
              "left":{"type":"brick","children":{"left":{"type":"brick"}}}}}}}}}"#;
        let e = BodyTree::from_json_str(ring).unwrap_err();
        assert_eq!(e.path, "front/left/left/left");
        assert!(e.problem.contains("occupied"), "{e}");
    }
}
