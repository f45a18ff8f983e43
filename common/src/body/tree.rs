//! The body tree: a checked tree of modules ([`super::module`]) and the JSON tree format.
//!
//! A [`BodyTree`] keeps its children in the order they were attached (the key order of the
//! JSON it was read from), so reading and writing a tree round-trips exactly. Everything the
//! science computes from a tree (grid cells, measures, tree-edit distance, the hinge order of
//! the brain) walks it in canonical face order instead, through
//! [`Module::children_in_face_order`]; [`BodyTree::canonical`] returns the stored form.

use crate::body::module::{Face, Module, ModuleType, TreeError, child_path};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value;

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
        crate::body::grid::place(&tree.root)?;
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
        return Err(err(format!("rotation {} is not 0, 1, 2 or 3", m.rotation)));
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
                return Err(err(format!("rotation must be 0, 1, 2 or 3, found {v}")));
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
