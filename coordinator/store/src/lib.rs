//! # coevo-store: the experiment's database, the only code that touches SQLite
//!
//! A database holds one experiment (a run or a study): its runs with their configurations,
//! every individual as soon as it is evaluated (the results that arrived together in one
//! transaction, so a crash loses at most the jobs in flight and never half a row), and each
//! completed generation's population and innovation tracker, which is all a resumed run needs.
//! The types it persists are `coevo-experiment`'s; each reader's rows are its own file.
//!
//! ## Layout
//!
//! * this file: [`Store`] (create, open with the schema and science-version checks, journal
//!   mode, metadata), [`StoreError`], [`JournalMode`], [`PAGE_SIZE`];
//! * [`schema`]: the tables and their migrations;
//! * [`write`]: the writes (a run, evaluated individuals, a completed generation);
//! * [`runs`]: the driver's reads, to continue a run ([`RunRecord`], [`GenerationRecord`],
//!   whole individuals);
//! * [`report_rows`]: the report's read ([`ReportRow`]);
//! * [`export_rows`]: `coevo export`'s read ([`ExportRow`]);
//! * [`status_reads`]: `coevo status`'s reads ([`RunTotals`], when rows were stored);
//! * [`checkpoint`]: WAL checkpoints on a thread of their own;
//! * [`writer_lock`]: the lock file that keeps a second coordinator from writing;
//! * [`file_system`]: whether the database is on a network file system (where WAL is unsafe).

pub mod checkpoint;
pub mod export_rows;
pub mod file_system;
pub mod report_rows;
pub mod runs;
pub mod schema;
pub mod status_reads;
pub mod write;
pub mod writer_lock;

pub use export_rows::ExportRow;
pub use report_rows::ReportRow;
pub use runs::{GenerationRecord, RunRecord};
pub use status_reads::RunTotals;

use coevo_common::SCIENCE_VERSION;
use rusqlite::{Connection, OptionalExtension, params};
use std::path::{Path, PathBuf};

/// Whether the file at `path` is certainly not a coevo database, from its first 100 bytes:
/// not SQLite at all, or an SQLite file marked by another application (a database whose first
/// page is still only in its `-wal` file is given the benefit of the doubt).
fn is_foreign(path: &Path) -> bool {
    use std::io::Read;
    let mut header = [0u8; 100];
    let read = std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut header));
    if read.is_err() || &header[..16] != b"SQLite format 3\0" {
        return read.is_ok() || std::fs::metadata(path).is_ok_and(|m| m.len() < 100);
    }
    let app = i64::from(u32::from_be_bytes([
        header[68], header[69], header[70], header[71],
    ]));
    let mut wal = path.as_os_str().to_owned();
    wal.push("-wal");
    app != schema::APPLICATION_ID && !Path::new(&wal).exists()
}

/// What is missing of `path`: the file, or already its directory.
fn missing(path: &Path) -> String {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.exists() => {
            format!("no such file (there is no directory {})", dir.display())
        }
        _ => "no such file".to_string(),
    }
}

