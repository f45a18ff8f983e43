//! One coordinator per database: the exclusive lock a coordinator (`coevo run`, `coevo study`,
//! with or without `--resume`) holds on its database for as long as it runs. It is an
//! operating-system lock (`flock`) on a file next to the database, `DB.lock`, so a crashed or
//! killed coordinator never leaves it held: the kernel releases it with the process, and
//! nobody has to remove anything by hand. The file says who holds it (process id, host,
//! since when), so a refused second coordinator can name the holder. Readers (`status`,
//! `export`, `report`, `replay`) never take it: they read while a study runs.
//!
//! SQLite's own locking is not enough: it locks per transaction, so two coordinators that
//! take turns writing one database both succeed, and each stores its own copy of every
//! generation.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Why the database could not be claimed.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds the lock.
    #[error(
        "{} is in use by another coordinator ({holder}; lock file {}): one database takes one coordinator at a time. Stop that one first (it can be resumed with --resume), or use another --db",
        db.display(),
        lock.display()
    )]
    InUse {
        /// The database.
        db: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// Who holds it, as it wrote itself into the file.
        holder: String,
    },
    /// The database's directory does not exist.
    #[error("database {}: there is no directory {}", db.display(), dir.display())]
    NoDirectory {
        /// The database.
        db: PathBuf,
        /// Its directory.
        dir: PathBuf,
    },
    /// The lock file could not be opened or locked.
    #[error("cannot lock {} (for the database {}): {source}", lock.display(), db.display())]
    Io {
        /// The database.
        db: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// The held lock: released when dropped, or by the kernel when the process dies.
#[derive(Debug)]
pub struct WriterLock {
    // Held open: closing the file releases the lock.
    _file: File,
    path: PathBuf,
    held: bool,
}

/// The lock file of database `db`: `DB.lock` beside it.
pub fn lock_path(db: &Path) -> PathBuf {
    let mut name = db.as_os_str().to_owned();
    name.push(".lock");
    PathBuf::from(name)
}

impl WriterLock {
    /// Claims database `db` for this process, which is described in the lock file as
    /// `holder` (for example `pid 4242 on node-7 since 2026-12-21 18:00:00 UTC`). Refused,
    /// naming the holder, while another process holds it.
    pub fn acquire(db: &Path, holder: &str) -> Result<WriterLock, LockError> {
        if let Some(dir) = db.parent()
            && !dir.as_os_str().is_empty()
            && !dir.is_dir()
        {
            return Err(LockError::NoDirectory {
                db: db.to_path_buf(),
                dir: dir.to_path_buf(),
            });
        }
        let lock = lock_path(db);
        let io = |source| LockError::Io {
            db: db.to_path_buf(),
            lock: lock.clone(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&lock)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let holder = match text.trim() {
                    "" => "a process that has not written its name yet".to_string(),
                    t => t.to_string(),
                };
                return Err(LockError::InUse {
                    db: db.to_path_buf(),
                    lock,
                    holder,
                });
            }
            // A file system without locks (Lustre mounted without `flock`, some FUSE file
            // systems): nothing can be enforced there; the caller warns and goes on, as
            // before locks existed, rather than refusing every study on it.
            Err(TryLockError::Error(e)) if unsupported(&e) => {
                return Ok(WriterLock {
                    _file: file,
                    path: lock,
                    held: false,
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        // Ours: say who holds it (the previous holder's words, if any, are replaced).
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        file.write_all(format!("{holder}\n").as_bytes())
            .and_then(|()| file.sync_data())
            .map_err(io)?;
        Ok(WriterLock {
            _file: file,
            path: lock,
            held: true,
        })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// False when the file system does not lock: then a second coordinator cannot be
    /// refused.
    pub fn held(&self) -> bool {
        self.held
    }
}

/// Whether `e` says the file system has no locks (ENOSYS, EOPNOTSUPP, ENOLCK on Linux).
fn unsupported(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::Unsupported || matches!(e.raw_os_error(), Some(37 | 38 | 95))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_claim_is_refused_naming_the_holder_and_a_released_lock_is_free_again() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("study.sqlite");
        let first = WriterLock::acquire(&db, "pid 1 on alpha").unwrap();
        assert_eq!(first.path(), dir.path().join("study.sqlite.lock"));
        let e = WriterLock::acquire(&db, "pid 2 on beta").unwrap_err();
        let text = e.to_string();
        assert!(
            matches!(&e, LockError::InUse { holder, .. } if holder == "pid 1 on alpha"),
            "{text}"
        );
        assert!(
            text.contains("study.sqlite is in use by another coordinator (pid 1 on alpha"),
            "{text}"
        );
        drop(first);
        // Released (the file stays, and names its last holder until the next one).
        let again = WriterLock::acquire(&db, "pid 3 on gamma").unwrap();
        assert_eq!(
            std::fs::read_to_string(again.path()).unwrap(),
            "pid 3 on gamma\n"
        );
    }
}
