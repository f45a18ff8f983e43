//! Physics against analytic solutions (issue 27, point 6).
//!
//! Each test sets up a case whose exact answer is known in closed form, computed here from the
//! [`Layout`]'s boxes (their masses, sizes, centres and orientations) and the physics settings,
//! independently of rapier, and compares rapier's result with it:
//!
//! * a servo's step response: one hinge link turning about an axis fixed in space (the core
//!   held fixed, no gravity), `I θ'' = kp (θt - θ) - kd θ'`, overdamped without armature and
//!   underdamped with the study's armature;
//! * a box on a tilted plane (gravity tilted): it stays for `tan θ < μ` and slides with
//!   `g (sin θ - μ cos θ)` for `tan θ > μ`;
//! * an unactuated hinge link as a physical pendulum: its small-amplitude period
//!   `2π sqrt(I / (m g d))`, with and without armature;
//! * an unactuated body dropped on the ground: its mechanical energy (from the first step,
//!   which is a free fall, exactly as semi-implicit Euler predicts) never rises above where it
//!   started, nor above an earlier low by more than contact position correction can give back.
//!
//! None of them is chaotic: the first three are linear (or linearised) systems with one degree
//! of freedom and no contact (a block sliding on a plane has one contact state throughout), so
//! a small change of step or of the last bits moves the answer by a small amount, and the
//! tolerances can be set from the discretisation error. The fourth is a bound, not a
//! trajectory: whatever path the bouncing body takes, contacts, friction and joint limits may
//! only take energy away.
//!
//! Each tolerance is justified where it is asserted, and is checked to be tighter than the
//! change a wrong physical parameter (inertia, gain, friction) would make.

use coevo_common::body::BodyTree;
use coevo_common::config::PhysicsConfig;
use coevo_common::scene::layout::{Part, PartKind, Vec3};
use coevo_common::scene::{CollisionShapes, Layout, Scene};
use std::f64::consts::PI;

const ONE_HINGE: &str = r#"{"type":"core","rotation":0,"children":{"front":{"type":"hinge","rotation":0,"children":{}}}}"#;
const CORE_ONLY: &str = r#"{"type":"core","rotation":0,"children":{}}"#;
const PLUS_4_HINGE_BRICK_LIMBS: &str = r#"{"type":"core","rotation":0,"children":{
    "front":{"type":"hinge","rotation":0,"children":{"attachment":{"type":"brick","rotation":0}}},
    "right":{"type":"hinge","rotation":0,"children":{"attachment":{"type":"brick","rotation":0}}},
    "back":{"type":"hinge","rotation":0,"children":{"attachment":{"type":"brick","rotation":0}}},
    "left":{"type":"hinge","rotation":0,"children":{"attachment":{"type":"brick","rotation":0}}}}}"#;
/// A body whose core link is not symmetric (one hinge frame on the front, one on the left):
/// its centre of mass is off the core's centre.
const ASYMMETRIC: &str = r#"{"type":"core","rotation":0,"children":{
    "front":{"type":"hinge","rotation":0,"children":{"attachment":{"type":"brick","rotation":0,
        "children":{"front":{"type":"hinge","rotation":0}}}}},
    "left":{"type":"hinge","rotation":0,"children":{}}}}"#;

/// The study's physical model without armature unless a case names its own: no hidden
/// multibody damping (`multibody_damping = 0`, the default since science version 5; versions 1
/// to 4 kept rapier's 0.1, which an analytic response cannot match: docs/science.md section 10). Armature 0 keeps the
/// analytic cases' inertia the link's alone; the servo and pendulum cases set the study's
/// 0.002 where they say so.
fn study_model() -> PhysicsConfig {
    PhysicsConfig {
        multibody_damping: 0.0,
        armature: 0.0,
        ..PhysicsConfig::default()
    }
}

fn layout(json: &str) -> Layout {
    let tree = BodyTree::from_json_str(json).unwrap();
    Layout::of(&tree, CollisionShapes::Plate).unwrap()
}

fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// A box's moment of inertia about the line through `point` along the unit vector `axis`:
/// its own inertia about the parallel line through its centre (`m/3 (h_j^2 + h_k^2)` about
/// each of its own axes, `h` the half extents, projected on the axis) plus `m r^2` (the
/// parallel-axis theorem, `r` the centre's distance from the line).
fn box_inertia_about(p: &Part, point: Vec3, axis: Vec3) -> f64 {
    let h = p.half_extents;
    let own = [
        p.mass / 3.0 * (h[1] * h[1] + h[2] * h[2]),
        p.mass / 3.0 * (h[0] * h[0] + h[2] * h[2]),
        p.mass / 3.0 * (h[0] * h[0] + h[1] * h[1]),
    ];
    // The axis in the box's frame: its components along the box's three axes (the columns).
    let a: Vec<f64> = p.rotation.iter().map(|col| dot(*col, axis)).collect();
    let centre = a[0] * a[0] * own[0] + a[1] * a[1] * own[1] + a[2] * a[2] * own[2];
    let r = sub(p.center, point);
    let along = dot(r, axis);
    centre + p.mass * (dot(r, r) - along * along)
}

