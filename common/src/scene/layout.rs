//! The physical layout of a body: every box of every module with its size, mass and world pose
//! at spawn, grouped into rigid links joined by hinges (docs/science.md section 10). Pure geometry, no physics
//! engine: the rapier world ([`super::world`]) and the MJCF export ([`crate::mjcf`]) are both
//! built from it, so they cannot disagree.

use crate::body::grid::{Axis, Placed, place};
use crate::body::{BodyTree, ModuleType, TreeError};
use crate::config::CollisionShapes;
use serde::{Deserialize, Serialize};

/// Core box size (m).
pub const CORE_SIZE: [f64; 3] = [0.089, 0.089, 0.0603];
/// Core mass (kg).
pub const CORE_MASS: f64 = 0.250;
/// Brick box size (m).
pub const BRICK_SIZE: [f64; 3] = [0.06288625, 0.06288625, 0.0603];
/// Brick mass (kg).
pub const BRICK_MASS: f64 = 0.030;
/// Hinge frame box size (m); rigidly part of the parent's link.
pub const FRAME_SIZE: [f64; 3] = [0.018, 0.053, 0.0165891];
/// Hinge frame mass (kg).
pub const FRAME_MASS: f64 = 0.011;
/// Centre of the frame box from the parent face (m).
pub const FRAME_OFFSET: f64 = 0.009;
/// The joint from the parent face (m).
pub const JOINT_OFFSET: f64 = 0.034525;
/// The servo link's origin (and servo1's centre) from the parent face (m).
pub const SERVO_OFFSET: f64 = 0.052525;
/// Servo1 box size (m).
pub const SERVO1_SIZE: [f64; 3] = [0.0583, 0.0512, 0.020];
/// Servo1 mass (kg).
pub const SERVO1_MASS: f64 = 0.058;
/// Servo2 (the plate) box size (m).
pub const SERVO2_SIZE: [f64; 3] = [0.002, 0.053, 0.053];
/// Servo2 mass (kg).
pub const SERVO2_MASS: f64 = 0.020;
/// Servo2's centre beyond the servo origin (m).
pub const SERVO2_OFFSET: f64 = 0.03015;
/// The hinge's child face beyond the servo origin (m).
pub const HINGE_CHILD_OFFSET: f64 = 0.03115;

/// What a box is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PartKind {
    /// The core.
    Core,
    /// A brick.
    Brick,
    /// A hinge's frame (on the parent side of the joint).
    HingeFrame,
    /// A hinge's servo body.
    Servo1,
    /// A hinge's end plate.
    Servo2,
}

/// A 3-vector.
pub type Vec3 = [f64; 3];
/// A rotation matrix, stored as its three columns.
pub type Mat3 = [Vec3; 3];

/// One box.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// What it is.
    pub kind: PartKind,
    /// The canonical index of the module it belongs to.
    pub module: usize,
    /// Its centre in the world at spawn.
    pub center: Vec3,
    /// Its orientation in the world (columns: the module's forward, left, up).
    pub rotation: Mat3,
    /// Half its size along its own axes.
    pub half_extents: Vec3,
    /// Its mass.
    pub mass: f64,
    /// Whether it is a collider under the chosen collision shapes.
    pub collides: bool,
}

/// A hinge joint between a link and its parent link.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The parent link.
    pub parent: usize,
    /// The joint's position in the world at spawn.
    pub anchor: Vec3,
    /// The rotation axis in the world at spawn (the hinge's local y).
    pub axis: Vec3,
    /// The hinge's index in canonical hinge order.
    pub hinge: usize,
    /// The hinge's module path.
    pub path: String,
}

/// A rigid link: a set of boxes moving together.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// The link frame's origin in the world at spawn (the core's centre, or a servo origin).
    pub origin: Vec3,
    /// The link frame's orientation.
    pub rotation: Mat3,
    /// Its boxes.
    pub parts: Vec<Part>,
    /// The joint to its parent (None for the core's link).
    pub joint: Option<Joint>,
}

/// A body's physical layout at spawn: links in tree order (parents before children), the core's
/// link first, hinges numbered in canonical order; lifted so the lowest collider touches z = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The links.
    pub links: Vec<Link>,
    /// For each hinge (canonical order), its link.
    pub hinge_links: Vec<usize>,
}

