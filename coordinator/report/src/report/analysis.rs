//! The numbers of the report (docs/science.md section 8) as tables: efficacy with its comparisons,
//! efficiency, learning delta and morphological intelligence, diversity, the compute spent,
//! the settings, the per-generation series behind every figure, the PCA and the best robots.
//! Every aggregate is over runs: each run contributes one value (its population's mean, or
//! its final value), and the interval is +-1.96 standard errors over runs.

use super::study::{
    Condition, GenerationPoint, RunSeries, TRAITS, control_of, query_label, system_label,
};
use super::table::{Cell, Table};
use crate::stats::{Summary, mann_whitney, median, pca, summary, welch};
use coevo_common::develop::QueryMechanism;
use coevo_common::evolve::{BodyMode, System};
use std::collections::BTreeMap;

/// One run's values of a quantity per generation.
pub type RunValues = Vec<(u32, f64)>;

/// What the tables were computed with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// An absolute efficiency threshold (None: 75% of the best condition's final best,
    /// averaged over its runs).
    pub efficiency_threshold: Option<f64>,
    /// How many best robots per condition.
    pub best: usize,
    /// What the Fidelity section checks (None: leave it out).
    pub fidelity: Option<crate::fidelity::FidelityPlan>,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            efficiency_threshold: None,
            best: 10,
            fidelity: Some(crate::fidelity::FidelityPlan::default()),
        }
    }
}

/// The evolving-body runs of a condition.
pub fn runs_of(runs: &[RunSeries], c: Condition) -> Vec<&RunSeries> {
    runs.iter()
        .filter(|r| r.condition == c && r.body == BodyMode::Evolving)
        .collect()
}

/// The frozen-body runs of a condition.
pub fn controls_of(runs: &[RunSeries], c: Condition) -> Vec<&RunSeries> {
    runs.iter()
        .filter(|r| r.condition == c && r.body == BodyMode::Frozen)
        .collect()
}

/// The conditions with at least one evolving-body run, in report order.
pub fn present(runs: &[RunSeries]) -> Vec<Condition> {
    Condition::ALL
        .into_iter()
        .filter(|c| !runs_of(runs, *c).is_empty())
        .collect()
}

/// A per-generation series over runs: for each generation that any run reached, the summary
/// of the runs' values.
pub fn over_runs(series: &[Vec<(u32, f64)>]) -> Vec<(u32, Summary)> {
    let mut by_gen: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
    for s in series {
        for &(g, v) in s {
            by_gen.entry(g).or_default().push(v);
        }
    }
    by_gen.into_iter().map(|(g, v)| (g, summary(&v))).collect()
}

/// A run's series of one quantity.
pub fn run_series(run: &RunSeries, f: impl Fn(&GenerationPoint) -> f64) -> Vec<(u32, f64)> {
    run.generations
        .iter()
        .map(|g| (g.generation, f(g)))
        .collect()
}

/// A run's morphological intelligence per generation: its mean learning delta minus its
/// frozen-body control's (generations both completed). None without a control.
pub fn morphological_intelligence(runs: &[RunSeries], run: &RunSeries) -> Option<Vec<(u32, f64)>> {
    let control = control_of(runs, run)?;
    Some(
        run.generations
            .iter()
            .filter_map(|g| {
                let c = control
                    .generations
                    .iter()
                    .find(|cg| cg.generation == g.generation)?;
                Some((g.generation, g.learning_delta - c.learning_delta))
            })
            .collect(),
    )
}

/// The efficiency threshold: the given one, or 75% of the highest final-generation *best*
/// fitness among the conditions, the best averaged over each condition's runs (evolving
/// bodies; the controls are not conditions of the study). Efficiency is about finding the
/// best solution, and a threshold tied to the final *mean* was passed by generation 0's best
/// robot at small scale (docs/science.md section 8). NaN when there is no run.
pub fn threshold(runs: &[RunSeries], options: &Options) -> f64 {
    options.efficiency_threshold.unwrap_or_else(|| {
        let best = present(runs)
            .into_iter()
            .map(|c| {
                runs_of(runs, c)
                    .iter()
                    .filter_map(|r| r.final_best())
                    .collect::<Vec<f64>>()
            })
            .filter(|v| !v.is_empty())
            .map(|v| summary(&v).mean)
            .fold(f64::NEG_INFINITY, f64::max);
        if best.is_finite() {
            0.75 * best
        } else {
            f64::NAN
        }
    })
}

/// The final-generation mean fitness of each run.
pub fn final_means(runs: &[&RunSeries]) -> Vec<f64> {
    runs.iter().filter_map(|r| r.final_mean()).collect()
}

