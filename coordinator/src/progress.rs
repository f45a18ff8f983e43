//! Progress of an experiment: an indicatif bar on a terminal, a plain log line every few
//! seconds otherwise, nothing with `--quiet`.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProgressMode {
    /// A live bar (stderr is a terminal).
    Bar,
    /// A line on stderr every few seconds.
    Log,
    /// The same every few seconds, as a log event (target `coevo::progress`, info level):
    /// with `--log-format json` every line on stderr is a JSON object.
    Events,
    /// Nothing.
    Quiet,
}

impl ProgressMode {
    /// Bar on a terminal, log lines otherwise, nothing when quiet.
    pub fn detect(quiet: bool) -> ProgressMode {
        if quiet {
            ProgressMode::Quiet
        } else if std::io::stderr().is_terminal() {
            ProgressMode::Bar
        } else {
            ProgressMode::Log
        }
    }
}

/// Counts what has been done and shows it.
pub struct Progress {
    mode: ProgressMode,
    bar: Option<ProgressBar>,
    start: Instant,
    last_log: Instant,
    total: u64,
    done: u64,
    simulations: u64,
    simulated_seconds: f64,
    best: f64,
    sum: f64,
    count: u64,
    stage: String,
    failed: u64,
    dispatch: Option<std::sync::Arc<crate::dispatch::Dispatch>>,
}

impl Progress {
    /// Progress over `total` jobs of which `done` are already stored.
    pub fn new(mode: ProgressMode, total: u64, done: u64) -> Progress {
        let bar = (mode == ProgressMode::Bar).then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} jobs, ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b.set_position(done);
            b
        });
        Progress {
            mode,
            bar,
            start: Instant::now(),
            last_log: Instant::now(),
            total,
            done,
            simulations: 0,
            simulated_seconds: 0.0,
            best: f64::NEG_INFINITY,
            sum: 0.0,
            count: 0,
            stage: String::new(),
            failed: 0,
            dispatch: None,
        }
    }

    /// How progress is shown (with `Events`, every stderr line must be a log event).
    pub fn mode(&self) -> ProgressMode {
        self.mode
    }

    /// Shows the connected workers and their throughput from `dispatch`.
    pub fn watch_workers(&mut self, dispatch: std::sync::Arc<crate::dispatch::Dispatch>) {
        self.dispatch = Some(dispatch);
    }

    /// Names what is being evaluated (e.g. "generation 3").
    pub fn stage(&mut self, stage: String) {
        if let Some(b) = &self.bar {
            b.set_prefix(stage.clone());
        }
        self.stage = stage;
    }

    /// One job finished (`failed`: it is stored as failed).
    pub fn job_done(
        &mut self,
        failed: bool,
        fitness: f64,
        simulations: u64,
        simulated_seconds: f64,
    ) {
        crate::telemetry::individual_stored(failed, simulations, simulated_seconds);
        self.done += 1;
        self.failed += u64::from(failed);
        self.simulations += simulations;
        self.simulated_seconds += simulated_seconds;
        if fitness.is_finite() {
            self.best = self.best.max(fitness);
            self.sum += fitness;
            self.count += 1;
        }
        let elapsed = self.start.elapsed().as_secs_f64().max(1e-9);
        let mut summary = format!(
            "{:.1} evals/s, {:.0} sim s/s, best {:.3}, mean {:.3}",
            self.simulations as f64 / elapsed,
            self.simulated_seconds / elapsed,
            self.best,
            if self.count > 0 {
                self.sum / self.count as f64
            } else {
                0.0
            }
        );
        if self.failed > 0 {
            summary.push_str(&format!(", {} failed", self.failed));
        }
        if let Some(d) = &self.dispatch {
            let s = d.status();
            let slots: u32 = s.workers.iter().map(|w| w.slots).sum();
            summary.push_str(&format!(
                ", {} worker(s) with {slots} slot(s), {} queued, {} running",
                s.workers.len(),
                s.jobs.queued,
                s.jobs.running
            ));
        }
        match self.mode {
            ProgressMode::Bar => {
                if let Some(b) = &self.bar {
                    b.set_position(self.done);
                    b.set_message(summary);
                }
            }
            ProgressMode::Log | ProgressMode::Events => {
                if self.last_log.elapsed() >= Duration::from_secs(10) || self.done == self.total {
                    self.last_log = Instant::now();
                    if self.mode == ProgressMode::Events {
                        tracing::info!(
                            target: "coevo::progress",
                            stage = %self.stage,
                            done = self.done,
                            total = self.total,
                            "{summary}"
                        );
                    } else {
                        eprintln!(
                            "{}: {}/{} jobs, {summary}",
                            self.stage, self.done, self.total
                        );
                    }
                }
            }
            ProgressMode::Quiet => {}
        }
    }

    /// The experiment is over.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}
