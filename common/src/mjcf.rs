//! The robot as a MuJoCo MJCF model: the same boxes, masses, joints, servos and floor as the
//! simulation (built from the same [`Layout`]), so any evolved robot can be loaded, checked
//! and viewed in MuJoCo.

use crate::body::{BodyTree, TreeError};
use crate::config::CollisionShapes;
use crate::config::PhysicsConfig;
use crate::scene::layout::{Layout, Mat3, Vec3, mat_vec};
use std::fmt::Write;

fn transpose(m: &Mat3) -> Mat3 {
    [
        [m[0][0], m[1][0], m[2][0]],
        [m[0][1], m[1][1], m[2][1]],
        [m[0][2], m[1][2], m[2][2]],
    ]
}

/// a * b for matrices stored as columns.
fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    [mat_vec(a, b[0]), mat_vec(a, b[1]), mat_vec(a, b[2])]
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// The unit quaternion (w, x, y, z) of a rotation matrix (columns).
fn quaternion(m: &Mat3) -> [f64; 4] {
    // Element (row r, column c) is m[c][r].
    let e = |r: usize, c: usize| m[c][r];
    let trace = e(0, 0) + e(1, 1) + e(2, 2);
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (e(2, 1) - e(1, 2)) / s,
            (e(0, 2) - e(2, 0)) / s,
            (e(1, 0) - e(0, 1)) / s,
        ]
    } else if e(0, 0) > e(1, 1) && e(0, 0) > e(2, 2) {
        let s = (1.0 + e(0, 0) - e(1, 1) - e(2, 2)).sqrt() * 2.0;
        [
            (e(2, 1) - e(1, 2)) / s,
            0.25 * s,
            (e(0, 1) + e(1, 0)) / s,
            (e(0, 2) + e(2, 0)) / s,
        ]
    } else if e(1, 1) > e(2, 2) {
        let s = (1.0 + e(1, 1) - e(0, 0) - e(2, 2)).sqrt() * 2.0;
        [
            (e(0, 2) - e(2, 0)) / s,
            (e(0, 1) + e(1, 0)) / s,
            0.25 * s,
            (e(1, 2) + e(2, 1)) / s,
        ]
    } else {
        let s = (1.0 + e(2, 2) - e(0, 0) - e(1, 1)).sqrt() * 2.0;
        [
            (e(1, 0) - e(0, 1)) / s,
            (e(0, 2) + e(2, 0)) / s,
            (e(1, 2) + e(2, 1)) / s,
            0.25 * s,
        ]
    };
    // Clean the -0.0 and rounding noise of axis-aligned rotations.
    q.map(|v| if v.abs() < 1e-15 { 0.0 } else { v })
}

fn fmt3(v: Vec3) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

fn fmt4(v: [f64; 4]) -> String {
    format!("{} {} {} {}", v[0], v[1], v[2], v[3])
}

/// MuJoCo's integration step in the exported model (seconds): Revolve2's.
pub const MUJOCO_TIMESTEP: f64 = 0.001;

