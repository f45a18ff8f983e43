//! The evaluation parameters: development limits, physics, controller, task and learning.
//! Every default is the paper's (docs/science.md sections 3 to 6 and 10); every field is a
//! configuration key, and
//! [`EvalConfig::validate`] names the key and the allowed range of anything out of range.

use crate::develop::DevelopConfig;
use crate::learn::RevDeConfig;
use serde::{Deserialize, Serialize};

/// Which boxes are colliders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionShapes {
    /// Every box collides.
    Full,
    /// Only the core, the bricks and each hinge's servo2 plate collide; the frame and servo1
    /// boxes are mass and inertia only.
    Plate,
}

crate::named_enum!(CollisionShapes, "collision shape set", { Full => "full", Plate => "plate" });

/// Whether robot parts collide with each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelfCollision {
    /// Parts collide unless a hinge joins them.
    Nonadjacent,
    /// Parts only collide with the ground.
    None,
}

/// The physics settings; fitness values are comparable only under one setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Physics steps per simulated second. 120 since science version 5, with the study's model
    /// (armature, no hidden damping): one step past the knee of the cost-against-error curve of
    /// learned robots against the converged reference (80 Hz), and the lowest rate measured
    /// that keeps ground penetration within its 5 mm bound (docs/science.md section 11). 40 in
    /// version 4 (45 before), with rapier's hidden damping.
    pub physics_hz: u32,
    /// Solver iterations (substeps) per step.
    pub solver_iterations: u32,
    /// Internal PGS iterations per solver iteration.
    pub pgs_iterations: u32,
    /// Which boxes are colliders.
    pub collision_shapes: CollisionShapes,
    /// How far apart two shapes may be for the solver to see a (speculative) contact (m).
    /// rapier's default, 0.02, is the default here: 0.005 costs a quarter fewer instructions
    /// on the "+" robot but lets the 25-module salamander sink 16 mm (0.01: 11 mm), beyond the
    /// 5 mm sanity bound.
    pub contact_prediction_m: f64,
    /// rapier's contact recycling: a contact pair whose relative pose moved less than 0.05 m
    /// since its last full narrow-phase update keeps its contact points instead of computing
    /// them again. On (rapier's default) in every science version so far; the fidelity
    /// reference turns it off: its tolerance is absolute, so a finer step recycles for longer
    /// (docs/science.md sections 10 and 11). The half-space ground's pairs are never recycled
    /// (its bounding box is infinite), robot-robot pairs are.
    pub contact_recycling: bool,
    /// Reflected rotor inertia added to each hinge's joint-space inertia (kg m^2), MuJoCo's
    /// `armature`: 0.002, the study's model (Revolve2 1.2.4), since science version 5;
    /// versions 1 to 4 had 0 (docs/science.md section 10).
    pub armature: f64,
    /// Viscous damping on every angular degree of freedom of the robot's multibody (N m s /
    /// rad): on each hinge, besides the servo's `servo_kd`, and on the core's rotation against
    /// the world. rapier puts 0.1 on every one "for stability"; science versions 1 to 4 kept it
    /// without knowing (each hinge's damping was then 0.15 instead of the study's 0.05, and the
    /// core's rotation was braked by a drag no robot has). Found by the servo's analytic step
    /// response (common/tests/physics_analytic.rs). 0 since science version 5: the study's
    /// MuJoCo model has none (docs/science.md sections 10 and 11).
    pub multibody_damping: f64,
    /// Whether non-adjacent robot parts collide.
    pub self_collision: SelfCollision,
    /// Friction of the ground and of robot parts.
    pub friction: f64,
    /// Servo stiffness (N m / rad).
    pub servo_kp: f64,
    /// Servo damping (N m s / rad).
    pub servo_kd: f64,
    /// Servo torque limit (N m).
    pub servo_max_torque: f64,
    /// Joint range: angles in [-range, range] (rad).
    pub joint_range: f64,
    /// Gravity (m / s^2, downward).
    pub gravity: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            physics_hz: 120,
            solver_iterations: 1,
            pgs_iterations: 6,
            collision_shapes: CollisionShapes::Plate,
            contact_prediction_m: 0.02,
            contact_recycling: true,
            armature: 0.002,
            multibody_damping: 0.0,
            self_collision: SelfCollision::Nonadjacent,
            friction: 1.0,
            servo_kp: 1.0,
            servo_kd: 0.05,
            servo_max_torque: 0.948,
            // 60 degrees, 1.047197551 rad (docs/science.md section 10).
            joint_range: std::f64::consts::FRAC_PI_3,
            gravity: 9.81,
        }
    }
}