/// The mean of a sample as a cell (no value for an empty sample).
fn mean(x: &[f64]) -> Cell {
    if x.is_empty() {
        Cell::Missing
    } else {
        summary(x).mean.into()
    }
}

fn summary_cells(s: &Summary) -> Vec<Cell> {
    if s.n == 0 {
        return vec![Cell::Missing; 4];
    }
    vec![
        s.mean.into(),
        s.sd.into(),
        s.ci_low.into(),
        s.ci_high.into(),
    ]
}

/// Efficacy per condition.
pub fn efficacy(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "efficacy",
        "Efficacy",
        "Efficacy: the mean post-learning fitness (m) of each run's final generation, averaged \
         over runs, with its 95% interval (+-1.96 SE over runs).",
        &[
            "condition",
            "runs",
            "complete_runs",
            "mean",
            "sd",
            "ci_low",
            "ci_high",
        ],
    );
    for c in Condition::ALL {
        let rs = runs_of(runs, c);
        let s = summary(&final_means(&rs));
        let mut row: Vec<Cell> = vec![
            c.label().into(),
            rs.len().into(),
            rs.iter().filter(|r| r.complete()).count().into(),
        ];
        row.extend(summary_cells(&s));
        t.push(row);
    }
    t
}

/// The comparisons of efficacy: BFS vs random within each system, Lamarckian vs Darwinian
/// within each query mechanism.
pub fn comparisons(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "efficacy_tests",
        "Efficacy comparisons",
        "Comparisons of final-generation mean fitness between conditions (one value per run): \
         Welch's t-test with Cohen's d, and the Mann-Whitney U test (normal approximation with \
         tie and continuity corrections) with the rank-biserial correlation; two-sided p-values. \
         A comparison needs at least two runs on each side.",
        &[
            "comparison",
            "n_a",
            "n_b",
            "mean_a",
            "mean_b",
            "welch_t",
            "welch_p",
            "cohen_d",
            "mann_whitney_u",
            "mann_whitney_p",
            "rank_biserial",
            "note",
        ],
    );
    let pairs = [
        (Condition::ALL[0], Condition::ALL[2]),
        (Condition::ALL[1], Condition::ALL[3]),
        (Condition::ALL[0], Condition::ALL[1]),
        (Condition::ALL[2], Condition::ALL[3]),
    ];
    for (a, b) in pairs {
        let (xa, xb) = (
            final_means(&runs_of(runs, a)),
            final_means(&runs_of(runs, b)),
        );
        let name = format!("{} vs {}", a.label(), b.label());
        let mut row: Vec<Cell> = vec![name.into(), xa.len().into(), xb.len().into()];
        row.push(mean(&xa));
        row.push(mean(&xb));
        if xa.len() >= 2 && xb.len() >= 2 {
            let w = welch(&xa, &xb);
            let u = mann_whitney(&xa, &xb);
            row.extend([
                w.statistic.into(),
                w.p.into(),
                w.effect.into(),
                u.statistic.into(),
                u.p.into(),
                u.effect.into(),
                Cell::Missing,
            ]);
        } else {
            row.extend(vec![Cell::Missing; 6]);
            row.push(
                if xa.is_empty() || xb.is_empty() {
                    "a condition has no runs"
                } else {
                    "fewer than two runs on a side"
                }
                .into(),
            );
        }
        t.push(row);
    }
    t
}

/// Efficiency per condition.
pub fn efficiency(runs: &[RunSeries], threshold: f64) -> Table {
    let mut t = Table::new(
        "efficiency",
        "Efficiency",
        "Efficiency: the evaluations (simulations, learning trials included) until the \
         population's best post-learning fitness first reaches the threshold; mean and median \
         over the runs that reached it, and how many did.",
        &[
            "condition",
            "threshold",
            "runs",
            "reached",
            "mean_evaluations",
            "sd",
            "ci_low",
            "ci_high",
            "median_evaluations",
        ],
    );
    for c in Condition::ALL {
        let rs = runs_of(runs, c);
        let reached: Vec<f64> = rs
            .iter()
            .filter_map(|r| r.evaluations_to(threshold))
            .map(|e| e as f64)
            .collect();
        let mut row: Vec<Cell> = vec![
            c.label().into(),
            threshold.into(),
            rs.len().into(),
            reached.len().into(),
        ];
        row.extend(summary_cells(&summary(&reached)));
        row.push(median(&reached).into());
        t.push(row);
    }
    t
}

