//! The study as the report sees it: the runs of a database grouped into conditions, and every
//! per-run, per-generation series of docs/science.md section 8 computed from the stored individuals and
//! populations. Pure computation over what [`Store`] returns; no drawing, no files.

use coevo_common::develop::QueryMechanism;
use coevo_common::evolve::{BodyMode, System};
use coevo_common::measures::ted::{LabelledTree, labelled_distance};
use coevo_store::{ReportRow, RunRecord, Store, StoreError};
use std::collections::HashMap;

pub use coevo_common::measures::TRAITS;

/// A condition of the study: a query mechanism and an evolution system (the body mode says
/// whether a run is the condition itself or its frozen-body control).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Condition {
    /// The query mechanism.
    pub query: QueryMechanism,
    /// The evolution system.
    pub system: System,
}

impl Condition {
    /// The paper's four conditions, in the report's order (which fixes their colours).
    pub const ALL: [Condition; 4] = [
        Condition {
            query: QueryMechanism::Bfs,
            system: System::Lamarckian,
        },
        Condition {
            query: QueryMechanism::Bfs,
            system: System::Darwinian,
        },
        Condition {
            query: QueryMechanism::Random,
            system: System::Lamarckian,
        },
        Condition {
            query: QueryMechanism::Random,
            system: System::Darwinian,
        },
    ];

    /// Its position in [`Condition::ALL`] (its colour).
    pub fn index(self) -> usize {
        Condition::ALL.iter().position(|c| *c == self).unwrap_or(0)
    }

    /// "BFS Lamarckian".
    pub fn label(self) -> String {
        format!("{} {}", query_label(self.query), system_label(self.system))
    }

    /// "bfs-lamarckian", for file names.
    pub fn slug(self) -> String {
        format!("{}-{}", self.query.name(), self.system.name())
    }
}

/// "BFS" or "Random".
pub fn query_label(q: QueryMechanism) -> &'static str {
    match q {
        QueryMechanism::Bfs => "BFS",
        QueryMechanism::Random => "Random",
    }
}

/// "Lamarckian" or "Darwinian".
pub fn system_label(s: System) -> &'static str {
    match s {
        System::Lamarckian => "Lamarckian",
        System::Darwinian => "Darwinian",
    }
}

/// One generation of one run, summarised over its population (the survivors of that
/// generation, as stored).
#[derive(Debug, Clone, PartialEq)]
pub struct GenerationPoint {
    /// The generation.
    pub generation: u32,
    /// Mean post-learning fitness of the population.
    pub mean_fitness: f64,
    /// Best post-learning fitness of the population.
    pub max_fitness: f64,
    /// Mean learning delta (post - pre) of the population.
    pub learning_delta: f64,
    /// Mean pairwise tree-edit distance over the population.
    pub diversity: f64,
    /// Mean of each trait over the population.
    pub traits: [f64; 8],
    /// Simulations of every individual born up to and including this generation.
    pub evaluations: u64,
}

/// One run with its series.
#[derive(Debug, Clone)]
pub struct RunSeries {
    /// The stored run.
    pub record: RunRecord,
    /// Its condition.
    pub condition: Condition,
    /// Evolving bodies or the frozen-body control.
    pub body: BodyMode,
    /// Every completed generation, in order.
    pub generations: Vec<GenerationPoint>,
    /// Every stored individual, by id.
    pub individuals: Vec<ReportRow>,
    /// The tree-edit distance of each offspring to its fitter parent: (child id, parent id,
    /// distance).
    pub parent_distances: Vec<(u64, u64, usize)>,
}

impl RunSeries {
    /// Whether every configured generation is complete.
    pub fn complete(&self) -> bool {
        self.generations.len() == self.record.config.generations
    }

    /// Mean post-learning fitness of its last completed generation (its efficacy).
    pub fn final_mean(&self) -> Option<f64> {
        self.generations.last().map(|g| g.mean_fitness)
    }

    /// Best post-learning fitness of its last completed generation.
    pub fn final_best(&self) -> Option<f64> {
        self.generations.last().map(|g| g.max_fitness)
    }

    /// The evaluations until the population's best post-learning fitness first reached
    /// `threshold` (None if it never did).
    pub fn evaluations_to(&self, threshold: f64) -> Option<u64> {
        self.generations
            .iter()
            .find(|g| g.max_fitness >= threshold)
            .map(|g| g.evaluations)
    }
}

/// Loads every run of `store` and computes its series.
pub fn load(store: &Store) -> Result<Vec<RunSeries>, StoreError> {
    let mut out = Vec::new();
    for record in store.runs()? {
        let individuals = store.report_rows(record.run_id)?;
        let populations = store.populations(record.run_id)?;
        out.push(series(record, individuals, &populations));
    }
    Ok(out)
}