/// The controller settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// CPG updates (and target changes) per simulated second.
    pub control_hz: u32,
    /// The initial value of every CPG neuron.
    pub cpg_initial_state: f64,
    /// Closed-loop steering on or off.
    pub steering: bool,
    /// The exponent of the steering damping.
    pub steering_power: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            control_hz: 5,
            cpg_initial_state: std::f64::consts::FRAC_1_SQRT_2,
            steering: true,
            steering_power: 7.0,
        }
    }
}

/// The point-navigation task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Simulated seconds per episode.
    pub sim_seconds: f64,
    /// Position samples per simulated second.
    pub sample_hz: u32,
    /// The targets, in order (x, y in m).
    pub targets: Vec<[f64; 2]>,
    /// A target is reached within this distance (m).
    pub reach_radius: f64,
    /// The weight of the path length in the fitness.
    pub omega: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            sim_seconds: 40.0,
            sample_hz: 5,
            targets: vec![[1.0, -1.0], [0.0, -2.0]],
            reach_radius: 0.1,
            omega: 0.1,
        }
    }
}

/// Everything that decides an evaluation's result besides the genotypes and the seed.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Development.
    pub develop: DevelopConfig,
    /// Physics.
    pub physics: PhysicsConfig,
    /// Controller.
    pub control: ControlConfig,
    /// Task.
    pub task: TaskConfig,
    /// Lifetime learning.
    pub learning: RevDeConfig,
}

fn check(ok: bool, key: &str, value: impl std::fmt::Display, range: &str) -> Result<(), String> {
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{key} = {value}: must be {}",
            range_in_words(range)
        ))
    }
}

/// A range as written in the checks (`1..=100`, `>= 0`, `(0, 0.1]`, `[0, 1] kg m^2`) in
/// words (`from 1 to 100`, `0 or more`, `more than 0 and at most 0.1`, `from 0 to 1 kg m^2`);
/// anything else as it is.
pub fn range_in_words(range: &str) -> String {
    if let Some((a, b)) = range.split_once("..=") {
        return format!("from {a} to {b}");
    }
    if let Some(x) = range.strip_prefix(">= ") {
        return format!("{x} or more");
    }
    if let Some(x) = range.strip_prefix("> ") {
        return format!("more than {x}");
    }
    let (interval, unit) = match range.find([']', ')']) {
        Some(end) => (&range[..=end], range[end + 1..].trim()),
        None => return range.to_string(),
    };
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    let Some((low, high)) = interval[1..interval.len() - 1].split_once(", ") else {
        return range.to_string();
    };
    match (interval.starts_with('['), interval.ends_with(']')) {
        (true, true) => format!("from {low} to {high}{unit}"),
        (false, true) => format!("more than {low} and at most {high}{unit}"),
        (true, false) => format!("at least {low} and less than {high}{unit}"),
        (false, false) => format!("more than {low} and less than {high}{unit}"),
    }
}

