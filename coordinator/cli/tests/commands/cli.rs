//! The `coevo body` command-line contract: names, output keys, errors.

use super::binary::{coevo, run_ok};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn ok_json(args: &[&str]) -> Value {
    serde_json::from_str(&run_ok(args)).expect("JSON on stdout")
}

fn fails_with(args: &[&str], needle: &str) {
    let out = coevo(args);
    assert!(!out.status.success(), "coevo {args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "one-line error expected: {err}"
    );
    assert!(
        err.contains(needle),
        "error for {args:?} should mention {needle:?}: {err}"
    );
}

fn reference_bodies() -> Vec<Value> {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../common/tests/data/morph_measures.json");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["bodies"].as_array().unwrap().clone()
}

fn write(dir: &Path, name: &str, value: &Value) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string(value).unwrap()).unwrap();
    p
}

#[test]
fn measures_prints_every_key_and_every_cell() {
    let dir = tempfile::tempdir().unwrap();
    let body = reference_bodies()
        .into_iter()
        .find(|b| b["name"] == "mixed_rotations_3d")
        .unwrap();
    let file = write(dir.path(), "t.json", &body["tree"]);
    let out = ok_json(&["body", "measures", file.to_str().unwrap()]);
    let keys: Vec<&str> = out
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    assert_eq!(
        keys,
        [
            "m",
            "b",
            "h",
            "leaves",
            "depth",
            "width",
            "height",
            "rel_size",
            "proportion",
            "rel_num_limbs",
            "symmetry",
            "branching",
            "coverage",
            "rel_num_bricks",
            "rel_num_hinges",
            "length_of_limbs",
            "joints",
            "cells"
        ]
    );
    assert_eq!(out["m"], body["measures"]["num_modules"]);
    for m in body["measures"]["modules_dfs"].as_array().unwrap() {
        let path = m["path"].as_str().unwrap();
        assert_eq!(
            out["cells"][path], m["grid_cell_rel_core"],
            "cell of {path}"
        );
    }
}

#[test]
fn ted_prints_the_distance() {
    let dir = tempfile::tempdir().unwrap();
    let bodies = reference_bodies();
    let find = |n: &str| bodies.iter().find(|b| b["name"] == n).unwrap()["tree"].clone();
    let a = write(dir.path(), "a.json", &find("plus_4_hinges"));
    let b = write(dir.path(), "b.json", &find("plus_4_hinge_brick_limbs"));
    let out = ok_json(&["body", "ted", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert_eq!(out, serde_json::json!({"ted": 12}));
}

#[test]
fn random_and_develop_agree_and_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    for query in ["bfs", "random"] {
        let r = ok_json(&["body", "random", "--query", query, "--seed", "5"]);
        assert_eq!(
            r,
            ok_json(&["body", "random", "--query", query, "--seed", "5"])
        );
        assert_ne!(
            r,
            ok_json(&["body", "random", "--query", query, "--seed", "6"])
        );
        let whole = write(dir.path(), "whole.json", &r);
        let genome = write(dir.path(), "genome.json", &r["genome"]);
        for file in [whole, genome] {
            let tree = ok_json(&["body", "develop", file.to_str().unwrap(), "--query", query]);
            assert_eq!(tree, r["tree"], "{query}");
        }
        // The printed tree is a valid input to the other commands.
        let tree = write(dir.path(), "tree.json", &r["tree"]);
        let m = ok_json(&["body", "measures", tree.to_str().unwrap()]);
        assert!(m["m"].as_u64().unwrap() <= 10);
    }
}

#[test]
fn bad_input_gives_a_one_line_error_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &["body", "measures", "/no/such/tree.json"],
        "cannot read /no/such/tree.json",
    );
    let broken = dir.path().join("broken.json");
    std::fs::write(&broken, "{\"type\": \"core\",").unwrap();
    fails_with(
        &["body", "measures", broken.to_str().unwrap()],
        "not valid JSON",
    );
    let bad_face = write(
        dir.path(),
        "face.json",
        &serde_json::json!({"type": "core", "children": {"front": {"type": "hinge", "children": {"attachment": {"type": "brick", "children": {"back": {"type": "brick"}}}}}}}),
    );
    fails_with(
        &["body", "measures", bad_face.to_str().unwrap()],
        "`front/attachment/back`",
    );
    let bad_type = write(
        dir.path(),
        "type.json",
        &serde_json::json!({"type": "wheel"}),
    );
    fails_with(
        &[
            "body",
            "ted",
            bad_type.to_str().unwrap(),
            bad_face.to_str().unwrap(),
        ],
        "wheel",
    );
    // A tree is not a genome.
    let tree = write(
        dir.path(),
        "tree.json",
        &serde_json::json!({"type": "core"}),
    );
    fails_with(
        &["body", "develop", tree.to_str().unwrap(), "--query", "bfs"],
        "not a valid body genotype",
    );
    let out = coevo(&["body", "random", "--query", "sideways"]);
    assert!(!out.status.success());
}

