//! WAL checkpoints on a thread of their own. In WAL mode every commit appends its pages to
//! the write-ahead log, and a checkpoint copies them into the database file and syncs it.
//! SQLite's default runs that checkpoint on the committing connection, inside the commit that
//! crosses 1,000 pages: the driver thread, which stores every result, then also wrote every
//! page a second time and waited for the syncs (a fifth of its time in a 1,000-worker
//! `bench-dispatch`, and up to 80 ms per sync; moving them here alone raised that benchmark's
//! mean by a third at 1,000 workers and by a few percent, within the noise, at 50; docs/performance.md,
//! "The coordinator's capacity"). A [`Checkpointer`] opens a
//! second connection and runs passive checkpoints on it, which never block the writer (nor
//! readers such as `coevo status`); the writer keeps an automatic checkpoint only as a
//! backstop, at [`BACKSTOP_PAGES`], for a checkpointer that falls far behind.
//!
//! SQLite restarts the log from its beginning only when the writer begins a transaction with
//! all of the log copied. Under a steady stream of commits a background pass rarely ends in
//! such a gap, so the log grows to the backstop; the writer's own checkpoint there finds
//! nearly everything copied already, copies the rest, syncs, and the next transaction
//! restarts the log. So the log stays under about [`BACKSTOP_PAGES`] (64 MiB), and
//! `journal_size_limit` truncates the file to that after a restart (a long reader pinning an
//! old snapshot can hold it larger meanwhile, as without this thread). Nothing here changes
//! what is stored or when a transaction is durable (a checkpoint only moves committed pages).

use super::StoreError;
use rusqlite::Connection;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{RecvTimeoutError, Sender, channel};
use std::thread::JoinHandle;
use std::time::Duration;

/// How often the checkpointer looks at the log.
pub const INTERVAL: Duration = Duration::from_millis(100);

/// The writer's own automatic checkpoint, in pages (64 MiB at 16 KiB pages): where the log
/// restarts (see above), and all of the checkpointing if the thread fell behind.
pub const BACKSTOP_PAGES: u32 = 4_096;

/// What the log file is truncated to when it restarts, in bytes.
pub const JOURNAL_SIZE_LIMIT: i64 = 64 * 1024 * 1024;

/// A running checkpoint thread; stopped (after one last checkpoint) and joined on drop.
pub struct Checkpointer {
    stop: Option<Sender<()>>,
    thread: Option<JoinHandle<()>>,
}

impl Checkpointer {
    /// Starts checkpointing `path` (a database in WAL mode) every [`INTERVAL`] on a
    /// connection of its own. `conn` is the writer's connection: its automatic checkpoint
    /// is moved out to [`BACKSTOP_PAGES`].
    pub fn start(path: &Path, writer: &Connection) -> Result<Checkpointer, StoreError> {
        let sqlite = |source| StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        };
        let conn = super::Store::connect(
            path,
            rusqlite::OpenFlags::SQLITE_OPEN_READ_WRITE | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )?;
        conn.execute_batch("PRAGMA synchronous = NORMAL;")
            .map_err(sqlite)?;
        writer
            .pragma_update(None, "wal_autocheckpoint", BACKSTOP_PAGES)
            .map_err(sqlite)?;
        writer
            .query_row(
                &format!("PRAGMA journal_size_limit = {JOURNAL_SIZE_LIMIT}"),
                [],
                |_| Ok(()),
            )
            .map_err(sqlite)?;
        let (stop, stopped) = channel::<()>();
        let db: PathBuf = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("coevo-checkpoint".into())
            .spawn(move || {
                let mut failures = 0u64;
                loop {
                    let last = !matches!(
                        stopped.recv_timeout(INTERVAL),
                        Err(RecvTimeoutError::Timeout)
                    );
                    match checkpoint(&conn) {
                        Ok(()) => failures = 0,
                        // Not an error of the study: the pages stay in the log, and the
                        // next checkpoint (or the writer's backstop) copies them. Said once
                        // per spell of failures (a full disk would fail every pass).
                        Err(e) => {
                            failures += 1;
                            if failures == 1 {
                                tracing::warn!(db = %db.display(), error = %e, "a background checkpoint of the database failed (the writer's own checkpoint takes over; a full or failing disk?)");
                            } else {
                                tracing::debug!(db = %db.display(), error = %e, failures, "a background checkpoint failed again");
                            }
                        }
                    }
                    if last {
                        return;
                    }
                }
            })
            .map_err(|source| StoreError::Thread {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Checkpointer {
            stop: Some(stop),
            thread: Some(thread),
        })
    }
}

