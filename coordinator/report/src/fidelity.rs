//! `coevo fidelity`: how much a stored fitness owes to the simulation's numerical settings, in
//! fitness units (docs/science.md section 11). The robots that selection ranks (each run's final
//! population by default, or each run's N best) are simulated again with their learned brains:
//!
//! * under the run's own physics, which must reproduce the stored fitness bit for bit (an error
//!   otherwise: the database and this binary disagree);
//! * under the same physics with the robot moved 1 µm at spawn: the **chaos floor**, how far a
//!   fitness moves for a difference no setting can be blamed for;
//! * under the **reference**, a setting shown converged (rate, iterations, colliders, PGS,
//!   contact prediction and contact recycling are the reference's; the model, such as the servo,
//!   the friction and the armature, stays the run's);
//! * for some of them, under a setting twice as fine in rate and iterations as the reference:
//!   the **reference's own error**.
//!
//! Over the sample it gives the median and 90th percentile of |reference - stored|, Spearman's
//! rank correlation between stored and reference fitness, and the same figures for the chaos
//! floor and the reference's own error. Ratios and counts "within 10%" mislead near zero
//! fitness; they are not reported.
//!
//! The result is a typed [`FidelityReport`]: its `serde::Serialize` form is the JSON of
//! `coevo fidelity --json` (`serde_json::to_value(&report)`), its `Display` form the table and
//! summary `coevo fidelity` prints. Its parts ([`Reference`], [`RobotCheck`], [`Summary`])
//! serialize on their own too; a figure with no robots (NaN) is written as `null`.

use crate::stats::{median, quantile, spearman};
use coevo_common::config::EvalConfig;
use coevo_common::scene::CollisionShapes;
use coevo_common::simulate::{Probe, resimulate, resimulate_displaced};
use coevo_experiment::ea::Individual;
use coevo_store::{RunRecord, Store, StoreError};
use serde::{Serialize, Serializer};
use std::fmt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How far the chaos floor moves the robot at spawn (m, along x): 1 µm, far above the
/// engine's single-precision resolution at the robot's coordinates (about 4 nm at 0.05 m) and far
/// below anything physical.
pub const NUDGE_M: f64 = 1e-6;

/// Serializes a float, or `null` when it is not finite (a figure with no robots is NaN).
fn finite_or_null<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    if x.is_finite() {
        s.serialize_f64(*x)
    } else {
        s.serialize_none()
    }
}

/// Serializes a value as its `Display` string.
fn display<T: fmt::Display, S: Serializer>(x: &T, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(x)
}

/// Why a fidelity check failed.
#[derive(Debug, thiserror::Error)]
pub enum FidelityError {
    /// The database refused.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The sample holds no robot to check (a median over none would be NaN).
    #[error(
        "nothing to check: no valid robot with hinges in the sample ({sample}) of {runs} run(s); a median over no robot is not a fidelity"
    )]
    Empty {
        /// The sample asked for.
        sample: String,
        /// The runs read.
        runs: usize,
    },
    /// The run asked for is not in the database.
    #[error("the database has no run {0}")]
    NoRun(i64),
    /// The reference setting is not a valid configuration.
    #[error("the reference physics setting is invalid: {0}")]
    Settings(String),
    /// A stored body does not build.
    #[error("run {run} individual {id}: {message}")]
    Body {
        /// The run.
        run: i64,
        /// The individual.
        id: u64,
        /// What is wrong.
        message: String,
    },
    /// The run's own physics did not reproduce the stored fitness.
    #[error(
        "run {run} individual {id}: replayed fitness {replayed}, the database holds {stored}: not reproduced (a database of another science version or build?)"
    )]
    Mismatch {
        /// The run.
        run: i64,
        /// The individual.
        id: u64,
        /// The stored fitness.
        stored: f64,
        /// The replayed fitness.
        replayed: f64,
    },
}

/// Which robots are checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sample {
    /// Every robot (valid, with hinges) of each run's final population: what selection ranks.
    Final,
    /// The N best robots (valid, with hinges) of each run over all its generations (the winners
    /// of many draws: their stored fitness is biased upward by the setting's errors).
    Top(usize),
}

