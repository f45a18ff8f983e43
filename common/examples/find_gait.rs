//! Finds the fixtures of the locomotion tests (run once per science version; the outputs are
//! stored in `tests/data/`, see its README). Every gait is learned with steering off by RevDE
//! (seed 2024) maximising the forward distance, where the steering's notion of left and right
//! holds.
//!
//! `cargo run --release -p coevo-common --example find_gait > common/tests/data/gait_fixture.json`:
//! CPG weights that carry the 10-module "+" robot far in 40 s (25 RevDE iterations).
//!
//! `cargo run --release -p coevo-common --example find_gait steering > common/tests/data/steering_gaits.jsonl`:
//! for every reference body of `morph_measures.json` with hinges on both sides, in the file's
//! order, a gait (10 iterations), and two targets 1.5 m away, 45 degrees to either side of where
//! that gait carries the robot, with the final distance to each with steering and without. One
//! JSON object a line, one line a body; the bodies are learned on every core, and the output
//! does not depend on how many.

use coevo_common::body::BodyTree;
use coevo_common::config::EvalConfig;
use coevo_common::learn::{LearnOutcome, RevDeConfig, learn};
use coevo_common::rng::from_u64;
use coevo_common::simulate::{Probe, Robot, simulate};
use coevo_common::task::Side;
use serde_json::{Value, json};

const PLUS_10: &str = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0}}}}}, "right": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "back": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "left": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}}}"#;

/// A gait for `robot` learned with steering off by `iterations` of RevDE (population 20):
/// the learning's outcome and where the gait ends.
fn forward_gait(robot: &Robot, iterations: usize) -> (LearnOutcome, [f64; 3]) {
    let mut config = EvalConfig::default();
    config.control.steering = false;
    let distance = |w: &[f64]| {
        let e = simulate(robot, w, &config, Probe::default());
        let p = e.samples.last().map_or([0.0; 3], |s| s.position);
        if e.invalid {
            f64::NEG_INFINITY
        } else {
            p[0] - 0.5 * p[1].abs()
        }
    };
    let revde = RevDeConfig {
        population: 20,
        iterations,
        init_sigma: 1.0,
        ..RevDeConfig::default()
    };
    let start: Vec<f64> = (0..robot.brain.len())
        .map(|i| if i < robot.hinges() { 2.0 } else { 0.5 })
        .collect();
    let out = learn(&start, &revde, from_u64(2024), distance);
    let e = simulate(robot, &out.best, &config, Probe::default());
    let end = e.samples.last().expect("samples").position;
    (out, end)
}

fn main() {
    match std::env::args().nth(1).as_deref() {
        None => plus_gait(),
        Some("steering") => steering_gaits(),
        Some(other) => panic!("unknown fixture `{other}` (none, or `steering`)"),
    }
}

fn plus_gait() {
    let tree = BodyTree::from_json_str(PLUS_10).expect("valid tree");
    let robot = Robot::new(&tree, &EvalConfig::default()).expect("fits the brain grid");
    let (out, end) = forward_gait(&robot, 25);
    println!(
        "{}",
        serde_json::to_string_pretty(&json!({
            "robot": "plus_4_limbs_plus_extra_hinge_10mod",
            "weights": out.best,
            "objective": out.best_fitness,
            "final_position": end,
        }))
        .expect("json")
    );
}

/// One line of the steering fixture.
fn steering_case(name: &str, tree: &BodyTree) -> Value {
    let robot = Robot::new(tree, &EvalConfig::default()).expect("fits the brain grid");
    let (out, end) = forward_gait(&robot, 10);
    let weights = out.best;
    let heading = end[1].atan2(end[0]);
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
            json!({"target": target, "with": miss(target, true), "without": miss(target, false)})
        })
        .collect();
    json!({"robot": name, "seed": 2024, "weights": weights, "objective": out.best_fitness,
        "final_position": end, "side_targets": sides})
}

fn steering_gaits() {
    let dir = format!("{}/tests/data", env!("CARGO_MANIFEST_DIR"));
    let bodies: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{dir}/morph_measures.json"))
            .expect("the reference bodies"),
    )
    .expect("json");
    let both_sides: Vec<(String, BodyTree)> = bodies["bodies"]
        .as_array()
        .expect("bodies")
        .iter()
        .filter_map(|b| {
            let tree = BodyTree::from_json(&b["tree"]).expect("a valid tree");
            let robot = Robot::new(&tree, &EvalConfig::default()).ok()?;
            (robot.sides.contains(&Side::Left) && robot.sides.contains(&Side::Right))
                .then(|| (b["name"].as_str().expect("a name").to_string(), tree))
        })
        .collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut lines: Vec<(usize, String)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some((name, tree)) = both_sides.get(i) else {
                            return done;
                        };
                        let v = steering_case(name, tree);
                        done.push((i, serde_json::to_string(&v).expect("json")));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("a learning thread"))
            .collect()
    });
    lines.sort();
    for (_, line) in lines {
        println!("{line}");
    }
}
