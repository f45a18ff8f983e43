//! Named robots for the benchmark and the sanity checks: the reference "+" robots and a few
//! developed bodies.

use coevo_common::body::BodyTree;
use coevo_common::develop::{DevelopConfig, QueryMechanism, develop};
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::brain::BrainGenotype;
use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
use coevo_common::rng::{Purpose, Seed, StreamId, stream};

/// The 10-module "+" of the reference vectors (`plus_4_limbs_plus_extra_hinge_10mod`): four
/// hinge-brick arms and one more hinge on the front arm, 5 hinges.
pub const PLUS_10: &str = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0}}}}}, "right": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "back": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "left": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}}}"#;

/// The "+" with 8 hinges: four arms of two hinges each.
pub const PLUS_8_HINGES: &str = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "hinge", "rotation": 0}}}, "right": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "hinge", "rotation": 0}}}, "back": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "hinge", "rotation": 0}}}, "left": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "hinge", "rotation": 0}}}}}"#;

/// A robot by name: `plus10`, `plus8`, or `random-N` (the random-query body of the initial
/// genotype with seed N, as `coevo body random --query random --seed N` prints it).
pub fn by_name(name: &str) -> Option<BodyTree> {
    match name {
        "plus10" => BodyTree::from_json_str(PLUS_10).ok(),
        "plus8" => BodyTree::from_json_str(PLUS_8_HINGES).ok(),
        _ => {
            let seed: u64 = name.strip_prefix("random-")?.parse().ok()?;
            Some(random_body(seed, QueryMechanism::Random))
        }
    }
}

/// The body of the initial genotype with seed `seed`.
pub fn random_body(seed: u64, query: QueryMechanism) -> BodyTree {
    let mut rng = stream(
        Seed(seed),
        StreamId {
            purpose: Purpose::InitialBody,
            generation: 0,
            individual: 0,
        },
    );
    let genome = BodyGenotype::random(
        &mut InnovationTracker::new(),
        &CppnMutationConfig::default(),
        &mut rng,
    );
    develop(&genome, query, &DevelopConfig::default())
}

/// The random brain of seed `seed` (N(0, 1) weights).
pub fn random_brain(seed: u64) -> BrainGenotype {
    let mut rng = stream(
        Seed(seed),
        StreamId {
            purpose: Purpose::InitialBrain,
            generation: 0,
            individual: 0,
        },
    );
    BrainGenotype::random(&mut rng)
}