impl Sample {
    /// `final` or `top N`.
    pub fn label(&self) -> String {
        match self {
            Sample::Final => "final".into(),
            Sample::Top(n) => format!("top {n}"),
        }
    }
}

/// The numerical settings of the reference: they replace the run's, and everything else (the
/// model: servo, friction, armature, self-collision, the task) stays the run's.
///
/// Serializes as the `reference` and `finer` objects of `coevo fidelity --json`: its fields in
/// order, [`Reference::collision`] as `collision_shapes` (`"full"` or `"plate"`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reference {
    /// Physics rate (Hz; the control rate must divide it).
    pub physics_hz: u32,
    /// Solver iterations (substeps).
    pub solver_iterations: u32,
    /// PGS iterations per solver iteration.
    pub pgs_iterations: u32,
    /// Which boxes are colliders.
    #[serde(rename = "collision_shapes", serialize_with = "display")]
    pub collision: CollisionShapes,
    /// Speculative contact distance (m).
    pub contact_prediction_m: f64,
    /// Contact recycling.
    pub contact_recycling: bool,
}

impl Default for Reference {
    /// The converged reference of docs/science.md section 11: 480 Hz, 8 solver iterations of
    /// 6 PGS iterations, every box a collider, contact prediction 0.02 m, contact recycling
    /// off. Each of these was shown to converge by doubling (or halving) it alone.
    fn default() -> Reference {
        Reference {
            physics_hz: 480,
            solver_iterations: 8,
            pgs_iterations: 6,
            collision: CollisionShapes::Full,
            contact_prediction_m: 0.02,
            contact_recycling: false,
        }
    }
}

impl Reference {
    /// `config` with this setting's numerics.
    pub fn apply(&self, config: &EvalConfig) -> Result<EvalConfig, FidelityError> {
        let mut fine = config.clone();
        let p = &mut fine.physics;
        p.physics_hz = self.physics_hz;
        p.solver_iterations = self.solver_iterations;
        p.pgs_iterations = self.pgs_iterations;
        p.collision_shapes = self.collision;
        p.contact_prediction_m = self.contact_prediction_m;
        p.contact_recycling = self.contact_recycling;
        fine.validate().map_err(FidelityError::Settings)?;
        Ok(fine)
    }

    /// The setting twice as fine in rate and in solver iterations: what the reference's own
    /// error is measured against.
    pub fn finer(&self) -> Reference {
        Reference {
            physics_hz: self.physics_hz * 2,
            solver_iterations: self.solver_iterations * 2,
            ..*self
        }
    }

    /// The setting in words.
    pub fn describe(&self) -> String {
        format!(
            "{} Hz, {} solver iterations of {} PGS iterations, {} collision shapes, contact \
             prediction {} m, contact recycling {}",
            self.physics_hz,
            self.solver_iterations,
            self.pgs_iterations,
            self.collision,
            self.contact_prediction_m,
            if self.contact_recycling { "on" } else { "off" }
        )
    }
}

/// What to check.
#[derive(Debug, Clone)]
pub struct FidelityOptions {
    /// The database.
    pub db: PathBuf,
    /// One run (None: every run).
    pub run: Option<i64>,
    /// Which robots.
    pub sample: Sample,
    /// The reference.
    pub reference: Reference,
    /// How many robots of the sample (evenly spread over it) are also simulated under the
    /// setting twice as fine as the reference (0: none).
    pub reference_error_robots: usize,
    /// Threads (the result does not depend on their number).
    pub threads: usize,
}

/// One robot simulated again.
///
/// Serializes as an entry of the `robots` of `coevo fidelity --json`: its fields in order, with
/// [`RobotCheck::difference`] as `difference` after `reference_nudged_fitness`.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotCheck {
    /// Its run.
    pub run: i64,
    /// Its id.
    pub id: u64,
    /// The generation it was born in.
    pub generation: u32,
    /// The stored post-learning fitness.
    pub stored_fitness: f64,
    /// The fitness under the run's own physics (equal to the stored one, bit for bit, when
    /// this build reproduces the database).
    pub replayed_fitness: f64,
    /// The fitness under the run's own physics, the robot moved [`NUDGE_M`] at spawn.
    pub nudged_fitness: f64,
    /// The fitness under the reference.
    pub reference_fitness: f64,
    /// The fitness under the setting twice as fine as the reference, when simulated.
    pub finer_fitness: Option<f64>,
    /// With the finer one: the fitness under the reference, the robot moved [`NUDGE_M`] at
    /// spawn (the chaos floor at the reference, which its own error cannot go below).
    pub reference_nudged_fitness: Option<f64>,
    /// The displacement under the run's own physics (m).
    pub stored_displacement: f64,
    /// The displacement under the reference (m).
    pub reference_displacement: f64,
    /// The reference's episode was invalid (the body flew off, a NaN).
    pub reference_invalid: bool,
}