impl Layout {
    /// The same layout with everything moved by `offset` (m): the spawn pose nudged, for the
    /// chaos floor of a fidelity check (docs/science.md section 11).
    pub fn translated(&self, offset: Vec3) -> Layout {
        let mut out = self.clone();
        let shift = |p: &mut Vec3| *p = add_scaled(*p, 1.0, offset);
        for link in &mut out.links {
            shift(&mut link.origin);
            for part in &mut link.parts {
                shift(&mut part.center);
            }
            if let Some(j) = &mut link.joint {
                shift(&mut j.anchor);
            }
        }
        out
    }
}

fn to_f(a: Axis) -> Vec3 {
    [f64::from(a[0]), f64::from(a[1]), f64::from(a[2])]
}

/// a + s b
pub fn add_scaled(a: Vec3, s: f64, b: Vec3) -> Vec3 {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The frame of a placed module: columns forward, left (= up x forward), up.
fn frame(p: &Placed) -> Mat3 {
    let f = to_f(p.forward);
    let u = to_f(p.up);
    [f, cross(u, f), u]
}

/// R v
pub fn mat_vec(r: &Mat3, v: Vec3) -> Vec3 {
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}

/// The eight corners of a box in the world.
pub fn corners(part: &Part) -> [Vec3; 8] {
    let mut out = [[0.0; 3]; 8];
    for (i, c) in out.iter_mut().enumerate() {
        let s = |bit: usize| if i & (1 << bit) == 0 { -1.0 } else { 1.0 };
        let local = [
            s(0) * part.half_extents[0],
            s(1) * part.half_extents[1],
            s(2) * part.half_extents[2],
        ];
        let d = mat_vec(&part.rotation, local);
        *c = [
            part.center[0] + d[0],
            part.center[1] + d[1],
            part.center[2] + d[2],
        ];
    }
    out
}

fn half(size: [f64; 3]) -> Vec3 {
    [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0]
}

impl Layout {
    /// The layout of `tree` with the given collision shapes.
    pub fn of(tree: &BodyTree, shapes: CollisionShapes) -> Result<Layout, TreeError> {
        let placed = place(tree.root())?;
        Ok(Layout::from_placed(&placed, shapes))
    }

    /// The layout from a placement.
    pub fn from_placed(placed: &[Placed], shapes: CollisionShapes) -> Layout {
        let collides = |kind: PartKind| match shapes {
            CollisionShapes::Full => true,
            CollisionShapes::Plate => {
                matches!(kind, PartKind::Core | PartKind::Brick | PartKind::Servo2)
            }
        };
        let part = |kind, module, center, rotation, size: [f64; 3], mass| Part {
            kind,
            module,
            center,
            rotation,
            half_extents: half(size),
            mass,
            collides: collides(kind),
        };
        let mut links: Vec<Link> = Vec::new();
        let mut hinge_links = Vec::new();
        // For every module: the link it belongs to (for hinges: the servo link) and the world
        // point of each face, where children attach.
        let mut link_of = vec![0usize; placed.len()];
        let mut child_face_point = vec![[0.0; 3]; placed.len()];
        for (i, p) in placed.iter().enumerate() {
            let r = frame(p);
            let f = r[0];
            // Where this module attaches: its parent's face point in direction f.
            let origin = match p.parent {
                None => [0.0; 3],
                Some(parent) => {
                    let half_len = match placed[parent].kind {
                        ModuleType::Core => CORE_SIZE[0] / 2.0,
                        ModuleType::Brick => BRICK_SIZE[0] / 2.0,
                        ModuleType::Hinge => 0.0,
                    };
                    add_scaled(child_face_point[parent], half_len, f)
                }
            };
            match p.kind {
                ModuleType::Core => {
                    links.push(Link {
                        origin,
                        rotation: r,
                        parts: vec![part(PartKind::Core, i, origin, r, CORE_SIZE, CORE_MASS)],
                        joint: None,
                    });
                    link_of[i] = 0;
                    // Faces at half the core's size from its centre: the centre itself is
                    // stored, the offset is added per face (above).
                    child_face_point[i] = origin;
                }
                ModuleType::Brick => {
                    let centre = add_scaled(origin, BRICK_SIZE[0] / 2.0, f);
                    let link = link_of[p.parent.unwrap_or(0)];
                    links[link].parts.push(part(
                        PartKind::Brick,
                        i,
                        centre,
                        r,
                        BRICK_SIZE,
                        BRICK_MASS,
                    ));
                    link_of[i] = link;
                    child_face_point[i] = centre;
                }
                ModuleType::Hinge => {
                    let parent_link = link_of[p.parent.unwrap_or(0)];
                    links[parent_link].parts.push(part(
                        PartKind::HingeFrame,
                        i,
                        add_scaled(origin, FRAME_OFFSET, f),
                        r,
                        FRAME_SIZE,
                        FRAME_MASS,
                    ));
                    let servo = add_scaled(origin, SERVO_OFFSET, f);
                    let hinge = hinge_links.len();
                    links.push(Link {
                        origin: servo,
                        rotation: r,
                        parts: vec![
                            part(PartKind::Servo1, i, servo, r, SERVO1_SIZE, SERVO1_MASS),
                            part(
                                PartKind::Servo2,
                                i,
                                add_scaled(servo, SERVO2_OFFSET, f),
                                r,
                                SERVO2_SIZE,
                                SERVO2_MASS,
                            ),
                        ],
                        joint: Some(Joint {
                            parent: parent_link,
                            anchor: add_scaled(origin, JOINT_OFFSET, f),
                            axis: r[1],
                            hinge,
                            path: p.path.clone(),
                        }),
                    });
                    link_of[i] = links.len() - 1;
                    hinge_links.push(links.len() - 1);
                    // The hinge's child face is at a fixed distance: store the point itself
                    // (the half-length added for a hinge parent above is 0).
                    child_face_point[i] = add_scaled(servo, HINGE_CHILD_OFFSET, f);
                }
            }
        }
        let mut layout = Layout { links, hinge_links };
        layout.lift();
        layout
    }

    /// Moves everything up so that the lowest collider corner is at z = 0.
    fn lift(&mut self) {
        let lowest = self
            .links
            .iter()
            .flat_map(|l| l.parts.iter())
            .filter(|p| p.collides)
            .flat_map(|p| corners(p).into_iter().map(|c| c[2]))
            .fold(f64::INFINITY, f64::min);
        let dz = if lowest.is_finite() { -lowest } else { 0.0 };
        for link in &mut self.links {
            link.origin[2] += dz;
            for p in &mut link.parts {
                p.center[2] += dz;
            }
            if let Some(j) = &mut link.joint {
                j.anchor[2] += dz;
            }
        }
    }

    /// Total mass.
    pub fn mass(&self) -> f64 {
        self.links
            .iter()
            .flat_map(|l| l.parts.iter())
            .map(|p| p.mass)
            .sum()
    }

    /// The joints in canonical hinge order.
    pub fn joints(&self) -> impl Iterator<Item = &Joint> + '_ {
        self.hinge_links
            .iter()
            .filter_map(move |&l| self.links[l].joint.as_ref())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{Face, Module};

    #[test]
    fn a_hinge_on_the_front_matches_revolve2s_model() {
        // Revolve2's MJCF of the "+" robot: joint 0.079025 from the core's centre, servo1 at
        // +0.018 from the joint, servo2 at +0.04815, a brick beyond at +0.0805931.
        let tree = BodyTree::new(
            Module::new(ModuleType::Core, 0).with(
                Face::Front,
                Module::new(ModuleType::Hinge, 0)
                    .with(Face::Attachment, Module::new(ModuleType::Brick, 0)),
            ),
        )
        .unwrap();
        let l = Layout::of(&tree, CollisionShapes::Full).unwrap();
        let core_z = l.links[0].origin[2];
        assert!(
            (core_z - 0.03015).abs() < 1e-12,
            "the core rests on the ground"
        );
        let j = l.links[1].joint.as_ref().unwrap();
        assert!((j.anchor[0] - 0.079025).abs() < 1e-12);
        assert_eq!(j.axis, [0.0, 1.0, 0.0]);
        let s = &l.links[1].parts;
        assert!((s[0].center[0] - (0.079025 + 0.018)).abs() < 1e-12);
        assert!((s[1].center[0] - (0.079025 + 0.04815)).abs() < 1e-12);
        let brick = s.iter().find(|p| p.kind == PartKind::Brick).unwrap();
        assert!((brick.center[0] - (0.079025 + 0.0805931)).abs() < 1e-6);
        assert!((l.mass() - (0.25 + 0.089 + 0.03)).abs() < 1e-12);
        assert_eq!(l.links[0].parts[1].kind, PartKind::HingeFrame);
    }
}