/// The analytic mass properties of hinge `hinge`'s link about its joint axis: (moment of
/// inertia, mass, distance of the centre of mass from the axis). Only the link's own boxes
/// (servo1 and servo2 for a bare hinge; the frame belongs to the parent).
fn hinge_link(layout: &Layout, hinge: usize) -> (f64, f64, f64) {
    let link = &layout.links[layout.hinge_links[hinge]];
    let joint = link.joint.as_ref().unwrap();
    assert!(
        link.parts
            .iter()
            .all(|p| matches!(p.kind, PartKind::Servo1 | PartKind::Servo2)),
        "a bare hinge's link is its servo1 and servo2"
    );
    let inertia: f64 = link
        .parts
        .iter()
        .map(|p| box_inertia_about(p, joint.anchor, joint.axis))
        .sum();
    let mass: f64 = link.parts.iter().map(|p| p.mass).sum();
    let mut com = [0.0; 3];
    for p in &link.parts {
        for (c, x) in com.iter_mut().zip(p.center) {
            *c += p.mass * x / mass;
        }
    }
    let r = sub(com, joint.anchor);
    let along = dot(r, joint.axis);
    (inertia, mass, (dot(r, r) - along * along).sqrt())
}

/// The step response from rest of `i θ'' = kp (target - θ) - kd θ'` at time `t`.
fn step_response(i: f64, kp: f64, kd: f64, target: f64, t: f64) -> f64 {
    let disc = kd * kd - 4.0 * i * kp;
    if disc > 0.0 {
        let s1 = (-kd + disc.sqrt()) / (2.0 * i);
        let s2 = (-kd - disc.sqrt()) / (2.0 * i);
        target * (1.0 + (s2 * (s1 * t).exp() - s1 * (s2 * t).exp()) / (s1 - s2))
    } else {
        let sigma = kd / (2.0 * i);
        let wd = (-disc).sqrt() / (2.0 * i);
        target * (1.0 - (-sigma * t).exp() * ((wd * t).cos() + sigma / wd * (wd * t).sin()))
    }
}