/// The MJCF model of `tree`.
pub fn to_mjcf(
    tree: &BodyTree,
    shapes: CollisionShapes,
    physics: &PhysicsConfig,
) -> Result<String, TreeError> {
    let layout = Layout::of(tree, shapes)?;
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); layout.links.len()];
    for (i, l) in layout.links.iter().enumerate() {
        if let Some(j) = &l.joint {
            children[j.parent].push(i);
        }
    }
    let mut out = String::new();
    let _ = writeln!(out, "<mujoco model=\"coevo robot\">");
    let _ = writeln!(out, "  <compiler angle=\"radian\" autolimits=\"true\"/>");
    // MuJoCo integrates with its own step: the study's (Revolve2's) 1 ms RK4, not rapier's
    // 1/physics_hz, at which MuJoCo's explicit integration diverges (MuJoCo 4.1 reports a bad
    // acceleration 0.27 s into a resting "+" robot at 1/45 s Euler). The model, not the
    // integration, is what the export carries (docs/science.md section 11).
    let _ = writeln!(
        out,
        "  <option timestep=\"{MUJOCO_TIMESTEP}\" integrator=\"RK4\" gravity=\"0 0 {}\"/>",
        -physics.gravity
    );
    let _ = writeln!(out, "  <worldbody>");
    let _ = writeln!(
        out,
        "    <geom name=\"floor\" type=\"plane\" size=\"10 10 0.1\" friction=\"{} 0.005 0.0001\"/>",
        physics.friction
    );
    write_link(&mut out, &layout, &children, 0, None, 2, physics);
    let _ = writeln!(out, "  </worldbody>");
    let _ = writeln!(out, "  <actuator>");
    // The servo as a `general` actuator: force = kp * ctrl - kp * q - kd * qdot, clamped to
    // the torque limit; what MuJoCo 3's `position` with `kv` means, spelled so MuJoCo 2.3
    // (the version Revolve2 1.2.4 pins, which has no `kv`) loads it too.
    for j in layout.joints() {
        let _ = writeln!(
            out,
            "    <general name=\"servo{h}\" joint=\"hinge{h}\" gaintype=\"fixed\" biastype=\"affine\" gainprm=\"{kp}\" biasprm=\"0 {} {}\" forcerange=\"{} {}\" ctrlrange=\"{} {}\"/>",
            -physics.servo_kp,
            -physics.servo_kd,
            -physics.servo_max_torque,
            physics.servo_max_torque,
            -physics.joint_range,
            physics.joint_range,
            h = j.hinge,
            kp = physics.servo_kp
        );
    }
    let _ = writeln!(out, "  </actuator>");
    let _ = writeln!(out, "</mujoco>");
    Ok(out)
}

fn write_link(
    out: &mut String,
    layout: &Layout,
    children: &[Vec<usize>],
    index: usize,
    parent: Option<usize>,
    depth: usize,
    physics: &PhysicsConfig,
) {
    let pad = "  ".repeat(depth);
    let link = &layout.links[index];
    let (pos, rot) = match parent {
        None => (link.origin, link.rotation),
        Some(p) => {
            let pl = &layout.links[p];
            let inv = transpose(&pl.rotation);
            (
                mat_vec(&inv, sub(link.origin, pl.origin)),
                mat_mul(&inv, &link.rotation),
            )
        }
    };
    let _ = writeln!(
        out,
        "{pad}<body name=\"link{index}\" pos=\"{}\" quat=\"{}\">",
        fmt3(pos),
        fmt4(quaternion(&rot))
    );
    let inv = transpose(&link.rotation);
    match &link.joint {
        None => {
            let _ = writeln!(out, "{pad}  <freejoint name=\"root\"/>");
        }
        Some(j) => {
            let _ = writeln!(
                out,
                "{pad}  <joint name=\"hinge{}\" type=\"hinge\" pos=\"{}\" axis=\"{}\" range=\"{} {}\" armature=\"{}\"/>",
                j.hinge,
                fmt3(mat_vec(&inv, sub(j.anchor, link.origin))),
                fmt3(mat_vec(&inv, j.axis)),
                -physics.joint_range,
                physics.joint_range,
                physics.armature
            );
        }
    }
    for (k, p) in link.parts.iter().enumerate() {
        let collide = if p.collides {
            ""
        } else {
            " contype=\"0\" conaffinity=\"0\""
        };
        let _ = writeln!(
            out,
            "{pad}  <geom name=\"link{index}_{k}_{:?}\" type=\"box\" size=\"{}\" pos=\"{}\" quat=\"{}\" mass=\"{}\"{collide}/>",
            p.kind,
            fmt3(p.half_extents),
            fmt3(mat_vec(&inv, sub(p.center, link.origin))),
            fmt4(quaternion(&mat_mul(&inv, &p.rotation))),
            p.mass
        );
    }
    for &c in &children[index] {
        write_link(out, layout, children, c, Some(index), depth + 1, physics);
    }
    let _ = writeln!(out, "{pad}</body>");
}