/// Learning delta and morphological intelligence per condition (final generation).
pub fn morphological_intelligence_table(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "morphological_intelligence",
        "Learning delta and morphological intelligence",
        "Final-generation mean learning delta (post- minus pre-learning fitness, m) of the \
         evolving-body runs and of their frozen-body controls, and the morphological \
         intelligence (their difference, run by run: same condition and seed); means over \
         runs with 95% intervals.",
        &[
            "condition",
            "runs",
            "matched_controls",
            "learning_delta",
            "learning_delta_frozen",
            "mi_mean",
            "mi_sd",
            "mi_ci_low",
            "mi_ci_high",
            "note",
        ],
    );
    for c in Condition::ALL {
        let rs = runs_of(runs, c);
        let final_ld = |r: &&RunSeries| r.generations.last().map(|g| g.learning_delta);
        let ld: Vec<f64> = rs.iter().filter_map(final_ld).collect();
        let controls = controls_of(runs, c);
        let ld_frozen: Vec<f64> = controls.iter().filter_map(final_ld).collect();
        let mi: Vec<f64> = rs
            .iter()
            .filter_map(|r| morphological_intelligence(runs, r))
            .filter_map(|s| s.last().map(|p| p.1))
            .collect();
        let mut row: Vec<Cell> = vec![
            c.label().into(),
            rs.len().into(),
            mi.len().into(),
            mean(&ld),
            mean(&ld_frozen),
        ];
        row.extend(summary_cells(&summary(&mi)));
        row.push(
            if rs.is_empty() {
                "no evolving-body runs"
            } else if mi.is_empty() {
                "no frozen-body control runs"
            } else {
                ""
            }
            .into(),
        );
        t.push(row);
    }
    t
}

/// Final diversity per condition, and the distance of offspring to their fitter parent.
pub fn diversity(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "diversity",
        "Diversity",
        "Final-generation diversity: the mean tree-edit distance over all pairs of the \
         population (unit costs, empty faces as leaves), averaged over runs; and the mean \
         distance of every offspring to its fitter parent.",
        &[
            "condition",
            "runs",
            "diversity_mean",
            "sd",
            "ci_low",
            "ci_high",
            "offspring",
            "mean_distance_to_fitter_parent",
        ],
    );
    for c in Condition::ALL {
        let rs = runs_of(runs, c);
        let finals: Vec<f64> = rs
            .iter()
            .filter_map(|r| r.generations.last().map(|g| g.diversity))
            .collect();
        let d: Vec<f64> = rs
            .iter()
            .flat_map(|r| r.parent_distances.iter().map(|p| p.2 as f64))
            .collect();
        let mut row: Vec<Cell> = vec![c.label().into(), rs.len().into()];
        row.extend(summary_cells(&summary(&finals)));
        row.push(d.len().into());
        row.push(mean(&d));
        t.push(row);
    }
    t
}

/// The compute spent, per condition and body mode.
pub fn compute(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "compute",
        "Compute",
        "The compute spent: evaluated individuals, simulations (learning trials included), \
         simulated seconds (physics steps times the time step), and the CPU seconds of the \
         evaluations where they were recorded (on whichever machine ran them).",
        &[
            "condition",
            "body",
            "runs",
            "individuals",
            "failed",
            "simulations",
            "simulated_seconds",
            "physics_steps",
            "cpu_seconds",
            "cpu_recorded_individuals",
        ],
    );
    let mut total = [0.0f64; 7];
    for c in Condition::ALL {
        for body in [BodyMode::Evolving, BodyMode::Frozen] {
            let rs: Vec<&RunSeries> = runs
                .iter()
                .filter(|r| r.condition == c && r.body == body)
                .collect();
            if rs.is_empty() {
                continue;
            }
            let mut v = [0.0f64; 7];
            for r in &rs {
                let dt = 1.0 / f64::from(r.record.config.physics.physics_hz);
                for i in &r.individuals {
                    v[0] += 1.0;
                    v[1] += f64::from(u8::from(i.failed));
                    v[2] += i.simulations as f64;
                    v[3] += i.physics_steps as f64 * dt;
                    v[4] += i.physics_steps as f64;
                    if let Some(s) = i.cpu_seconds {
                        v[5] += s;
                        v[6] += 1.0;
                    }
                }
            }
            for k in 0..7 {
                total[k] += v[k];
            }
            t.push(compute_row(c.label(), body.name(), rs.len(), &v));
        }
    }
    t.push(compute_row("all".into(), "", runs.len(), &total));
    t
}

