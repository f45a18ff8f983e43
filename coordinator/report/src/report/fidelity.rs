//! The report's Fidelity section (docs/science.md section 11): the robots selection ranks (the
//! final population of each condition's first evolving-body runs, or each condition's N best)
//! simulated again with their learned brains under their run's own physics (which must
//! reproduce the stored fitness bit for bit), nudged by 1 µm (the chaos floor), under the
//! converged reference and, for some, twice as finely: a table per robot, a summary table per
//! condition in fitness units, and a figure of stored against reference fitness per condition.
//! The same check as `coevo fidelity` ([`crate::fidelity::check_all`]).
//!
//! A robot this build does not reproduce (a database of another science version) is not an
//! error here: the report is still written, and the table and its caption say so.

use super::ReportError;
use super::analysis::{best_robots, runs_of};
use super::study::{Condition, RunSeries};
use super::table::{Table, readable_number};
use crate::fidelity::{
    FidelityPlan, RobotCheck, Sample, Summary, Work, check_all, sample_of, spread,
};
use coevo_store::Store;

/// One checked robot of a condition.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionCheck {
    /// Its condition.
    pub condition: Condition,
    /// Its rank among the condition's checked robots (1 = best stored fitness).
    pub rank: usize,
    /// The check.
    pub check: RobotCheck,
}

/// Checks the robots of `plan` on up to `threads` threads; the results do not depend on the
/// number of threads.
pub fn checks(
    store: &Store,
    runs: &[RunSeries],
    plan: &FidelityPlan,
    threads: usize,
) -> Result<Vec<ConditionCheck>, ReportError> {
    let mut work: Vec<(Condition, Work)> = Vec::new();
    let finer = plan.reference.finer();
    for c in Condition::ALL {
        let mut chosen: Vec<(i64, coevo_experiment::ea::Individual)> = Vec::new();
        match plan.sample {
            Sample::Final => {
                let mut series = runs_of(runs, c);
                if plan.runs_per_condition > 0 {
                    series.truncate(plan.runs_per_condition);
                }
                for s in series {
                    for ind in sample_of(store, &s.record, Sample::Final)? {
                        chosen.push((s.record.run_id, ind));
                    }
                }
                chosen.sort_by(|a, b| {
                    b.1.result
                        .post_fitness
                        .total_cmp(&a.1.result.post_fitness)
                        .then(a.0.cmp(&b.0))
                        .then(a.1.id.cmp(&b.1.id))
                });
            }
            Sample::Top(n) => {
                let best = best_robots(runs, c, usize::MAX)
                    .into_iter()
                    .filter(|b| !b.row.invalid && b.row.measures.h > 0)
                    .take(n);
                for b in best {
                    if let Some(ind) = store.individuals(b.run, &[b.row.id])?.into_iter().next() {
                        chosen.push((b.run, ind));
                    }
                }
            }
        }
        for (run, ind) in chosen {
            let Some(series) = runs.iter().find(|r| r.record.run_id == run) else {
                continue;
            };
            let config = series.record.config.eval();
            work.push((
                c,
                Work {
                    run,
                    individual: ind,
                    reference: plan.reference.apply(&config)?,
                    finer: if plan.reference_error_robots > 0 {
                        Some(finer.apply(&config)?)
                    } else {
                        None
                    },
                    config,
                },
            ));
        }
    }
    let chosen = spread(work.len(), plan.reference_error_robots);
    for ((_, w), chosen) in work.iter_mut().zip(chosen) {
        if !chosen {
            w.finer = None;
        }
    }
    let jobs: Vec<Work> = work.iter().map(|(_, w)| w.clone()).collect();
    let mut out = Vec::with_capacity(work.len());
    let mut rank = 0;
    let mut last = None;
    for ((c, _), result) in work.iter().zip(check_all(&jobs, threads)) {
        if last != Some(*c) {
            rank = 0;
            last = Some(*c);
        }
        rank += 1;
        out.push(ConditionCheck {
            condition: *c,
            rank,
            check: result?,
        });
    }
    Ok(out)
}

