//! Experiments end to end with the real binary: results do not depend on the thread count,
//! a run killed with `kill -9` resumes to the same results, a study completes, and a corrupt
//! or foreign database is refused without being modified.

use super::binary::{command, run_ok};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn export(db: &Path) -> String {
    run_ok(&[
        "export",
        "individuals",
        "--db",
        db.to_str().unwrap(),
        "--format",
        "csv",
    ])
}

fn smoke(db: &Path, threads: &str) {
    run_ok(&[
        "run",
        "--preset",
        "smoke",
        "--seed",
        "7",
        "--threads",
        threads,
        "--db",
        db.to_str().unwrap(),
        "--quiet",
    ]);
}

/// A copy at `db` of the smoke run with seed 7 on 2 threads, which is made once per test
/// binary (in cargo's temporary directory for tests) for the tests that read it or alter a copy
/// of it: it is the same run each time, and 6 of them were most of this binary's time.
fn smoke_copy(db: &Path) {
    static TEMPLATE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    let template = TEMPLATE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
        let path = dir.join(format!("experiments-smoke-{}.sqlite", std::process::id()));
        // Templates of earlier test processes that have ended (a live one keeps its own).
        for old in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let name = old.file_name().to_string_lossy().into_owned();
            let pid = name
                .strip_prefix("experiments-smoke-")
                .and_then(|rest| rest.split('.').next());
            if let Some(pid) = pid
                && !Path::new("/proc").join(pid).exists()
            {
                let _ = std::fs::remove_file(old.path());
            }
        }
        smoke(&path, "2");
        path
    });
    // The run has exited: SQLite checkpointed its write-ahead log into the file and removed it.
    let wal = PathBuf::from(format!("{}-wal", template.display()));
    assert!(
        !wal.exists(),
        "the smoke run left its log behind: {}",
        wal.display()
    );
    std::fs::copy(template, db).expect("copy the smoke run");
}

fn db(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

#[test]
fn thread_count_does_not_change_the_results() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (db(&dir, "a.sqlite"), db(&dir, "b.sqlite"));
    smoke(&a, "1");
    smoke_copy(&b);
    let (ea, eb) = (export(&a), export(&b));
    assert_eq!(ea, eb);
    // 6 + 3 + 3 individuals and a header.
    assert_eq!(ea.lines().count(), 13);
    assert!(ea.starts_with("run,query,system,body,repetition,seed,generation,id,parent1,parent2,pre_fitness,post_fitness,invalid"));
    // JSON lines too.
    let jsonl = run_ok(&[
        "export",
        "individuals",
        "--db",
        a.to_str().unwrap(),
        "--format",
        "jsonl",
    ]);
    assert_eq!(jsonl.lines().count(), 12);
    let first: serde_json::Value = serde_json::from_str(jsonl.lines().next().unwrap()).unwrap();
    assert_eq!(first["generation"], 0);
    // A database that holds a run is not overwritten.
    let out = command()
        .args([
            "run",
            "--preset",
            "smoke",
            "--db",
            a.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("already holds an experiment"));
}

/// Individuals stored so far, read through the export (0 while the database is not there).
fn stored(db: &Path) -> usize {
    match command()
        .args(["export", "individuals", "--db", db.to_str().unwrap()])
        .output()
    {
        Ok(out) if out.status.success() => String::from_utf8_lossy(&out.stdout)
            .lines()
            .count()
            .saturating_sub(1),
        _ => 0,
    }
}

#[test]
fn a_run_killed_with_sigkill_resumes_to_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let reference = db(&dir, "ref.sqlite");
    smoke_copy(&reference);
    let c = db(&dir, "c.sqlite");
    let mut child = command()
        .args([
            "run",
            "--preset",
            "smoke",
            "--seed",
            "7",
            "--threads",
            "1",
            "--db",
            c.to_str().unwrap(),
            "--quiet",
        ])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once some, but not all, individuals are stored.
    let start = Instant::now();
    while stored(&c) < 3 && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let at_kill = stored(&c);
    assert!(at_kill >= 3, "nothing was stored before the kill");
    assert!(
        at_kill < 12,
        "the run finished before the kill; make the test run longer"
    );
    run_ok(&[
        "run",
        "--resume",
        "--db",
        c.to_str().unwrap(),
        "--threads",
        "2",
        "--quiet",
    ]);
    assert_eq!(export(&c), export(&reference));
    // Resuming a finished run changes nothing.
    run_ok(&["run", "--resume", "--db", c.to_str().unwrap(), "--quiet"]);
    assert_eq!(export(&c), export(&reference));
}