/// Why the database refused an operation.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// SQLite failed.
    #[error("database {}: {source}", path.display())]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// The error.
        source: rusqlite::Error,
    },
    /// There is no such file (or not even its directory).
    #[error("database {}: {}", path.display(), missing(path))]
    Missing {
        /// The file.
        path: PathBuf,
    },
    /// The file is not a coevo database.
    #[error("{} is not a coevo database (refusing to touch it)", path.display())]
    Foreign {
        /// The file.
        path: PathBuf,
    },
    /// Written by a newer coevo.
    #[error("{} has schema version {found}; this coevo reads up to {}", path.display(), schema::SCHEMA_VERSION)]
    NewerSchema {
        /// The file.
        path: PathBuf,
        /// Its version.
        found: i64,
    },
    /// Written by an older coevo, and opened for reading only (which cannot migrate it).
    #[error("{} has schema version {found}, older than this coevo's {}: continue it once with `coevo run --resume` or `coevo study --resume` (which brings it up to date), then read it", path.display(), schema::SCHEMA_VERSION)]
    OlderSchema {
        /// The file.
        path: PathBuf,
        /// Its version.
        found: i64,
    },
    /// Written by another science version.
    #[error(
        "{} was written by science version {found}, this coevo computes science version {SCIENCE_VERSION}: its results cannot be continued or mixed",
        path.display()
    )]
    ScienceVersion {
        /// The file.
        path: PathBuf,
        /// Its science version.
        found: String,
    },
    /// The file already holds an experiment.
    #[error("{} already holds an experiment (continue it with --resume, or choose another --db)", path.display())]
    Exists {
        /// The file.
        path: PathBuf,
    },
    /// SQLite did not switch the journal mode.
    #[error("database {}: asked for journal mode {asked}, SQLite kept {kept} (is another process using the database?)", path.display())]
    JournalMode {
        /// The file.
        path: PathBuf,
        /// The mode asked for.
        asked: JournalMode,
        /// The mode SQLite reports.
        kept: String,
    },
    /// The background checkpoint thread did not start.
    #[error("database {}: cannot start its checkpoint thread: {source}", path.display())]
    Thread {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A value to store does not encode.
    #[error("database {}: cannot encode {what}: {message}", path.display())]
    Encode {
        /// The file.
        path: PathBuf,
        /// What.
        what: &'static str,
        /// Why.
        message: String,
    },
    /// A stored value does not decode.
    #[error("database {}: corrupt {what}: {message}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What.
        what: &'static str,
        /// Why.
        message: String,
    },
}

/// The page size of a new database: 16 KiB, not SQLite's 4 KiB. An individual's row holds its
/// 49 KB brain, which 4 KiB pages cut into a chain of 13 overflow pages, each written,
/// checksummed in the WAL and checkpointed on its own. Measured on a 2-core AMD EPYC
/// (2026-12-16, `bench-dispatch --workers 50 --slots 32 --jobs 4000`, alternating runs): 4 KiB
/// 1,286-1,699 jobs/s (mean of 4: 1,530), 16 KiB 1,487-1,859 (1,749), 64 KiB 1,964 and 2,021
/// (2 runs); a smoke study's
/// database is the same size with 4 and 16 KiB pages (10.3 MB) and 28% larger with 64 KiB (a
/// leaf page then holds one row and the rest of it is empty), so 16 KiB.
pub const PAGE_SIZE: u32 = 16384;

/// How long any connection waits for another's lock before failing (a reader's scan must
/// never stop a running study).
const BUSY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(60);

/// SQLite's journal: `wal` (the default: readers such as `coevo status` never block the
/// writer) or `delete` (a rollback journal, safe on network file systems such as NFS and
/// Lustre, where WAL's shared memory is not).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JournalMode {
    /// Write-ahead log.
    #[default]
    Wal,
    /// Rollback journal, deleted after each transaction.
    Delete,
}

coevo_common::named_enum!(JournalMode, "journal mode", {
    Wal => "wal",
    Delete => "delete",
});

/// An open coevo database.
pub struct Store {
    // Declared before `conn`, so dropped first: the checkpoint thread's last checkpoint and
    // its connection end before the writer's (whose close then finds little left to copy).
    checkpointer: Option<checkpoint::Checkpointer>,
    conn: Connection,
    path: PathBuf,
    // Dropped last: the lock outlives the connection, so nobody else writes before this
    // process has closed the file.
    writer_lock: Option<writer_lock::WriterLock>,
}

impl Store {
    /// Keeps `lock` (this database's [`writer_lock::WriterLock`]) for as long as the store
    /// lives: what a coordinator does, so that no second one writes here meanwhile.
    pub fn hold(&mut self, lock: writer_lock::WriterLock) {
        self.writer_lock = Some(lock);
    }