fn compute_row(label: String, body: &str, runs: usize, v: &[f64; 7]) -> Vec<Cell> {
    vec![
        label.into(),
        body.into(),
        runs.into(),
        (v[0] as u64).into(),
        (v[1] as u64).into(),
        (v[2] as u64).into(),
        v[3].into(),
        (v[4] as u64).into(),
        if v[6] > 0.0 {
            v[5].into()
        } else {
            Cell::Missing
        },
        (v[6] as u64).into(),
    ]
}

/// The study's settings: every configuration key with its value (or values, where runs
/// differ, as query, system, body and seed do).
pub fn settings(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "settings",
        "Settings",
        "The configuration of the study's runs (every key; physics and learning included). \
         Where runs differ, every value is listed.",
        &["key", "value"],
    );
    let mut values: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for r in runs {
        let Ok(v) = toml::Value::try_from(&r.record.config) else {
            continue;
        };
        let mut flat = Vec::new();
        flatten("", &v, &mut flat);
        for (k, v) in flat {
            let slot = values.entry(k.clone()).or_insert_with(|| {
                order.push(k.clone());
                Vec::new()
            });
            if !slot.contains(&v) {
                slot.push(v);
            }
        }
    }
    for k in order {
        let v = values[&k].join(", ");
        t.push(vec![k.into(), v.into()]);
    }
    t
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        toml::Value::String(s) => out.push((prefix.to_string(), s.clone())),
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

/// Every per-generation series behind the figures, in long form.
pub fn per_generation(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "per_generation",
        "Per-generation series",
        "Every per-generation series behind the figures: for each condition, body mode, \
         generation and quantity, the mean over runs and its 95% interval.",
        &[
            "condition",
            "body",
            "generation",
            "quantity",
            "runs",
            "mean",
            "ci_low",
            "ci_high",
        ],
    );
    for c in Condition::ALL {
        for body in [BodyMode::Evolving, BodyMode::Frozen] {
            let rs: Vec<&RunSeries> = runs
                .iter()
                .filter(|r| r.condition == c && r.body == body)
                .collect();
            if rs.is_empty() {
                continue;
            }
            let mut quantities: Vec<(String, Vec<RunValues>)> = vec![
                (
                    "mean_fitness".into(),
                    rs.iter()
                        .map(|r| run_series(r, |g| g.mean_fitness))
                        .collect(),
                ),
                (
                    "max_fitness".into(),
                    rs.iter()
                        .map(|r| run_series(r, |g| g.max_fitness))
                        .collect(),
                ),
                (
                    "learning_delta".into(),
                    rs.iter()
                        .map(|r| run_series(r, |g| g.learning_delta))
                        .collect(),
                ),
                (
                    "diversity".into(),
                    rs.iter().map(|r| run_series(r, |g| g.diversity)).collect(),
                ),
                (
                    "evaluations".into(),
                    rs.iter()
                        .map(|r| run_series(r, |g| g.evaluations as f64))
                        .collect(),
                ),
            ];
            if body == BodyMode::Evolving {
                let mi: Vec<Vec<(u32, f64)>> = rs
                    .iter()
                    .filter_map(|r| morphological_intelligence(runs, r))
                    .collect();
                if !mi.is_empty() {
                    quantities.push(("morphological_intelligence".into(), mi));
                }
            }
            for (k, name) in TRAITS.iter().enumerate() {
                quantities.push((
                    (*name).to_string(),
                    rs.iter().map(|r| run_series(r, |g| g.traits[k])).collect(),
                ));
            }
            for (name, series) in quantities {
                for (g, s) in over_runs(&series) {
                    t.push(vec![
                        c.label().into(),
                        body.name().into(),
                        u64::from(g).into(),
                        name.clone().into(),
                        s.n.into(),
                        s.mean.into(),
                        s.ci_low.into(),
                        s.ci_high.into(),
                    ]);
                }
            }
        }
    }
    t
}

/// The PCA of one query mechanism: every individual of its Lamarckian and Darwinian
/// evolving-body runs, with its system.
pub struct TraitPca {
    /// The query mechanism.
    pub query: QueryMechanism,
    /// The analysis.
    pub pca: crate::stats::Pca,
    /// The system of each row of `pca.scores`.
    pub systems: Vec<System>,
}

/// The PCA per query mechanism that has individuals (at least 3).
pub fn trait_pcas(runs: &[RunSeries]) -> Vec<TraitPca> {
    let mut out = Vec::new();
    for query in QueryMechanism::ALL {
        let mut rows = Vec::new();
        let mut systems = Vec::new();
        for r in runs
            .iter()
            .filter(|r| r.condition.query == query && r.body == BodyMode::Evolving)
        {
            for i in &r.individuals {
                rows.push(i.measures.traits().to_vec());
                systems.push(r.condition.system);
            }
        }
        if rows.len() >= 3 {
            out.push(TraitPca {
                query,
                pca: pca(&rows),
                systems,
            });
        }
    }
    out
}