#[test]
fn a_smoke_study_completes_with_every_condition_and_its_control() {
    let dir = tempfile::tempdir().unwrap();
    let s = db(&dir, "study.sqlite");
    run_ok(&[
        "study",
        "--preset",
        "smoke",
        "--runs",
        "2",
        "--seed",
        "1",
        "--db",
        s.to_str().unwrap(),
        "--quiet",
    ]);
    let csv = export(&s);
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    // 2 queries x 2 systems x 2 body modes x 2 repetitions = 16 runs of 12 individuals.
    assert_eq!(rows.len(), 16 * 12);
    let conditions: std::collections::BTreeSet<(&str, &str, &str)> =
        rows.iter().map(|r| (r[1], r[2], r[3])).collect();
    assert_eq!(conditions.len(), 8);
    // The frozen control of a condition starts from its run's initial robots: same
    // generation-0 bodies (measures) for the same repetition.
    let gen0 = |body: &str| -> Vec<String> {
        rows.iter()
            .filter(|r| {
                r[1] == "bfs" && r[2] == "lamarckian" && r[3] == body && r[4] == "0" && r[6] == "0"
            })
            .map(|r| r[14..].join(","))
            .collect()
    };
    assert_eq!(gen0("evolving"), gen0("frozen"));
    // Frozen runs only ever hold their initial bodies.
    let frozen_bodies: std::collections::BTreeSet<String> = rows
        .iter()
        .filter(|r| r[3] == "frozen" && r[0] == rows.iter().find(|x| x[3] == "frozen").unwrap()[0])
        .map(|r| r[14..].join(","))
        .collect();
    assert!(frozen_bodies.len() <= 6);

    // `tools/evolved_bodies.py` makes `coevo bench`'s evolved set from such a database: the
    // hinge counts of every evaluated individual of the evolving runs (8 of 12 each), and
    // bodies with hinges from their final populations that the bench reads back.
    let out = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/evolved_bodies.py"))
        .arg(&s)
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let set = coevo_coordinator::bench::EvolvedSet::parse(&text).unwrap();
    // Column 16 is `h`, the hinges (no robot of this study fails, so all of them count).
    let mut hinges = std::collections::BTreeMap::new();
    for r in rows.iter().filter(|r| r[3] == "evolving") {
        *hinges
            .entry(r[16].parse::<usize>().unwrap())
            .or_insert(0u64) += 1;
    }
    assert_eq!(set.hinge_distribution, hinges);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 8);
    assert!(runs.iter().all(|r| r["final_generation"] == 2), "{runs:?}");
    assert!(!set.bodies.is_empty());
    assert!(set.bodies.iter().all(|b| (1..=9).contains(&b.1)));
}

