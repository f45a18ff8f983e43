//! A good gait moves the robot, and the closed-loop steering turns it towards a target on its
//! side (fixtures found once by `examples/find_gait.rs`, see `common/tests/data/README.md`).

use coevo_common::body::BodyTree;
use coevo_common::config::EvalConfig;
use coevo_common::simulate::{Probe, Robot, simulate};
use serde_json::Value;

fn fixture() -> (Robot, Vec<f64>, Value) {
    let dir = format!("{}/tests/data", env!("CARGO_MANIFEST_DIR"));
    let f: Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{dir}/gait_fixture.json")).unwrap())
            .unwrap();
    let bodies: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{dir}/morph_measures.json")).unwrap(),
    )
    .unwrap();
    let body = bodies["bodies"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["name"] == f["robot"])
        .unwrap();
    let tree = BodyTree::from_json(&body["tree"]).unwrap();
    let robot = Robot::new(&tree, &EvalConfig::default()).unwrap();
    let weights: Vec<f64> = f["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_f64().unwrap())
        .collect();
    assert_eq!(weights.len(), robot.brain.len());
    (robot, weights, f)
}

fn final_xy(robot: &Robot, weights: &[f64], config: &EvalConfig) -> [f64; 2] {
    let e = simulate(
        robot,
        weights,
        config,
        Probe {
            sanity: true,
            ..Probe::default()
        },
    );
    assert!(!e.invalid);
    let s = e.sanity.unwrap();
    assert!(s.penetration < 5e-3 && s.speed < 3.0, "{s:?}");
    let p = e.samples.last().unwrap().position;
    [p[0], p[1]]
}

#[test]
fn a_good_gait_carries_the_plus_robot_half_a_metre() {
    let (robot, weights, _) = fixture();
    let mut config = EvalConfig::default();
    config.control.steering = false;
    let p = final_xy(&robot, &weights, &config);
    let d = p[0].hypot(p[1]);
    assert!(d >= 0.5, "moved only {d} m: {p:?}");
    // Zero weights (constant servo targets) do not move it: the gait is what carries it.
    let zeros = vec![0.0; weights.len()];
    let still = final_xy(&robot, &zeros, &config);
    assert!(still[0].hypot(still[1]) < 0.1, "{still:?}");
}

#[test]
fn steering_brings_the_robot_closer_to_a_target_on_its_side() {
    let (robot, weights, f) = fixture();
    for side in f["side_targets"].as_array().unwrap() {
        let target = [
            side["target"][0].as_f64().unwrap(),
            side["target"][1].as_f64().unwrap(),
        ];
        let mut on = EvalConfig::default();
        on.task.targets = vec![target];
        let mut off = on.clone();
        off.control.steering = false;
        let miss = |c: &EvalConfig| {
            let p = final_xy(&robot, &weights, c);
            (p[0] - target[0]).hypot(p[1] - target[1])
        };
        let (with, without) = (miss(&on), miss(&off));
        assert!(
            with < without,
            "target {target:?}: {with} m with steering, {without} m without"
        );
    }
}