/// The per-robot table (`fidelity`): its caption gives the sample, the reference and whether
/// every stored fitness was reproduced.
pub fn table(checks: &[ConditionCheck], plan: &FidelityPlan) -> Table {
    let unreproduced = checks.iter().filter(|c| !c.check.reproduced()).count();
    let reproduction = if checks.is_empty() {
        String::new()
    } else if unreproduced == 0 {
        " Every stored fitness was reproduced bit for bit under the run's own physics.".into()
    } else {
        format!(
            " {unreproduced} of the {} stored fitnesses were NOT reproduced under the run's own \
             physics: this database was made by another science version or build, and the \
             comparison is with this build's physics.",
            checks.len()
        )
    };
    let finer = plan.reference.finer();
    let mut t = Table::new(
        "fidelity",
        "Fidelity",
        &format!(
            "{} simulated again with their learned brains: under their run's own physics \
             (replayed), the same with the robot moved 1 µm at spawn (nudged: the chaos floor), \
             under the converged reference (reference: {}) and, for up to {} of them, twice as \
             finely ({} Hz, {} solver iterations: finer); difference = reference - stored; \
             fitness and displacement in m.{reproduction}",
            capitalised(&plan.describe_sample()),
            plan.reference.describe(),
            plan.reference_error_robots,
            finer.physics_hz,
            finer.solver_iterations
        ),
        &[
            "condition",
            "rank",
            "run",
            "id",
            "generation",
            "stored_fitness",
            "replayed_fitness",
            "nudged_fitness",
            "reference_fitness",
            "finer_fitness",
            "difference",
            "stored_displacement",
            "reference_displacement",
            "reproduced",
        ],
    );
    for c in checks {
        let k = &c.check;
        t.push(vec![
            c.condition.label().into(),
            c.rank.into(),
            (k.run as u64).into(),
            k.id.into(),
            u64::from(k.generation).into(),
            k.stored_fitness.into(),
            k.replayed_fitness.into(),
            k.nudged_fitness.into(),
            k.reference_fitness.into(),
            k.finer_fitness.into(),
            k.difference().into(),
            k.stored_displacement.into(),
            k.reference_displacement.into(),
            if k.reproduced() { "yes" } else { "no" }.into(),
        ]);
    }
    t
}

/// The summary table (`fidelity_summary`): per condition and over all, the error of the
/// study's setting in fitness units next to the chaos floor and the reference's own error.
pub fn summary_table(checks: &[ConditionCheck]) -> Table {
    let mut t = Table::new(
        "fidelity_summary",
        "Fidelity in fitness units",
        "Per condition and over every checked robot: the median and 90th percentile of \
         |reference - stored| (m), Spearman's rank correlation of stored and reference fitness, \
         the chaos floor (|nudged - stored|: how far a 1 µm nudge at spawn moves a fitness) and \
         the reference's own error (|finer - reference|, over the robots simulated twice as \
         finely) and, on the same robots, the chaos floor at the reference (|reference nudged - \
         reference|). A setting's error is meaningful only against those floors.",
        &[
            "condition",
            "robots",
            "median_abs_difference",
            "p90_abs_difference",
            "median_difference",
            "spearman",
            "chaos_floor_median",
            "chaos_floor_p90",
            "reference_error_robots",
            "reference_error_median",
            "reference_error_p90",
            "reference_chaos_median",
        ],
    );
    let mut row = |label: String, s: Summary| {
        let f = |x: f64| -> super::table::Cell { x.is_finite().then_some(x).into() };
        t.push(vec![
            label.into(),
            s.robots.into(),
            f(s.median_abs_difference),
            f(s.p90_abs_difference),
            f(s.median_difference),
            f(s.spearman),
            f(s.chaos_floor_median),
            f(s.chaos_floor_p90),
            s.reference_error_robots.into(),
            f(s.reference_error_median),
            f(s.reference_error_p90),
            f(s.reference_chaos_median),
        ]);
    };
    for c in Condition::ALL {
        let of: Vec<RobotCheck> = checks
            .iter()
            .filter(|k| k.condition == c)
            .map(|k| k.check.clone())
            .collect();
        if !of.is_empty() {
            row(c.label(), Summary::of(&of));
        }
    }
    let all: Vec<RobotCheck> = checks.iter().map(|k| k.check.clone()).collect();
    row("all".into(), Summary::of(&all));
    t
}

/// The summary over every checked robot, in one sentence (for the figure's caption).
pub fn overall(checks: &[ConditionCheck]) -> String {
    let all: Vec<RobotCheck> = checks.iter().map(|k| k.check.clone()).collect();
    let s = Summary::of(&all);
    let n = |x: f64| {
        if x.is_finite() {
            readable_number(x)
        } else {
            "n/a".into()
        }
    };
    format!(
        "Over the {} robots: median |reference - stored| {} m (90th percentile {} m), Spearman \
         {}; chaos floor median {} m; the reference's own error median {} m.",
        s.robots,
        n(s.median_abs_difference),
        n(s.p90_abs_difference),
        n(s.spearman),
        n(s.chaos_floor_median),
        n(s.reference_error_median)
    )
}

fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}
