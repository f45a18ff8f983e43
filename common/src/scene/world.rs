//! The rapier3d world of one robot: the only code that names rapier types.
//!
//! Every link of the [`Layout`] becomes a dynamic rigid body whose mass properties are the sum
//! of its boxes' (colliders carry no mass, so the `plate` model keeps the full inertia); every
//! hinge a multibody revolute joint (reduced coordinates: it cannot come apart) with a
//! force-based position servo, a hard range and contacts between its two links disabled.
//! Impulse joints were measured as an alternative: cheaper per step, but no setting measured
//! kept the links within the 1 mm joint-gap bound (docs/science.md section 10).

use super::layout::{Layout, Mat3, Part, Vec3 as V3};
use crate::config::{PhysicsConfig, SelfCollision};
use rapier3d::prelude::*;

type Vec3 = rapier3d::math::Vector;

fn v(a: V3) -> Vec3 {
    Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

fn rot(m: &Mat3) -> Rotation {
    Rotation::from_mat3(&rapier3d::math::Mat3::from_cols(v(m[0]), v(m[1]), v(m[2])))
}

fn pose(origin: V3, m: &Mat3) -> Pose {
    Pose::from_parts(v(origin), rot(m))
}

struct Hinge {
    joint: MultibodyJointHandle,
    parent: RigidBodyHandle,
    child: RigidBodyHandle,
    anchor1: Vec3,
    anchor2: Vec3,
}

struct ColliderBox {
    body: RigidBodyHandle,
    /// The box in its body's frame.
    local: Pose,
    half: Vec3,
}

/// Physical sanity figures of one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sanity {
    /// The largest distance between a joint's anchor as seen from its two links (m).
    pub joint_gap: f64,
    /// The deepest corner of a collider below the ground (m).
    pub penetration: f64,
    /// The fastest link (m/s).
    pub speed: f64,
    /// The largest amount by which a hinge angle leaves its range (rad).
    pub range_excess: f64,
}

impl Sanity {
    /// The element-wise maximum.
    pub fn max(self, o: Sanity) -> Sanity {
        Sanity {
            joint_gap: self.joint_gap.max(o.joint_gap),
            penetration: self.penetration.max(o.penetration),
            speed: self.speed.max(o.speed),
            range_excess: self.range_excess.max(o.range_excess),
        }
    }
}

/// A robot on the ground, ready to step.
pub struct Scene {
    world: PhysicsWorld,
    links: Vec<RigidBodyHandle>,
    hinges: Vec<Hinge>,
    boxes: Vec<ColliderBox>,
    kp: f32,
    kd: f32,
    range: f32,
}

impl Scene {
    /// Builds the world of `layout` under `physics`.
    pub fn new(layout: &Layout, physics: &PhysicsConfig) -> Scene {
        let mut world = PhysicsWorld::new();
        world.gravity = Vec3::new(0.0, 0.0, -(physics.gravity as f32));
        let ip = &mut world.integration_parameters;
        ip.dt = 1.0 / physics.physics_hz as f32;
        ip.num_solver_iterations = physics.solver_iterations as usize;
        ip.num_internal_pgs_iterations = physics.pgs_iterations as usize;
        ip.max_ccd_substeps = 0;
        ip.length_unit = 1.0;
        ip.normalized_prediction_distance = physics.contact_prediction_m as f32;
        ip.contact_recycling = physics.contact_recycling;

        let ground_group =
            InteractionGroups::new(Group::GROUP_1, Group::ALL, InteractionTestMode::And);
        let robot_filter = match physics.self_collision {
            SelfCollision::Nonadjacent => Group::GROUP_1 | Group::GROUP_2,
            SelfCollision::None => Group::GROUP_1,
        };
        let robot_group =
            InteractionGroups::new(Group::GROUP_2, robot_filter, InteractionTestMode::And);
        let friction = physics.friction as f32;

        let ground = world.bodies.insert(RigidBodyBuilder::fixed());
        world.colliders.insert_with_parent(
            // The ground is a half-space bounded by z = 0 (science version 4; before, a
            // 200 x 200 x 2 m box with its top face there): the same plane under the robot, and
            // a box meets it by its face's vertices instead of a box-box separating-axis test
            // and clipping (docs/science.md section 10).
            ColliderBuilder::halfspace(rapier3d::na::Unit::new_unchecked(Vec3::Z))
                .friction(friction)
                .restitution(0.0)
                .collision_groups(ground_group),
            ground,
            &mut world.bodies,
        );

        let mut links = Vec::with_capacity(layout.links.len());
        let mut boxes = Vec::new();
        for link in &layout.links {
            let body_pose = pose(link.origin, &link.rotation);
            let inverse = body_pose.inverse();
            let mut mass = MassProperties::default();
            for p in &link.parts {
                mass += part_mass(p, &inverse);
            }
            let handle = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(body_pose)
                    .additional_mass_properties(mass)
                    .can_sleep(false)
                    .ccd_enabled(false),
            );
            for p in link.parts.iter().filter(|p| p.collides) {
                let local = inverse * pose(p.center, &p.rotation);
                let half = v(p.half_extents);
                world.colliders.insert_with_parent(
                    ColliderBuilder::cuboid(half.x, half.y, half.z)
                        .position(local)
                        .density(0.0)
                        .friction(friction)
                        .restitution(0.0)
                        .collision_groups(robot_group),
                    handle,
                    &mut world.bodies,
                );
                boxes.push(ColliderBox {
                    body: handle,
                    local,
                    half,
                });
            }
            links.push(handle);
        }

