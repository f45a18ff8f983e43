//! `coevo replay`: re-simulates a stored individual with its learned brain, checks that the
//! stored post-learning fitness is reproduced bit for bit, and writes its trajectory, MJCF,
//! servo targets and 3-D replay page (`replay_page`).
//!
//! [`run`] gives a typed [`ReplayReport`]: its `serde::Serialize` form is the JSON `coevo
//! replay` prints (`serde_json::to_value(&report)`; the command has no text form).

use crate::replay_page::PageError;
use coevo_common::evaluate::EvalError;
use coevo_common::genotype::brain::LayoutError;
use coevo_common::mjcf::to_mjcf;
use coevo_common::simulate::{Episode, Probe, Robot, resimulate, simulate};
use coevo_store::{Store, StoreError};
use serde::Serialize;
use serde_json::json;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The database refused.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// No such run or individual.
    #[error("run {run} has no individual {id}")]
    NotFound {
        /// The run.
        run: i64,
        /// The individual.
        id: u64,
    },
    /// The body could not be simulated again.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The body cannot be laid out.
    #[error(transparent)]
    Layout(#[from] LayoutError),
    /// The replay page could not be made.
    #[error(transparent)]
    Page(#[from] PageError),
    /// A file could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The replay did not reproduce the stored fitness.
    #[error("replay gave fitness {replayed}, the database holds {stored}: not reproduced")]
    Mismatch {
        /// The stored fitness.
        stored: f64,
        /// The replayed fitness.
        replayed: f64,
    },
}

/// What to replay and where to write.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The database.
    pub db: PathBuf,
    /// The run id (1 for a single run).
    pub run: i64,
    /// The individual's id within the run.
    pub individual: u64,
    /// Write the 5 Hz samples here.
    pub trajectory: Option<PathBuf>,
    /// Write the MJCF model here.
    pub mjcf: Option<PathBuf>,
    /// Write the servo targets of every control step here.
    pub targets: Option<PathBuf>,
    /// Write the 3-D replay page here.
    pub html: Option<PathBuf>,
}

/// What a replay found: the individual, its stored and replayed fitness, where it ended.
///
/// Serializes as the JSON of `coevo replay`: its fields in order (`html_bytes` is `null`
/// without a replay page).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// The run id.
    pub run: i64,
    /// The individual's id within the run.
    pub individual: u64,
    /// The generation it was born in.
    pub generation: u32,
    /// The stored post-learning fitness.
    pub stored_fitness: f64,
    /// The fitness of the replay with the learned brain.
    pub replayed_fitness: f64,
    /// The replay reproduced the stored fitness bit for bit (false only for an invalid or
    /// failed individual, whose replay is not required to reproduce it; otherwise a difference
    /// is [`ReplayError::Mismatch`]).
    pub reproduced: bool,
    /// The core's position at the episode's last sample (m; the origin when no episode was
    /// simulated: a body without hinges, unless its trajectory or targets were asked for).
    pub final_position: [f64; 3],
    /// The core's displacement in the floor plane from the first sample to the last (m).
    pub displacement: f64,
    /// The hinges.
    pub hinges: usize,
    /// The size of the 3-D replay page written (bytes; None when none was asked for).
    pub html_bytes: Option<usize>,
}

