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
            let placed = place(&tree).expect("no two modules in one cell");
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
