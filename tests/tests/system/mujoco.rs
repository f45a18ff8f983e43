//! The MJCF export in a real MuJoCo: MuJoCo 2.3.7 (the version Revolve2 1.2.4, the study's
//! tool, pins) and a current MuJoCo, each in a Python venv made from the package registry
//! (`target/python/`, kept for reruns), load the exported "+" robot of ten modules and a
//! random body, weigh them (0.815 kg for the "+"), count their actuators, and step them
//! without MuJoCo's divergence warning; `tools/mujoco_replay.py` drives a stored robot's
//! model with the servo targets `coevo replay --targets` wrote. No registry: the test fails
//! saying so; it never skips.

use coevo_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// MuJoCo 2.3.7 and the current release at the time of writing (pinned, so the test checks
/// the same MuJoCo every day; raise it on purpose).
const MUJOCO: [(&str, &str); 2] = [("mujoco-2.3.7", "2.3.7"), ("mujoco-4.1.0", "4.1.0")];

fn tool() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/mujoco_replay.py")
}

fn python(which: (&str, &str)) -> PathBuf {
    python_venv(which.0, &format!("mujoco=={}", which.1))
}

/// Runs the tool with `args` in `python`; its one JSON line.
fn mujoco_tool(python: &Path, args: &[&Path]) -> Value {
    let mut c = std::process::Command::new(python);
    c.arg(tool());
    for a in args {
        c.arg(a);
    }
    let out = c.output().expect("run mujoco_replay.py");
    assert!(
        out.status.success(),
        "mujoco_replay.py {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "mujoco_replay.py printed `{}`: {e}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn write_tree(dir: &Path, name: &str, tree: &Value) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, tree.to_string()).unwrap();
    path
}

fn mjcf_of(dir: &Path, tree: &Path) -> PathBuf {
    let out = coevo(&["body", "mjcf", tree.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = tree.with_extension("xml");
    std::fs::write(&path, &out.stdout).unwrap();
    assert!(path.starts_with(dir));
    path
}

#[test]
fn the_mjcf_export_loads_weighs_and_steps_in_mujoco_2_3_and_current() {
    let dir = tempfile::tempdir().unwrap();
    let bodies: Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../common/tests/data/morph_measures.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let plus10 = bodies["bodies"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["name"] == "plus_4_limbs_plus_extra_hinge_10mod")
        .unwrap()["tree"]
        .clone();
    let random = coevo(&["body", "random", "--query", "bfs", "--seed", "3"]);
    assert!(random.status.success());
    let random: Value = serde_json::from_slice(&random.stdout).unwrap();
    let hinges_of = |t: &Value| t.to_string().matches("\"hinge\"").count();
    let models = [
        (
            "plus10",
            mjcf_of(dir.path(), &write_tree(dir.path(), "plus10.json", &plus10)),
            Some(0.815),
            hinges_of(&plus10),
        ),
        (
            "random",
            mjcf_of(
                dir.path(),
                &write_tree(dir.path(), "random.json", &random["tree"]),
            ),
            None,
            hinges_of(&random["tree"]),
        ),
    ];
    assert_eq!(models[0].3, 5, "the \"+\" of ten modules has five hinges");
    assert!(models[1].3 > 0, "the random body has hinges");
    for which in MUJOCO {
        let python = python(which);
        for (name, xml, mass, hinges) in &models {
            let r = mujoco_tool(&python, &[Path::new("check"), xml]);
            let what = format!("{name} in MuJoCo {}: {r}", which.1);
            assert_eq!(r["mujoco_version"], which.1, "{what}");
            assert_eq!(r["actuators"].as_u64(), Some(*hinges as u64), "{what}");
            assert_eq!(r["hinges"].as_u64(), Some(*hinges as u64), "{what}");
            if let Some(m) = mass {
                assert!(
                    (r["total_mass"].as_f64().unwrap() - m).abs() < 1e-9,
                    "{what}"
                );
            }
            assert_eq!(r["finite"], true, "{what}");
            assert_eq!(r["unstable_warnings"], 0, "{what}");
            let z = r["core_position"][2].as_f64().unwrap();
            assert!(
                (0.0..0.5).contains(&z),
                "the core rests on the floor: {what}"
            );
        }
    }
}

#[test]
fn a_stored_robot_replays_in_mujoco_with_the_servo_targets_rapier_used() {
    let dir = tempfile::tempdir().unwrap();
    // A smoke run (the harness's; its database is DIR/run.sqlite), and its best robot with
    // hinges.
    let individuals = local_export(
        dir.path(),
        "run",
        &["run", "--preset", "smoke", "--seed", "7"],
    );
    let db = dir.path().join("run.sqlite");
    let (xml, targets) = (dir.path().join("best.xml"), dir.path().join("best.csv"));
    let best = best_individual(&individuals);
    let replayed = coevo(&[
        "replay",
        "--db",
        db.to_str().unwrap(),
        "--individual",
        &best.to_string(),
        "--mjcf",
        xml.to_str().unwrap(),
        "--targets",
        targets.to_str().unwrap(),
    ]);
    assert!(
        replayed.status.success(),
        "{}",
        String::from_utf8_lossy(&replayed.stderr)
    );
    let rapier: Value = serde_json::from_slice(&replayed.stdout).unwrap();
    let csv = std::fs::read_to_string(&targets).unwrap();
    let hinges = rapier["hinges"].as_u64().unwrap() as usize;
    let header = csv.lines().nth(1).unwrap();
    assert_eq!(header.split(',').count(), hinges + 1, "{header}");
    // One row per control step of the episode: 5 s of the smoke preset at 5 Hz.
    let rows = csv.lines().count() - 2;
    assert_eq!(rows, 25, "{csv}");
    // `coevo eval --targets` drives the same body open loop with those targets: the same
    // episode as the closed-loop replay (the steering is in the targets), bit for bit.
    let tree = dir.path().join("best-tree.json");
    let read = std::process::Command::new("python3")
        .args([
            "-c",
            "import sqlite3,sys; c=sqlite3.connect(sys.argv[1]); \
             open(sys.argv[3],'w').write(c.execute('SELECT tree FROM individuals WHERE id = ?', \
             (int(sys.argv[2]),)).fetchone()[0])",
            db.to_str().unwrap(),
            &best.to_string(),
            tree.to_str().unwrap(),
        ])
        .status()
        .expect("python3");
    assert!(read.success());
    let open_loop = coevo(&[
        "eval",
        "--tree",
        tree.to_str().unwrap(),
        "--targets",
        targets.to_str().unwrap(),
        "--sim-seconds",
        "5",
        "--json",
    ]);
    assert!(
        open_loop.status.success(),
        "{}",
        String::from_utf8_lossy(&open_loop.stderr)
    );
    let open: Value = serde_json::from_slice(&open_loop.stdout).unwrap();
    assert_eq!(open["open_loop"], true, "{open}");
    assert_eq!(open["target_rows"].as_u64(), Some(rows as u64), "{open}");
    assert_eq!(
        open["displacement"].as_f64(),
        rapier["displacement"].as_f64(),
        "open loop {open}, replay {rapier}"
    );
    // A targets file for another body is refused, naming the file and the counts.
    let short = dir.path().join("short.csv");
    std::fs::write(&short, "t\n0\n").unwrap();
    let refused = coevo(&[
        "eval",
        "--tree",
        tree.to_str().unwrap(),
        "--targets",
        short.to_str().unwrap(),
    ]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("short.csv") && err.contains("0 hinge column(s)"),
        "{err}"
    );
    for which in MUJOCO {
        let r = mujoco_tool(&python(which), &[Path::new("replay"), &xml, &targets]);
        let what = format!("MuJoCo {}: {r}", which.1);
        assert_eq!(r["control_steps"].as_u64(), Some(rows as u64), "{what}");
        assert_eq!(r["finite"], true, "{what}");
        assert_eq!(r["unstable_warnings"], 0, "{what}");
        let d = r["mujoco_displacement"].as_f64().unwrap();
        assert!(d.is_finite() && d < 10.0, "{what}");
        assert_eq!(
            r["rapier_displacement"].as_f64(),
            rapier["displacement"].as_f64(),
            "{what}"
        );
    }
}

/// The id of the fittest robot with hinges in a `coevo export individuals` CSV.
fn best_individual(csv: &str) -> u64 {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };
    let (id, hinges, fitness) = (col("id"), col("h"), col("post_fitness"));
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[hinges].parse::<f64>().unwrap_or(0.0) > 0.0)
        .max_by(|a, b| {
            let f = |r: &Vec<&str>| r[fitness].parse::<f64>().unwrap_or(f64::MIN);
            f(a).total_cmp(&f(b))
        })
        .map(|f| f[id].parse().unwrap())
        .expect("a robot with hinges")
}