impl RobotCheck {
    /// The run's own physics reproduced the stored fitness bit for bit.
    pub fn reproduced(&self) -> bool {
        self.replayed_fitness.to_bits() == self.stored_fitness.to_bits()
    }

    /// Reference minus stored fitness: the setting's error for this robot (m).
    pub fn difference(&self) -> f64 {
        self.reference_fitness - self.stored_fitness
    }
}

/// The JSON shape of a [`RobotCheck`]: its fields with the computed difference among them.
#[derive(Serialize)]
struct RobotCheckWire {
    run: i64,
    id: u64,
    generation: u32,
    stored_fitness: f64,
    replayed_fitness: f64,
    nudged_fitness: f64,
    reference_fitness: f64,
    finer_fitness: Option<f64>,
    reference_nudged_fitness: Option<f64>,
    difference: f64,
    stored_displacement: f64,
    reference_displacement: f64,
    reference_invalid: bool,
}

impl Serialize for RobotCheck {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        RobotCheckWire {
            run: self.run,
            id: self.id,
            generation: self.generation,
            stored_fitness: self.stored_fitness,
            replayed_fitness: self.replayed_fitness,
            nudged_fitness: self.nudged_fitness,
            reference_fitness: self.reference_fitness,
            finer_fitness: self.finer_fitness,
            reference_nudged_fitness: self.reference_nudged_fitness,
            difference: self.difference(),
            stored_displacement: self.stored_displacement,
            reference_displacement: self.reference_displacement,
            reference_invalid: self.reference_invalid,
        }
        .serialize(s)
    }
}

/// A sample's figures, all in fitness units (m).
///
/// Serializes as the `summary` of `coevo fidelity --json`: its fields in order, a figure with
/// no robots (NaN) as `null`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Robots checked.
    pub robots: usize,
    /// Median of |reference - stored|.
    #[serde(serialize_with = "finite_or_null")]
    pub median_abs_difference: f64,
    /// 90th percentile of |reference - stored|.
    #[serde(serialize_with = "finite_or_null")]
    pub p90_abs_difference: f64,
    /// Median of reference - stored (a bias of the setting, when far from 0).
    #[serde(serialize_with = "finite_or_null")]
    pub median_difference: f64,
    /// Spearman's rank correlation between stored and reference fitness.
    #[serde(serialize_with = "finite_or_null")]
    pub spearman: f64,
    /// Median of |nudged - stored|: the chaos floor.
    #[serde(serialize_with = "finite_or_null")]
    pub chaos_floor_median: f64,
    /// 90th percentile of |nudged - stored|.
    #[serde(serialize_with = "finite_or_null")]
    pub chaos_floor_p90: f64,
    /// Robots also simulated twice as finely as the reference.
    pub reference_error_robots: usize,
    /// Median of |finer - reference| over those: the reference's own error.
    #[serde(serialize_with = "finite_or_null")]
    pub reference_error_median: f64,
    /// 90th percentile of |finer - reference|.
    #[serde(serialize_with = "finite_or_null")]
    pub reference_error_p90: f64,
    /// Median of |reference nudged - reference| over the same robots: the chaos floor at the
    /// reference.
    #[serde(serialize_with = "finite_or_null")]
    pub reference_chaos_median: f64,
    /// Robots whose stored fitness this build did not reproduce.
    pub unreproduced: usize,
}

