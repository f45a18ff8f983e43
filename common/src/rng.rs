//! Random streams of the science: one named generator, seeds derived from what a draw is for.
//!
//! Every random draw in coevo comes from a [`ScienceRng`] (ChaCha8, a published algorithm whose
//! output is fixed by its specification, unlike `StdRng`). A stream is identified by the run
//! seed and a [`StreamId`] (purpose, generation, individual), so a result does not depend on
//! which worker computed it, in which order, or whether the run was restarted in between.
//!
//! The conversions from raw 64-bit words to floats, ranges, normals and permutations are
//! written here rather than taken from `rand`'s distributions, so that a change in `rand`'s
//! sampling algorithms can never change a result. Transcendental functions come from `libm`
//! (pure Rust), so results do not depend on the platform's C maths library either.

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// The random generator every part of the science uses.
pub type ScienceRng = rand_chacha::ChaCha8Rng;

/// A run seed, as the user gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Seed(pub u64);

/// What a random stream is used for. The discriminants are part of the science: never reorder
/// or reuse them (append new purposes at the end).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[repr(u64)]
pub enum Purpose {
    /// Creating an initial body genotype (CPPN and its query seed).
    InitialBody = 1,
    /// Creating an initial brain genotype.
    InitialBrain = 2,
    /// Choosing parents (tournaments).
    ParentSelection = 3,
    /// Crossing two bodies.
    BodyCrossover = 4,
    /// Mutating a body.
    BodyMutation = 5,
    /// Mutating a brain.
    BrainMutation = 6,
    /// The RevDE learner of one individual.
    Learning = 7,
    /// Survivor selection (tie breaks).
    Survivors = 8,
    /// Anything a test or a tool draws (never used by an experiment).
    Tooling = 9,
    /// The seeds of a study's runs.
    RunSeed = 10,
}

/// Identifies one random stream of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct StreamId {
    /// What the draws are for.
    pub purpose: Purpose,
    /// The generation the draws belong to.
    pub generation: u64,
    /// The individual (or pair, or slot) within the generation.
    pub individual: u64,
}

/// SplitMix64's finaliser: a bijective 64-bit mixer with good avalanche.
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The 64-bit seed of the stream `id` of the run seeded with `seed`.
pub fn derive_seed(seed: Seed, id: StreamId) -> u64 {
    let mut h = mix64(seed.0);
    for word in [id.purpose as u64, id.generation, id.individual] {
        h = mix64(h ^ word);
    }
    h
}

/// The random stream `id` of the run seeded with `seed`.
pub fn stream(seed: Seed, id: StreamId) -> ScienceRng {
    ScienceRng::seed_from_u64(derive_seed(seed, id))
}

/// A generator seeded directly with a 64-bit value (for example a genotype's query seed).
pub fn from_u64(seed: u64) -> ScienceRng {
    ScienceRng::seed_from_u64(seed)
}

/// A uniform float in [0, 1) with 53 random bits.
pub fn uniform<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform float in [lo, hi).
pub fn uniform_in<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * uniform(rng)
}

/// A uniform integer in 0..n (n > 0), without modulo bias (rejection sampling).
pub fn below<R: Rng + ?Sized>(rng: &mut R, n: usize) -> usize {
    assert!(n > 0, "below(0) has no value to draw");
    let n = n as u64;
    // The largest multiple of n that fits: draws at or above it are rejected.
    let zone = u64::MAX - (u64::MAX % n);
    loop {
        let x = rng.next_u64();
        if x < zone {
            return (x % n) as usize;
        }
    }
}

/// True with probability `p`.
pub fn chance<R: Rng + ?Sized>(rng: &mut R, p: f64) -> bool {
    uniform(rng) < p
}

/// A standard normal draw (Box-Muller, the cosine branch; two uniforms per draw).
pub fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // 1 - u is in (0, 1], so the logarithm is finite.
    let u1 = 1.0 - uniform(rng);
    let u2 = uniform(rng);
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(std::f64::consts::TAU * u2)
}

/// A normal draw with the given mean and standard deviation.
pub fn gaussian<R: Rng + ?Sized>(rng: &mut R, mean: f64, sd: f64) -> f64 {
    mean + sd * normal(rng)
}

/// A uniformly random permutation of 0..n (Fisher-Yates).
pub fn permutation<R: Rng + ?Sized>(rng: &mut R, n: usize) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = below(rng, i + 1);
        p.swap(i, j);
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(purpose: Purpose, generation: u64, individual: u64) -> StreamId {
        StreamId {
            purpose,
            generation,
            individual,
        }
    }

    #[test]
    fn streams_differ_by_every_component() {
        let base = derive_seed(Seed(1), id(Purpose::Learning, 3, 4));
        assert_ne!(base, derive_seed(Seed(2), id(Purpose::Learning, 3, 4)));
        assert_ne!(base, derive_seed(Seed(1), id(Purpose::BodyMutation, 3, 4)));
        assert_ne!(base, derive_seed(Seed(1), id(Purpose::Learning, 4, 4)));
        assert_ne!(base, derive_seed(Seed(1), id(Purpose::Learning, 3, 5)));
        // generation and individual are not interchangeable
        assert_ne!(
            derive_seed(Seed(1), id(Purpose::Learning, 3, 4)),
            derive_seed(Seed(1), id(Purpose::Learning, 4, 3))
        );
    }

    #[test]
    fn streams_are_pinned() {
        // Pins the seed derivation, the generator and the conversions: if any of them changes
        // (a new rand_chacha, an edit here), every result changes, and SCIENCE_VERSION must.
        let sid = id(Purpose::Tooling, 0, 0);
        assert_eq!(derive_seed(Seed(42), sid), 12463939315354294814);
        let mut r = stream(Seed(42), sid);
        assert_eq!(r.next_u64(), 11624721761189302789);
        assert_eq!(r.next_u64(), 10180752679623014718);
        let mut r = from_u64(5);
        assert_eq!(normal(&mut r).to_bits(), 13817782151729572533);
        assert_eq!(uniform(&mut r).to_bits(), 4605529949681474204);
    }

    #[test]
    fn uniform_and_below_stay_in_range() {
        let mut r = from_u64(7);
        for _ in 0..10_000 {
            let u = uniform(&mut r);
            assert!((0.0..1.0).contains(&u));
            assert!(below(&mut r, 3) < 3);
        }
    }

    #[test]
    fn normal_has_unit_moments() {
        let mut r = from_u64(11);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| normal(&mut r)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "variance {var}");
    }

    #[test]
    fn permutation_is_a_permutation() {
        let mut r = from_u64(3);
        let mut p = permutation(&mut r, 10);
        p.sort_unstable();
        assert_eq!(p, (0..10).collect::<Vec<_>>());
    }
}