/// `tools/engine_cost.py` (cost at equal accuracy, docs/science.md section 11) on two bodies of
/// the evolved set, 2-s episodes and short ladders, in the current MuJoCo's venv: both engines
/// are checked against their own references, each chosen step meets the tolerance, and the
/// ratio of the costs is a positive number.
#[test]
fn the_equal_accuracy_tool_compares_both_engines_against_their_references() {
    let dir = tempfile::tempdir().unwrap();
    let tool = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/engine_cost.py");
    let json = dir.path().join("cost.json");
    let out = std::process::Command::new(python(MUJOCO[1]))
        .arg(tool)
        .args(["--coevo", bin_dir().join("coevo").to_str().unwrap()])
        .args(["--out", dir.path().join("cache").to_str().unwrap()])
        .args(["--bodies", "2", "--sim-seconds", "2", "--check-bodies", "0"])
        .args(["--coevo-ladder", "40,240x8:full:off"])
        .args(["--mujoco-ladder", "20,1"])
        .args([
            "--mujoco-reference-ms",
            "1",
            "--timing-repeats",
            "0",
            "--quiet",
        ])
        .args(["--tolerance", "0.5", "--json", json.to_str().unwrap()])
        .output()
        .expect("run engine_cost.py");
    assert!(
        out.status.success(),
        "engine_cost.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["bodies"].as_array().unwrap().len(), 2, "{v}");
    assert_eq!(v["meta"]["mujoco_version"], MUJOCO[1].1, "{v}");
    for engine in ["coevo", "mujoco"] {
        assert!(v["chosen"][engine].is_string(), "{engine}: {v}");
    }
    let ratio = v["ratio"]["total"].as_f64().unwrap();
    assert!(ratio.is_finite() && ratio > 0.0, "{v}");
}