impl Summary {
    /// The figures of `checks` (NaN where a figure has no robots).
    pub fn of(checks: &[RobotCheck]) -> Summary {
        let abs: Vec<f64> = checks.iter().map(|c| c.difference().abs()).collect();
        let signed: Vec<f64> = checks.iter().map(RobotCheck::difference).collect();
        let chaos: Vec<f64> = checks
            .iter()
            .map(|c| (c.nudged_fitness - c.replayed_fitness).abs())
            .collect();
        let finer: Vec<f64> = checks
            .iter()
            .filter_map(|c| c.finer_fitness.map(|f| (f - c.reference_fitness).abs()))
            .collect();
        let reference_chaos: Vec<f64> = checks
            .iter()
            .filter_map(|c| {
                c.reference_nudged_fitness
                    .map(|f| (f - c.reference_fitness).abs())
            })
            .collect();
        let stored: Vec<f64> = checks.iter().map(|c| c.stored_fitness).collect();
        let reference: Vec<f64> = checks.iter().map(|c| c.reference_fitness).collect();
        let nan = |x: Option<f64>| x.unwrap_or(f64::NAN);
        Summary {
            robots: checks.len(),
            median_abs_difference: nan(median(&abs)),
            p90_abs_difference: nan(quantile(&abs, 0.9)),
            median_difference: nan(median(&signed)),
            spearman: nan(spearman(&stored, &reference)),
            chaos_floor_median: nan(median(&chaos)),
            chaos_floor_p90: nan(quantile(&chaos, 0.9)),
            reference_error_robots: finer.len(),
            reference_error_median: nan(median(&finer)),
            reference_error_p90: nan(quantile(&finer, 0.9)),
            reference_chaos_median: nan(median(&reference_chaos)),
            unreproduced: checks.iter().filter(|c| !c.reproduced()).count(),
        }
    }

    /// The figures in one paragraph.
    pub fn describe(&self) -> String {
        let n = |x: f64| {
            if x.is_finite() {
                format!("{x:.4}")
            } else {
                "n/a".into()
            }
        };
        format!(
            "{} robots: |reference - stored| median {} m, 90th percentile {} m (median signed \
             difference {} m); Spearman {}; chaos floor (1 µm nudge) median {} m, 90th \
             percentile {} m; the reference's own error (against twice its rate and iterations, \
             {} robots) median {} m, 90th percentile {} m, next to its chaos floor (the same \
             robots nudged 1 µm under the reference) median {} m.",
            self.robots,
            n(self.median_abs_difference),
            n(self.p90_abs_difference),
            n(self.median_difference),
            n(self.spearman),
            n(self.chaos_floor_median),
            n(self.chaos_floor_p90),
            self.reference_error_robots,
            n(self.reference_error_median),
            n(self.reference_error_p90),
            n(self.reference_chaos_median),
        )
    }
}

/// One robot to check: its run, the stored individual, the run's configuration, the
/// reference's, and the finer one when its reference error is to be measured.
#[derive(Debug, Clone)]
pub struct Work {
    /// The run.
    pub run: i64,
    /// The individual.
    pub individual: Individual,
    /// The run's configuration.
    pub config: EvalConfig,
    /// The run's configuration under the reference.
    pub reference: EvalConfig,
    /// The run's configuration twice as fine as the reference, for this robot.
    pub finer: Option<EvalConfig>,
}

/// Simulates one robot of [`Work`]. A mismatch with the stored fitness is not an error here:
/// [`RobotCheck::reproduced`] says.
pub fn check(work: &Work) -> Result<RobotCheck, FidelityError> {
    let ind = &work.individual;
    let body = |e: coevo_common::genotype::brain::LayoutError| FidelityError::Body {
        run: work.run,
        id: ind.id,
        message: e.to_string(),
    };
    let tree = &ind.result.tree;
    let weights = &ind.result.learned_weights;
    let replayed = resimulate(tree, weights, &work.config, Probe::default()).map_err(body)?;
    let nudged =
        resimulate_displaced(tree, weights, &work.config, [NUDGE_M, 0.0, 0.0]).map_err(body)?;
    let reference = resimulate(tree, weights, &work.reference, Probe::default()).map_err(body)?;
    let (finer, reference_nudged) = match &work.finer {
        Some(c) => (
            Some(
                resimulate(tree, weights, c, Probe::default())
                    .map_err(body)?
                    .fitness,
            ),
            Some(
                resimulate_displaced(tree, weights, &work.reference, [NUDGE_M, 0.0, 0.0])
                    .map_err(body)?
                    .fitness,
            ),
        ),
        None => (None, None),
    };
    Ok(RobotCheck {
        run: work.run,
        id: ind.id,
        generation: ind.generation,
        stored_fitness: ind.result.post_fitness,
        replayed_fitness: replayed.fitness,
        nudged_fitness: nudged.fitness,
        reference_fitness: reference.fitness,
        finer_fitness: finer,
        reference_nudged_fitness: reference_nudged,
        stored_displacement: replayed.displacement,
        reference_displacement: reference.displacement,
        reference_invalid: reference.episode.as_ref().is_some_and(|e| e.invalid),
    })
}