    fn err(&self) -> impl Fn(rusqlite::Error) -> StoreError + '_ {
        |source| StoreError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    fn corrupt(&self, what: &'static str, message: impl ToString) -> StoreError {
        StoreError::Corrupt {
            path: self.path.clone(),
            what,
            message: message.to_string(),
        }
    }

    /// Opens `path` with `flags`. Every connection waits for another's lock instead of
    /// failing: a reader for the writer's transaction, and the writer for a reader (`coevo
    /// status`, `coevo export`) in rollback-journal mode.
    fn connect(path: &Path, flags: rusqlite::OpenFlags) -> Result<Connection, StoreError> {
        let failed = |source| StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        };
        let conn = Connection::open_with_flags(path, flags).map_err(failed)?;
        conn.busy_timeout(BUSY_TIMEOUT).map_err(failed)?;
        Ok(conn)
    }

    /// Sets the journal mode (kept in the file: a later open uses it too) and checks that
    /// SQLite took it. A running checkpoint thread is stopped first (its connection would keep
    /// SQLite from leaving WAL mode) and started again if the mode is still WAL.
    pub fn set_journal_mode(&mut self, mode: JournalMode) -> Result<(), StoreError> {
        let background = self.checkpointer.take().is_some();
        let got: String = self
            .conn
            .query_row(&format!("PRAGMA journal_mode = {}", mode.name()), [], |r| {
                r.get(0)
            })
            .map_err(self.err())?;
        if !got.eq_ignore_ascii_case(mode.name()) {
            return Err(StoreError::JournalMode {
                path: self.path.clone(),
                asked: mode,
                kept: got,
            });
        }
        if background {
            self.checkpoint_in_background()?;
        }
        Ok(())
    }

    /// Moves WAL checkpoints to a thread of their own (see [`checkpoint`]), for the writer
    /// of a study: the thread that stores results no longer copies every page a second time
    /// nor waits for the syncs. Does nothing in rollback-journal mode, or when running
    /// already.
    pub fn checkpoint_in_background(&mut self) -> Result<(), StoreError> {
        if self.checkpointer.is_some() || !self.in_wal_mode()? {
            return Ok(());
        }
        self.checkpointer = Some(checkpoint::Checkpointer::start(&self.path, &self.conn)?);
        Ok(())
    }

    /// Copies the whole write-ahead log into the database file now (after stopping the
    /// checkpoint thread, if it runs, which makes its last pass first): what a benchmark
    /// waits for before it stops its clock. Nothing in rollback-journal mode.
    pub fn checkpoint(&mut self) -> Result<(), StoreError> {
        self.checkpointer = None;
        self.conn
            .query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))
            .map_err(self.err())
    }

    /// Whether checkpoints run on their own thread.
    pub fn checkpoints_in_background(&self) -> bool {
        self.checkpointer.is_some()
    }

    /// Whether the database is in WAL mode.
    pub fn in_wal_mode(&self) -> Result<bool, StoreError> {
        Ok(self
            .journal_mode()?
            .eq_ignore_ascii_case(JournalMode::Wal.name()))
    }

    /// The journal mode in use.
    pub fn journal_mode(&self) -> Result<String, StoreError> {
        self.conn
            .query_row("PRAGMA journal_mode", [], |r| r.get(0))
            .map_err(self.err())
    }

    /// Per-connection settings. The journal mode is the file's own (WAL from
    /// [`Store::create`], or what `--journal-mode` set): opening a database to read or export
    /// it never changes it (switching a database on NFS back to WAL under a running study
    /// would be unsafe).
    fn tune(&self) -> Result<(), StoreError> {
        self.conn
            .execute_batch("PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON;")
            .map_err(self.err())
    }

    /// Creates a new database at `path` (the file must not hold anything yet), in WAL mode.
    pub fn create(path: &Path) -> Result<Store, StoreError> {
        Store::create_with(path, JournalMode::Wal)
    }

    /// Creates a new database at `path` in journal mode `journal` (set before anything is
    /// written: a database meant for NFS never runs in WAL mode).
    pub fn create_with(path: &Path, journal: JournalMode) -> Result<Store, StoreError> {
        if path.exists() && std::fs::metadata(path).map(|m| m.len() > 0).unwrap_or(true) {
            // Another file is not "an experiment": it is said as what it is, from its header
            // alone (opening it with SQLite could leave -wal and -shm files beside it).
            return Err(if is_foreign(path) {
                StoreError::Foreign {
                    path: path.to_path_buf(),
                }
            } else {
                StoreError::Exists {
                    path: path.to_path_buf(),
                }
            });
        }
        let mut conn = Store::connect(path, rusqlite::OpenFlags::default())?;
        // The page size is set before the first write (a database keeps its own).
        conn.execute_batch(&format!("PRAGMA page_size = {PAGE_SIZE};"))
            .map_err(|source| StoreError::Sqlite {
                path: path.to_path_buf(),
                source,
            })?;
        conn.query_row(
            &format!("PRAGMA journal_mode = {}", journal.name()),
            [],
            |r| r.get::<_, String>(0),
        )
        .map_err(|source| StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        })?;
        schema::migrate(&mut conn, 0).map_err(|source| StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        })?;
        let mut store = Store {
            checkpointer: None,
            conn,
            path: path.to_path_buf(),
            writer_lock: None,
        };
        store.tune()?;
        store.set_journal_mode(journal)?;
        store
            .conn
            .execute(
                "INSERT INTO meta (key, value) VALUES ('science_version', ?1)",
                params![SCIENCE_VERSION.to_string()],
            )
            .map_err(store.err())?;
        Ok(store)
    }

    /// Opens an existing coevo database, checking that it is one, of a schema this build
    /// reads (migrating an older one) and of this science version; a file that fails a check
    /// is left untouched.
    pub fn open(path: &Path) -> Result<Store, StoreError> {
        Store::open_with(path, false, false)
    }

    /// Opens an existing coevo database to read its results (`export`, `report`, `replay`):
    /// as [`Store::open`] (an older schema is migrated), but a database of an older science
    /// version is accepted, with a warning: its results stand as computed, it is only never
    /// continued.
    pub fn open_for_reading(path: &Path) -> Result<Store, StoreError> {
        Store::open_with(path, false, true)
    }

    /// Opens an existing coevo database for reading only (`coevo status` while a study
    /// runs): the same checks, nothing written, no migration (a database of an older schema
    /// is refused, naming the command that brings it up to date).
    pub fn open_read_only(path: &Path) -> Result<Store, StoreError> {
        Store::open_with(path, true, true)
    }

    fn open_with(path: &Path, read_only: bool, older_science: bool) -> Result<Store, StoreError> {
        if !path.exists() {
            return Err(StoreError::Missing {
                path: path.to_path_buf(),
            });
        }
        let access = if read_only {
            rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY
        } else {
            rusqlite::OpenFlags::SQLITE_OPEN_READ_WRITE
        };
        let mut conn = Store::connect(path, access | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX)?;
        let foreign = || StoreError::Foreign {
            path: path.to_path_buf(),
        };
        // Only "not a database" means a foreign file; any other failure (busy, a read-only
        // directory that cannot hold WAL's shared-memory file, ...) is said as it is.
        let app: i64 = conn
            .query_row("PRAGMA application_id", [], |r| r.get(0))
            .map_err(|source| match source.sqlite_error_code() {
                Some(rusqlite::ErrorCode::NotADatabase) | None => foreign(),
                Some(_) => StoreError::Sqlite {
                    path: path.to_path_buf(),
                    source,
                },
            })?;
        if app != schema::APPLICATION_ID {
            return Err(foreign());
        }
        let version: i64 = conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(|_| foreign())?;
        if version > schema::SCHEMA_VERSION {
            return Err(StoreError::NewerSchema {
                path: path.to_path_buf(),
                found: version,
            });
        }
        let science: Option<String> = conn
            .query_row(
                "SELECT value FROM meta WHERE key = 'science_version'",
                [],
                |r| r.get(0),
            )
            .optional()
            .map_err(|_| foreign())?;
        let science = science.ok_or_else(foreign)?;
        // Reading a database of an older science version is fine (its results are what they
        // were; `status`, `report`, `replay` and `fidelity` read them); continuing or mixing it
        // is not. A newer one is refused either way.
        let older = science
            .parse::<u32>()
            .is_ok_and(|v| (1..SCIENCE_VERSION).contains(&v));
        if older_science && older {
            tracing::warn!(
                db = %path.display(),
                science_version = %science,
                current = SCIENCE_VERSION,
                "reading a database of an older science version: its results stand as computed; replaying a body whose result that version changed does not reproduce it"
            );
        } else if science != SCIENCE_VERSION.to_string() {
            return Err(StoreError::ScienceVersion {
                path: path.to_path_buf(),
                found: science,
            });
        }
        if version < schema::SCHEMA_VERSION {
            if read_only {
                return Err(StoreError::OlderSchema {
                    path: path.to_path_buf(),
                    found: version,
                });
            }
            schema::migrate(&mut conn, version).map_err(|source| StoreError::Sqlite {
                path: path.to_path_buf(),
                source,
            })?;
        }
        let store = Store {
            checkpointer: None,
            conn,
            path: path.to_path_buf(),
            writer_lock: None,
        };
        if !read_only {
            store.tune()?;
        }
        Ok(store)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A metadata value.
    pub fn meta(&self, key: &str) -> Result<Option<String>, StoreError> {
        self.conn
            .query_row("SELECT value FROM meta WHERE key = ?1", params![key], |r| {
                r.get(0)
            })
            .optional()
            .map_err(self.err())
    }

    /// Sets a metadata value.
    pub fn set_meta(&self, key: &str, value: &str) -> Result<(), StoreError> {
        self.conn
            .execute(
                "INSERT INTO meta (key, value) VALUES (?1, ?2) ON CONFLICT(key) DO UPDATE SET value = ?2",
                params![key, value],
            )
            .map(|_| ())
            .map_err(self.err())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_database_over_a_file_says_what_the_file_is_and_touches_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("a.sqlite");
        drop(Store::create(&db).unwrap());
        let before: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .count()
            .to_string()
            .into();
        let e = Store::create(&db).err().expect("refused");
        assert!(matches!(e, StoreError::Exists { .. }), "{e}");
        let after: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .count()
            .to_string()
            .into();
        assert_eq!(before, after, "no -wal or -shm file appeared");
        for (name, bytes) in [
            ("notes.txt", b"my notes\n".to_vec()),
            ("long.txt", vec![b'x'; 4096]),
        ] {
            let file = dir.path().join(name);
            std::fs::write(&file, &bytes).unwrap();
            let e = Store::create(&file).err().expect("refused");
            assert!(matches!(e, StoreError::Foreign { .. }), "{name}: {e}");
            assert_eq!(std::fs::read(&file).unwrap(), bytes);
        }
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            3,
            "nothing beside the files"
        );
    }

    #[test]
    fn a_new_database_has_16_kib_pages_in_either_journal_mode() {
        let dir = tempfile::tempdir().unwrap();
        for (name, mode) in [
            ("w.sqlite", JournalMode::Wal),
            ("d.sqlite", JournalMode::Delete),
        ] {
            let store = Store::create_with(&dir.path().join(name), mode).unwrap();
            let page: u32 = store
                .conn
                .query_row("PRAGMA page_size", [], |r| r.get(0))
                .unwrap();
            assert_eq!(page, PAGE_SIZE, "{name}");
            assert!(
                store
                    .journal_mode()
                    .unwrap()
                    .eq_ignore_ascii_case(mode.name())
            );
        }
    }
}
