//! Benchmarks of the science that runs outside the physics: developing a body from its
//! genotype (both mechanisms), the measures, the tree-edit distance, and a CPG step; and the
//! cost of building a robot's rapier scene, which every one of a job's 280 simulations pays
//! (issue 14: set against the episode's cost from `coevo bench`, it says whether building the
//! scene once per job and resetting it could pay).
//!
//! Run with `cargo bench -p coevo-common`.

use coevo_common::body::BodyTree;
use coevo_common::controller::cpg::{Cpg, DEFAULT_INITIAL_STATE};
use coevo_common::develop::{DevelopConfig, QueryMechanism, develop};
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::brain::{BrainGenotype, BrainLayout};
use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
use coevo_common::measures::{measure, tree_edit_distance};
use coevo_common::rng::from_u64;
use coevo_common::scene::Scene;
use coevo_common::simulate::Robot;
use divan::{Bencher, black_box};

fn main() {
    divan::main();
}

/// 64 random initial genotypes (10 initial mutations each, as in generation 0), plus 40 more
/// mutations each so some have hidden nodes, like genotypes a few generations in.
fn genotypes() -> Vec<BodyGenotype> {
    let mut tracker = InnovationTracker::new();
    let config = CppnMutationConfig::default();
    let mut rng = from_u64(1);
    (0..64)
        .map(|_| {
            let mut g = BodyGenotype::random(&mut tracker, &config, &mut rng);
            for _ in 0..40 {
                g.mutate(&mut tracker, &config, &mut rng);
            }
            g
        })
        .collect()
}

fn bodies() -> Vec<BodyTree> {
    genotypes()
        .iter()
        .map(|g| develop(g, QueryMechanism::Random, &DevelopConfig::default()))
        .collect()
}

#[divan::bench(args = [QueryMechanism::Bfs, QueryMechanism::Random], sample_count = 1000)]
fn develop_body(bencher: Bencher, mechanism: QueryMechanism) {
    let gs = genotypes();
    let config = DevelopConfig::default();
    let mut i = 0;
    bencher.bench_local(|| {
        i = (i + 1) % gs.len();
        develop(black_box(&gs[i]), mechanism, &config)
    });
}

#[divan::bench(sample_count = 1000)]
fn measures(bencher: Bencher) {
    let bs = bodies();
    let mut i = 0;
    bencher.bench_local(|| {
        i = (i + 1) % bs.len();
        measure(black_box(&bs[i]), 10)
    });
}

#[divan::bench(sample_count = 1000)]
fn tree_edit_distance_pair(bencher: Bencher) {
    let bs = bodies();
    let mut i = 0;
    bencher.bench_local(|| {
        i = (i + 1) % bs.len();
        tree_edit_distance(black_box(&bs[i]), black_box(&bs[(i * 7 + 3) % bs.len()]))
    });
}

#[divan::bench(sample_count = 1000)]
fn cpg_rk4_step_8_hinges(bencher: Bencher) {
    let tree = BodyTree::from_json_str(
        r#"{"type":"core","children":{
        "front":{"type":"hinge","children":{"attachment":{"type":"hinge"}}},
        "right":{"type":"hinge","children":{"attachment":{"type":"hinge"}}},
        "back":{"type":"hinge","children":{"attachment":{"type":"hinge"}}},
        "left":{"type":"hinge","children":{"attachment":{"type":"hinge"}}}}}"#,
    )
    .expect("a valid tree");
    let layout = BrainLayout::of(&tree).expect("inside the brain grid");
    let weights = layout.extract(&BrainGenotype::random(&mut from_u64(2)));
    let mut cpg = Cpg::new(&layout, &weights, DEFAULT_INITIAL_STATE);
    let mut out = vec![0.0; cpg.len()];
    bencher.bench_local(|| {
        cpg.step(0.2);
        cpg.outputs(&mut out);
        black_box(&out);
    });
}

/// Building the scene of the 10-module "+" (5 hinges) under the paper's physics.
#[divan::bench(sample_count = 1000)]
fn scene_build_plus10(bencher: Bencher) {
    let tree = BodyTree::from_json_str(
        r#"{"type":"core","children":{
        "front":{"type":"hinge","children":{"attachment":{"type":"brick","children":{"front":{"type":"hinge"}}}}},
        "right":{"type":"hinge","children":{"attachment":{"type":"brick"}}},
        "back":{"type":"hinge","children":{"attachment":{"type":"brick"}}},
        "left":{"type":"hinge","children":{"attachment":{"type":"brick"}}}}}"#,
    )
    .expect("a valid tree");
    let config = coevo_common::config::EvalConfig::default();
    let robot = Robot::new(&tree, &config).expect("the + lays out");
    bencher.bench_local(|| Scene::new(black_box(&robot.layout), &config.physics));
}
