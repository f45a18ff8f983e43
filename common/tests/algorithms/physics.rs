//! Physical sanity (docs/science.md section 10) on the reference robots and on random developed bodies: joints
//! stay together, nothing sinks into the ground, nothing flies, hinges stay in range; a robot
//! commanded to stand still stays where it was put; a servo settles near its target.

use coevo_common::body::BodyTree;
use coevo_common::config::EvalConfig;
use coevo_common::develop::{DevelopConfig, QueryMechanism, develop};
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::brain::BrainGenotype;
use coevo_common::genotype::brain::LayoutError;
use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
use coevo_common::rng::from_u64;
use coevo_common::scene::{CollisionShapes, Layout, Sanity, Scene};
use coevo_common::simulate::{Probe, Robot, simulate};
use serde_json::Value;

fn reference(names: &[&str]) -> Vec<(String, BodyTree)> {
    let path = format!(
        "{}/tests/data/morph_measures.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["bodies"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|b| names.contains(&b["name"].as_str().unwrap()))
        .map(|b| {
            (
                b["name"].as_str().unwrap().to_string(),
                BodyTree::from_json(&b["tree"]).unwrap(),
            )
        })
        .collect()
}

const REFERENCE_ROBOTS: [&str; 8] = [
    "plus_4_hinges",
    "plus_4_hinge_brick_limbs",
    "plus_4_limbs_plus_extra_hinge_10mod",
    "spider_v1",
    "snake_v1",
    "salamander_v1",
    "babya_v1",
    "penguin_v1",
];

fn config_for(tree: &BodyTree, shapes: CollisionShapes) -> EvalConfig {
    let mut c = EvalConfig::default();
    c.develop.max_modules = tree.module_count().max(10);
    c.physics.collision_shapes = shapes;
    c
}

fn random_bodies(n: u64) -> Vec<(String, BodyTree)> {
    let mut tracker = InnovationTracker::new();
    let mut rng = from_u64(77);
    let mut out = Vec::new();
    while out.len() < n as usize {
        let g = BodyGenotype::random(&mut tracker, &CppnMutationConfig::default(), &mut rng);
        let mechanism = if out.len() % 2 == 0 {
            QueryMechanism::Bfs
        } else {
            QueryMechanism::Random
        };
        let t = develop(&g, mechanism, &DevelopConfig::default());
        if t.module_count() >= 5 && coevo_common::measures::measure(&t, 10).unwrap().h > 0 {
            out.push((format!("random body {} ({mechanism})", out.len()), t));
        }
    }
    out
}

fn assert_sane(name: &str, shapes: CollisionShapes, s: Sanity) {
    // The figures of every body, for `--nocapture` (docs/science.md section 10 quotes the worst).
    eprintln!("sanity {name} ({shapes:?}): {s:?}");
    assert!(
        s.joint_gap < 1e-3,
        "{name} ({shapes:?}): joint gap {} m",
        s.joint_gap
    );
    assert!(
        s.penetration < 5e-3,
        "{name} ({shapes:?}): penetration {} m",
        s.penetration
    );
    assert!(s.speed < 3.0, "{name} ({shapes:?}): speed {} m/s", s.speed);
    assert!(
        s.range_excess < 0.05,
        "{name} ({shapes:?}): range exceeded by {} rad",
        s.range_excess
    );
}

/// Drives the robot with its CPG and random weights; a robot whose hinges leave the brain
/// grid (the 16-module snake) gets a travelling sine wave instead, straight on the scene.
fn check_sanity(name: &str, tree: &BodyTree, shapes: CollisionShapes, brain_seed: u64) {
    let config = config_for(tree, shapes);
    match Robot::new(tree, &config) {
        Ok(robot) => {
            let weights = robot
                .brain
                .extract(&BrainGenotype::random(&mut from_u64(brain_seed)));
            let e = simulate(
                &robot,
                &weights,
                &config,
                Probe {
                    sanity: true,
                    ..Probe::default()
                },
            );
            assert!(!e.invalid, "{name}: invalid");
            assert_sane(name, shapes, e.sanity.unwrap());
        }
        Err(LayoutError::OutsideGrid { .. }) => {
            let layout = Layout::of(tree, shapes).unwrap();
            let hinges = layout.hinge_links.len();
            let mut scene = Scene::new(&layout, &config.physics);
            let mut worst = Sanity::default();
            let hz = u64::from(config.physics.physics_hz);
            let control_every = hz / u64::from(config.control.control_hz);
            for step in 0..config.steps() {
                if step % control_every == 0 {
                    let t = step as f64 / hz as f64;
                    let targets: Vec<f64> = (0..hinges)
                        .map(|i| config.physics.joint_range * (3.0 * t + i as f64).sin())
                        .collect();
                    scene.set_targets(&targets);
                }
                scene.step();
                worst = worst.max(scene.sanity());
            }
            assert!(scene.is_finite(), "{name}: invalid");
            assert_sane(name, shapes, worst);
        }
        Err(e) => panic!("{name}: {e}"),
    }
}

#[test]
fn reference_robots_stay_physical() {
    for (name, tree) in reference(&REFERENCE_ROBOTS) {
        for shapes in [CollisionShapes::Plate, CollisionShapes::Full] {
            check_sanity(&name, &tree, shapes, 5);
        }
    }
}

#[test]
fn random_developed_bodies_stay_physical() {
    for (name, tree) in random_bodies(12) {
        check_sanity(&name, &tree, CollisionShapes::Plate, 9);
    }
}

#[test]
fn reference_robots_commanded_to_zero_stay_put() {
    for (name, tree) in reference(&REFERENCE_ROBOTS) {
        let config = config_for(&tree, CollisionShapes::Plate);
        let layout = Layout::of(&tree, CollisionShapes::Plate).unwrap();
        let mut scene = Scene::new(&layout, &config.physics);
        let zeros = vec![0.0; layout.hinge_links.len()];
        scene.set_targets(&zeros);
        let start = scene.core_position();
        for _ in 0..config.steps() {
            scene.step();
        }
        let end = scene.core_position();
        let drift = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt();
        assert!(drift < 0.01, "{name}: drifted {drift} m in 40 s");
        assert!(scene.sanity().penetration < 5e-3, "{name}");
    }
}

#[test]
fn a_servo_in_the_air_settles_near_its_target() {
    // No gravity and no ground contact load: the limb is effectively in the air.
    let tree = BodyTree::from_json_str(
        r#"{"type":"core","children":{"front":{"type":"hinge","children":{"attachment":{"type":"brick"}}}}}"#,
    )
    .unwrap();
    let mut config = EvalConfig::default();
    config.physics.gravity = 0.0;
    let robot = Robot::new(&tree, &config).unwrap();
    let mut scene = Scene::new(&robot.layout, &config.physics);
    // Two simulated seconds per target.
    let two_seconds = 2 * config.physics.physics_hz;
    for target in [0.5, -0.8, 0.9] {
        scene.set_targets(&[target]);
        for _ in 0..two_seconds {
            scene.step();
        }
        let angle = scene.hinge_angles()[0];
        assert!(
            (angle - target).abs() < 0.05,
            "target {target}, angle {angle}"
        );
    }
    // Beyond the range, the target is clamped to the limit.
    scene.set_targets(&[5.0]);
    for _ in 0..two_seconds {
        scene.step();
    }
    let angle = scene.hinge_angles()[0];
    assert!(
        (angle - config.physics.joint_range).abs() < 0.05,
        "angle {angle}"
    );
}

#[test]
fn a_body_without_hinges_does_not_move() {
    let tree = BodyTree::from_json_str(r#"{"type":"core","children":{"front":{"type":"brick"}}}"#)
        .unwrap();
    let config = EvalConfig::default();
    let robot = Robot::new(&tree, &config).unwrap();
    let e = simulate(
        &robot,
        &[],
        &config,
        Probe {
            sanity: true,
            ..Probe::default()
        },
    );
    assert!(e.fitness.abs() < 1e-3, "{}", e.fitness);
}
