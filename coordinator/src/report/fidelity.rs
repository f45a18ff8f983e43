//! The report's Fidelity section (docs/science.md section 11): the best robots of each
//! condition simulated again with their learned brains, under their run's own physics (which
//! must reproduce the stored fitness bit for bit) and under a finer setting, as a table and as a
//! figure of stored against fine fitness per condition. The same check as `coevo fidelity`
//! ([`crate::fidelity::check`]), over the study's best robots instead of each run's.
//!
//! A robot this build does not reproduce (a database of another science version) is not an
//! error here: the report is still written, and the table and its caption say so.

use super::ReportError;
use super::analysis::best_robots;
use super::stats::median;
use super::study::{Condition, RunSeries};
use super::table::{Table, readable_number};
use crate::fidelity::{FineSetting, RobotCheck, check};
use crate::storage::Store;

/// One best robot of a condition, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionCheck {
    /// Its condition.
    pub condition: Condition,
    /// Its rank among the condition's best robots (1 = best).
    pub rank: usize,
    /// The check.
    pub check: RobotCheck,
}

/// Checks the `n` best robots (valid, with hinges) of every condition's evolving-body runs.
/// The robots are simulated on up to `threads` threads; each is simulated alone and the result
/// does not depend on the number of threads.
pub fn checks(
    store: &Store,
    runs: &[RunSeries],
    n: usize,
    setting: FineSetting,
    threads: usize,
) -> Result<Vec<ConditionCheck>, ReportError> {
    // What to simulate: (condition, rank, run, individual, the run's configuration).
    let mut work = Vec::new();
    for c in Condition::ALL {
        let chosen = best_robots(runs, c, usize::MAX)
            .into_iter()
            .filter(|b| !b.row.invalid && b.row.measures.h > 0)
            .take(n);
        for (k, b) in chosen.enumerate() {
            let Some(series) = runs.iter().find(|r| r.record.run_id == b.run) else {
                continue;
            };
            let config = series.record.config.eval();
            let fine = setting.apply(&config)?;
            let Some(ind) = store.individuals(b.run, &[b.row.id])?.into_iter().next() else {
                continue;
            };
            work.push((c, k + 1, b.run, ind, config, fine));
        }
    }
    let threads = threads.clamp(1, work.len().max(1));
    let mut results: Vec<Option<Result<RobotCheck, crate::fidelity::FidelityError>>> =
        (0..work.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let chunks: Vec<_> = results
            .chunks_mut(work.len().div_ceil(threads).max(1))
            .collect();
        let mut start = 0;
        for chunk in chunks {
            let work = &work[start..start + chunk.len()];
            start += chunk.len();
            scope.spawn(move || {
                for (slot, (_, _, run, ind, config, fine)) in chunk.iter_mut().zip(work) {
                    *slot = Some(check(*run, ind, config, fine));
                }
            });
        }
    });
    let mut out = Vec::with_capacity(work.len());
    for ((c, rank, ..), result) in work.iter().zip(results) {
        let check = result.expect("every robot was simulated")?;
        out.push(ConditionCheck {
            condition: *c,
            rank: *rank,
            check,
        });
    }
    Ok(out)
}

/// The checks as the report's `fidelity` table; its caption gives the setting, the median
/// ratio fine / stored and whether every stored fitness was reproduced.
pub fn table(checks: &[ConditionCheck], setting: FineSetting, n: usize) -> Table {
    let ratios: Vec<f64> = checks.iter().filter_map(|c| c.check.ratio()).collect();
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
    let median_note = match median(&ratios) {
        Some(m) => format!(
            " Median fine / stored fitness over the robots with positive stored fitness: {}.",
            readable_number(m)
        ),
        None => String::new(),
    };
    let mut t = Table::new(
        "fidelity",
        "Fidelity",
        &format!(
            "The best robots (up to {n}; valid, with hinges) of each condition simulated again with \
             their learned brains under their run's own physics (replayed) and under a finer \
             setting (fine: {} Hz, {} solver iterations, {} collision shapes); fitness and \
             displacement in m.{reproduction}{median_note}",
            setting.physics_hz, setting.solver_iterations, setting.collision
        ),
        &[
            "condition",
            "rank",
            "run",
            "id",
            "generation",
            "stored_fitness",
            "replayed_fitness",
            "fine_fitness",
            "ratio",
            "stored_displacement",
            "fine_displacement",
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
            k.fine_fitness.into(),
            k.ratio().into(),
            k.stored_displacement.into(),
            k.fine_displacement.into(),
            if k.reproduced() { "yes" } else { "no" }.into(),
        ]);
    }
    t
}