/// Checks every robot of `work` on up to `threads` threads, in `work`'s order; each robot is
/// simulated alone, so the results do not depend on the number of threads.
pub fn check_all(work: &[Work], threads: usize) -> Vec<Result<RobotCheck, FidelityError>> {
    let threads = threads.clamp(1, work.len().max(1));
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, Result<RobotCheck, FidelityError>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(w) = work.get(i) else { break };
                        mine.push((i, check(w)));
                    }
                    mine
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a fidelity thread panicked"))
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

/// Marks which of `n` robots get the finer simulation: `m` of them, evenly spread.
pub fn spread(n: usize, m: usize) -> Vec<bool> {
    let mut chosen = vec![false; n];
    let m = m.min(n);
    for k in 0..m {
        chosen[k * n / m] = true;
    }
    chosen
}

/// The robots of `sample` of one run (valid, with hinges), best first, ties by id.
pub fn sample_of(
    store: &Store,
    record: &RunRecord,
    sample: Sample,
) -> Result<Vec<Individual>, FidelityError> {
    let rows = store.report_rows(record.run_id)?;
    let eligible = |r: &coevo_store::ReportRow| !r.failed && !r.invalid && r.measures.h > 0;
    let mut ids: Vec<(f64, u64)> = match sample {
        Sample::Final => {
            let populations = store.populations(record.run_id)?;
            let Some((_, last)) = populations.last() else {
                return Ok(Vec::new());
            };
            rows.iter()
                .filter(|r| eligible(r) && last.contains(&r.id))
                .map(|r| (r.post_fitness, r.id))
                .collect()
        }
        Sample::Top(_) => rows
            .iter()
            .filter(|r| eligible(r))
            .map(|r| (r.post_fitness, r.id))
            .collect(),
    };
    ids.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    if let Sample::Top(n) = sample {
        ids.truncate(n);
    }
    let order: Vec<u64> = ids.iter().map(|(_, id)| *id).collect();
    let mut inds = store.individuals(record.run_id, &order)?;
    inds.sort_by_key(|i| order.iter().position(|&x| x == i.id));
    Ok(inds)
}

/// The result of `coevo fidelity`.
///
/// Serializes as the JSON of `coevo fidelity --json`: `reference`, `finer` (the setting twice
/// as fine, [`Reference::finer`]), `sample` ([`Sample::label`]), `nudge_m` ([`NUDGE_M`]),
/// `summary` and `robots`. Displays as the table of `coevo fidelity`: a row per robot, then
/// the sample, the settings and the summary in words.
#[derive(Debug, Clone)]
pub struct FidelityReport {
    /// The reference.
    pub reference: Reference,
    /// The sample.
    pub sample: Sample,
    /// Every robot checked, run by run, best first.
    pub robots: Vec<RobotCheck>,
    /// The sample's figures.
    pub summary: Summary,
}

/// The JSON shape of a [`FidelityReport`]: with the finer setting, the sample's label and the
/// nudge spelled out.
#[derive(Serialize)]
struct FidelityReportWire<'a> {
    reference: &'a Reference,
    finer: Reference,
    sample: String,
    nudge_m: f64,
    summary: &'a Summary,
    robots: &'a [RobotCheck],
}

impl Serialize for FidelityReport {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        FidelityReportWire {
            reference: &self.reference,
            finer: self.reference.finer(),
            sample: self.sample.label(),
            nudge_m: NUDGE_M,
            summary: &self.summary,
            robots: &self.robots,
        }
        .serialize(s)
    }
}