/// Computes one run's series from its individuals and populations.
pub fn series(
    record: RunRecord,
    individuals: Vec<ReportRow>,
    populations: &[(u32, Vec<u64>)],
) -> RunSeries {
    let by_id: HashMap<u64, usize> = individuals
        .iter()
        .enumerate()
        .map(|(i, r)| (r.id, i))
        .collect();
    let labelled: Vec<LabelledTree> = individuals
        .iter()
        .map(|r| LabelledTree::of(&r.tree))
        .collect();
    let mut generations = Vec::new();
    for (g, ids) in populations {
        let members: Vec<usize> = ids.iter().filter_map(|id| by_id.get(id).copied()).collect();
        if members.is_empty() {
            continue;
        }
        let n = members.len() as f64;
        let mean = |f: &dyn Fn(&ReportRow) -> f64| {
            members.iter().map(|&i| f(&individuals[i])).sum::<f64>() / n
        };
        let mut pairs = 0u64;
        let mut total = 0u64;
        for (a, &i) in members.iter().enumerate() {
            for &j in &members[a + 1..] {
                total += labelled_distance(&labelled[i], &labelled[j]) as u64;
                pairs += 1;
            }
        }
        let mut traits = [0.0; 8];
        for (t, slot) in traits.iter_mut().enumerate() {
            *slot = mean(&|r| r.measures.traits()[t]);
        }
        generations.push(GenerationPoint {
            generation: *g,
            mean_fitness: mean(&|r| r.post_fitness),
            max_fitness: members
                .iter()
                .map(|&i| individuals[i].post_fitness)
                .fold(f64::NEG_INFINITY, f64::max),
            learning_delta: mean(&|r| r.post_fitness - r.pre_fitness),
            diversity: if pairs == 0 {
                0.0
            } else {
                total as f64 / pairs as f64
            },
            traits,
            evaluations: individuals
                .iter()
                .filter(|r| r.generation <= *g)
                .map(|r| r.simulations)
                .sum(),
        });
    }
    // The fitter parent: the higher post-learning fitness; a tie goes to the first parent.
    let parent_distances = individuals
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            let (a, b) = r.parents?;
            let (ia, ib) = (*by_id.get(&a)?, *by_id.get(&b)?);
            let fitter = if individuals[ib].post_fitness > individuals[ia].post_fitness {
                ib
            } else {
                ia
            };
            Some((
                r.id,
                individuals[fitter].id,
                labelled_distance(&labelled[i], &labelled[fitter]),
            ))
        })
        .collect();
    RunSeries {
        condition: Condition {
            query: record.config.query,
            system: record.config.system,
        },
        body: record.config.body,
        record,
        generations,
        individuals,
        parent_distances,
    }
}

/// The frozen-body control of an evolving run: same condition, repetition and seed.
pub fn control_of<'a>(runs: &'a [RunSeries], run: &RunSeries) -> Option<&'a RunSeries> {
    runs.iter().find(|r| {
        r.body == BodyMode::Frozen
            && r.condition == run.condition
            && r.record.repetition == run.record.repetition
            && r.record.config.seed == run.record.config.seed
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use coevo_common::body::BodyTree;
    use coevo_common::measures::measure;
    use coevo_common::measures::ted::tree_edit_distance;
    use coevo_experiment::config::Preset;

    fn row(
        id: u64,
        generation: u32,
        parents: Option<(u64, u64)>,
        tree: &str,
        pre: f64,
        post: f64,
    ) -> ReportRow {
        let tree = BodyTree::from_json_str(tree).unwrap();
        ReportRow {
            id,
            generation,
            parents,
            measures: measure(&tree, 10).unwrap(),
            tree,
            pre_fitness: pre,
            post_fitness: post,
            invalid: false,
            simulations: 10,
            physics_steps: 900,
            cpu_seconds: Some(0.5),
            failed: false,
        }
    }

    #[test]
    fn series_by_hand() {
        let core = r#"{"type": "core", "rotation": 0}"#;
        let one = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0}}}"#;
        let two = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0},
                      "left": {"type": "brick", "rotation": 0}}}"#;
        let rows = vec![
            row(0, 0, None, core, 0.0, 1.0),
            row(1, 0, None, one, 0.5, 2.0),
            row(2, 0, None, two, 1.0, 3.0),
            row(3, 1, Some((1, 2)), one, 2.0, 4.0),
        ];
        let trees: Vec<BodyTree> = rows.iter().map(|r| r.tree.clone()).collect();
        let record = RunRecord {
            run_id: 1,
            repetition: 0,
            config: Preset::Smoke.config(),
        };
        let s = series(record, rows, &[(0, vec![2, 1, 0]), (1, vec![3, 2])]);
        assert_eq!(s.generations.len(), 2);
        let g0 = &s.generations[0];
        assert_eq!(g0.mean_fitness, 2.0);
        assert_eq!(g0.max_fitness, 3.0);
        assert_eq!(g0.learning_delta, (1.0 + 1.5 + 2.0) / 3.0);
        let d = |a: usize, b: usize| tree_edit_distance(&trees[a], &trees[b]) as f64;
        assert_eq!(g0.diversity, (d(0, 1) + d(0, 2) + d(1, 2)) / 3.0);
        assert_eq!(g0.evaluations, 30);
        let g1 = &s.generations[1];
        assert_eq!(g1.mean_fitness, 3.5);
        assert_eq!(g1.diversity, d(3, 2));
        assert_eq!(g1.evaluations, 40);
        // Child 3's fitter parent is 2 (post 3.0 > 2.0).
        assert_eq!(s.parent_distances, vec![(3, 2, d(3, 2) as usize)]);
        assert_eq!(s.final_mean(), Some(3.5));
        assert_eq!(s.evaluations_to(3.0), Some(30));
        assert_eq!(s.evaluations_to(3.5), Some(40));
        assert_eq!(s.evaluations_to(9.0), None);
        assert!(!s.complete(), "smoke has 3 generations, 2 are here");
    }
}