#[test]
fn corrupt_and_foreign_databases_are_refused_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let garbage = db(&dir, "garbage.sqlite");
    std::fs::write(&garbage, b"this is not a database, just some bytes........").unwrap();
    let before = std::fs::read(&garbage).unwrap();
    for args in [
        vec![
            "run",
            "--resume",
            "--db",
            garbage.to_str().unwrap(),
            "--quiet",
        ],
        vec!["export", "individuals", "--db", garbage.to_str().unwrap()],
    ] {
        let out = command().args(&args).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("not a coevo database"), "{err}");
    }
    assert_eq!(std::fs::read(&garbage).unwrap(), before);

    // A real coevo database whose science version is another: refused, untouched.
    let a = db(&dir, "a.sqlite");
    smoke_copy(&a);
    let conn_path = a.to_str().unwrap().to_string();
    let status = Command::new("python3")
        .args([
            "-c",
            "import sqlite3,sys; c=sqlite3.connect(sys.argv[1]); c.execute(\"UPDATE meta SET value='999' WHERE key='science_version'\"); c.commit()",
            &conn_path,
        ])
        .status();
    if status.map(|s| s.success()).unwrap_or(false) {
        let before = std::fs::read(&a).unwrap();
        let out = command()
            .args(["run", "--resume", "--db", &conn_path, "--quiet"])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("science version 999")
                && err.contains(&format!(
                    "science version {}",
                    coevo_common::SCIENCE_VERSION
                )),
            "{err}"
        );
        assert_eq!(std::fs::read(&a).unwrap(), before);
    }

    // A missing database, and a bad configuration that names its key.
    let out = command()
        .args(["run", "--resume", "--db", "/no/such.sqlite"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[physics]\nphysics_hz = 44\n").unwrap();
    let out = command()
        .args([
            "run",
            "--preset",
            "smoke",
            "--config",
            bad.to_str().unwrap(),
            "--db",
            db(&dir, "x.sqlite").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("control.control_hz"), "{err}");
    assert!(
        !db(&dir, "x.sqlite").exists(),
        "nothing is created for a bad configuration"
    );
}

#[test]
fn replay_reproduces_every_stored_fitness_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let a = db(&dir, "a.sqlite");
    smoke_copy(&a);
    let csv = dir.path().join("r.csv");
    let xml = dir.path().join("r.xml");
    for id in 0..12 {
        let out = run_ok(&[
            "replay",
            "--db",
            a.to_str().unwrap(),
            "--individual",
            &id.to_string(),
            "--trajectory",
            csv.to_str().unwrap(),
            "--mjcf",
            xml.to_str().unwrap(),
        ]);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["reproduced"], true, "individual {id}: {v}");
        assert!(
            std::fs::read_to_string(&xml)
                .unwrap()
                .starts_with("<mujoco")
        );
        assert!(
            std::fs::read_to_string(&csv)
                .unwrap()
                .starts_with("t,x,y,z,yaw")
        );
    }
    let out = command()
        .args(["replay", "--db", a.to_str().unwrap(), "--individual", "99"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no individual 99"));

    // A replay page that cannot be written: a clear error naming the file, and the database
    // as it was (it is only read).
    let before = std::fs::read(&a).unwrap();
    let nowhere = dir.path().join("no-such-dir").join("r.html");
    let out = command()
        .args([
            "replay",
            "--db",
            a.to_str().unwrap(),
            "--individual",
            "3",
            "--html",
        ])
        .arg(&nowhere)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cannot write") && err.contains("r.html"),
        "{err}"
    );
    assert_eq!(std::fs::read(&a).unwrap(), before);
}

#[test]
fn fidelity_reproduces_the_sample_and_reports_in_fitness_units() {
    let dir = tempfile::tempdir().unwrap();
    let a = db(&dir, "a.sqlite");
    smoke_copy(&a);
    // A cheap reference (the tests' budget), the smoke run's final population.
    let reference = [
        "--physics-hz",
        "80",
        "--solver-iterations",
        "2",
        "--reference-error-robots",
        "2",
    ];
    let mut args = vec!["fidelity", "--db", a.to_str().unwrap(), "--json"];
    args.extend(reference);
    let v: serde_json::Value = serde_json::from_str(&run_ok(&args)).unwrap();
    assert_eq!(v["sample"], "final");
    assert_eq!(v["reference"]["physics_hz"], 80);
    assert_eq!(v["reference"]["contact_recycling"], false);
    assert_eq!(v["finer"]["physics_hz"], 160);
    assert_eq!(v["finer"]["solver_iterations"], 4);
    let robots = v["robots"].as_array().unwrap();
    // The final population (smoke: 6), less robots without hinges or invalid.
    let export = run_ok(&["export", "populations", "--db", a.to_str().unwrap()]);
    let rows: Vec<Vec<u64>> = export
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let last_generation = rows.iter().map(|r| r[1]).max().unwrap();
    let final_ids: Vec<u64> = rows
        .iter()
        .filter(|r| r[1] == last_generation)
        .map(|r| r[3])
        .collect();
    assert!(!robots.is_empty() && robots.len() <= final_ids.len(), "{v}");
    for r in robots {
        assert!(
            final_ids.contains(&r["id"].as_u64().unwrap()),
            "{r} not final"
        );
    }
    let mut last = f64::INFINITY;
    let mut abs = Vec::new();
    let mut finer = 0;
    for r in robots {
        // The run's own physics reproduces the stored fitness exactly (else an error).
        assert_eq!(r["stored_fitness"], r["replayed_fitness"], "{r}");
        let stored = r["stored_fitness"].as_f64().unwrap();
        assert!(stored <= last, "best first: {v}");
        last = stored;
        let reference = r["reference_fitness"].as_f64().unwrap();
        assert!(reference.is_finite() && r["nudged_fitness"].as_f64().unwrap().is_finite());
        assert_eq!(r["difference"].as_f64().unwrap(), reference - stored, "{r}");
        abs.push((reference - stored).abs());
        finer += usize::from(r["finer_fitness"].is_f64());
        // The robots simulated twice as finely are also nudged under the reference.
        assert_eq!(
            r["finer_fitness"].is_f64(),
            r["reference_nudged_fitness"].is_f64(),
            "{r}"
        );
        assert!(r["run"].as_i64().is_some() && r["id"].as_u64().is_some());
    }
    assert_eq!(finer, 2.min(robots.len()), "{v}");
    // The summary is the median of the absolute differences, recomputed here.
    let n = abs.len();
    let median = crate::median_of(&abs);
    let s = &v["summary"];
    assert_eq!(s["robots"], n);
    assert!(
        (s["median_abs_difference"].as_f64().unwrap() - median).abs() < 1e-15,
        "{s}"
    );
    assert!(s["p90_abs_difference"].as_f64().unwrap() >= median, "{s}");
    assert!(s["chaos_floor_median"].as_f64().unwrap() >= 0.0, "{s}");
    assert_eq!(s["reference_error_robots"], 2.min(n));
    assert!(last_generation > 0);
    // `--sample top 1`: one robot, the run's best over all generations.
    let mut args = vec![
        "fidelity",
        "--db",
        a.to_str().unwrap(),
        "--sample",
        "top",
        "--top",
        "1",
        "--json",
    ];
    args.extend(reference);
    let top: serde_json::Value = serde_json::from_str(&run_ok(&args)).unwrap();
    assert_eq!(top["sample"], "top 1");
    assert_eq!(top["robots"].as_array().unwrap().len(), 1);
    assert!(
        top["robots"][0]["stored_fitness"].as_f64().unwrap()
            >= robots[0]["stored_fitness"].as_f64().unwrap()
    );
    // The table form, and a reference the control rate does not divide.
    let mut args = vec!["fidelity", "--db", a.to_str().unwrap()];
    args.extend(reference);
    let table = run_ok(&args);
    assert!(table.contains("|reference - stored| median"), "{table}");
    assert!(table.contains("chaos floor"), "{table}");
    assert!(
        !table.contains("within 10%") && !table.contains("fine / stored"),
        "{table}"
    );
    // `--top` without `--sample top` is refused, not silently ignored.
    let lone_top = command()
        .args(["fidelity", "--db", a.to_str().unwrap(), "--top", "3"])
        .output()
        .unwrap();
    assert!(!lone_top.status.success());
    assert!(
        String::from_utf8_lossy(&lone_top.stderr).contains("--sample top"),
        "{}",
        String::from_utf8_lossy(&lone_top.stderr)
    );
    // A sample of no robot is an error, never a NaN median (issue 30; was: `median NaN`
    // next to "every stored fitness reproduced").
    let none = command()
        .args([
            "fidelity",
            "--db",
            a.to_str().unwrap(),
            "--sample",
            "top",
            "--top",
            "0",
        ])
        .output()
        .unwrap();
    assert!(!none.status.success());
    let said = String::from_utf8_lossy(&none.stderr);
    assert!(
        said.contains("nothing to check: no valid robot with hinges in the sample (top 0)"),
        "{said}"
    );
    let bad = command()
        .args([
            "fidelity",
            "--db",
            a.to_str().unwrap(),
            "--physics-hz",
            "91",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("control_hz"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}

/// Runs a Python sqlite3 statement on `db` (python3 is part of the machine, see README).
fn sql(db: &std::path::Path, statement: &str) {
    let status = Command::new("python3")
        .args([
            "-c",
            "import sqlite3,sys; c=sqlite3.connect(sys.argv[1]); c.execute(sys.argv[2]); c.commit()",
            db.to_str().unwrap(),
            statement,
        ])
        .status()
        .expect("python3");
    assert!(status.success(), "{statement}");
}

#[test]
fn a_changed_fitness_is_not_reproduced_and_an_older_science_version_is_read_never_continued() {
    let dir = tempfile::tempdir().unwrap();
    let a = db(&dir, "a.sqlite");
    smoke_copy(&a);
    let best: serde_json::Value = serde_json::from_str(&run_ok(&[
        "fidelity",
        "--db",
        a.to_str().unwrap(),
        "--sample",
        "top",
        "--top",
        "1",
        "--physics-hz",
        "80",
        "--solver-iterations",
        "1",
        "--reference-error-robots",
        "0",
        "--json",
    ]))
    .unwrap();
    let id = best["robots"][0]["id"].as_u64().unwrap();
    // The best robot's stored fitness, nudged: fidelity refuses to compare.
    sql(
        &a,
        &format!("UPDATE individuals SET post_fitness = post_fitness + 1e-9 WHERE id = {id}"),
    );
    let out = command()
        .args([
            "fidelity",
            "--db",
            a.to_str().unwrap(),
            "--sample",
            "top",
            "--top",
            "1",
            "--physics-hz",
            "80",
            "--reference-error-robots",
            "0",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not reproduced"), "{err}");

    // A database of science version 1 is read (export, status) but not continued.
    sql(
        &a,
        "UPDATE meta SET value = '1' WHERE key = 'science_version'",
    );
    let export = run_ok(&["export", "individuals", "--db", a.to_str().unwrap()]);
    assert!(export.lines().count() > 1);
    let out = command()
        .args(["run", "--resume", "--db", a.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("science version 1"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