impl fmt::Display for FidelityReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:>4} {:>6} {:>4}  {:>9} {:>9} {:>9} {:>9} {:>9}  {:>7} {:>7}",
            "run",
            "id",
            "gen",
            "stored",
            "nudged",
            "reference",
            "finer",
            "ref-stor",
            "disp",
            "ref disp"
        )?;
        for r in &self.robots {
            let finer = r
                .finer_fitness
                .map_or_else(|| "-".to_string(), |x| format!("{x:.4}"));
            writeln!(
                f,
                "{:>4} {:>6} {:>4}  {:>9.4} {:>9.4} {:>9.4} {:>9} {:>+9.4}  {:>7.3} {:>7.3}",
                r.run,
                r.id,
                r.generation,
                r.stored_fitness,
                r.nudged_fitness,
                r.reference_fitness,
                finer,
                r.difference(),
                r.stored_displacement,
                r.reference_displacement,
            )?;
        }
        let finer = self.reference.finer();
        writeln!(
            f,
            "sample: {}; reference: {}; finer: {} Hz, {} solver iterations\n{}\nevery stored \
             fitness reproduced bit for bit under the run's own physics",
            self.sample.label(),
            self.reference.describe(),
            finer.physics_hz,
            finer.solver_iterations,
            self.summary.describe()
        )
    }
}

/// Runs the check.
pub fn run(options: &FidelityOptions) -> Result<FidelityReport, FidelityError> {
    let store = Store::open_read_only(&options.db)?;
    let runs = store.runs()?;
    let runs: Vec<_> = match options.run {
        Some(r) => vec![
            runs.into_iter()
                .find(|x| x.run_id == r)
                .ok_or(FidelityError::NoRun(r))?,
        ],
        None => runs,
    };
    let mut work = Vec::new();
    for record in &runs {
        let config = record.config.eval();
        let reference = options.reference.apply(&config)?;
        // The finer setting only where it is simulated (its rate or iterations may be beyond
        // the configuration's limits for a fine reference).
        let finer = if options.reference_error_robots > 0 {
            Some(options.reference.finer().apply(&config)?)
        } else {
            None
        };
        for ind in sample_of(&store, record, options.sample)? {
            work.push(Work {
                run: record.run_id,
                individual: ind,
                config: config.clone(),
                reference: reference.clone(),
                finer: finer.clone(),
            });
        }
    }
    if work.is_empty() {
        return Err(FidelityError::Empty {
            sample: options.sample.label(),
            runs: runs.len(),
        });
    }
    let chosen = spread(work.len(), options.reference_error_robots);
    for (w, chosen) in work.iter_mut().zip(chosen) {
        if !chosen {
            w.finer = None;
        }
    }
    let mut robots = Vec::with_capacity(work.len());
    for result in check_all(&work, options.threads) {
        let c = result?;
        if !c.reproduced() {
            return Err(FidelityError::Mismatch {
                run: c.run,
                id: c.id,
                stored: c.stored_fitness,
                replayed: c.replayed_fitness,
            });
        }
        robots.push(c);
    }
    Ok(FidelityReport {
        reference: options.reference,
        sample: options.sample,
        summary: Summary::of(&robots),
        robots,
    })
}

/// What the Fidelity section checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FidelityPlan {
    /// Which robots: each run's final population, or each condition's N best.
    pub sample: Sample,
    /// With [`Sample::Final`]: the final populations of the first N evolving-body runs of each
    /// condition (0: every run). A reference simulation costs about 100 of the study's, so
    /// checking every run of the paper's design would cost a tenth of the study itself.
    pub runs_per_condition: usize,
    /// The reference.
    pub reference: Reference,
    /// Robots (evenly spread over the checked ones) also simulated twice as finely as the
    /// reference: its own error.
    pub reference_error_robots: usize,
}

impl Default for FidelityPlan {
    fn default() -> FidelityPlan {
        FidelityPlan {
            sample: Sample::Final,
            runs_per_condition: 1,
            reference: Reference::default(),
            reference_error_robots: 10,
        }
    }
}