/// rapier's force-based motor on one dof, step by step: the implicit spring-damper
/// `i (v' - v) / dt = kp (target - θ - dt v') - kd v'`, `θ' = θ + dt v'` (rapier's
/// `MotorModel::ForceBased` coefficients; the same recurrence as backward Euler on the spring
/// and damper). The gap between this and the analytic response is the discretisation error
/// a correct engine with this integrator makes.
fn implicit_motor(i: f64, kp: f64, kd: f64, target: f64, dt: f64, steps: usize) -> Vec<f64> {
    let c = dt * dt * kp + dt * kd;
    let (mut theta, mut v) = (0.0, 0.0);
    (0..steps)
        .map(|_| {
            v = (i * v + dt * kp * (target - theta)) / (i + c);
            theta += dt * v;
            theta
        })
        .collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn the_link_inertia_is_the_layouts() {
    // The analytic figures the other tests use, against a hand calculation of the two boxes
    // (servo1 0.058 kg, 0.0583 x 0.0512 x 0.020 m, centre 0.018 m beyond the axis; servo2
    // 0.020 kg, 0.002 x 0.053 x 0.053 m, centre 0.04815 m beyond; the axis along their y).
    let (i, m, d) = hinge_link(&layout(ONE_HINGE), 0);
    let by_hand = 0.058 / 12.0 * (0.0583f64.powi(2) + 0.020f64.powi(2))
        + 0.058 * 0.018f64.powi(2)
        + 0.020 / 12.0 * (0.002f64.powi(2) + 0.053f64.powi(2))
        + 0.020 * 0.04815f64.powi(2);
    assert!((i - by_hand).abs() < 1e-12, "{i} against {by_hand}");
    assert!((m - 0.078).abs() < 1e-12);
    assert!((d - (0.058 * 0.018 + 0.020 * 0.04815) / 0.078).abs() < 1e-12);
}

/// The one-hinge body lifted 0.1 m (nothing near the ground), its core fixed, no gravity,
/// stepped `steps` times after a step of the servo target to `target`: the hinge angle after
/// each step, and the core's displacement at the end.
fn servo_run(physics: &PhysicsConfig, target: f64, steps: usize) -> (Vec<f64>, f64) {
    let layout = layout(ONE_HINGE).translated([0.0, 0.0, 0.1]);
    let mut scene = Scene::new(&layout, physics);
    scene.fix_core();
    scene.set_gravity([0.0; 3]);
    scene.set_targets(&[target]);
    let start = scene.core_position();
    let angles = (0..steps)
        .map(|_| {
            scene.step();
            scene.hinge_angles()[0]
        })
        .collect();
    let end = scene.core_position();
    (
        angles,
        sub(end, start).iter().map(|x| x.abs()).fold(0.0, f64::max),
    )
}

struct ServoCase {
    /// The link's moment of inertia about the axis plus the armature (kg m^2).
    inertia: f64,
    /// rapier's joint damping on the hinge besides the servo's kd (N m s / rad).
    hidden_damping: f64,
    dt: f64,
    simulated: Vec<f64>,
    analytic: Vec<f64>,
    /// Max |rapier - analytic| (rad).
    error: f64,
    /// Max |implicit motor recurrence - analytic| (rad): the discretisation error.
    discretisation: f64,
    /// Max |rapier - implicit motor recurrence| (rad).
    against_recurrence: f64,
    /// Max |rapier - analytic with kd + the hidden damping| (rad).
    error_with_hidden_damping: f64,
    /// How far the analytic response moves when the inertia, or the gain, is 10% off (rad).
    sensitivity_inertia: f64,
    sensitivity_gain: f64,
    /// How far the core moved (m).
    core_moved: f64,
}

fn servo_case(hz: u32, armature: f64, target: f64, seconds: f64) -> ServoCase {
    let physics = PhysicsConfig {
        physics_hz: hz,
        armature,
        ..study_model()
    };
    let layout = layout(ONE_HINGE);
    let hidden_damping = Scene::new(&layout, &physics).joint_damping()[0];
    let (link, _, _) = hinge_link(&layout, 0);
    let i = link + armature;
    let (kp, kd) = (physics.servo_kp, physics.servo_kd);
    let dt = 1.0 / f64::from(hz);
    let steps = (seconds * f64::from(hz)).round() as usize;
    let (simulated, core_moved) = servo_run(&physics, target, steps);
    let curve = |i: f64, kp: f64, kd: f64| -> Vec<f64> {
        (1..=steps)
            .map(|n| step_response(i, kp, kd, target, n as f64 * dt))
            .collect()
    };
    let analytic = curve(i, kp, kd);
    let recurrence = implicit_motor(i, kp, kd, target, dt, steps);
    ServoCase {
        inertia: i,
        hidden_damping,
        dt,
        error: max_abs_diff(&simulated, &analytic),
        discretisation: max_abs_diff(&recurrence, &analytic),
        against_recurrence: max_abs_diff(&simulated, &recurrence),
        error_with_hidden_damping: max_abs_diff(&simulated, &curve(i, kp, kd + hidden_damping)),
        sensitivity_inertia: max_abs_diff(&curve(1.1 * i, kp, kd), &analytic),
        sensitivity_gain: max_abs_diff(&curve(i, 1.1 * kp, kd), &analytic),
        core_moved,
        simulated,
        analytic,
    }
}

impl ServoCase {
    fn report(&self, label: &str, target: f64) {
        let p = study_model();
        let zeta = p.servo_kd / (2.0 * (p.servo_kp * self.inertia).sqrt());
        eprintln!(
            "{label}: I = {:.6e} kg m^2, zeta = {zeta:.3}; max |rapier - analytic| {:.3e} rad \
             ({:.3}% of the step); implicit-motor discretisation {:.3e}; rapier - recurrence \
             {:.3e}; 10% inertia moves the analytic curve {:.3e}, 10% gain {:.3e}; rapier's \
             hidden joint damping {} N m s/rad, against which the error is {:.3e}; core moved {:.1e} m",
            self.inertia,
            self.error,
            100.0 * self.error / target,
            self.discretisation,
            self.against_recurrence,
            self.sensitivity_inertia,
            self.sensitivity_gain,
            self.hidden_damping,
            self.error_with_hidden_damping,
            self.core_moved,
        );
    }
}

/// The first maximum of a sampled curve: (value, time).
fn first_peak(x: &[f64], dt: f64) -> (f64, f64) {
    let n = (1..x.len() - 1)
        .find(|&n| x[n] >= x[n - 1] && x[n] > x[n + 1])
        .unwrap_or(x.len() - 1);
    (x[n], (n + 1) as f64 * dt)
}

/// The servo step tolerance: the implicit motor's own discretisation error (measured above as
/// the gap between its recurrence and the analytic curve: a correct engine with rapier's
/// integrator makes it) plus 2e-5 rad for single precision (rapier is f32: an angle of 0.1
/// rad has a rounding step of 7.5e-9 rad, accumulated over up to 20,000 steps).
fn servo_tolerance(c: &ServoCase) -> f64 {
    c.discretisation + 2e-5
}

fn check_servo(c: &ServoCase, label: &str) {
    let tol = servo_tolerance(c);
    // The tolerance must be able to see a 10% error of the inertia or of the gain: at 20 kHz
    // it is several times smaller than either.
    assert!(
        2.0 * tol < c.sensitivity_inertia.min(c.sensitivity_gain),
        "{label}: a tolerance of {tol:.2e} rad could not tell a 10% error of the inertia \
         ({:.2e}) or of the gain ({:.2e})",
        c.sensitivity_inertia,
        c.sensitivity_gain
    );
    assert!(
        c.core_moved < 1e-9,
        "{label}: the fixed core moved {} m",
        c.core_moved
    );
    assert!(
        c.error < tol,
        "{label}: the step response is {:.3e} rad from the analytic one (tolerance {tol:.2e}); \
         rapier adds a joint damping of {} N m s/rad to the hinge (Multibody::damping, its \
         default for every angular dof): against the analytic response with kd + that damping \
         the error is {:.3e} rad",
        c.error,
        c.hidden_damping,
        c.error_with_hidden_damping
    );
}

#[test]
fn a_servo_step_response_matches_the_analytic_one_overdamped() {
    // Armature 0 (science versions 1 to 4): I = 8.8e-5 kg m^2, zeta = 2.66, poles at -20.7 and
    // -543 1/s; 0.4 s is eight time constants of the slow pole. 20 kHz: the fast pole is
    // resolved (dt |s| = 0.027) and the implicit motor's discretisation error (2e-5 rad) is
    // well under what a 10% error of the inertia (2.9e-4 rad; the slow pole is mostly
    // kp / kd, the inertia shows in the first milliseconds) or the gain (3.6e-3) changes.
    let target = 0.1;
    for hz in [2000, 20000] {
        let c = servo_case(hz, 0.0, target, 0.4);
        c.report(&format!("servo {hz} Hz, armature 0"), target);
        if hz == 20000 {
            check_servo(&c, "servo, armature 0");
        }
    }
}

#[test]
fn a_servo_step_response_matches_the_analytic_one_underdamped() {
    // Armature 0.002 kg m^2 (the study's model): I = 2.09e-3 kg m^2, zeta = 0.547, damped
    // period 0.343 s, overshoot exp(-zeta pi / sqrt(1 - zeta^2)) = 12.8%, first peak at half
    // the damped period.
    let target = 0.1;
    for hz in [2000, 20000] {
        let c = servo_case(hz, 0.002, target, 1.0);
        c.report(&format!("servo {hz} Hz, armature 0.002"), target);
        let (peak, at) = first_peak(&c.simulated, c.dt);
        let (apeak, aat) = first_peak(&c.analytic, c.dt);
        eprintln!(
            "  overshoot {:.4}% (analytic {:.4}%), first peak at {:.5} s (analytic {:.5} s)",
            100.0 * (peak / target - 1.0),
            100.0 * (apeak / target - 1.0),
            at,
            aat
        );
        if hz == 20000 {
            check_servo(&c, "servo, armature 0.002");
            // The overshoot within 0.1 percentage point and the peak time within 1 ms: the
            // implicit motor's numerical damping at 20 kHz (zeta grows by omega dt / 2 =
            // 5.5e-4) changes them by 0.03 points and 0.1 ms (two samples); a 10% error of the
            // inertia (armature included: a missing armature is a factor of 24) changes them
            // by 1.8 points and 5 ms.
            assert!(
                (peak - apeak).abs() < 1e-3 * target,
                "overshoot {:.3}% against {:.3}%",
                100.0 * (peak / target - 1.0),
                100.0 * (apeak / target - 1.0)
            );
            assert!(
                (at - aat).abs() < 1e-3,
                "first peak at {at} s against {aat} s"
            );
        }
    }
}

#[test]
fn the_servo_error_at_the_studys_step() {
    // For the record (the default 120 Hz and version 4's 40 Hz, 1 solver iteration): the implicit motor is
    // far from the continuous servo at a coarse step, whatever the engine does right. Only a loose bound: at 40 Hz rapier's own
    // recurrence is 8 and 14% of the step from the analytic curve (armature 0 and 0.002); 25%
    // leaves room for that and fails on a servo three times as damped. At 120 Hz it is 3.1 and
    // 5.7%, held to 10%.
    let target = 0.1;
    for (hz, bound) in [(40, 0.25), (120, 0.10)] {
        for armature in [0.0, 0.002] {
            let c = servo_case(hz, armature, target, 1.0);
            c.report(&format!("servo {hz} Hz, armature {armature}"), target);
            eprintln!("  rapier   {:.5?}", &c.simulated[..8]);
            eprintln!("  analytic {:.5?}", &c.analytic[..8]);
            assert!(
                c.error < bound * target,
                "{hz} Hz, armature {armature}: {:.1}% of the step from the analytic response",
                100.0 * c.error / target
            );
        }
    }
}

#[test]
fn hinges_have_no_damping_besides_the_servo() {
    // In the study's model the servo is the only torque on a hinge (docs/science.md section
    // 10): no joint damping once `multibody_damping` is 0.
    let physics = study_model();
    let d = Scene::new(&layout(PLUS_4_HINGE_BRICK_LIMBS), &physics).joint_damping();
    assert!(
        d.iter().all(|&x| x == 0.0),
        "rapier's multibody damps every hinge with {d:?} N m s/rad besides the servo's kd = {}",
        physics.servo_kd
    );
    // Since science version 5 the default is the study's model (no hidden damping, armature
    // 0.002), pinned here so that changing it is a deliberate science change.
    let default = PhysicsConfig::default();
    assert_eq!((default.multibody_damping, default.armature), (0.0, 0.002));
    let d = Scene::new(&layout(PLUS_4_HINGE_BRICK_LIMBS), &default).joint_damping();
    assert!(d.iter().all(|&x| x == 0.0), "{d:?}");
    // Versions 1 to 4's model stays reachable: `multibody_damping = 0.1` is rapier's own value
    // on every hinge (and the core's rotation).
    let v4 = PhysicsConfig {
        multibody_damping: 0.1,
        ..default
    };
    let d = Scene::new(&layout(PLUS_4_HINGE_BRICK_LIMBS), &v4).joint_damping();
    assert!(d.iter().all(|&x| (x - 0.1).abs() < 1e-7), "{d:?}");
}

/// A core on the ground under gravity tilted by `atan(slope)` about the world y axis (the
/// plane's downhill direction is +x), friction `mu`: the core's x displacement after each
/// step, and how far it left the line (y and z).
fn slide(json: &str, hz: u32, slope: f64, mu: f64, seconds: f64) -> (Vec<f64>, f64) {
    let physics = PhysicsConfig {
        physics_hz: hz,
        friction: mu,
        ..study_model()
    };
    let theta = slope.atan();
    let g = physics.gravity;
    let mut scene = Scene::new(&layout(json), &physics);
    scene.set_gravity([g * theta.sin(), 0.0, -g * theta.cos()]);
    let start = scene.core_position();
    let steps = (seconds * f64::from(hz)).round() as usize;
    let xs = (0..steps)
        .map(|_| {
            scene.step();
            scene.core_position()[0] - start[0]
        })
        .collect();
    let end = scene.core_position();
    (xs, (end[1] - start[1]).hypot(end[2] - start[2]))
}

// rapier combines two colliders' friction by their average (CoefficientCombineRule::Average,
// the default, on both the ground and the robot): with `physics.friction` on both, the
// contact's coefficient is that value.
const MU: f64 = 0.5;

/// The core alone is a rigid body (rapier's simplified friction: one cone per manifold and a
/// twist row); with a hinge it is a multibody's root (a Coulomb cone at every contact point,
/// the robots' case); either way only the core touches the ground.
const BOXES: [(&str, &str); 2] = [("core", CORE_ONLY), ("core and a hinge", ONE_HINGE)];

#[test]
fn a_box_stays_on_a_gentle_slope() {
    // tan 21.8 deg = 0.4 < mu = 0.5: static friction holds the core. The core cannot tip
    // (that would need tan theta > its half width over half height, 1.48).
    for hz in [40, 240, 1000] {
        for (name, json) in BOXES {
            let (xs, off) = slide(json, hz, 0.4, MU, 3.0);
            let half = xs[xs.len() / 6 - 1];
            let end = xs[xs.len() - 1];
            eprintln!(
                "stick, {name}, {hz} Hz: {half:.3e} m after 0.5 s, {end:.3e} m after 3 s, \
                 off the line {off:.3e} m"
            );
            // Once the contact has formed, static friction holds at every step, the study's
            // 40 Hz included: under 0.1 mm from 0.5 s to 3 s (measured: 7 µm at most). The
            // first steps slip at 40 Hz (4.4 mm for the rigid-body core, whose first step
            // slides as if without friction; 2.2 mm with the hinge), so the total is asserted
            // from 240 Hz on: under 1 mm in 3 s. A friction of mu^2 = 0.25 (multiplied
            // instead of averaged) or none slides the core 0.3 or 6.5 m.
            assert!(
                (end - half).abs() < 1e-4,
                "{name}, {hz} Hz: crept {} m from 0.5 s to 3 s",
                end - half
            );
            if hz >= 240 {
                assert!(
                    xs.iter().all(|x| x.abs() < 1e-3),
                    "{name}, {hz} Hz: drift {end} m"
                );
            }
        }
    }
}

#[test]
fn a_box_slides_down_a_steep_slope_with_coulomb_friction() {
    // tan theta = 0.6 > mu = 0.5: the core slides with a = g (sin theta - mu cos theta) =
    // 0.841 m/s^2; in 2 s, a t^2 / 2 = 1.682 m. Near the sticking threshold the acceleration is
    // very sensitive to the friction: mu 10% off changes it by 50%, no friction by 500%.
    let seconds = 2.0;
    let theta = 0.6f64.atan();
    let a = 9.81 * (theta.sin() - MU * theta.cos());
    for hz in [40, 240, 1000] {
        for (name, json) in BOXES {
            let (xs, off) = slide(json, hz, 0.6, MU, seconds);
            let dt = 1.0 / f64::from(hz);
            let n = xs.len();
            let expect = 0.5 * a * seconds * seconds;
            let d = xs[n - 1];
            // The acceleration once sliding: the velocity's slope from 0.5 s to the end.
            let k = n / 4;
            let v = |m: usize| (xs[m] - xs[m - 1]) / dt;
            let accel = (v(n - 1) - v(k)) / ((n - 1 - k) as f64 * dt);
            eprintln!(
                "slide, {name}, {hz} Hz: {d:.5} m in {seconds} s, analytic {expect:.5} m \
                 ({:+.3}%; semi-implicit Euler alone {:+.3}%); acceleration {accel:.5} m/s^2, \
                 analytic {a:.5} ({:+.3}%); off the line {off:.2e} m",
                100.0 * (d / expect - 1.0),
                100.0 * (1.0 / (seconds / dt)),
                100.0 * (accel / a - 1.0)
            );
            // The acceleration within 0.2% at every step, the study's 40 Hz included: with the
            // contact steady, the integration is exact for a constant acceleration, up to the
            // f32 rounding of positions near 1.7 m (1.2e-7 m over the velocity differences:
            // 0.03% at 1 kHz).
            assert!(
                (accel / a - 1.0).abs() < 2e-3,
                "{name}, {hz} Hz: acceleration {accel} against {a}"
            );
            if hz == 1000 {
                // The distance within 1%: semi-implicit Euler overshoots a t^2 / 2 by dt / t
                // (0.05%), and the start by up to 0.17% more at 1 kHz: the rigid-body core's
                // first step slides as if without friction (x = g sin theta dt^2, measured),
                // the next two brake harder, a net gain of about 0.4 of a step's worth of
                // friction (6% of the distance at 40 Hz, printed, not asserted).
                assert!(
                    (d / expect - 1.0).abs() < 1e-2,
                    "{name}: slid {d} m against {expect} m"
                );
                assert!(off < 1e-3, "{name}: left the line by {off} m");
            }
        }
    }
}

/// The one-hinge body lifted 0.1 m, core fixed, the hinge free (no gains, no torque),
/// gravity `g` along the link (+x) turned up by `alpha`: the link's equilibrium is at the
/// angle -alpha (rotating it up), and it starts at rest at 0. The hinge angle after each step.
fn pendulum(hz: u32, armature: f64, alpha: f64, seconds: f64, max_torque: f64) -> Vec<f64> {
    let physics = PhysicsConfig {
        physics_hz: hz,
        armature,
        servo_kp: 0.0,
        servo_kd: 0.0,
        servo_max_torque: max_torque,
        ..study_model()
    };
    let g = physics.gravity;
    let layout = layout(ONE_HINGE).translated([0.0, 0.0, 0.1]);
    let mut scene = Scene::new(&layout, &physics);
    scene.fix_core();
    scene.set_gravity([g * alpha.cos(), 0.0, g * alpha.sin()]);
    let steps = (seconds * f64::from(hz)).round() as usize;
    (0..steps)
        .map(|_| {
            scene.step();
            scene.hinge_angles()[0]
        })
        .collect()
}

/// The mean period of `x - centre` from its zero crossings (linearly interpolated), and the
/// number of crossings.
fn period(x: &[f64], centre: f64, dt: f64) -> (f64, usize) {
    let mut crossings = Vec::new();
    for n in 1..x.len() {
        let (a, b) = (x[n - 1] - centre, x[n] - centre);
        if a != 0.0 && (a < 0.0) != (b < 0.0) {
            // Sample n is at time (n + 1) dt.
            crossings.push((n as f64 + a / (a - b)) * dt);
        }
    }
    let k = crossings.len();
    if k < 2 {
        return (f64::NAN, k);
    }
    (2.0 * (crossings[k - 1] - crossings[0]) / (k - 1) as f64, k)
}

#[test]
fn an_unactuated_hinge_swings_with_the_pendulum_period() {
    // A servo with kp = kd = 0 is still a velocity motor in rapier (target velocity 0: a brake
    // up to its torque limit, printed below), so the hinge is freed with a torque limit of 0.
    let alpha = 0.05;
    let (link, m, d) = hinge_link(&layout(ONE_HINGE), 0);
    let damping = Scene::new(&layout(ONE_HINGE), &study_model()).joint_damping()[0];
    for (hz, armature, seconds) in [
        (2000, 0.0, 1.5),
        (2000, 0.002, 6.5),
        (40, 0.0, 1.5),
        (40, 0.002, 6.5),
    ] {
        let i = link + armature;
        let omega = (m * 9.81 * d / i).sqrt();
        let dt = 1.0 / f64::from(hz);
        // The small-amplitude period with its first finite-amplitude term (1 + alpha^2 / 16:
        // 1.6e-4 here), and that of semi-implicit Euler, which rapier integrates gravity with:
        // the linear oscillator's discrete frequency is 2 asin(omega dt / 2) / dt, shorter by
        // (omega dt)^2 / 24 (2e-6 at 2 kHz, 0.58% at 40 Hz without armature).
        let amplitude = 1.0 + alpha * alpha / 16.0;
        let t0 = 2.0 * PI / omega * amplitude;
        let euler = PI * dt / (omega * dt / 2.0).asin() * amplitude;
        let x = pendulum(hz, armature, alpha, seconds, 0.0);
        let (t, k) = period(&x, -alpha, dt);
        let lo = x.iter().cloned().fold(f64::MAX, f64::min);
        let hi = x.iter().cloned().fold(f64::MIN, f64::max);
        eprintln!(
            "pendulum {hz} Hz, armature {armature}: period {t:.6} s, analytic {t0:.6} s \
             ({:+.4}%), semi-implicit Euler's {euler:.6} s ({:+.4}%), {k} crossings, angle in \
             [{lo:.5}, {hi:.5}]",
            100.0 * (t / t0 - 1.0),
            100.0 * (t / euler - 1.0)
        );
        // Three periods or more, within 0.1% of the discrete period: the zero crossings,
        // interpolated linearly, are good to about (omega dt)^2 / 8 of a step (3e-5 s at
        // 40 Hz, nothing at 2 kHz); 0.1% of the period is 0.2% of the inertia or of m g d.
        assert!(
            k >= 6 && (t / euler - 1.0).abs() < 1e-3,
            "{hz} Hz, armature {armature}: period {t} s against {euler} s ({k} crossings, angle \
             in [{lo}, {hi}] about the equilibrium {}); rapier's joint damping on the hinge is \
             {damping} N m s/rad (zeta = {:.1})",
            -alpha,
            damping / (2.0 * (i * m * 9.81 * d).sqrt())
        );
        if hz == 2000 {
            // Undamped: the swing keeps its amplitude (from 0 to -2 alpha) within 1%.
            assert!(
                hi.abs() < 0.01 * alpha && (lo + 2.0 * alpha).abs() < 0.01 * alpha,
                "{hz} Hz, armature {armature}: angle in [{lo}, {hi}]"
            );
        }
    }
    let x = pendulum(2000, 0.0, alpha, 0.5, study_model().servo_max_torque);
    eprintln!(
        "kp = kd = 0 with the torque limit 0.948 N m: angle in [{:.3e}, {:.3e}] (free: [{:.3}, 0])",
        x.iter().cloned().fold(f64::MAX, f64::min),
        x.iter().cloned().fold(f64::MIN, f64::max),
        -2.0 * alpha
    );
}

/// The mechanical energy of `json` lifted 0.1 m and dropped, its hinges without gains: at
/// spawn from the layout (at rest: the sum of m g z over the boxes), then after each step;
/// and the body's mass.
fn energy_run(json: &str, hz: u32, max_torque: f64, seconds: f64) -> (Vec<f64>, f64) {
    let physics = PhysicsConfig {
        physics_hz: hz,
        servo_kp: 0.0,
        servo_kd: 0.0,
        servo_max_torque: max_torque,
        ..study_model()
    };
    let layout = layout(json).translated([0.0, 0.0, 0.1]);
    let e0: f64 = layout
        .links
        .iter()
        .flat_map(|l| l.parts.iter())
        .map(|p| p.mass * physics.gravity * p.center[2])
        .sum();
    let mut scene = Scene::new(&layout, &physics);
    let mut e = vec![e0];
    let steps = (seconds * f64::from(hz)).round() as usize;
    for _ in 0..steps {
        scene.step();
        e.push(scene.mechanical_energy());
    }
    (e, layout.mass())
}

/// The largest rise of `e` above its running minimum, and the step where it is.
fn largest_rise(e: &[f64]) -> (f64, usize) {
    let mut low = f64::MAX;
    let (mut rise, mut at) = (0.0, 0);
    for (n, &x) in e.iter().enumerate() {
        low = low.min(x);
        if x - low > rise {
            (rise, at) = (x - low, n);
        }
    }
    (rise, at)
}

#[test]
fn an_unactuated_body_gains_no_energy() {
    let g = study_model().gravity;
    for (name, json) in [
        ("plus", PLUS_4_HINGE_BRICK_LIMBS),
        ("asymmetric", ASYMMETRIC),
    ] {
        for hz in [40, 400] {
            // Free hinges (no gains, no torque): nothing but gravity, the contacts and the
            // joint limits acts on the body.
            let (e, mass) = energy_run(json, hz, 0.0, 3.0);
            let dt = 1.0 / f64::from(hz);
            let (rise, at) = largest_rise(&e);
            let e0 = e[0];
            let max = e.iter().cloned().fold(f64::MIN, f64::max);
            eprintln!(
                "energy {name} {hz} Hz: E0 {e0:.5} J, after one step {:.6} J, max - E0 {:.3e} J, \
                 largest rise above an earlier minimum {rise:.3e} J (step {at}), final {:.5} J",
                e[1],
                max - e0,
                e[e.len() - 1]
            );
            // The first step is a free fall (0.1 m up, beyond the 0.02-m contact prediction):
            // semi-implicit Euler loses exactly m g^2 dt^2 / 2 in it (v = g dt, the fall is
            // v dt: the potential drops by m g^2 dt^2, the kinetic energy gains half that).
            let first = e0 - 0.5 * mass * g * g * dt * dt;
            assert!(
                (e[1] - first).abs() < 1e-5 * e0,
                "{name}, {hz} Hz: {} J after one step against {first} J",
                e[1]
            );
            // Never above the start, and never more than 0.5 mm of the body's weight above an
            // earlier low: what rapier's contact position correction can give back when it
            // pushes a body out of the ground (the penetrations here are at most 0.25 mm; the
            // measured rises are a tenth of the bound or less). The braked hinges below gain
            // nine times the bound at 40 Hz once rapier's default joint damping is gone.
            let tol = mass * g * 5e-4;
            assert!(
                max <= e0 && rise < tol,
                "{name}, {hz} Hz: energy {max} J against {e0} J at spawn; rose {rise} J above \
                 an earlier low at step {at} (tolerance {tol:.2e} J)"
            );
        }
    }
    // For the record, not asserted: kp = kd = 0 with the default torque limit brakes each
    // hinge (see the pendulum). Without rapier's default joint damping, two of the four hinges
    // of the body lying on the ground then creep (0.5 rad in 3 s at 40 Hz) and lift their
    // limbs, which the brakes keep there: the energy rises. Probably the contacts' position
    // correction lifting a limb a little every step (a ratchet). The study never brakes.
    for hz in [40, 400] {
        let (e, _) = energy_run(PLUS_4_HINGE_BRICK_LIMBS, hz, 0.948, 3.0);
        let (rise, at) = largest_rise(&e);
        eprintln!(
            "energy plus {hz} Hz, braked hinges: largest rise above an earlier minimum \
             {rise:.3e} J (step {at}), final {:.5} J",
            e[e.len() - 1]
        );
    }
}