/// Replays an individual; returns the report.
pub fn run(options: &ReplayOptions) -> Result<ReplayReport, ReplayError> {
    let store = Store::open_for_reading(&options.db)?;
    let record = store
        .runs()?
        .into_iter()
        .find(|r| r.run_id == options.run)
        .ok_or(ReplayError::NotFound {
            run: options.run,
            id: options.individual,
        })?;
    let ind = store
        .individuals(options.run, &[options.individual])?
        .into_iter()
        .next()
        .ok_or(ReplayError::NotFound {
            run: options.run,
            id: options.individual,
        })?;
    let config = record.config.eval();
    let tree = &ind.result.tree;
    let probe = Probe {
        sanity: true,
        targets: options.targets.is_some(),
    };
    let again = resimulate(tree, &ind.result.learned_weights, &config, probe)?;
    let (replayed, hinges, displacement) = (again.fitness, again.hinges, again.displacement);
    // A body without hinges is not simulated for its fitness (0); asked for its trajectory,
    // it is simulated standing still.
    let still = match (&again.episode, &options.trajectory, &options.targets) {
        (None, Some(_), _) | (None, _, Some(_)) => {
            let robot = Robot::new(tree, &config)?;
            Some(simulate(&robot, &[], &config, probe))
        }
        _ => None,
    };
    let episode = again.episode.as_ref().or(still.as_ref());
    let first = episode
        .and_then(|e| e.samples.first())
        .map_or([0.0; 3], |s| s.position);
    let last = episode
        .and_then(|e| e.samples.last())
        .map_or(first, |s| s.position);
    let delta = [last[0] - first[0], last[1] - first[1]];
    if let (Some(path), Some(episode)) = (&options.trajectory, episode) {
        write_trajectory(path, episode).map_err(|source| ReplayError::Write {
            path: path.clone(),
            source,
        })?;
    }
    if let (Some(path), Some(episode)) = (&options.targets, episode) {
        let figures = json!({
            "run": options.run,
            "individual": options.individual,
            "control_hz": config.control.control_hz,
            "settle_seconds": 0.0,
            "rapier_displacement": displacement,
            "rapier_delta": delta,
        });
        let mut csv = format!("# {figures}\nt");
        for h in 0..hinges {
            csv.push_str(&format!(",hinge{h}"));
        }
        csv.push('\n');
        let dt = 1.0 / f64::from(config.control.control_hz);
        for (k, row) in episode.targets.iter().enumerate() {
            csv.push_str(&format!("{}", k as f64 * dt));
            for v in row {
                csv.push_str(&format!(",{v}"));
            }
            csv.push('\n');
        }
        std::fs::write(path, csv).map_err(|source| ReplayError::Write {
            path: path.clone(),
            source,
        })?;
    }
    if let Some(path) = &options.mjcf {
        let xml = to_mjcf(tree, config.physics.collision_shapes, &config.physics)
            .map_err(LayoutError::from)?;
        std::fs::write(path, xml).map_err(|source| ReplayError::Write {
            path: path.clone(),
            source,
        })?;
    }
    let stored = ind.result.post_fitness;
    if !ind.result.invalid && ind.error.is_none() && replayed.to_bits() != stored.to_bits() {
        return Err(ReplayError::Mismatch { stored, replayed });
    }
    let mut page_bytes = None;
    if let Some(path) = &options.html {
        let title =
            crate::replay_page::page_title(options.run, options.individual, ind.generation, stored);
        page_bytes = Some(crate::replay_page::write_page(
            path,
            tree,
            &ind.result.learned_weights,
            &config,
            &title,
        )?);
    }
    Ok(ReplayReport {
        run: options.run,
        individual: options.individual,
        generation: ind.generation,
        stored_fitness: stored,
        replayed_fitness: replayed,
        reproduced: replayed.to_bits() == stored.to_bits(),
        final_position: last,
        displacement,
        hinges,
        html_bytes: page_bytes,
    })
}

/// Writes an episode's samples as CSV: t, x, y, z, yaw (`coevo replay --trajectory`, `coevo
/// eval --trajectory`).
pub fn write_trajectory(path: &Path, episode: &Episode) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "t,x,y,z,yaw")?;
    for s in &episode.samples {
        writeln!(
            f,
            "{},{},{},{},{}",
            s.t, s.position[0], s.position[1], s.position[2], s.yaw
        )?;
    }
    f.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(html_bytes: Option<usize>) -> ReplayReport {
        ReplayReport {
            run: 1,
            individual: 42,
            generation: 3,
            stored_fitness: 0.125,
            replayed_fitness: 0.125,
            reproduced: true,
            final_position: [0.5, -0.25, 0.0625],
            displacement: 0.75,
            hinges: 4,
            html_bytes,
        }
    }

    #[test]
    fn the_report_serializes_in_the_json_order() {
        assert_eq!(
            serde_json::to_string(&report(None)).unwrap(),
            "{\"run\":1,\"individual\":42,\"generation\":3,\"stored_fitness\":0.125,\
             \"replayed_fitness\":0.125,\"reproduced\":true,\"final_position\":[0.5,-0.25,0.0625],\
             \"displacement\":0.75,\"hinges\":4,\"html_bytes\":null}"
        );
        assert_eq!(
            serde_json::to_value(report(Some(9))).unwrap()["html_bytes"],
            9
        );
    }
}