impl FidelityPlan {
    /// The sample in words, for captions.
    pub fn describe_sample(&self) -> String {
        match self.sample {
            Sample::Final if self.runs_per_condition == 0 => {
                "every robot (valid, with hinges) of the final population of every evolving-body \
                 run"
                .into()
            }
            Sample::Final => format!(
                "every robot (valid, with hinges) of the final population of the first {} \
                 evolving-body run(s) of each condition",
                self.runs_per_condition
            ),
            Sample::Top(n) => format!(
                "the {n} best robots (valid, with hinges) of each condition over all generations"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reference_that_the_control_rate_does_not_divide_is_refused() {
        let config = coevo_experiment::config::Preset::Quick.config().eval();
        let mut setting = Reference::default();
        let fine = setting.apply(&config).unwrap();
        assert_eq!(fine.physics.physics_hz, 480);
        assert_eq!(fine.physics.solver_iterations, 8);
        assert_eq!(fine.physics.collision_shapes, CollisionShapes::Full);
        assert!(!fine.physics.contact_recycling);
        // The model stays the run's.
        assert_eq!(fine.physics.servo_kp, config.physics.servo_kp);
        assert_eq!(fine.physics.armature, config.physics.armature);
        let finer = setting.finer();
        assert_eq!((finer.physics_hz, finer.solver_iterations), (960, 16));
        setting.physics_hz = 241;
        let e = setting.apply(&config).unwrap_err().to_string();
        assert!(e.contains("control_hz"), "{e}");
    }

    fn robot(stored: f64, reference: f64, nudged: f64, finer: Option<f64>) -> RobotCheck {
        RobotCheck {
            run: 1,
            id: 2,
            generation: 0,
            stored_fitness: stored,
            replayed_fitness: stored,
            nudged_fitness: nudged,
            reference_fitness: reference,
            finer_fitness: finer,
            reference_nudged_fitness: finer.map(|f| f + 0.001),
            stored_displacement: 1.0,
            reference_displacement: 1.1,
            reference_invalid: false,
        }
    }

    #[test]
    fn the_summary_is_in_fitness_units() {
        // Differences 0.1, -0.2, 0.3, 0.0: |d| sorted 0, 0.1, 0.2, 0.3.
        let checks = vec![
            robot(0.5, 0.6, 0.5, Some(0.61)),
            robot(0.4, 0.2, 0.41, None),
            robot(0.1, 0.4, 0.1, None),
            robot(0.3, 0.3, 0.33, Some(0.28)),
        ];
        let s = Summary::of(&checks);
        assert_eq!(s.robots, 4);
        assert!((s.median_abs_difference - 0.15).abs() < 1e-12, "{s:?}");
        // Type-7 quantile: 0.2 + 0.7 * (0.3 - 0.2).
        assert!((s.p90_abs_difference - 0.27).abs() < 1e-12, "{s:?}");
        assert!((s.median_difference - 0.05).abs() < 1e-12, "{s:?}");
        // Ranks of stored 4 3 1 2, of reference 4 1 3 2: d^2 = 0 4 4 0, rho = 1 - 6*8/60.
        assert!((s.spearman - 0.2).abs() < 1e-12, "{s:?}");
        // Chaos |nudged - stored|: 0, 0.01, 0, 0.03: median 0.005.
        assert!((s.chaos_floor_median - 0.005).abs() < 1e-12, "{s:?}");
        assert_eq!(s.reference_error_robots, 2);
        assert!((s.reference_error_median - 0.015).abs() < 1e-12, "{s:?}");
        // The nudged reference is finer + 0.001: |0.611 - 0.6| and |0.281 - 0.3|, median 0.015.
        assert!((s.reference_chaos_median - 0.015).abs() < 1e-12, "{s:?}");
        assert_eq!(s.unreproduced, 0);
        let mut bad = checks.clone();
        bad[0].replayed_fitness = f64::from_bits(0.5f64.to_bits() + 1);
        assert_eq!(Summary::of(&bad).unreproduced, 1);
        assert!(!bad[0].reproduced() && bad[1].reproduced());
        // An empty sample has no figures, and says so in JSON as null.
        let empty = Summary::of(&[]);
        assert!(empty.median_abs_difference.is_nan());
        let json = serde_json::to_value(empty).unwrap();
        assert_eq!(json["spearman"], serde_json::Value::Null);
        assert_eq!(json["robots"], 0);
    }

    fn keys(v: &serde_json::Value) -> Vec<&str> {
        v.as_object()
            .expect("an object")
            .keys()
            .map(String::as_str)
            .collect()
    }

    #[test]
    fn the_report_serializes_in_the_json_order_and_displays_as_a_table() {
        let robots = vec![
            robot(0.5, 0.6, 0.5, Some(0.61)),
            robot(0.4, 0.2, 0.41, None),
        ];
        let report = FidelityReport {
            reference: Reference::default(),
            sample: Sample::Top(3),
            summary: Summary::of(&robots),
            robots,
        };
        let json = serde_json::to_value(&report).unwrap();
        assert_eq!(
            keys(&json),
            [
                "reference",
                "finer",
                "sample",
                "nudge_m",
                "summary",
                "robots"
            ]
        );
        let setting = [
            "physics_hz",
            "solver_iterations",
            "pgs_iterations",
            "collision_shapes",
            "contact_prediction_m",
            "contact_recycling",
        ];
        assert_eq!(keys(&json["reference"]), setting);
        assert_eq!(keys(&json["finer"]), setting);
        assert_eq!(json["reference"]["collision_shapes"], "full");
        assert_eq!(json["finer"]["physics_hz"], 960);
        assert_eq!(json["sample"], "top 3");
        assert_eq!(json["nudge_m"], NUDGE_M);
        assert_eq!(
            keys(&json["summary"]),
            [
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
                "unreproduced",
            ]
        );
        // Each figure is written as its value, or as null when it is NaN.
        for (k, v) in json["summary"].as_object().unwrap() {
            let x = report_figure(&report.summary, k);
            assert_eq!(v.is_null(), x.is_nan(), "{k}");
            assert!(v.is_null() || v.as_f64() == Some(x), "{k}");
        }
        assert_eq!(
            keys(&json["robots"][0]),
            [
                "run",
                "id",
                "generation",
                "stored_fitness",
                "replayed_fitness",
                "nudged_fitness",
                "reference_fitness",
                "finer_fitness",
                "reference_nudged_fitness",
                "difference",
                "stored_displacement",
                "reference_displacement",
                "reference_invalid",
            ]
        );
        assert_eq!(json["robots"][0]["difference"], 0.6 - 0.5);
        assert_eq!(json["robots"][0]["finer_fitness"], 0.61);
        assert_eq!(json["robots"][1]["finer_fitness"], serde_json::Value::Null);
        assert_eq!(json["robots"][1]["reference_invalid"], false);

        let text = report.to_string();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 1 + 2 + 3, "{text}");
        assert!(lines[0].starts_with(" run     id  gen"), "{text}");
        assert!(
            lines[1].contains("0.6100") && lines[1].contains("+0.1000"),
            "{text}"
        );
        assert!(
            lines[2].contains("        -") && lines[2].contains("-0.2000"),
            "{text}"
        );
        assert!(
            lines[3].starts_with("sample: top 3; reference: 480 Hz"),
            "{text}"
        );
        assert!(
            lines[3].ends_with("finer: 960 Hz, 16 solver iterations"),
            "{text}"
        );
        assert_eq!(lines[4], report.summary.describe());
        assert!(text.ends_with("under the run's own physics\n"), "{text}");
    }

    /// A summary's figure by its JSON name.
    fn report_figure(s: &Summary, key: &str) -> f64 {
        match key {
            "robots" => s.robots as f64,
            "median_abs_difference" => s.median_abs_difference,
            "p90_abs_difference" => s.p90_abs_difference,
            "median_difference" => s.median_difference,
            "spearman" => s.spearman,
            "chaos_floor_median" => s.chaos_floor_median,
            "chaos_floor_p90" => s.chaos_floor_p90,
            "reference_error_robots" => s.reference_error_robots as f64,
            "reference_error_median" => s.reference_error_median,
            "reference_error_p90" => s.reference_error_p90,
            "reference_chaos_median" => s.reference_chaos_median,
            "unreproduced" => s.unreproduced as f64,
            other => panic!("no figure {other}"),
        }
    }

    #[test]
    fn the_finer_robots_are_spread_over_the_sample() {
        assert_eq!(spread(5, 0), vec![false; 5]);
        assert_eq!(spread(4, 2), vec![true, false, true, false]);
        assert_eq!(spread(3, 10), vec![true; 3]);
        assert_eq!(spread(10, 3).iter().filter(|&&c| c).count(), 3);
    }
}
