//! `coevo status --db FILE`: where a study stands, read from its database without writing
//! to it (so it works while the study runs, from another shell, a login node or a cron job):
//! per run its generation, individuals, failures, simulations and CPU time, then the totals,
//! the recent throughput and an ETA. The throughput is measured from when the last results
//! were stored, so it is what the cluster delivers now, whatever its size.
//!
//! [`read`] gives a typed [`StudyStatus`]: its `serde::Serialize` form is the JSON of
//! `coevo status --json` (`serde_json::to_value(&status)`), its `Display` form the table and
//! summary line `coevo status` prints.

use coevo_store::{Store, StoreError};
use serde::{Serialize, Serializer};
use std::fmt;

/// How many of the latest stored individuals the throughput is measured over.
const RATE_WINDOW: usize = 200;

/// A study is taken as not running when nothing was stored for this long (seconds).
const IDLE_SECONDS: f64 = 600.0;

/// One run's standing.
///
/// Serializes as an entry of the `runs` of `coevo status --json`: its fields in order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunStatus {
    /// The run's id.
    pub run: i64,
    /// Its condition, e.g. `bfs-lamarckian-evolving`.
    pub condition: String,
    /// Its repetition.
    pub repetition: u32,
    /// Generations completed (0 before the first).
    pub generations_done: u32,
    /// Generations in all.
    pub generations: u32,
    /// Individuals stored.
    pub individuals: u64,
    /// Individuals in all when the run is done.
    pub individuals_total: u64,
    /// Failed individuals stored.
    pub failed: u64,
    /// Simulations.
    pub simulations: u64,
    /// CPU seconds.
    pub cpu_seconds: f64,
}

/// The study's standing.
///
/// Serializes as the JSON of `coevo status --json`: `runs`, then the totals (`individuals`,
/// `individuals_total`, `failed`, `simulations`, `cpu_seconds`), `complete`, `running`,
/// `rate_per_second`, `seconds_since_last_result` ([`StudyStatus::since_last_seconds`]) and
/// `eta_seconds` (`null` where unknown). Displays as the table of `coevo status`: a row per run,
/// the totals and a line saying whether it is complete, running (with its ETA) or idle.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyStatus {
    /// Each run.
    pub runs: Vec<RunStatus>,
    /// Individuals stored per second lately (None: too few timed results).
    pub rate_per_second: Option<f64>,
    /// Seconds since the last result was stored (None: no timed result).
    pub since_last_seconds: Option<f64>,
}

impl StudyStatus {
    /// Individuals stored, of all runs.
    pub fn individuals(&self) -> u64 {
        self.runs.iter().map(|r| r.individuals).sum()
    }

    /// Individuals in all when the study is done.
    pub fn individuals_total(&self) -> u64 {
        self.runs.iter().map(|r| r.individuals_total).sum()
    }

    /// Every run is done.
    pub fn complete(&self) -> bool {
        self.runs
            .iter()
            .all(|r| r.generations_done >= r.generations)
    }

    /// Whether results are arriving (something stored within the last ten minutes).
    pub fn running(&self) -> bool {
        !self.complete() && self.since_last_seconds.is_some_and(|s| s < IDLE_SECONDS)
    }

    /// Seconds to the end at the recent throughput (None when done, idle or unknown).
    pub fn eta_seconds(&self) -> Option<f64> {
        let left = self.individuals_total().saturating_sub(self.individuals());
        match self.rate_per_second {
            Some(rate) if self.running() && rate > 0.0 => Some(left as f64 / rate),
            _ => None,
        }
    }

    /// Failed individuals stored, of all runs.
    pub fn failed(&self) -> u64 {
        self.runs.iter().map(|r| r.failed).sum()
    }

    /// Simulations, of all runs.
    pub fn simulations(&self) -> u64 {
        self.runs.iter().map(|r| r.simulations).sum()
    }

    /// CPU seconds, of all runs.
    pub fn cpu_seconds(&self) -> f64 {
        self.runs.iter().map(|r| r.cpu_seconds).sum()
    }
}

