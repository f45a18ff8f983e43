//! The database schema and its migrations, keyed on `PRAGMA user_version`; a coevo database
//! is marked with `PRAGMA application_id`.

use rusqlite::Connection;

/// Marks a coevo database ("COEV").
pub const APPLICATION_ID: i64 = 0x434F_4556;

/// Migrations: entry k takes a database from version k to k + 1.
const MIGRATIONS: &[&str] = &[
    // 0 -> 1: the first schema.
    "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
     CREATE TABLE runs (
        run_id INTEGER PRIMARY KEY,
        query TEXT NOT NULL,
        system TEXT NOT NULL,
        body TEXT NOT NULL,
        repetition INTEGER NOT NULL,
        seed INTEGER NOT NULL,
        config TEXT NOT NULL
     );
     CREATE TABLE individuals (
        run_id INTEGER NOT NULL REFERENCES runs(run_id),
        id INTEGER NOT NULL,
        generation INTEGER NOT NULL,
        parent1 INTEGER,
        parent2 INTEGER,
        body TEXT NOT NULL,
        tree TEXT NOT NULL,
        brain BLOB NOT NULL,
        learned_weights TEXT NOT NULL,
        pre_fitness REAL NOT NULL,
        post_fitness REAL NOT NULL,
        learning_curve TEXT NOT NULL,
        measures TEXT NOT NULL,
        invalid INTEGER NOT NULL,
        invalid_simulations INTEGER NOT NULL,
        simulations INTEGER NOT NULL,
        physics_steps INTEGER NOT NULL,
        science_version INTEGER NOT NULL,
        error TEXT,
        PRIMARY KEY (run_id, id)
     );
     CREATE TABLE generations (
        run_id INTEGER NOT NULL REFERENCES runs(run_id),
        generation INTEGER NOT NULL,
        population TEXT NOT NULL,
        tracker TEXT NOT NULL,
        PRIMARY KEY (run_id, generation)
     );",
    // 1 -> 2: the CPU seconds of each evaluation (NULL where not recorded).
    "ALTER TABLE individuals ADD COLUMN cpu_seconds REAL;",
    // 2 -> 3: when each individual was stored (Unix seconds; NULL before), for `coevo
    // status`'s throughput and ETA. Bookkeeping only: never exported, never part of a result.
    // The two indexes answer `coevo status` without reading the rows (each holds a 49 KB
    // brain: scanning them would hold a reader's lock on the writer for seconds).
    "ALTER TABLE individuals ADD COLUMN stored_at REAL;
     CREATE INDEX individuals_progress
        ON individuals (run_id, simulations, cpu_seconds, error IS NOT NULL);
     CREATE INDEX individuals_stored_at ON individuals (stored_at);",
];

/// The schema version this build writes.
pub const SCHEMA_VERSION: i64 = MIGRATIONS.len() as i64;

/// Brings a database (new, or of an older version) to [`SCHEMA_VERSION`], in one transaction.
pub fn migrate(conn: &mut Connection, from: i64) -> rusqlite::Result<()> {
    let tx = conn.transaction()?;
    for sql in &MIGRATIONS[from as usize..] {
        tx.execute_batch(sql)?;
    }
    tx.pragma_update(None, "application_id", APPLICATION_ID)?;
    tx.pragma_update(None, "user_version", SCHEMA_VERSION)?;
    tx.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_version_1_database_gains_the_new_columns_and_keeps_its_rows() {
        let mut conn = Connection::open_in_memory().unwrap();
        conn.execute_batch(MIGRATIONS[0]).unwrap();
        conn.pragma_update(None, "user_version", 1).unwrap();
        conn.execute(
            "INSERT INTO runs VALUES (1, 'bfs', 'lamarckian', 'evolving', 0, 7, '')",
            [],
        )
        .unwrap();
        migrate(&mut conn, 1).unwrap();
        let version: i64 = conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .unwrap();
        assert_eq!(version, SCHEMA_VERSION);
        assert_eq!(SCHEMA_VERSION, 3);
        let runs: i64 = conn
            .query_row("SELECT COUNT(*) FROM runs", [], |r| r.get(0))
            .unwrap();
        assert_eq!(runs, 1);
        // The new columns exist and read NULL for old rows.
        conn.execute_batch("SELECT cpu_seconds, stored_at FROM individuals")
            .unwrap();
    }
}