/// The PCA loadings and explained variance.
pub fn pca_table(pcas: &[TraitPca]) -> Table {
    let mut t = Table::new(
        "pca",
        "PCA of the traits",
        "Principal components of the 8 standardised traits, per query mechanism (every \
         individual of its Lamarckian and Darwinian evolving-body runs): each trait's loading \
         on the first two components, and the share of variance each explains.",
        &["query", "individuals", "trait", "pc1", "pc2"],
    );
    for p in pcas {
        let n = p.systems.len();
        for (j, name) in TRAITS.iter().enumerate() {
            t.push(vec![
                query_label(p.query).into(),
                n.into(),
                (*name).into(),
                p.pca.loadings[0][j].into(),
                p.pca.loadings[1][j].into(),
            ]);
        }
        t.push(vec![
            query_label(p.query).into(),
            n.into(),
            "explained_variance".into(),
            p.pca.explained[0].into(),
            p.pca.explained[1].into(),
        ]);
    }
    t
}

/// A robot among the best of its condition.
#[derive(Debug, Clone)]
pub struct BestRobot {
    /// Its run.
    pub run: i64,
    /// The individual.
    pub row: coevo_store::ReportRow,
}

/// The `n` best individuals (post-learning fitness, ties by run then id) of a condition's
/// evolving-body runs; failed evaluations excluded.
pub fn best_robots(runs: &[RunSeries], c: Condition, n: usize) -> Vec<BestRobot> {
    let mut all: Vec<BestRobot> = runs_of(runs, c)
        .into_iter()
        .flat_map(|r| {
            r.individuals
                .iter()
                .filter(|i| !i.failed && i.post_fitness.is_finite())
                .map(|i| BestRobot {
                    run: r.record.run_id,
                    row: i.clone(),
                })
        })
        .collect();
    all.sort_by(|a, b| {
        b.row
            .post_fitness
            .total_cmp(&a.row.post_fitness)
            .then(a.run.cmp(&b.run))
            .then(a.row.id.cmp(&b.row.id))
    });
    all.truncate(n);
    all
}

/// The best robots of every condition as a table.
pub fn best_table(runs: &[RunSeries], n: usize) -> Table {
    let mut t = Table::new(
        "best_robots",
        "Best robots",
        "The best robots of each condition by post-learning fitness (m), over all its runs.",
        &[
            "condition",
            "rank",
            "run",
            "id",
            "generation",
            "post_fitness",
            "pre_fitness",
            "modules",
            "hinges",
            "bricks",
        ],
    );
    for c in Condition::ALL {
        for (k, b) in best_robots(runs, c, n).iter().enumerate() {
            t.push(vec![
                c.label().into(),
                (k + 1).into(),
                (b.run as u64).into(),
                b.row.id.into(),
                u64::from(b.row.generation).into(),
                b.row.post_fitness.into(),
                b.row.pre_fitness.into(),
                b.row.measures.m.into(),
                b.row.measures.h.into(),
                b.row.measures.b.into(),
            ]);
        }
    }
    t
}

/// The runs of the study and how far each got.
pub fn runs_table(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "runs",
        "Runs",
        "Every run of the database: its condition, body mode, repetition and seed, and the \
         generations it completed.",
        &[
            "run",
            "query",
            "system",
            "body",
            "repetition",
            "seed",
            "generations_completed",
            "generations_configured",
            "individuals",
        ],
    );
    for r in runs {
        t.push(vec![
            (r.record.run_id as u64).into(),
            query_label(r.condition.query).into(),
            system_label(r.condition.system).into(),
            r.body.name().into(),
            u64::from(r.record.repetition).into(),
            r.record.config.seed.into(),
            r.generations.len().into(),
            r.record.config.generations.into(),
            r.individuals.len().into(),
        ]);
    }
    t
}

/// Each offspring's tree-edit distance to its fitter parent.
pub fn parent_distance_table(runs: &[RunSeries]) -> Table {
    let mut t = Table::new(
        "parent_distance",
        "Distance to the fitter parent",
        "The tree-edit distance of every offspring to its fitter parent (higher post-learning \
         fitness; a tie goes to the first parent).",
        &["run", "id", "fitter_parent", "distance"],
    );
    for r in runs {
        for &(id, parent, d) in &r.parent_distances {
            t.push(vec![
                (r.record.run_id as u64).into(),
                id.into(),
                parent.into(),
                d.into(),
            ]);
        }
    }
    t
}
