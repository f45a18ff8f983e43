//! Grid cells and orientations: where every module of a tree sits on the integer grid.
//!
//! The core sits at (0,0,0) with forward +x, left +y, up +z. A child's forward vector is its
//! parent's forward turned about the parent's up vector by the face's angle; its up vector is
//! the parent's up turned about the child's forward by the child's rotation (k quarter turns,
//! right-handed); its cell is the parent's cell plus its forward vector. All arithmetic is on
//! integer vectors, so it is exact.

use crate::body::module::{Face, Module, ModuleType, TreeError, child_path};

/// An integer grid cell (x, y, z) in the core's frame.
pub type Cell = [i32; 3];

/// An integer unit vector along one axis.
pub type Axis = [i32; 3];

/// A module placed on the grid.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placed {
    /// Faces from the core, joined by `/` (empty for the core).
    pub path: String,
    /// The module's type.
    pub kind: ModuleType,
    /// Its rotation (quarter turns).
    pub rotation: u8,
    /// Its grid cell.
    pub cell: Cell,
    /// The direction from its parent to it (for the core: +x).
    pub forward: Axis,
    /// Its up vector after its rotation.
    pub up: Axis,
    /// Edges from the core (core 0).
    pub depth: u32,
    /// The index of its parent in the placement list (None for the core).
    pub parent: Option<usize>,
    /// The parent's face it hangs on (None for the core).
    pub face: Option<Face>,
    /// The number of occupied faces.
    pub child_count: usize,
}

fn cross(a: Axis, b: Axis) -> Axis {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: Axis, b: Axis) -> i32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Turns `v` about the unit axis `axis` by `quarter_turns` quarter turns (right-handed).
pub fn rotate(v: Axis, axis: Axis, quarter_turns: i32) -> Axis {
    let mut v = v;
    for _ in 0..quarter_turns.rem_euclid(4) {
        // Rodrigues' formula at 90 degrees: v' = a (a . v) + a x v.
        let along = dot(axis, v);
        let c = cross(axis, v);
        v = [
            axis[0] * along + c[0],
            axis[1] * along + c[1],
            axis[2] * along + c[2],
        ];
    }
    v
}

/// The frame of a child attached on `face` of a module with frame (`forward`, `up`), rotated
/// by `rotation` quarter turns.
pub fn child_frame(forward: Axis, up: Axis, face: Face, rotation: u8) -> (Axis, Axis) {
    let child_forward = rotate(forward, up, face.quarter_turns());
    let child_up = rotate(up, child_forward, i32::from(rotation));
    (child_forward, child_up)
}

/// The cell next to `cell` in direction `dir`.
pub fn step(cell: Cell, dir: Axis) -> Cell {
    [cell[0] + dir[0], cell[1] + dir[1], cell[2] + dir[2]]
}

/// Places every module of the tree under `root` on the grid, in depth-first pre-order with children in
/// canonical face order (the canonical module order). Fails, naming the path, when two
/// modules share a cell.
pub fn place(root: &Module) -> Result<Vec<Placed>, TreeError> {
    let mut out = Vec::with_capacity(root.count());
    let mut seen = std::collections::BTreeMap::new();
    visit(
        root,
        String::new(),
        [0, 0, 0],
        ([1, 0, 0], [0, 0, 1]),
        0,
        None,
        &mut out,
        &mut seen,
    )?;
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn visit(
    m: &Module,
    path: String,
    cell: Cell,
    (forward, up): (Axis, Axis),
    depth: u32,
    parent: Option<(usize, Face)>,
    out: &mut Vec<Placed>,
    seen: &mut std::collections::BTreeMap<Cell, String>,
) -> Result<(), TreeError> {
    if let Some(other) = seen.get(&cell) {
        return Err(TreeError {
            path,
            problem: format!(
                "cell {cell:?} is already occupied by {}",
                crate::body::module::display_path(other)
            ),
        });
    }
    seen.insert(cell, path.clone());
    let index = out.len();
    out.push(Placed {
        path: path.clone(),
        kind: m.kind,
        rotation: m.rotation,
        cell,
        forward,
        up,
        depth,
        parent: parent.map(|(p, _)| p),
        face: parent.map(|(_, f)| f),
        child_count: m.children.len(),
    });
    for (face, child) in m.children_in_face_order() {
        let frame = child_frame(forward, up, face, child.rotation);
        visit(
            child,
            child_path(&path, face),
            step(cell, frame.0),
            frame,
            depth + 1,
            Some((index, face)),
            out,
            seen,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_point_where_their_names_say() {
        let f = [1, 0, 0];
        let up = [0, 0, 1];
        assert_eq!(child_frame(f, up, Face::Front, 0).0, [1, 0, 0]);
        assert_eq!(child_frame(f, up, Face::Left, 0).0, [0, 1, 0]);
        assert_eq!(child_frame(f, up, Face::Right, 0).0, [0, -1, 0]);
        assert_eq!(child_frame(f, up, Face::Back, 0).0, [-1, 0, 0]);
    }

    #[test]
    fn rotation_turns_up_about_forward() {
        let (fw, up) = child_frame([1, 0, 0], [0, 0, 1], Face::Front, 1);
        assert_eq!(fw, [1, 0, 0]);
        assert_eq!(up, [0, -1, 0]);
        let (_, up2) = child_frame([1, 0, 0], [0, 0, 1], Face::Front, 2);
        assert_eq!(up2, [0, 0, -1]);
        for k in 0..4 {
            assert_eq!(
                rotate([0, 0, 1], [1, 0, 0], k + 4),
                rotate([0, 0, 1], [1, 0, 0], k)
            );
        }
    }
}
