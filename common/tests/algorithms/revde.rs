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

#[test]
fn the_three_mutants_on_a_hand_worked_example() {
    // x1 = (1, 0), x2 = (0, 1), x3 = (2, 2), F = 0.5:
    // y1 = x1 + F (x2 - x3) = (1 - 1, 0 - 0.5)             = (0, -0.5)
    // y2 = x2 + F (x3 - y1) = (0 + 1, 1 + 1.25)            = (1, 2.25)
    // y3 = x3 + F (y1 - y2) = (2 - 0.5, 2 - 1.375)         = (1.5, 0.625)
    let [y1, y2, y3] =
        coevo_common::learn::revde::reversible_mutants(&[1.0, 0.0], &[0.0, 1.0], &[2.0, 2.0], 0.5);
    assert_eq!(y1, vec![0.0, -0.5]);
    assert_eq!(y2, vec![1.0, 2.25]);
    assert_eq!(y3, vec![1.5, 0.625]);
}

/// The candidates of one iteration with crossover rate `cr`, and the rows they came from.
fn one_iteration(cr: f64) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let config = RevDeConfig {
        population: 4,
        cr,
        ..RevDeConfig::default()
    };
    let mut de = RevDe::new(&[0.3, -0.7, 1.1], config, from_u64(5));
    let rows = de.ask().unwrap().to_vec();
    // Distinct fitnesses in row order, so the kept rows are the initial rows in order.
    de.tell(&[4.0, 3.0, 2.0, 1.0]).unwrap();
    (rows, de.ask().unwrap().to_vec())
}

#[test]
fn with_cr_1_the_candidates_are_the_mutants_of_rows_i_p_i_q_i() {
    let (rows, batch) = one_iteration(1.0);
    assert_eq!(batch.len(), 12, "3 candidates per row");
    for i in 0..4 {
        // Some (p, q) makes the three candidates of row i exactly its mutants.
        let found = (0..4)
            .flat_map(|p| (0..4).map(move |q| (p, q)))
            .any(|(p, q)| {
                let y = coevo_common::learn::revde::reversible_mutants(
                    &rows[i], &rows[p], &rows[q], 0.5,
                );
                batch[3 * i..3 * i + 3] == y[..]
            });
        assert!(found, "row {i}: {:?}", &batch[3 * i..3 * i + 3]);
    }
}

#[test]
fn with_cr_0_every_candidate_is_its_parent_and_crossover_mixes_elementwise() {
    let (rows, batch) = one_iteration(0.0);
    // y1 takes x1 = row i; y2 and y3 take rows p(i) and q(i): always rows of the population.
    for i in 0..4 {
        assert_eq!(batch[3 * i], rows[i]);
        assert!(rows.contains(&batch[3 * i + 1]) && rows.contains(&batch[3 * i + 2]));
    }
    // At CR 0.5 a candidate's elements come from its mutant or its parent, and both occur.
    let (rows, batch) = one_iteration(0.5);
    let (mut from_parent, mut from_mutant) = (0, 0);
    for i in 0..4 {
        let ok = (0..4)
            .flat_map(|p| (0..4).map(move |q| (p, q)))
            .any(|(p, q)| {
                let y = coevo_common::learn::revde::reversible_mutants(
                    &rows[i], &rows[p], &rows[q], 0.5,
                );
                let x = [&rows[i], &rows[p], &rows[q]];
                (0..3).all(|m| {
                    (0..3).all(|k| {
                        let c = batch[3 * i + m][k];
                        c == y[m][k] || c == x[m][k]
                    })
                })
            });
        assert!(ok, "row {i}");
        for k in 0..3 {
            if batch[3 * i][k] == rows[i][k] {
                from_parent += 1;
            } else {
                from_mutant += 1;
            }
        }
    }
    assert!(
        from_parent > 0 && from_mutant > 0,
        "{from_parent} {from_mutant}"
    );
}