/// The JSON shape of a [`StudyStatus`]: the runs, then the totals and the derived figures.
#[derive(Serialize)]
struct StudyStatusWire<'a> {
    runs: &'a [RunStatus],
    individuals: u64,
    individuals_total: u64,
    failed: u64,
    simulations: u64,
    cpu_seconds: f64,
    complete: bool,
    running: bool,
    rate_per_second: Option<f64>,
    seconds_since_last_result: Option<f64>,
    eta_seconds: Option<f64>,
}

impl Serialize for StudyStatus {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        StudyStatusWire {
            runs: &self.runs,
            individuals: self.individuals(),
            individuals_total: self.individuals_total(),
            failed: self.failed(),
            simulations: self.simulations(),
            cpu_seconds: self.cpu_seconds(),
            complete: self.complete(),
            running: self.running(),
            rate_per_second: self.rate_per_second,
            seconds_since_last_result: self.since_last_seconds,
            eta_seconds: self.eta_seconds(),
        }
        .serialize(s)
    }
}

impl fmt::Display for StudyStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:>4}  {:<28} {:>11} {:>13} {:>7} {:>12} {:>9}",
            "run", "condition", "generation", "individuals", "failed", "simulations", "CPU h"
        )?;
        for r in &self.runs {
            writeln!(
                f,
                "{:>4}  {:<28} {:>11} {:>13} {:>7} {:>12} {:>9.2}",
                r.run,
                format!("{} #{}", r.condition, r.repetition),
                format!("{}/{}", r.generations_done, r.generations),
                format!("{}/{}", r.individuals, r.individuals_total),
                r.failed,
                r.simulations,
                r.cpu_seconds / 3600.0
            )?;
        }
        writeln!(
            f,
            "total: {}/{} individuals, {} failed, {} simulations, {:.2} CPU hours",
            self.individuals(),
            self.individuals_total(),
            self.failed(),
            self.simulations(),
            self.cpu_seconds() / 3600.0
        )?;
        let state = if self.complete() {
            "complete".to_string()
        } else if let (true, Some(rate), Some(eta)) =
            (self.running(), self.rate_per_second, self.eta_seconds())
        {
            format!(
                "running: {:.1} individuals/min lately, ETA {}",
                rate * 60.0,
                duration(eta)
            )
        } else {
            match self.since_last_seconds {
                Some(s) => format!(
                    "not running (last result stored {} ago): continue it with --resume",
                    duration(s)
                ),
                None => "not started, or no timed result yet".to_string(),
            }
        };
        writeln!(f, "{state}")
    }
}

/// `3 h 05 min`, `12 min`, `40 s`.
fn duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{} h {:02} min", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{} min", s / 60)
    } else {
        format!("{s} s")
    }
}

/// The standing of the study in `store`, at `now` (Unix seconds).
pub fn read(store: &Store, now: f64) -> Result<StudyStatus, StoreError> {
    let mut runs = Vec::new();
    for record in store.runs()? {
        let c = &record.config;
        let totals = store.run_totals(record.run_id)?;
        let done = store
            .last_generation(record.run_id)?
            .map_or(0, |g| g.generation + 1);
        runs.push(RunStatus {
            run: record.run_id,
            condition: format!("{}-{}-{}", c.query, c.system, c.body),
            repetition: record.repetition,
            generations_done: done,
            generations: c.generations as u32,
            individuals: totals.individuals,
            individuals_total: (c.population + c.offspring * (c.generations - 1)) as u64,
            failed: totals.failed,
            simulations: totals.simulations,
            cpu_seconds: totals.cpu_seconds,
        });
    }
    let times = store.recent_store_times(RATE_WINDOW)?;
    Ok(StudyStatus {
        runs,
        rate_per_second: rate(&times),
        since_last_seconds: times.last().map(|t| (now - t).max(0.0)),
    })
}

