//! RevDE: budget, progress on a known objective, determinism.

use coevo_common::learn::{RevDe, RevDeConfig, learn};
use coevo_common::rng::from_u64;

fn shifted_sphere(x: &[f64]) -> f64 {
    // Maximised: the optimum 0 at x_k = 0.5 (1 + k / n), one to two initial spreads (0.5) from
    // the start in every coordinate.
    let n = x.len() as f64;
    -x.iter()
        .enumerate()
        .map(|(k, v)| (v - 0.5 * (1.0 + k as f64 / n)).powi(2))
        .sum::<f64>()
}

#[test]
fn the_default_budget_is_280_evaluations() {
    let config = RevDeConfig::default();
    assert_eq!(config.budget(), 280);
    let mut count = 0;
    let out = learn(&[0.0; 5], &config, from_u64(1), |x| {
        count += 1;
        shifted_sphere(x)
    });
    assert_eq!(count, 280);
    assert_eq!(out.evaluations, 280);
    assert_eq!(out.curve.len(), 10);
}

/// The error left after learning, as a fraction of the starting error.
fn remaining(config: &RevDeConfig, seed: u64) -> f64 {
    let start = vec![0.0; 20];
    let out = learn(&start, config, from_u64(seed), shifted_sphere);
    assert_eq!(out.initial_fitness, shifted_sphere(&start));
    assert_eq!(shifted_sphere(&out.best), out.best_fitness);
    assert!(
        out.curve.windows(2).all(|w| w[1] >= w[0]),
        "the curve went down"
    );
    out.best_fitness / shifted_sphere(&start)
}

#[test]
fn it_improves_a_shifted_sphere_in_20_dimensions() {
    // The paper's budget (10 + 9 x 30): every run improves, on average by over a quarter.
    // RevDE with 10 individuals converges early in 20 dimensions (its candidates are affine
    // combinations of 10 vectors, and truncation selection shrinks their spread): an
    // independent NumPy implementation of the same algorithm gives the same figures.
    let left: Vec<f64> = (0..8)
        .map(|s| remaining(&RevDeConfig::default(), s))
        .collect();
    assert!(left.iter().all(|&r| r < 0.95), "{left:?}");
    let mean = left.iter().sum::<f64>() / left.len() as f64;
    assert!(mean < 0.75, "mean remaining error {mean}: {left:?}");
}

#[test]
fn with_a_population_larger_than_the_dimension_it_goes_far() {
    let config = RevDeConfig {
        population: 30,
        iterations: 100,
        ..RevDeConfig::default()
    };
    for seed in 0..4 {
        let r = remaining(&config, seed);
        assert!(r < 0.3, "seed {seed}: {r} of the starting error left");
    }
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let config = RevDeConfig::default();
    let a = learn(&[0.5; 8], &config, from_u64(3), shifted_sphere);
    let b = learn(&[0.5; 8], &config, from_u64(3), shifted_sphere);
    assert_eq!(a, b);
    let c = learn(&[0.5; 8], &config, from_u64(4), shifted_sphere);
    assert_ne!(a.best, c.best);
}

#[test]
fn row_zero_is_the_inherited_vector_and_ties_keep_it() {
    let config = RevDeConfig::default();
    let de = RevDe::new(&[1.0, 2.0], config.clone(), from_u64(1));
    let batch = de.ask().unwrap();
    assert_eq!(batch.len(), 10);
    assert_eq!(batch[0], vec![1.0, 2.0]);
    assert!(batch[1..].iter().all(|r| r != &batch[0]));
    // A flat objective: nothing is better than the inherited vector.
    let out = learn(&[1.0, 2.0], &config, from_u64(1), |_| 0.5);
    assert_eq!(out.best, vec![1.0, 2.0]);
    assert_eq!(out.best_fitness, 0.5);
}

#[test]
fn non_finite_fitness_never_wins_and_bad_batches_are_refused() {
    let config = RevDeConfig::default();
    let out = learn(&[0.0; 3], &config, from_u64(2), |x| {
        if x[0] > 0.0 { f64::NAN } else { x[0] }
    });
    assert!(out.best_fitness.is_finite());
    let mut de = RevDe::new(&[0.0], config, from_u64(1));
    assert!(de.tell(&[1.0; 3]).is_err());
    while !de.is_done() {
        let n = de.ask().unwrap().len();
        de.tell(&vec![0.0; n]).unwrap();
    }
    assert!(de.ask().is_none());
    assert!(de.tell(&[0.0]).is_err());
}
