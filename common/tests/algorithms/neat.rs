//! NEAT operators: validity under any sequence of mutations, crossover, serialisation.

use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::cppn::{
    CppnGenome, CppnMutationConfig, GenomeError, InnovationTracker, MutationKind, NodeRole,
};
use coevo_common::rng::from_u64;
use proptest::prelude::*;

/// Rebuilding from the genes runs every structural check (ids, roles, duplicates, cycles).
fn assert_valid(g: &CppnGenome) {
    CppnGenome::from_parts(g.nodes().to_vec(), g.links().to_vec()).expect("a valid genome");
    assert!(!g.links().is_empty(), "the network lost all its links");
    for l in g.links() {
        assert!(
            l.weight.abs() <= 8.0,
            "weight {} outside the clamp",
            l.weight
        );
    }
}

fn structural_config() -> CppnMutationConfig {
    // Structural mutations far more often than the default, to exercise them.
    CppnMutationConfig {
        perturb_weights: 0.3,
        add_link: 0.3,
        change_activation: 0.1,
        remove_link: 0.2,
        add_node: 0.3,
        ..CppnMutationConfig::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn mutations_keep_the_network_feed_forward(seed in any::<u64>(), steps in 1usize..120) {
        let mut tracker = InnovationTracker::new();
        let mut rng = from_u64(seed);
        let config = structural_config();
        let mut g = CppnGenome::random(&mut tracker, &config, &mut rng);
        for _ in 0..steps {
            g.mutate(&mut tracker, &config, &mut rng);
            assert_valid(&g);
        }
        // Its outputs are finite and a function of the inputs.
        let net = g.compile();
        let out = net.evaluate([1.0, -2.0, 0.0, 3.0, 1.0]);
        prop_assert!(out.iter().all(|v| v.is_finite()));
        prop_assert_eq!(out, g.compile().evaluate([1.0, -2.0, 0.0, 3.0, 1.0]));
    }

    #[test]
    fn crossover_takes_matching_genes_from_both_parents_the_weaker_included(seed in any::<u64>()) {
        // b is a with every weight perturbed (same structure, so every gene matches) and is
        // the fitter: each child weight is a's or b's, and both parents contribute.
        let mut tracker = InnovationTracker::new();
        let mut rng = from_u64(seed);
        let config = structural_config();
        let mut a = BodyGenotype::random(&mut tracker, &config, &mut rng);
        for _ in 0..30 {
            a.mutate(&mut tracker, &config, &mut rng);
        }
        let mut b = a.clone();
        b.query_seed = a.query_seed.wrapping_add(1);
        b.cppn.apply(MutationKind::PerturbWeights, &mut tracker, &config, &mut rng);
        let child = a.crossover(0.0, &b, 1.0, &mut rng);
        prop_assert_eq!(child.query_seed, b.query_seed, "the seed of the fitter");
        let (mut from_weak, mut from_fit) = (0, 0);
        for (l, (la, lb)) in child.cppn.links().iter().zip(a.cppn.links().iter().zip(b.cppn.links())) {
            prop_assert_eq!(l.innovation, la.innovation);
            if la.weight == lb.weight {
                continue;
            }
            if l.weight == la.weight {
                from_weak += 1;
            } else {
                prop_assert_eq!(l.weight, lb.weight);
                from_fit += 1;
            }
        }
        // 25 or more differing genes, each a fair coin: both sides occur (p < 1e-7 to fail).
        let n = from_weak + from_fit;
        prop_assert!(n < 25 || (from_weak > 0 && from_fit > 0), "{} from a, {} from b", from_weak, from_fit);
    }

    #[test]
    fn crossover_keeps_the_fitter_structure(seed in any::<u64>()) {
        let mut tracker = InnovationTracker::new();
        let mut rng = from_u64(seed);
        let config = structural_config();
        let a = BodyGenotype::random(&mut tracker, &config, &mut rng);
        let mut b = a.clone();
        b.query_seed = a.query_seed.wrapping_add(1);
        for _ in 0..20 {
            b.mutate(&mut tracker, &config, &mut rng);
        }
        let child = a.crossover(0.0, &b, 1.0, &mut rng);
        assert_valid(&child.cppn);
        let pairs = |g: &CppnGenome| g.links().iter().map(|l| (l.innovation, l.from, l.to)).collect::<Vec<_>>();
        prop_assert_eq!(pairs(&child.cppn), pairs(&b.cppn));
        prop_assert_eq!(child.query_seed, b.query_seed);
        // every weight comes from one of the parents
        for l in child.cppn.links() {
            let from_b = b.cppn.links().iter().any(|x| x.innovation == l.innovation && x.weight == l.weight);
            let from_a = a.cppn.links().iter().any(|x| x.innovation == l.innovation && x.weight == l.weight);
            prop_assert!(from_a || from_b);
        }
    }

    #[test]
    fn serialisation_round_trips(seed in any::<u64>()) {
        let mut tracker = InnovationTracker::new();
        let mut rng = from_u64(seed);
        let config = structural_config();
        let mut g = BodyGenotype::random(&mut tracker, &config, &mut rng);
        for _ in 0..25 {
            g.mutate(&mut tracker, &config, &mut rng);
        }
        let text = serde_json::to_string(&g).unwrap();
        prop_assert_eq!(&BodyGenotype::from_json_str(&text).unwrap(), &g);
        let t = serde_json::to_string(&tracker).unwrap();
        let back: InnovationTracker = serde_json::from_str(&t).unwrap();
        prop_assert_eq!(back, tracker);
    }
}

#[test]
fn the_initial_genome_links_every_input_to_every_output_with_zero_weight() {
    let mut tracker = InnovationTracker::new();
    let g = CppnGenome::initial(&mut tracker);
    assert_eq!(g.links().len(), 25);
    assert!(g.links().iter().all(|l| l.weight == 0.0));
    assert_eq!(
        g.nodes()
            .iter()
            .filter(|n| n.role == NodeRole::Hidden)
            .count(),
        0
    );
    // The same innovations in every run.
    let mut other = InnovationTracker::new();
    assert_eq!(CppnGenome::initial(&mut other), g);
}

#[test]
fn the_same_split_gets_the_same_innovations_across_genomes() {
    let config = CppnMutationConfig::default();
    let mut tracker = InnovationTracker::new();
    let mut a = CppnGenome::initial(&mut tracker);
    let mut b = a.clone();
    // Drive both genomes with the same stream: the same link is split.
    assert!(a.apply(
        MutationKind::AddNode,
        &mut tracker,
        &config,
        &mut from_u64(5)
    ));
    assert!(b.apply(
        MutationKind::AddNode,
        &mut tracker,
        &config,
        &mut from_u64(5)
    ));
    assert_eq!(a, b);
    let before = tracker.innovations();
    let mut c = CppnGenome::initial(&mut tracker);
    assert!(c.apply(
        MutationKind::AddNode,
        &mut tracker,
        &config,
        &mut from_u64(5)
    ));
    assert_eq!(tracker.innovations(), before);
}

#[test]
fn impossible_mutations_are_refused_and_redrawn() {
    let config = CppnMutationConfig::default();
    let mut tracker = InnovationTracker::new();
    let mut g = CppnGenome::initial(&mut tracker);
    let mut rng = from_u64(1);
    // No hidden node: no activation to change.
    assert!(!g.apply(
        MutationKind::ChangeActivation,
        &mut tracker,
        &config,
        &mut rng
    ));
    // The initial genome is complete between inputs and outputs: no link to add.
    assert!(!g.apply(MutationKind::AddLink, &mut tracker, &config, &mut rng));
    // Removing down to one link, then no further.
    while g.links().len() > 1 {
        assert!(g.apply(MutationKind::RemoveLink, &mut tracker, &config, &mut rng));
    }
    assert!(!g.apply(MutationKind::RemoveLink, &mut tracker, &config, &mut rng));
    // A roulette of only impossible kinds plus perturbation always lands on something valid.
    let only_remove = CppnMutationConfig {
        perturb_weights: 1e-9,
        remove_link: 1.0,
        ..CppnMutationConfig::default()
    };
    let kind = g.mutate(&mut tracker, &only_remove, &mut rng);
    assert_ne!(kind, MutationKind::RemoveLink);
    assert!(!g.links().is_empty());
}

#[test]
fn corrupt_genomes_are_rejected_with_a_reason() {
    let mut tracker = InnovationTracker::new();
    let g = CppnGenome::initial(&mut tracker);
    let text = serde_json::to_string(&g).unwrap();

    let wrong_format = text.replacen("\"format\":1", "\"format\":99", 1);
    let e = CppnGenome::from_json_str(&wrong_format).unwrap_err();
    assert!(e.to_string().contains("format 99"), "{e}");

    let mut nodes = g.nodes().to_vec();
    let mut links = g.links().to_vec();
    links[0].to = 0; // into an input
    assert!(matches!(
        CppnGenome::from_parts(nodes.clone(), links.clone()),
        Err(GenomeError::Invalid(m)) if m.contains("enters an input")
    ));
    links = g.links().to_vec();
    links[3].weight = f64::NAN;
    assert!(CppnGenome::from_parts(nodes.clone(), links).is_err());
    nodes.pop();
    assert!(CppnGenome::from_parts(nodes, g.links().to_vec()).is_err());

    // A cycle through two hidden nodes.
    let mut rng = from_u64(9);
    let mut h = CppnGenome::initial(&mut tracker);
    let config = CppnMutationConfig::default();
    h.apply(MutationKind::AddNode, &mut tracker, &config, &mut rng);
    h.apply(MutationKind::AddNode, &mut tracker, &config, &mut rng);
    let hidden: Vec<u32> = h
        .nodes()
        .iter()
        .filter(|n| n.role == NodeRole::Hidden)
        .map(|n| n.id)
        .collect();
    let links = h.links().to_vec();
    let next = links.iter().map(|l| l.innovation).max().unwrap() + 1;
    let mut cyclic = links.clone();
    cyclic.push(coevo_common::genotype::cppn::LinkGene {
        innovation: next,
        from: hidden[0],
        to: hidden[1],
        weight: 0.5,
    });
    cyclic.push(coevo_common::genotype::cppn::LinkGene {
        innovation: next + 1,
        from: hidden[1],
        to: hidden[0],
        weight: 0.5,
    });
    let e = CppnGenome::from_parts(h.nodes().to_vec(), cyclic).unwrap_err();
    assert!(e.to_string().contains("cycle"), "{e}");
    // Without the two links the same genes are a valid genome again, equal to the original.
    let back = CppnGenome::from_parts(h.nodes().to_vec(), h.links().to_vec()).unwrap();
    assert_eq!(back, h);

    let e = BodyGenotype::from_json_str("{\"format\":1}").unwrap_err();
    assert!(e.to_string().contains("missing field"), "{e}");
    assert!(BodyGenotype::from_json_str("not json").is_err());
}