/// Results per second over `times` (ascending), once there are a few over a measurable span.
fn rate(times: &[f64]) -> Option<f64> {
    let (first, last) = (times.first()?, times.last()?);
    let span = last - first;
    (times.len() >= 3 && span > 0.0).then(|| (times.len() - 1) as f64 / span)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(done: u32, individuals: u64) -> RunStatus {
        RunStatus {
            run: 0,
            condition: "bfs-lamarckian-evolving".into(),
            repetition: 0,
            generations_done: done,
            generations: 30,
            individuals,
            individuals_total: 775,
            failed: 1,
            simulations: individuals * 280,
            cpu_seconds: 7200.0,
        }
    }

    #[test]
    fn the_eta_is_what_is_left_at_the_recent_rate() {
        let s = StudyStatus {
            runs: vec![run(10, 275), run(30, 775)],
            rate_per_second: Some(0.5),
            since_last_seconds: Some(3.0),
        };
        assert!(s.running() && !s.complete());
        assert_eq!(s.eta_seconds(), Some(1000.0));
        let text = s.to_string();
        assert!(text.contains("10/30"), "{text}");
        assert!(text.contains("275/775"), "{text}");
        assert!(text.contains("ETA 16 min"), "{text}");
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["individuals"], 1050);
        assert_eq!(json["eta_seconds"], 1000.0);
    }

    #[test]
    fn the_status_serializes_in_the_json_order() {
        let s = StudyStatus {
            runs: vec![run(10, 275), run(30, 775)],
            rate_per_second: None,
            since_last_seconds: Some(3.0),
        };
        let json = serde_json::to_value(&s).unwrap();
        let keys = |v: &serde_json::Value| -> Vec<String> {
            v.as_object().unwrap().keys().cloned().collect()
        };
        assert_eq!(
            keys(&json),
            [
                "runs",
                "individuals",
                "individuals_total",
                "failed",
                "simulations",
                "cpu_seconds",
                "complete",
                "running",
                "rate_per_second",
                "seconds_since_last_result",
                "eta_seconds",
            ]
        );
        assert_eq!(
            keys(&json["runs"][1]),
            [
                "run",
                "condition",
                "repetition",
                "generations_done",
                "generations",
                "individuals",
                "individuals_total",
                "failed",
                "simulations",
                "cpu_seconds",
            ]
        );
        assert_eq!(json["runs"][1]["generations_done"], 30);
        assert_eq!(json["failed"], 2);
        assert_eq!(json["simulations"], 1050 * 280);
        assert_eq!(json["cpu_seconds"], 14400.0);
        assert_eq!(json["rate_per_second"], serde_json::Value::Null);
        assert_eq!(json["seconds_since_last_result"], 3.0);
        assert_eq!(json["eta_seconds"], serde_json::Value::Null);
        let text = s.to_string();
        assert!(
            text.contains("total: 1050/1550 individuals, 2 failed, 294000 simulations, 4.00 CPU"),
            "{text}"
        );
    }

    #[test]
    fn an_idle_or_finished_study_has_no_eta() {
        let idle = StudyStatus {
            runs: vec![run(10, 275)],
            rate_per_second: Some(0.5),
            since_last_seconds: Some(7200.0),
        };
        assert!(!idle.running());
        assert_eq!(idle.eta_seconds(), None);
        assert!(
            idle.to_string()
                .contains("not running (last result stored 2 h 00 min ago)")
        );
        let done = StudyStatus {
            runs: vec![run(30, 775)],
            rate_per_second: Some(0.5),
            since_last_seconds: Some(1.0),
        };
        assert!(done.complete());
        assert_eq!(done.eta_seconds(), None);
        assert!(done.to_string().ends_with("complete\n"));
    }

    #[test]
    fn the_rate_needs_a_few_results_over_a_span() {
        assert_eq!(rate(&[]), None);
        assert_eq!(rate(&[5.0, 5.0, 5.0]), None);
        assert_eq!(rate(&[1.0, 2.0]), None);
        assert_eq!(rate(&[0.0, 1.0, 2.0, 4.0]), Some(0.75));
    }
}