impl EvalConfig {
    /// Checks every value, naming the first key out of range.
    pub fn validate(&self) -> Result<(), String> {
        self.develop.validate()?;
        self.learning.validate()?;
        let p = &self.physics;
        check(
            (1..=10_000).contains(&p.physics_hz),
            "physics.physics_hz",
            p.physics_hz,
            "1..=10000",
        )?;
        check(
            (1..=100).contains(&p.solver_iterations),
            "physics.solver_iterations",
            p.solver_iterations,
            "1..=100",
        )?;
        check(
            (1..=100).contains(&p.pgs_iterations),
            "physics.pgs_iterations",
            p.pgs_iterations,
            "1..=100",
        )?;
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        check(nonneg(p.friction), "physics.friction", p.friction, ">= 0")?;
        check(
            pos(p.contact_prediction_m) && p.contact_prediction_m <= 0.1,
            "physics.contact_prediction_m",
            p.contact_prediction_m,
            "(0, 0.1]",
        )?;
        check(
            nonneg(p.armature) && p.armature <= 1.0,
            "physics.armature",
            p.armature,
            "[0, 1] kg m^2",
        )?;
        check(
            nonneg(p.multibody_damping) && p.multibody_damping <= 100.0,
            "physics.multibody_damping",
            p.multibody_damping,
            "[0, 100] N m s / rad",
        )?;
        check(nonneg(p.servo_kp), "physics.servo_kp", p.servo_kp, ">= 0")?;
        check(nonneg(p.servo_kd), "physics.servo_kd", p.servo_kd, ">= 0")?;
        check(
            pos(p.servo_max_torque),
            "physics.servo_max_torque",
            p.servo_max_torque,
            "> 0",
        )?;
        check(
            pos(p.joint_range) && p.joint_range <= std::f64::consts::PI,
            "physics.joint_range",
            p.joint_range,
            "(0, pi]",
        )?;
        check(nonneg(p.gravity), "physics.gravity", p.gravity, ">= 0")?;
        let c = &self.control;
        check(
            c.control_hz >= 1 && p.physics_hz.is_multiple_of(c.control_hz),
            "control.control_hz",
            c.control_hz,
            "a divisor of physics.physics_hz",
        )?;
        check(
            c.cpg_initial_state.is_finite(),
            "control.cpg_initial_state",
            c.cpg_initial_state,
            "finite",
        )?;
        check(
            nonneg(c.steering_power),
            "control.steering_power",
            c.steering_power,
            ">= 0",
        )?;
        let t = &self.task;
        check(
            pos(t.sim_seconds) && t.sim_seconds <= 3600.0,
            "task.sim_seconds",
            t.sim_seconds,
            "(0, 3600]",
        )?;
        check(
            t.sample_hz >= 1 && p.physics_hz.is_multiple_of(t.sample_hz),
            "task.sample_hz",
            t.sample_hz,
            "a divisor of physics.physics_hz",
        )?;
        let steps = t.sim_seconds * f64::from(p.physics_hz);
        check(
            (steps - steps.round()).abs() < 1e-9,
            "task.sim_seconds",
            t.sim_seconds,
            "a whole number of physics steps",
        )?;
        check(
            !t.targets.is_empty(),
            "task.targets",
            "[]",
            "at least one target",
        )?;
        for tg in &t.targets {
            check(
                tg.iter().all(|v| v.is_finite()),
                "task.targets",
                format!("{tg:?}"),
                "finite",
            )?;
        }
        check(
            pos(t.reach_radius),
            "task.reach_radius",
            t.reach_radius,
            "> 0",
        )?;
        check(nonneg(t.omega), "task.omega", t.omega, ">= 0")?;
        Ok(())
    }

    /// Physics steps per episode.
    pub fn steps(&self) -> u64 {
        (self.task.sim_seconds * f64::from(self.physics.physics_hz)).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_the_studys() {
        let c = EvalConfig::default();
        c.validate().unwrap();
        // 40-s episodes at 120 Hz, the study's model: no hidden multibody damping, armature
        // 0.002; contact recycling on (science version 5; docs/science.md sections 10 and 11).
        assert_eq!(c.steps(), 4800);
        assert_eq!(
            (
                c.physics.multibody_damping,
                c.physics.armature,
                c.physics.contact_recycling
            ),
            (0.0, 0.002, true)
        );
        assert_eq!(c.learning.budget(), 280);
    }

    #[test]
    fn errors_name_the_key() {
        let mut c = EvalConfig::default();
        c.control.control_hz = 7;
        assert!(c.validate().unwrap_err().contains("control.control_hz"));
        let mut c = EvalConfig::default();
        c.task.reach_radius = -1.0;
        assert!(c.validate().unwrap_err().contains("task.reach_radius"));
        let mut c = EvalConfig::default();
        c.physics.armature = -0.002;
        assert!(c.validate().unwrap_err().contains("physics.armature"));
        let mut c = EvalConfig::default();
        c.physics.multibody_damping = f64::NAN;
        assert!(
            c.validate()
                .unwrap_err()
                .contains("physics.multibody_damping")
        );
        let e =
            serde_json::from_str::<EvalConfig>(r#"{"physics": {"physics_hertz": 3}}"#).unwrap_err();
        assert!(e.to_string().contains("physics_hertz"), "{e}");
    }
}
