//! The body genotype: a CPPN genome plus the seed of its random query stream.

use crate::genotype::cppn::{CppnGenome, CppnMutationConfig, GenomeError, InnovationTracker};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// The version of the body genotype's serialised form.
pub const BODY_FORMAT: u32 = 1;

/// What develops into a body: the CPPN and the seed of the random query mechanism's stream.
///
/// The query seed is drawn when the genotype is created, inherited with the body (from the
/// fitter parent in a crossover) and never mutated, so a genotype always develops into the
/// same body under every mechanism.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyGenotype {
    /// The CPPN.
    pub cppn: CppnGenome,
    /// Seeds the random query mechanism.
    pub query_seed: u64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BodyForm {
    format: u32,
    query_seed: u64,
    cppn: CppnGenome,
}

impl Serialize for BodyGenotype {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        BodyForm {
            format: BODY_FORMAT,
            query_seed: self.query_seed,
            cppn: self.cppn.clone(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for BodyGenotype {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<BodyGenotype, D::Error> {
        let form = BodyForm::deserialize(d)?;
        if form.format != BODY_FORMAT {
            return Err(serde::de::Error::custom(format!(
                "body genotype format {} is not supported (this build reads format {BODY_FORMAT})",
                form.format
            )));
        }
        Ok(BodyGenotype {
            cppn: form.cppn,
            query_seed: form.query_seed,
        })
    }
}

impl BodyGenotype {
    /// A random initial genotype: the initial CPPN after its initial mutations, and a fresh
    /// query seed (drawn first, from the same stream).
    pub fn random<R: Rng + ?Sized>(
        tracker: &mut InnovationTracker,
        config: &CppnMutationConfig,
        rng: &mut R,
    ) -> BodyGenotype {
        let query_seed = rng.next_u64();
        BodyGenotype {
            cppn: CppnGenome::random(tracker, config, rng),
            query_seed,
        }
    }

    /// One mutation of the CPPN (the query seed never mutates).
    pub fn mutate<R: Rng + ?Sized>(
        &mut self,
        tracker: &mut InnovationTracker,
        config: &CppnMutationConfig,
        rng: &mut R,
    ) {
        self.cppn.mutate(tracker, config, rng);
    }

    /// NEAT crossover of the CPPNs; the query seed comes from the fitter parent (`self` on a
    /// tie).
    pub fn crossover<R: Rng + ?Sized>(
        &self,
        self_fitness: f64,
        other: &BodyGenotype,
        other_fitness: f64,
        rng: &mut R,
    ) -> BodyGenotype {
        let query_seed = if other_fitness > self_fitness {
            other.query_seed
        } else {
            self.query_seed
        };
        BodyGenotype {
            cppn: self
                .cppn
                .crossover(self_fitness, &other.cppn, other_fitness, rng),
            query_seed,
        }
    }

    /// Reads the JSON form, checking the genome.
    pub fn from_json_str(text: &str) -> Result<BodyGenotype, GenomeError> {
        serde_json::from_str(text).map_err(|e| GenomeError::Unreadable(e.to_string()))
    }
}