/// One passive checkpoint: copies what it can without waiting for anyone.
fn checkpoint(conn: &Connection) -> Result<(), rusqlite::Error> {
    conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))
}

impl Drop for Checkpointer {
    fn drop(&mut self) {
        drop(self.stop.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{JournalMode, Store};
    use coevo_experiment::config::Preset;
    use coevo_experiment::ea::{self, Individual};

    fn individuals(n: usize) -> (coevo_experiment::config::ExperimentConfig, Vec<Individual>) {
        let mut config = Preset::Smoke.config();
        config.population = n;
        let (candidates, _) = ea::initial(&config);
        let all = candidates
            .iter()
            .map(|c| Individual {
                id: c.id,
                generation: 0,
                parents: None,
                body: c.job.body.clone(),
                brain: c.job.brain.clone(),
                result: coevo_common::evaluate::placeholder(&c.job),
                error: None,
                cpu_seconds: Some(0.0),
            })
            .collect();
        (config, all)
    }

    fn wal_autocheckpoint(store: &Store) -> u32 {
        store
            .conn
            .query_row("PRAGMA wal_autocheckpoint", [], |r| r.get(0))
            .unwrap()
    }

    #[test]
    fn background_checkpoints_copy_the_log_into_the_database_while_the_writer_goes_on() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.sqlite");
        let mut store = Store::create(&path).unwrap();
        let (config, all) = individuals(60);
        let run = store.add_run(0, &config).unwrap();
        let rows: Vec<(i64, &Individual)> = all.iter().map(|i| (run, i)).collect();
        let size = || std::fs::metadata(&path).unwrap().len();
        // Without the thread: 30 rows (1.5 MB, about a hundred 16 KiB pages) stay in the log,
        // below the writer's automatic checkpoint, so the database file does not grow.
        store.insert_individuals(&rows[..30]).unwrap();
        let before = size();
        std::thread::sleep(3 * INTERVAL);
        assert_eq!(size(), before, "nothing checkpoints without the thread");
        assert_eq!(wal_autocheckpoint(&store), 1000, "SQLite's default");

        store.checkpoint_in_background().unwrap();
        assert!(store.checkpoints_in_background());
        assert_eq!(wal_autocheckpoint(&store), BACKSTOP_PAGES);
        let limit: i64 = store
            .conn
            .query_row("PRAGMA journal_size_limit", [], |r| r.get(0))
            .unwrap();
        assert_eq!(limit, JOURNAL_SIZE_LIMIT);
        store.insert_individuals(&rows[30..]).unwrap();
        // 60 brains of 49 KB are in the database file within a few checkpoint intervals,
        // with the writer's connection open and idle.
        let brains = 60 * 49_280;
        let t0 = std::time::Instant::now();
        while size() < brains && t0.elapsed() < std::time::Duration::from_secs(20) {
            std::thread::sleep(INTERVAL);
        }
        assert!(size() >= brains, "{} bytes, before {before}", size());
        drop(store);
        let store = Store::open(&path).unwrap();
        let ids: Vec<_> = all.iter().map(|i| i.id).collect();
        assert_eq!(store.individuals(run, &ids).unwrap().len(), 60);
    }

    #[test]
    fn a_rollback_journal_has_no_checkpoints_to_move() {
        let dir = tempfile::tempdir().unwrap();
        let mut store =
            Store::create_with(&dir.path().join("d.sqlite"), JournalMode::Delete).unwrap();
        store.checkpoint_in_background().unwrap();
        assert!(!store.checkpoints_in_background());
        // A database moved out of WAL mode while its thread ran (`--resume --journal-mode
        // delete`): the thread is stopped first, else SQLite could not switch.
        let mut store = Store::create(&dir.path().join("w.sqlite")).unwrap();
        store.checkpoint_in_background().unwrap();
        assert!(store.checkpoints_in_background());
        store.set_journal_mode(JournalMode::Delete).unwrap();
        assert!(!store.checkpoints_in_background());
        assert!(store.journal_mode().unwrap().eq_ignore_ascii_case("delete"));
        store.set_journal_mode(JournalMode::Wal).unwrap();
        store.checkpoint_in_background().unwrap();
        store.set_journal_mode(JournalMode::Wal).unwrap();
        assert!(
            store.checkpoints_in_background(),
            "started again in WAL mode"
        );
    }
}
