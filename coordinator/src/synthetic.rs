//! Synthetic results, for tests of everything around the science (the driver, the dispatch,
//! resume, the service): the body is developed and measured as usual, the fitnesses are a
//! function of the job's wire bytes, no physics runs, so a result costs microseconds.

use coevo_common::evaluate::{Job, placeholder};
use coevo_common::outcome::{Evaluated, FailureKind, JobFailure};
use coevo_threads::eval_fn::EvalFn;
use std::sync::Arc;

/// A synthetic result for tests of everything around the science: the body is developed
/// and measured as usual (cheap), the fitnesses are a deterministic function of the job's
/// bytes, no physics runs. A job whose seed is divisible by `fail_every` (0: never) fails
/// with an evaluation error, like a body the science refuses.
pub fn synthetic(fail_every: u64) -> EvalFn {
    Arc::new(move |job: &Job| {
        if fail_every > 0 && job.seed.is_multiple_of(fail_every) {
            return Err(JobFailure::new(
                FailureKind::Evaluation,
                format!("synthetic failure (seed {})", job.seed),
            ));
        }
        // Of what a worker is sent, so a job decoded from it gives the same digest.
        let wire = coevo_proto::convert::encode_job(job);
        let d = coevo_proto::convert::digest(&[&wire.json, &wire.rows_le_bytes(), &wire.brain]);
        let mut result = placeholder(job);
        // The inherited weights as the learned ones: a result that answers its job (the
        // coordinator checks the count against the body's brain).
        if let Ok(layout) = coevo_common::genotype::brain::BrainLayout::of(&result.tree) {
            result.learned_weights = layout.extract(&job.brain);
        }
        result.pre_fitness = (d % 1000) as f64 / 1000.0;
        result.post_fitness = result.pre_fitness + ((d >> 10) % 1000) as f64 / 1000.0;
        result.invalid = false;
        result.simulations = 1;
        result.learning_curve = vec![result.pre_fitness, result.post_fitness];
        Ok(Evaluated {
            result,
            cpu_seconds: 0.0,
        })
    })
}