        let kp = physics.servo_kp as f32;
        let kd = physics.servo_kd as f32;
        let range = physics.joint_range as f32;
        let mut hinges = Vec::new();
        for (li, link) in layout.links.iter().enumerate() {
            let Some(j) = &link.joint else { continue };
            let parent_pose = pose(
                layout.links[j.parent].origin,
                &layout.links[j.parent].rotation,
            );
            let child_pose = pose(link.origin, &link.rotation);
            // The joint frame in the world: x along the hinge axis (rapier frees AngX).
            let r = &link.rotation;
            let neg_f = [-r[0][0], -r[0][1], -r[0][2]];
            let joint_world = rot(&[r[1], neg_f, r[2]]);
            let anchor = v(j.anchor);
            let frame1 = Pose::from_parts(
                parent_pose.inverse_transform_point(anchor),
                parent_pose.rotation.inverse() * joint_world,
            );
            let frame2 = Pose::from_parts(
                child_pose.inverse_transform_point(anchor),
                child_pose.rotation.inverse() * joint_world,
            );
            let data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(frame1)
                .local_frame2(frame2)
                .limits(JointAxis::AngX, [-range, range])
                .motor_model(JointAxis::AngX, MotorModel::ForceBased)
                .motor_position(JointAxis::AngX, 0.0, kp, kd)
                .motor_max_force(JointAxis::AngX, physics.servo_max_torque as f32)
                .contacts_enabled(false)
                .build();
            let handle = world
                .multibody_joints
                .insert(links[j.parent], links[li], data, true)
                .expect("a tree of links forms a valid multibody");
            hinges.push((
                j.hinge,
                Hinge {
                    joint: handle,
                    parent: links[j.parent],
                    child: links[li],
                    anchor1: frame1.translation,
                    anchor2: frame2.translation,
                },
            ));
        }
        // Armature: the reflected rotor inertia on each hinge's dof, added by rapier to the
        // diagonal of the multibody's joint-space inertia (MuJoCo's `armature`). Set once the
        // tree is complete: inserting a joint merges multibodies and reindexes their dofs.
        let armature = physics.armature as f32;
        for (_, h) in &hinges {
            if let Some((mb, id)) = world.multibody_joints.get_mut(h.joint) {
                let dof = mb.link(id).map(|l| l.assembly_id());
                if let Some(dof) = dof {
                    mb.armature_mut()[dof] = armature;
                }
            }
        }
        // rapier gives every angular dof of a multibody (each hinge's and the free root's
        // three) a viscous damping of 0.1 "for stability"; the study's model has none besides
        // the servo's kd. `multibody_damping` replaces it on exactly those dofs (0, the study's
        // model, since science version 5; versions 1 to 4 kept rapier's 0.1: docs/science.md
        // section 10).
        let damping = physics.multibody_damping as f32;
        if let Some((_, first)) = hinges.first()
            && let Some((mb, _)) = world.multibody_joints.get_mut(first.joint)
        {
            for d in mb.damping_mut().iter_mut() {
                if *d != 0.0 {
                    *d = damping;
                }
            }
        }
        hinges.sort_by_key(|(h, _)| *h);
        Scene {
            world,
            links,
            hinges: hinges.into_iter().map(|(_, h)| h).collect(),
            boxes,
            kp,
            kd,
            range,
        }
    }

    /// The number of hinges.
    pub fn hinge_count(&self) -> usize {
        self.hinges.len()
    }

    /// Sets every hinge's servo target (rad, canonical hinge order), clamped to the range.
    pub fn set_targets(&mut self, targets: &[f64]) {
        for (h, &t) in self.hinges.iter().zip(targets) {
            let t = (t as f32).clamp(-self.range, self.range);
            if let Some((mb, id)) = self.world.multibody_joints.get_mut(h.joint)
                && let Some(link) = mb.link_mut(id)
            {
                link.joint
                    .data
                    .set_motor_position(JointAxis::AngX, t, self.kp, self.kd);
            }
        }
    }

    /// Advances the world by one physics step.
    pub fn step(&mut self) {
        self.world.step();
    }

    /// The core's centre in the world.
    pub fn core_position(&self) -> [f64; 3] {
        let t = self.world.bodies[self.links[0]].translation();
        [f64::from(t.x), f64::from(t.y), f64::from(t.z)]
    }

    /// The core's heading: the angle of its forward axis in the ground plane (rad).
    pub fn core_yaw(&self) -> f64 {
        let f = self.world.bodies[self.links[0]].rotation() * Vec3::X;
        f64::from(f.y).atan2(f64::from(f.x))
    }

    /// Every link's pose in the world, in the layout's link order: position (m) and
    /// orientation as a unit quaternion `[x, y, z, w]` (what a replay draws).
    pub fn link_poses(&self) -> Vec<([f64; 3], [f64; 4])> {
        self.links
            .iter()
            .map(|&h| {
                let b = &self.world.bodies[h];
                let t = b.translation();
                let q = b.rotation();
                (
                    [f64::from(t.x), f64::from(t.y), f64::from(t.z)],
                    [
                        f64::from(q.x),
                        f64::from(q.y),
                        f64::from(q.z),
                        f64::from(q.w),
                    ],
                )
            })
            .collect()
    }

    /// True while every link's pose and velocity are finite.
    pub fn is_finite(&self) -> bool {
        self.links.iter().all(|&h| {
            let b = &self.world.bodies[h];
            b.position().is_finite() && b.linvel().is_finite() && b.angvel().is_finite()
        })
    }

    /// One figure per hinge (canonical order) read from its multibody and its link; NaN for a
    /// hinge whose joint is gone.
    fn per_hinge(&self, read: impl Fn(&Multibody, &MultibodyLink) -> f32) -> Vec<f64> {
        self.hinges
            .iter()
            .map(|h| {
                self.world
                    .multibody_joints
                    .get(h.joint)
                    .and_then(|(mb, id)| mb.link(id).map(|l| read(mb, l)))
                    .map_or(f64::NAN, f64::from)
            })
            .collect()
    }

    /// Each hinge's angle (rad, canonical order).
    pub fn hinge_angles(&self) -> Vec<f64> {
        self.per_hinge(|_, l| l.joint.coords()[3])
    }

    /// The sanity figures of the current instant.
    pub fn sanity(&self) -> Sanity {
        let bodies = &self.world.bodies;
        let mut s = Sanity::default();
        for h in &self.hinges {
            let a = bodies[h.parent].position().transform_point(h.anchor1);
            let b = bodies[h.child].position().transform_point(h.anchor2);
            s.joint_gap = s.joint_gap.max(f64::from((a - b).length()));
        }
        for b in &self.boxes {
            let p = *bodies[b.body].position() * b.local;
            for i in 0..8 {
                let sign = |bit: usize| if i & (1 << bit) == 0 { -1.0 } else { 1.0 };
                let corner = Vec3::new(sign(0) * b.half.x, sign(1) * b.half.y, sign(2) * b.half.z);
                let z = p.transform_point(corner).z;
                s.penetration = s.penetration.max(-f64::from(z));
            }
        }
        for &l in &self.links {
            s.speed = s.speed.max(f64::from(bodies[l].linvel().length()));
        }
        let range = f64::from(self.range);
        for a in self.hinge_angles() {
            s.range_excess = s.range_excess.max(a.abs() - range);
        }
        s
    }

    /// For tests and analytic checks: makes the core's body fixed in the world (rapier turns
    /// the multibody's free root into a fixed one at the next step), so every hinge turns
    /// about an axis fixed in space.
    pub fn fix_core(&mut self) {
        if let Some(b) = self.world.bodies.get_mut(self.links[0]) {
            b.set_body_type(RigidBodyType::Fixed, true);
        }
    }

    /// For tests and analytic checks: sets the gravity vector (m / s^2, world frame).
    pub fn set_gravity(&mut self, g: [f64; 3]) {
        self.world.gravity = Vec3::new(g[0] as f32, g[1] as f32, g[2] as f32);
    }

    /// For tests and analytic checks: the joint damping rapier's multibody applies to each
    /// hinge's dof besides the servo (N m s / rad, canonical order): `Multibody::damping`,
    /// an implicit torque -damping x angular velocity, which rapier sets to 0.1 by default for
    /// every free angular dof.
    pub fn joint_damping(&self) -> Vec<f64> {
        self.per_hinge(|mb, l| mb.damping()[l.assembly_id()])
    }

    /// For tests and analytic checks: the robot's mechanical energy (J): every link's kinetic
    /// energy (its centre of mass's translation and its rotation with its inertia), each
    /// hinge's armature energy (armature x angular velocity^2 / 2) and the potential energy
    /// -m g . c of every link in the world's gravity. A multibody link's velocity is its body
    /// jacobian times the multibody's generalized velocities (the link bodies' own velocities
    /// are those of the start of the last substep); a body outside a multibody (a body of one
    /// link) and a multibody before its first step (at rest, no jacobians yet) use the rigid
    /// body's velocities. Meaningful from the first step on: rapier gives the bodies their
    /// mass properties then.
    pub fn mechanical_energy(&self) -> f64 {
        let bodies = &self.world.bodies;
        let multibodies = &self.world.multibody_joints;
        let g = self.world.gravity;
        let mut energy = 0.0;
        let mut seen = Vec::new();
        for &h in &self.links {
            let b = &bodies[h];
            let local = &b.mass_properties().local_mprops;
            let mass = f64::from(b.mass());
            let com = b.position().transform_point(local.local_com);
            energy -= mass * f64::from(g.dot(com));
            if !b.is_dynamic() {
                continue;
            }
            let mut vels = (b.linvel(), b.angvel());
            if let Some(id) = multibodies.rigid_body_link(h)
                && let Some(mb) = multibodies.get_multibody(id.multibody)
            {
                let j = mb.body_jacobian(id.id);
                if mb.ndofs() > 0 && j.ncols() == mb.ndofs() {
                    let s = j * mb.generalized_velocity();
                    vels = (Vec3::new(s[0], s[1], s[2]), Vec3::new(s[3], s[4], s[5]));
                }
                if !seen.contains(&id.multibody) {
                    seen.push(id.multibody);
                    let q = mb.generalized_velocity();
                    for (a, w) in mb.armature().iter().zip(q.iter()) {
                        energy += 0.5 * f64::from(*a) * f64::from(*w) * f64::from(*w);
                    }
                }
            }
            let (lin, ang) = vels;
            let w = b.rotation().inverse() * ang;
            let inertia = local.reconstruct_inertia_matrix();
            energy += 0.5 * mass * f64::from(lin.length_squared());
            energy += 0.5 * f64::from(w.dot(inertia * w));
        }
        energy
    }
}

/// A box's mass properties in its link's frame.
fn part_mass(p: &Part, link_inverse: &Pose) -> MassProperties {
    let h = v(p.half_extents);
    let volume = 8.0 * h.x * h.y * h.z;
    let local = *link_inverse * pose(p.center, &p.rotation);
    MassProperties::from_cuboid(p.mass as f32 / volume, h).transform_by(&local)
}