#[test]
fn every_command_explains_itself() {
    for args in [
        vec!["--help"],
        vec!["body", "--help"],
        vec!["body", "measures", "--help"],
        vec!["body", "ted", "--help"],
        vec!["body", "random", "--help"],
        vec!["body", "develop", "--help"],
        vec!["body", "mjcf", "--help"],
        vec!["eval", "--help"],
        vec!["bench", "--help"],
    ] {
        let out = coevo(&args);
        assert!(out.status.success(), "{args:?}");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Usage: coevo"), "{args:?}: {text}");
    }
}

fn plus10(dir: &Path) -> PathBuf {
    let body = reference_bodies()
        .into_iter()
        .find(|b| b["name"] == "plus_4_limbs_plus_extra_hinge_10mod")
        .unwrap();
    write(dir, "plus10.json", &body["tree"])
}

#[test]
fn eval_reports_fitness_position_sanity_and_cost() {
    let dir = tempfile::tempdir().unwrap();
    let tree = plus10(dir.path());
    let csv = dir.path().join("t.csv");
    let out = ok_json(&[
        "eval",
        "--tree",
        tree.to_str().unwrap(),
        "--seed",
        "1",
        "--sim-seconds",
        "10",
        "--json",
        "--trajectory",
        csv.to_str().unwrap(),
    ]);
    for key in [
        "fitness",
        "final_position",
        "sanity",
        "simulations",
        "steps",
        "cpu_seconds",
    ] {
        assert!(out.get(key).is_some(), "missing {key}: {out}");
    }
    for key in ["max_joint_gap_m", "max_penetration_m", "max_body_speed_mps"] {
        assert!(out["sanity"][key].as_f64().unwrap() >= 0.0, "{key}");
    }
    assert_eq!(out["simulations"], 1);
    // 10 s at the default physics rate.
    let hz = coevo_common::config::EvalConfig::default()
        .physics
        .physics_hz;
    assert_eq!(out["steps"], 10 * u64::from(hz));
    assert_eq!(out["final_position"].as_array().unwrap().len(), 3);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "t,x,y,z,yaw");
    assert_eq!(lines.len(), 1 + 51, "samples at t = 0, 0.2, ..., 10");
    // The same run twice gives the same numbers.
    let again = ok_json(&[
        "eval",
        "--tree",
        tree.to_str().unwrap(),
        "--seed",
        "1",
        "--sim-seconds",
        "10",
        "--json",
    ]);
    assert_eq!(again["fitness"], out["fitness"]);
    // Text output names the figures.
    let text = coevo(&[
        "eval",
        "--tree",
        tree.to_str().unwrap(),
        "--sim-seconds",
        "2",
    ]);
    let text = String::from_utf8_lossy(&text.stdout);
    for word in [
        "fitness",
        "final position",
        "sanity",
        "simulations",
        "CPU seconds",
    ] {
        assert!(text.contains(word), "{text}");
    }
}

#[test]
fn eval_learn_runs_the_learning_job() {
    let dir = tempfile::tempdir().unwrap();
    let tree = plus10(dir.path());
    let learn = |threads: &str| {
        ok_json(&[
            "eval",
            "--tree",
            tree.to_str().unwrap(),
            "--learn",
            "--revde-iterations",
            "1",
            "--sim-seconds",
            "2",
            "--threads",
            threads,
            "--json",
        ])
    };
    let out = learn("1");
    assert_eq!(out["simulations"], 40);
    assert_eq!(out["threads"], 1);
    assert_eq!(out["helper_cpu_seconds"], 0.0, "one thread lends nothing");
    assert!(out["fitness"].as_f64().unwrap() >= out["pre_fitness"].as_f64().unwrap());
    // The batches' episodes on three threads: other threads did part of the work, and the
    // learned brain is the same, bit for bit.
    let three = learn("3");
    assert_eq!(three["threads"], 3);
    assert!(
        three["helper_cpu_seconds"].as_f64().unwrap() > 0.0,
        "{three}"
    );
    for key in [
        "weights",
        "fitness",
        "pre_fitness",
        "final_position",
        "steps",
    ] {
        assert_eq!(three[key], out[key], "{key} differs on 3 threads");
    }
    // No threads is refused, and so are threads without learning, naming the flag.
    for args in [&["--learn", "--threads", "0"][..], &["--threads", "2"][..]] {
        let mut cmd = vec!["eval", "--tree", tree.to_str().unwrap()];
        cmd.extend_from_slice(args);
        let refused = coevo(&cmd);
        assert!(!refused.status.success(), "{args:?} accepted");
        let err = String::from_utf8_lossy(&refused.stderr);
        assert!(err.contains("--threads"), "{args:?}: {err}");
    }
    // Without learning there is no pool to report.
    let once = ok_json(&[
        "eval",
        "--tree",
        tree.to_str().unwrap(),
        "--sim-seconds",
        "2",
        "--json",
    ]);
    assert!(once["threads"].is_null(), "{once}");
}

