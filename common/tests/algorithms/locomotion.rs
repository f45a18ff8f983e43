//! A good gait moves the robot, and the closed-loop steering damps the servo targets of the
//! target's side, which then swings less (the gait's fixture found once by
//! `examples/find_gait.rs`, see `common/tests/data/README.md`).

use coevo_common::body::BodyTree;
use coevo_common::config::EvalConfig;
use coevo_common::simulate::{Probe, Robot, simulate, simulate_with};
use coevo_common::task::Side;
use serde_json::Value;

fn data(file: &str) -> String {
    std::fs::read_to_string(format!("{}/tests/data/{file}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// The reference body `name` of `morph_measures.json`, ready to simulate.
fn reference_robot(name: &Value) -> Robot {
    let bodies: Value = serde_json::from_str(&data("morph_measures.json")).unwrap();
    let body = bodies["bodies"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["name"] == *name)
        .unwrap();
    let tree = BodyTree::from_json(&body["tree"]).unwrap();
    Robot::new(&tree, &EvalConfig::default()).unwrap()
}

fn fixture() -> (Robot, Vec<f64>) {
    let f: Value = serde_json::from_str(&data("gait_fixture.json")).unwrap();
    let robot = reference_robot(&f["robot"]);
    let weights: Vec<f64> = serde_json::from_value(f["weights"].clone()).unwrap();
    assert_eq!(weights.len(), robot.brain.len());
    (robot, weights)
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
    let (robot, weights) = fixture();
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

/// Which of the "+" robot's hinges are on which side: the left and right limbs' hinges, and the
/// three on the midline (front, front of front, back), which steering never damps.
#[test]
fn the_plus_robot_has_one_hinge_on_each_side_and_three_on_the_midline() {
    let (robot, _) = fixture();
    let count = |side| robot.sides.iter().filter(|s| **s == side).count();
    assert_eq!(
        (count(Side::Left), count(Side::Right), count(Side::Middle)),
        (1, 1, 3),
        "{:?}",
        robot.sides
    );
}

/// The steering's wiring in the episode (its geometry is `task::steering`'s unit test): the CPG
/// runs open loop, so with steering on every control step's servo targets are those of the same
/// gait with steering off, except that the hinges of one side (never the midline's) are all
/// scaled by one factor g in [0, 1]; nothing is damped before the robot has moved; and with the
/// study's first target (1, -1) ahead on the right of a robot walking +x, the first side damped
/// is the right.
#[test]
fn steering_scales_the_servo_targets_of_the_targets_side_only() {
    let (robot, weights) = fixture();
    let on = EvalConfig::default();
    assert_eq!(on.task.targets[0], [1.0, -1.0]);
    let mut off = on.clone();
    off.control.steering = false;
    let probe = Probe {
        targets: true,
        ..Probe::default()
    };
    let with = simulate(&robot, &weights, &on, probe).targets;
    let without = simulate(&robot, &weights, &off, probe).targets;
    assert_eq!(with.len(), without.len());
    assert!(with.len() >= 200, "{} control steps", with.len());
    assert_eq!(with[0], without[0], "damped before the robot moved");
    let mut damped = Vec::new();
    for (k, (a, b)) in with.iter().zip(&without).enumerate() {
        let changed: Vec<usize> = (0..a.len()).filter(|&i| a[i] != b[i]).collect();
        let Some(&first) = changed.first() else {
            continue;
        };
        let side = robot.sides[first];
        assert_ne!(side, Side::Middle, "step {k}: a midline hinge damped");
        let g = a[first] / b[first];
        assert!((0.0..=1.0).contains(&g), "step {k}: factor {g}");
        for (i, s) in robot.sides.iter().enumerate() {
            if *s == side {
                // Every hinge of the side, by the same factor (a zero target stays zero).
                assert!(
                    (a[i] - g * b[i]).abs() <= 1e-12 * b[i].abs().max(1.0),
                    "step {k}, hinge {i}: {} against {g} x {}",
                    a[i],
                    b[i]
                );
            } else {
                assert_eq!(a[i], b[i], "step {k}: hinge {i} of another side damped");
            }
        }
        damped.push(side);
    }
    assert!(
        damped.len() > with.len() / 2,
        "damped at {} of {} control steps",
        damped.len(),
        with.len()
    );
    assert_eq!(damped[0], Side::Right, "{damped:?}");
}

/// The damping reaches the body: the right limb's hinge, its servo targets scaled down while
/// the target is on the right, swings less (root mean square angle over the episode) than under
/// the same gait without steering, and the left limb's does not swing less by as much.
///
/// Whether damping a side also turns the robot towards it depends on the gait: the next test
/// asks it of many.
#[test]
fn a_damped_side_swings_less() {
    let (robot, weights) = fixture();
    let rms = |config: &EvalConfig| {
        let mut sum = vec![0.0; robot.hinges()];
        let mut n = 0.0;
        simulate_with(&robot, &weights, config, Probe::default(), |_, scene| {
            for (s, a) in sum.iter_mut().zip(scene.hinge_angles()) {
                *s += a * a;
            }
            n += 1.0;
        });
        sum.iter().map(|s| (s / n).sqrt()).collect::<Vec<f64>>()
    };
    let mut on = EvalConfig::default();
    on.task.targets = vec![[0.0, -100.0]];
    let mut off = on.clone();
    off.control.steering = false;
    let (with, without) = (rms(&on), rms(&off));
    let of = |side| robot.sides.iter().position(|s| *s == side).unwrap();
    let (right, left) = (of(Side::Right), of(Side::Left));
    let ratio = |i: usize| with[i] / without[i];
    assert!(
        ratio(right) < 0.5 && ratio(right) < ratio(left),
        "rms angle with / without steering: right hinge {}, left hinge {} ({with:?} against {without:?})",
        ratio(right),
        ratio(left)
    );
}

/// Steering brings robots closer to a target on their side, on the whole: for every reference
/// body with hinges on both sides, a gait learned with steering off and two targets 45 degrees
/// to either side of its path (`examples/find_gait.rs steering`, every such body, none chosen;
/// `common/tests/data/README.md`), steering ends closer to the target in more than half of the
/// cases and by a positive mean. Not in every case: damping one side turns some gaits the other
/// way or slows them (docs/science.md section 5 has the figures). The stored distances are
/// reproduced first, so the fixture is this physics'.
#[test]
fn steering_brings_robots_closer_to_a_target_on_their_side_on_the_whole() {
    let gaits = data("steering_gaits.jsonl");
    // Every reference body with hinges on both sides, in the file's order: none left out.
    let bodies: Value = serde_json::from_str(&data("morph_measures.json")).unwrap();
    let both_sides: Vec<&Value> = bodies["bodies"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| {
            let tree = BodyTree::from_json(&b["tree"]).unwrap();
            Robot::new(&tree, &EvalConfig::default())
                .is_ok_and(|r| r.sides.contains(&Side::Left) && r.sides.contains(&Side::Right))
        })
        .map(|b| &b["name"])
        .collect();
    let stored: Vec<Value> = gaits
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["robot"].clone())
        .collect();
    assert_eq!(stored.iter().collect::<Vec<_>>(), both_sides);
    let miss = |robot: &Robot, weights: &[f64], target: [f64; 2], steering: bool| {
        let mut c = EvalConfig::default();
        c.task.targets = vec![target];
        c.control.steering = steering;
        let p = final_xy(robot, weights, &c);
        (p[0] - target[0]).hypot(p[1] - target[1])
    };
    let mut gains = Vec::new();
    for line in gaits.lines() {
        let g: Value = serde_json::from_str(line).unwrap();
        let robot = reference_robot(&g["robot"]);
        let weights: Vec<f64> = serde_json::from_value(g["weights"].clone()).unwrap();
        for side in g["side_targets"].as_array().unwrap() {
            let target: [f64; 2] = serde_json::from_value(side["target"].clone()).unwrap();
            let (with, without) = (
                miss(&robot, &weights, target, true),
                miss(&robot, &weights, target, false),
            );
            assert_eq!(
                (with, without),
                (
                    side["with"].as_f64().unwrap(),
                    side["without"].as_f64().unwrap()
                ),
                "{}: the fixture is not this physics' (remake it with `find_gait steering`)",
                g["robot"]
            );
            gains.push(without - with);
        }
    }
    let closer = gains.iter().filter(|g| **g > 0.0).count();
    let mean = gains.iter().sum::<f64>() / gains.len() as f64;
    assert!(
        2 * closer > gains.len() && mean > 0.0,
        "closer with steering in {closer} of {} cases, by {mean} m on average: {gains:?}",
        gains.len()
    );
}
