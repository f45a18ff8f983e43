//! Development by both query mechanisms over many random genotypes.

use coevo_common::body::{ModuleType, place};
use coevo_common::develop::{DevelopConfig, QueryMechanism, develop};
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
use coevo_common::measures::measure;
use coevo_common::rng::{Purpose, Seed, StreamId, stream};
use std::collections::{BTreeMap, BTreeSet};

fn genotypes(n: u64) -> Vec<BodyGenotype> {
    let mut tracker = InnovationTracker::new();
    let config = CppnMutationConfig::default();
    (0..n)
        .map(|i| {
            let mut rng = stream(
                Seed(2024),
                StreamId {
                    purpose: Purpose::InitialBody,
                    generation: 0,
                    individual: i,
                },
            );
            BodyGenotype::random(&mut tracker, &config, &mut rng)
        })
        .collect()
}

#[test]
fn both_mechanisms_are_deterministic_and_within_limits() {
    let config = DevelopConfig::default();
    for mechanism in QueryMechanism::ALL {
        let mut sizes = BTreeMap::new();
        let (mut hinges, mut bricks, mut three_d) = (0, 0, 0);
        for g in genotypes(1000) {
            let tree = develop(&g, mechanism, &config);
            assert_eq!(
                tree,
                develop(&g, mechanism, &config),
                "{mechanism}: not deterministic"
            );
            assert!(
                tree.module_count() <= 10,
                "{mechanism}: {} modules",
                tree.module_count()
            );
            // place() rejects two modules in one cell.
            let placed = place(tree.root()).expect("no two modules in one cell");
            let cells: BTreeSet<_> = placed.iter().map(|p| p.cell).collect();
            assert_eq!(cells.len(), placed.len());
            let m = measure(&tree, 10).unwrap();
            *sizes.entry(m.m).or_insert(0) += 1;
            hinges += usize::from(m.h > 0);
            bricks += usize::from(m.b > 0);
            three_d += usize::from(m.height > 1);
            assert!(placed.iter().skip(1).all(|p| p.kind != ModuleType::Core));
        }
        eprintln!(
            "{mechanism}: sizes {sizes:?}, with hinges {hinges}, bricks {bricks}, 3-D {three_d}"
        );
        assert!(
            hinges > 100,
            "{mechanism}: only {hinges} bodies with hinges"
        );
        assert!(
            bricks > 100,
            "{mechanism}: only {bricks} bodies with bricks"
        );
        assert!(three_d > 20, "{mechanism}: only {three_d} 3-D bodies");
        assert!(sizes.len() >= 5, "{mechanism}: sizes {sizes:?}");
        assert!(
            sizes.keys().any(|&m| m >= 8),
            "{mechanism}: no large bodies: {sizes:?}"
        );
    }
}

#[test]
fn random_query_makes_at_most_nine_queries() {
    // Nine queries add at most nine modules; with a limit of 100 the limit never binds.
    let config = DevelopConfig {
        max_modules: 100,
        ..DevelopConfig::default()
    };
    for g in genotypes(300) {
        assert!(develop(&g, QueryMechanism::Random, &config).module_count() <= 10);
    }
}

#[test]
fn bfs_honours_a_larger_limit() {
    let config = DevelopConfig {
        max_modules: 30,
        ..DevelopConfig::default()
    };
    let mut largest = 0;
    for g in genotypes(300) {
        let n = develop(&g, QueryMechanism::Bfs, &config).module_count();
        assert!(n <= 30);
        largest = largest.max(n);
    }
    assert!(largest > 10, "the limit never mattered: largest {largest}");
}

#[test]
fn the_query_seed_drives_random_query_only() {
    let config = DevelopConfig::default();
    let mut differ = 0;
    for mut g in genotypes(200) {
        let bfs = develop(&g, QueryMechanism::Bfs, &config);
        let random = develop(&g, QueryMechanism::Random, &config);
        g.query_seed ^= 0x5555;
        assert_eq!(bfs, develop(&g, QueryMechanism::Bfs, &config));
        differ += usize::from(random != develop(&g, QueryMechanism::Random, &config));
    }
    assert!(
        differ > 10,
        "the query seed changed only {differ} random-query bodies"
    );
}

/// The initial CPPN (every link weight 0): every output is tanh(0) = 0, so argmax's tie goes
/// to the first output, brick, rotation 0, for every cell: a hand-built CPPN that says
/// "brick" everywhere.
fn all_bricks(query_seed: u64) -> BodyGenotype {
    let mut tracker = InnovationTracker::new();
    BodyGenotype {
        cppn: coevo_common::genotype::cppn::CppnGenome::initial(&mut tracker),
        query_seed,
    }
}

#[test]
fn bfs_fills_the_body_level_by_level_in_face_order() {
    let tree = develop(
        &all_bricks(0),
        QueryMechanism::Bfs,
        &DevelopConfig::default(),
    );
    // The core's four faces first, then the front brick's front, right and left, then the
    // right brick's front and right: ten modules. (Depth-first would grow one long arm.)
    let b = |children: serde_json::Value| serde_json::json!({"type": "brick", "rotation": 0, "children": children});
    let leaf = serde_json::json!({"type": "brick", "rotation": 0});
    let expected = serde_json::json!({"type": "core", "rotation": 0, "children": {
        "front": b(serde_json::json!({"front": leaf, "right": leaf, "left": leaf})),
        "right": b(serde_json::json!({"front": leaf, "right": leaf})),
        "back": leaf,
        "left": leaf,
    }});
    let expected = coevo_common::body::BodyTree::from_json(&expected).unwrap();
    assert_eq!(tree.canonical(), expected.canonical(), "{}", tree.to_json());
}

#[test]
fn random_query_picks_among_all_open_sockets_uniformly() {
    // Core and three bricks. Under a uniform choice among all open sockets the bricks form a
    // chain core-brick-brick-brick with probability 1/2 x 3/8 = 3/16 (the second brick takes
    // one of the first brick's 3 sockets out of 6, the third one of the second brick's 3 out of
    // 8); choosing a parent first and then one of its sockets would give 1/2 x 1/3 = 1/6.
    let config = DevelopConfig {
        max_modules: 4,
        ..DevelopConfig::default()
    };
    let n = 40_000;
    let mut chains = 0;
    let mut first_face = BTreeMap::new();
    for seed in 0..n {
        let tree = develop(&all_bricks(seed), QueryMechanism::Random, &config);
        assert_eq!(tree.module_count(), 4);
        let m = measure(&tree, 10).unwrap();
        chains += usize::from(m.leaves == 1);
        let placed = place(tree.root()).unwrap();
        *first_face.entry(placed[1].cell).or_insert(0) += 1;
    }
    let share = chains as f64 / n as f64;
    // Standard error 0.002: 3/16 +- 0.008 is 4 of them, and 1/6 is 10 away.
    assert!((share - 3.0 / 16.0).abs() < 0.008, "{share}");
    // The modules placed on the core are spread over its four faces.
    assert!(first_face.len() >= 4, "{first_face:?}");
}