#[test]
fn bench_reports_the_speed_keys() {
    let out = ok_json(&[
        "bench",
        "--json",
        "--runs",
        "1",
        "--robots",
        "plus10,random-3",
        "--sim-seconds",
        "2",
        "--revde-iterations",
        "0",
    ]);
    for key in [
        "robot",
        "sim_seconds",
        "physics_hz",
        "solver_iterations",
        "runs",
        "cpu_seconds_median",
        "realtime_factor_median",
        "us_per_step_median",
        "sanity",
        "bodies",
        "learning_job",
    ] {
        assert!(out.get(key).is_some(), "missing {key}");
    }
    assert_eq!(out["robot"], "plus10");
    assert_eq!(out["bodies"].as_array().unwrap().len(), 2);
    assert_eq!(out["learning_job"]["simulations"], 10);
    assert!(out["realtime_factor_median"].as_f64().unwrap() > 0.0);
    // The evolved set: every body timed, grouped by hinge count, and the projection.
    let set = coevo_coordinator::bench::EvolvedSet::embedded().unwrap();
    let evolved = &out["evolved"];
    assert_eq!(
        evolved["bodies"].as_array().unwrap().len(),
        set.bodies.len()
    );
    let per: Vec<&serde_json::Value> = evolved["per_hinges"].as_array().unwrap().iter().collect();
    let mut hinges: Vec<usize> = set.bodies.iter().map(|b| b.1).collect();
    hinges.sort_unstable();
    hinges.dedup();
    assert_eq!(per.len(), hinges.len(), "{per:?}");
    assert!(
        per.iter()
            .all(|h| h["realtime_factor_median"].as_f64().unwrap() > 0.0)
    );
    assert!(evolved["realtime_factor_median"].as_f64().unwrap() > 0.0);
    let paper = &out["paper_run"];
    assert_eq!(paper["robots"], 775);
    assert_eq!(paper["simulations_per_robot"], 280);
    assert_eq!(
        paper["sim_seconds"], 40.0,
        "a paper episode, whatever the bench's"
    );
    assert_eq!(paper["timed_with"]["sim_seconds"], 2.0);
    assert_eq!(
        paper["paper_settings"], false,
        "2-s episodes are not the paper's"
    );
    // The projection from the figures it reports: each hinge count at its median speed, over
    // the set's hinge distribution.
    let speeds: std::collections::BTreeMap<usize, f64> = per
        .iter()
        .map(|h| {
            (
                h["hinges"].as_u64().unwrap() as usize,
                h["realtime_factor_median"].as_f64().unwrap(),
            )
        })
        .collect();
    let cpu = coevo_coordinator::bench::cpu_seconds_per_robot(
        &speeds,
        &set.hinge_distribution,
        280,
        40.0,
    )
    .unwrap();
    let hours = out["paper_run_core_hours"].as_f64().unwrap();
    assert!(
        (hours - 775.0 * cpu / 3600.0).abs() < 1e-9 * hours,
        "{hours} vs {cpu}"
    );
    // Without the set.
    let without = ok_json(&[
        "bench",
        "--json",
        "--runs",
        "1",
        "--robots",
        "plus10",
        "--sim-seconds",
        "2",
        "--no-learning-job",
        "--no-evolved",
    ]);
    assert!(without.get("evolved").is_none() && without.get("paper_run_core_hours").is_none());
    fails_with(
        &["bench", "--robots", "wheelbarrow"],
        "unknown robot `wheelbarrow`",
    );
    // An out-of-range physics flag names its configuration key and the allowed range.
    fails_with(
        &[
            "bench",
            "--robots",
            "plus10",
            "--contact-prediction-m",
            "0.5",
        ],
        "physics.contact_prediction_m = 0.5: must be more than 0 and at most 0.1",
    );
    fails_with(
        &["bench", "--robots", "plus10", "--physics-hz", "44"],
        "control.control_hz",
    );
}

