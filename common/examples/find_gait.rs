//! Finds the fixtures of the gait and steering tests (run once; the output is stored in
//! `tests/data/gait_fixture.json`): CPG weights that carry the 10-module "+" robot far in 40 s
//! with steering off, found by RevDE maximising the distance from the origin, and a target on
//! the robot's side for the steering test.
//!
//! `cargo run --release -p coevo-common --example find_gait > common/tests/data/gait_fixture.json`

use coevo_common::body::BodyTree;
use coevo_common::config::EvalConfig;
use coevo_common::learn::{RevDeConfig, learn};
use coevo_common::rng::from_u64;
use coevo_common::simulate::{Probe, Robot, simulate};
use serde_json::json;

const PLUS_10: &str = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0}}}}}, "right": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "back": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "left": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}}}"#;

fn main() {
    let tree = BodyTree::from_json_str(PLUS_10).expect("valid tree");
    let mut config = EvalConfig::default();
    config.control.steering = false;
    let robot = Robot::new(&tree, &config).expect("fits the brain grid");
    let distance = |w: &[f64]| {
        let e = simulate(&robot, w, &config, Probe::default());
        let p = e.samples.last().map_or([0.0; 3], |s| s.position);
        // Forward (+x), where the steering's notion of left and right holds.
        if e.invalid {
            f64::NEG_INFINITY
        } else {
            p[0] - 0.5 * p[1].abs()
        }
    };
    let revde = RevDeConfig {
        population: 20,
        iterations: 25,
        init_sigma: 1.0,
        ..RevDeConfig::default()
    };
    let start: Vec<f64> = (0..robot.brain.len())
        .map(|i| if i < 5 { 2.0 } else { 0.5 })
        .collect();
    let out = learn(&start, &revde, from_u64(2024), distance);
    let weights = out.best;
    let e = simulate(&robot, &weights, &config, Probe::default());
    let end = e.samples.last().expect("samples").position;
    let heading = end[1].atan2(end[0]);
    // Targets 1.5 m away, 45 degrees to either side of where the robot walks.
    let miss = |target: [f64; 2], steering: bool| {
        let mut c = EvalConfig::default();
        c.task.targets = vec![target];
        c.control.steering = steering;
        let e = simulate(&robot, &weights, &c, Probe::default());
        let p = e.samples.last().expect("samples").position;
        (p[0] - target[0]).hypot(p[1] - target[1])
    };
    let sides: Vec<_> = [-1.0, 1.0]
        .iter()
        .map(|s: &f64| {
            let a = heading + s * std::f64::consts::FRAC_PI_4;
            let target = [1.5 * a.cos(), 1.5 * a.sin()];
            json!({"target": target, "miss_with_steering_m": miss(target, true), "miss_without_steering_m": miss(target, false)})
        })
        .collect();
    println!(
        "{}",
        serde_json::to_string_pretty(&json!({
            "robot": "plus_4_limbs_plus_extra_hinge_10mod",
            "weights": weights,
            "objective": out.best_fitness,
            "final_position": end,
            "side_targets": sides,
        }))
        .expect("json")
    );
}