#[test]
fn mjcf_prints_a_mujoco_model() {
    let dir = tempfile::tempdir().unwrap();
    let out = coevo(&["body", "mjcf", plus10(dir.path()).to_str().unwrap()]);
    assert!(out.status.success());
    let xml = String::from_utf8_lossy(&out.stdout);
    assert!(xml.starts_with("<mujoco"));
    assert_eq!(xml.matches("type=\"hinge\"").count(), 5);
    assert_eq!(xml.matches("<general ").count(), 5);
}

#[test]
fn eval_refuses_bad_robots_clearly() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &["eval", "--tree", "/no/tree.json"],
        "cannot read /no/tree.json",
    );
    // 11 hinges in a row would leave the 21 x 21 brain grid; as 12 modules they are refused
    // first, by the module limit (no body within the limit can leave the grid).
    let mut t = serde_json::json!({"type": "hinge"});
    for _ in 0..10 {
        t = serde_json::json!({"type": "hinge", "children": {"attachment": t}});
    }
    let snake = write(
        dir.path(),
        "snake.json",
        &serde_json::json!({"type": "core", "children": {"front": t}}),
    );
    fails_with(
        &["eval", "--tree", snake.to_str().unwrap()],
        "the body has 12 modules, more than the limit of 10 (--max-modules)",
    );
    let brain = write(
        dir.path(),
        "brain.json",
        &serde_json::json!({"format": 1, "rows": 440, "slots": 14, "weights": []}),
    );
    fails_with(
        &[
            "eval",
            "--tree",
            plus10(dir.path()).to_str().unwrap(),
            "--brain",
            brain.to_str().unwrap(),
        ],
        "not a valid brain genotype",
    );
}

/// The capacity benchmark end to end at a tiny size: its fake workers run in another
/// process, every job comes back, and the figures it promises are there and sane.
#[test]
fn bench_dispatch_drives_fake_workers_in_another_process_and_reports_its_figures() {
    let r = ok_json(&[
        "bench-dispatch",
        "--workers",
        "3",
        "--slots",
        "2",
        "--jobs",
        "24",
        "--heartbeat-interval-ms",
        "50",
        "--json",
    ]);
    assert_eq!(r["workers_connected"], 3, "{r}");
    assert_eq!(r["jobs"], 24, "{r}");
    assert_eq!(r["job_brain_bytes"], 440 * 14 * 8, "paper-size brains");
    // Of which a job carries only its body's rows (at most 10 of 440).
    let sent = r["job_wire_bytes_mean"].as_f64().unwrap();
    assert!(sent > 100.0 && sent < 20_000.0, "{r}");
    let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {r}"));
    assert!(f("jobs_per_second") > 0.0);
    // Checking a result against its job is measured, and is a part of a job's time (on the
    // coordinator's 2 runtime threads, at most twice the time between two results).
    let check = f("check_result_us_per_job");
    assert!(check > 0.0 && check < 2e6 / f("jobs_per_second"), "{r}");
    assert!(f("lease_latency_p50_ms") >= 0.0);
    assert!(f("lease_latency_p99_ms") >= f("lease_latency_p50_ms"));
    assert!(f("heartbeats_per_second") > 0.0, "{r}");
    assert!(f("peak_rss_mb") >= f("rss_before_batch_mb") && f("rss_before_batch_mb") > 0.0);
}

/// `--log-format json`: every line the coordinator writes to stderr is a JSON object, the
/// progress lines included (as `coevo::progress` events).
#[test]
fn json_logs_make_every_stderr_line_a_json_object() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("j.sqlite");
    let out = coevo(&[
        "--log-format",
        "json",
        "run",
        "--preset",
        "smoke",
        "--seed",
        "7",
        "--threads",
        "2",
        "--db",
        &db.to_string_lossy(),
        // Serving too: its "listening" line is an event as well.
        "--listen",
        "127.0.0.1:0",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("coordinator listening on 127.0.0.1:"),
        "{stderr}"
    );
    let events: Vec<Value> = stderr
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect();
    assert!(
        events
            .iter()
            .any(|e| e["target"] == "coevo::progress" && e["fields"]["total"].as_u64().is_some()),
        "{stderr}"
    );
}

#[test]
fn eval_gives_a_body_without_hinges_fitness_0_as_the_evaluation_does() {
    let dir = tempfile::tempdir().unwrap();
    let tree = write(
        dir.path(),
        "bricks.json",
        &serde_json::json!({"type": "core", "children": {"front": {"type": "brick"}}}),
    );
    let v = ok_json(&["eval", "--tree", tree.to_str().unwrap(), "--json"]);
    assert_eq!(v["fitness"].as_f64(), Some(0.0), "{v}");
    assert_eq!(v["simulations"].as_u64(), Some(0), "{v}");
    assert_eq!(v["hinges"].as_u64(), Some(0), "{v}");
}
