//! `coevo report` end to end: a smoke study's report has every file, non-trivial, and its
//! numbers equal those recomputed here from `coevo export individuals` and `coevo export
//! populations`; a study with conditions missing gets a report that says so; `coevo body
//! draw` writes SVG and PNG and refuses other formats.

use super::binary::{coevo, run_ok};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// A CSV without quoted fields as rows of column -> value.
fn csv(text: &str) -> Vec<HashMap<String, String>> {
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

fn num(row: &HashMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key} = {:?} is not a number", row[key]))
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs())),
        "{what}: report {a}, recomputed {b}"
    );
}

fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

fn label(query: &str, system: &str) -> String {
    let q = if query == "bfs" { "BFS" } else { "Random" };
    let s = if system == "lamarckian" {
        "Lamarckian"
    } else {
        "Darwinian"
    };
    format!("{q} {s}")
}

/// One run's per-generation population means recomputed from the exports.
struct Run {
    condition: String,
    body: String,
    repetition: String,
    /// generation -> (mean post, max post, mean post - pre, cumulative simulations, traits)
    generations: BTreeMap<u32, (f64, f64, f64, f64, Vec<f64>)>,
}

const TRAITS: [&str; 8] = [
    "rel_size",
    "proportion",
    "rel_num_limbs",
    "symmetry",
    "branching",
    "coverage",
    "rel_num_bricks",
    "rel_num_hinges",
];

fn recompute(db: &Path) -> Vec<Run> {
    let d = db.to_str().unwrap();
    let individuals = csv(&run_ok(&["export", "individuals", "--db", d]));
    let populations = csv(&run_ok(&["export", "populations", "--db", d]));
    let mut by_key: HashMap<(String, String), &HashMap<String, String>> = HashMap::new();
    for i in &individuals {
        by_key.insert((i["run"].clone(), i["id"].clone()), i);
    }
    let mut runs: BTreeMap<u64, Run> = BTreeMap::new();
    let mut members: BTreeMap<(u64, u32), Vec<&HashMap<String, String>>> = BTreeMap::new();
    for p in &populations {
        let run: u64 = p["run"].parse().unwrap();
        let g: u32 = p["generation"].parse().unwrap();
        members
            .entry((run, g))
            .or_default()
            .push(by_key[&(p["run"].clone(), p["id"].clone())]);
    }
    for ((run, g), pop) in members {
        let first = pop[0];
        let r = runs.entry(run).or_insert_with(|| Run {
            condition: label(&first["query"], &first["system"]),
            body: first["body"].clone(),
            repetition: first["repetition"].clone(),
            generations: BTreeMap::new(),
        });
        let post: Vec<f64> = pop.iter().map(|i| num(i, "post_fitness")).collect();
        let delta: Vec<f64> = pop
            .iter()
            .map(|i| num(i, "post_fitness") - num(i, "pre_fitness"))
            .collect();
        let sims: f64 = individuals
            .iter()
            .filter(|i| i["run"] == run.to_string() && num(i, "generation") <= f64::from(g))
            .map(|i| num(i, "simulations"))
            .sum();
        let traits = TRAITS
            .iter()
            .map(|t| mean(&pop.iter().map(|i| num(i, t)).collect::<Vec<_>>()))
            .collect();
        r.generations.insert(
            g,
            (
                mean(&post),
                post.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                mean(&delta),
                sims,
                traits,
            ),
        );
    }
    runs.into_values().collect()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_smoke_study_report_has_every_file_and_the_numbers_of_the_export() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("study.sqlite");
    let out = dir.path().join("report");
    let d = db.to_str().unwrap();
    run_ok(&[
        "study", "--preset", "smoke", "--runs", "2", "--seed", "1", "--db", d, "--quiet",
    ]);
    // A cheap reference (the tests' budget; the default is docs/science.md section 11's).
    run_ok(&[
        "report",
        "--db",
        d,
        "--out",
        out.to_str().unwrap(),
        "--fidelity-physics-hz",
        "80",
        "--fidelity-solver-iterations",
        "2",
        "--fidelity-reference-error-robots",
        "3",
    ]);

    // The page names every analysis, and links figures that exist.
    let html = read(&out.join("report.html"));
    let lower = html.to_lowercase();
    for term in [
        "efficacy",
        "efficiency",
        "diversity",
        "learning delta",
        "morphological intelligence",
        "pca",
        "best robots",
        "compute",
        "settings",
        "fidelity",
    ] {
        assert!(lower.contains(term), "report.html does not mention {term}");
    }
    assert!(
        !lower.contains("missing from this study"),
        "a full study lacks nothing"
    );
    let md = read(&out.join("report.md"));
    assert!(md.contains("## Efficacy") && md.contains("figures/fitness.png"));

    // Every drawing of a best-robots figure links to its robot's replay page, which exists,
    // embeds three.js and draws that robot.
    let mut replays = 0;
    for slug in [
        "bfs-lamarckian",
        "bfs-darwinian",
        "random-lamarckian",
        "random-darwinian",
    ] {
        for rank in 1..=3 {
            let href = format!("replays/best_{slug}-{rank}.html");
            assert!(
                html.contains(&format!("<a class=\"replay\" href=\"{href}\"")),
                "report.html does not link {href}"
            );
            assert!(
                md.contains(&format!("]({href})")),
                "report.md does not link {href}"
            );
            let page = read(&out.join(&href));
            assert!(page.contains("var REVISION=\"111\"") && page.contains("replay-data"));
            assert!(page.contains(&format!("best #{rank}:")), "{href}");
            replays += 1;
        }
    }
    assert_eq!(replays, 12);

    // Figures: PNG and SVG of each, non-trivial.
    let mut pngs = 0;
    for entry in std::fs::read_dir(out.join("figures")).unwrap() {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        match path.extension().and_then(|e| e.to_str()) {
            Some("png") => {
                pngs += 1;
                assert!(
                    bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
                    "{}",
                    path.display()
                );
                assert!(
                    bytes.len() > 5_000,
                    "{} is {} bytes",
                    path.display(),
                    bytes.len()
                );
                assert!(path.with_extension("svg").exists());
                let name = path.file_stem().unwrap().to_str().unwrap().to_string();
                assert!(
                    html.contains(&format!("figures/{name}.png")),
                    "report.html does not show {name}"
                );
            }
            Some("svg") => {
                let text = String::from_utf8(bytes).unwrap();
                assert!(
                    text.contains("<svg") && text.contains("<text"),
                    "{}",
                    path.display()
                );
            }
            other => panic!("unexpected file {} ({other:?})", path.display()),
        }
    }
    assert!(pngs >= 10, "{pngs} PNG figures");

    // Tables: every CSV has a header and rows.
    let tables = out.join("tables");
    for name in [
        "efficacy",
        "efficacy_tests",
        "efficiency",
        "morphological_intelligence",
        "diversity",
        "compute",
        "settings",
        "runs",
        "pca",
        "best_robots",
        "fidelity",
        "per_generation",
        "parent_distance",
    ] {
        let rows = csv(&read(&tables.join(format!("{name}.csv"))));
        assert!(!rows.is_empty(), "{name}.csv has no rows");
    }

    // The numbers equal those recomputed from the exports.
    let runs = recompute(&db);
    assert_eq!(
        runs.len(),
        16,
        "4 conditions x 2 body modes x 2 repetitions"
    );
    let finals = |cond: &str, body: &str| -> Vec<f64> {
        runs.iter()
            .filter(|r| r.condition == cond && r.body == body)
            .map(|r| r.generations.values().last().unwrap().0)
            .collect()
    };
    let efficacy = csv(&read(&tables.join("efficacy.csv")));
    let mut best_mean = f64::NEG_INFINITY;
    for row in &efficacy {
        let f = finals(&row["condition"], "evolving");
        assert_eq!(f.len(), 2, "{}", row["condition"]);
        assert_eq!(num(row, "runs"), 2.0);
        close(
            num(row, "mean"),
            mean(&f),
            &format!("efficacy of {}", row["condition"]),
        );
        best_mean = best_mean.max(mean(&f));
    }
    assert_eq!(efficacy.len(), 4);

    // Every per-generation mean over runs.
    let per_gen = csv(&read(&tables.join("per_generation.csv")));
    let mut checked = 0;
    for row in &per_gen {
        let g: u32 = row["generation"].parse().unwrap();
        let values: Vec<f64> = runs
            .iter()
            .filter(|r| r.condition == row["condition"] && r.body == row["body"])
            .filter_map(|r| r.generations.get(&g))
            .filter_map(|p| match row["quantity"].as_str() {
                "mean_fitness" => Some(p.0),
                "max_fitness" => Some(p.1),
                "learning_delta" => Some(p.2),
                "evaluations" => Some(p.3),
                t => TRAITS.iter().position(|x| *x == t).map(|k| p.4[k]),
            })
            .collect();
        if values.is_empty() {
            continue; // diversity and morphological intelligence: checked below / elsewhere
        }
        assert_eq!(num(row, "runs") as usize, values.len());
        close(
            num(row, "mean"),
            mean(&values),
            &format!(
                "{} {} gen {g} {}",
                row["condition"], row["body"], row["quantity"]
            ),
        );
        checked += 1;
    }
    // 4 conditions x 2 body modes x 3 generations x (4 + 8 traits) quantities.
    assert_eq!(checked, 4 * 2 * 3 * 12);

    // Morphological intelligence: final learning delta, evolving minus its control.
    for row in csv(&read(&tables.join("morphological_intelligence.csv"))) {
        let mi: Vec<f64> = runs
            .iter()
            .filter(|r| r.condition == row["condition"] && r.body == "evolving")
            .map(|r| {
                let control = runs
                    .iter()
                    .find(|c| {
                        c.condition == r.condition
                            && c.body == "frozen"
                            && c.repetition == r.repetition
                    })
                    .unwrap();
                r.generations.values().last().unwrap().2
                    - control.generations.values().last().unwrap().2
            })
            .collect();
        close(
            num(&row, "mi_mean"),
            mean(&mi),
            "morphological intelligence",
        );
    }

    // Efficiency: 75% of the highest final-generation best fitness among the conditions,
    // averaged over each condition's runs (not the final mean).
    let best_final_best = efficacy
        .iter()
        .map(|row| {
            let bests: Vec<f64> = runs
                .iter()
                .filter(|r| r.condition == row["condition"] && r.body == "evolving")
                .map(|r| r.generations.values().last().unwrap().1)
                .collect();
            mean(&bests)
        })
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(best_final_best > best_mean, "the best is above the mean");
    let threshold = 0.75 * best_final_best;
    for row in csv(&read(&tables.join("efficiency.csv"))) {
        close(num(&row, "threshold"), threshold, "threshold");
        let reached: Vec<f64> = runs
            .iter()
            .filter(|r| r.condition == row["condition"] && r.body == "evolving")
            .filter_map(|r| {
                r.generations
                    .values()
                    .find(|p| p.1 >= threshold)
                    .map(|p| p.3)
            })
            .collect();
        assert_eq!(num(&row, "reached") as usize, reached.len());
        if !reached.is_empty() {
            close(num(&row, "mean_evaluations"), mean(&reached), "efficiency");
        }
    }

    // Compute: every simulation of the export.
    let individuals = csv(&run_ok(&["export", "individuals", "--db", d]));
    let sims: f64 = individuals.iter().map(|i| num(i, "simulations")).sum();
    let compute = csv(&read(&tables.join("compute.csv")));
    let all = compute.iter().find(|r| r["condition"] == "all").unwrap();
    assert_eq!(num(all, "simulations"), sims);
    assert_eq!(num(all, "individuals") as usize, individuals.len());
    assert!(num(all, "cpu_seconds") > 0.0, "CPU time is recorded");
    assert_eq!(
        num(all, "cpu_recorded_individuals") as usize,
        individuals.len()
    );

    // The best robots are the fittest individuals of their condition.
    let best = csv(&read(&tables.join("best_robots.csv")));
    for cond in ["BFS Lamarckian", "Random Darwinian"] {
        let mut post: Vec<f64> = individuals
            .iter()
            .filter(|i| label(&i["query"], &i["system"]) == cond && i["body"] == "evolving")
            .map(|i| num(i, "post_fitness"))
            .collect();
        post.sort_by(|a, b| b.total_cmp(a));
        let listed: Vec<f64> = best
            .iter()
            .filter(|r| r["condition"] == cond)
            .map(|r| num(r, "post_fitness"))
            .collect();
        assert_eq!(listed, post[..listed.len()].to_vec(), "{cond}");
        assert_eq!(listed.len(), 10.min(post.len()));
    }

    // Fidelity: the final population (robots valid, with hinges) of each condition's first
    // evolving-body run, best first, each stored fitness reproduced bit for bit (the CSV holds
    // shortest round-trip numbers), the difference reference - stored, and the figure.
    let fidelity = csv(&read(&tables.join("fidelity.csv")));
    let populations = run_ok(&["export", "populations", "--db", d]);
    let populations: Vec<Vec<u64>> = populations
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert!(html.contains("figures/fidelity.png"));
    let mut finer = 0;
    for cond in [
        "BFS Lamarckian",
        "BFS Darwinian",
        "Random Lamarckian",
        "Random Darwinian",
    ] {
        let rows: Vec<_> = fidelity.iter().filter(|r| r["condition"] == cond).collect();
        assert!(!rows.is_empty(), "{cond}");
        let run: u64 = rows[0]["run"].parse().unwrap();
        let last = populations
            .iter()
            .filter(|p| p[0] == run)
            .map(|p| p[1])
            .max()
            .unwrap();
        let final_ids: Vec<u64> = populations
            .iter()
            .filter(|p| p[0] == run && p[1] == last)
            .map(|p| p[3])
            .collect();
        let mut eligible: Vec<f64> = individuals
            .iter()
            .filter(|i| {
                i["run"].parse::<u64>().unwrap() == run
                    && final_ids.contains(&i["id"].parse().unwrap())
                    && i["invalid"] == "0"
                    && num(i, "h") > 0.0
            })
            .map(|i| num(i, "post_fitness"))
            .collect();
        eligible.sort_by(|a, b| b.total_cmp(a));
        let stored: Vec<f64> = rows.iter().map(|r| num(r, "stored_fitness")).collect();
        assert_eq!(stored, eligible, "{cond}: the final population, best first");
        for r in rows {
            assert_eq!(
                r["run"].parse::<u64>().unwrap(),
                run,
                "one run per condition"
            );
            assert_eq!(r["reproduced"], "yes", "{r:?}");
            assert_eq!(r["replayed_fitness"], r["stored_fitness"], "{r:?}");
            close(
                num(r, "difference"),
                num(r, "reference_fitness") - num(r, "stored_fitness"),
                "fidelity difference",
            );
            finer += usize::from(!r["finer_fitness"].is_empty());
        }
    }
    assert_eq!(finer, 3, "--fidelity-reference-error-robots 3");
    // The summary: per condition and over all, the median |difference| recomputed.
    let summary = csv(&read(&tables.join("fidelity_summary.csv")));
    let all = summary.iter().find(|r| r["condition"] == "all").unwrap();
    let abs: Vec<f64> = fidelity
        .iter()
        .map(|r| num(r, "difference").abs())
        .collect();
    let n = abs.len();
    let median = crate::median_of(&abs);
    assert_eq!(num(all, "robots"), n as f64);
    close(
        num(all, "median_abs_difference"),
        median,
        "median |difference|",
    );
    assert_eq!(num(all, "reference_error_robots"), 3.0);
    // The reference is applied: the smoke runs' 120 Hz and the reference's 80 Hz do not give
    // the same fitness for every robot; the caption says the setting and the reproduction.
    assert!(
        fidelity
            .iter()
            .any(|r| r["reference_fitness"] != r["stored_fitness"]),
        "the reference changed no fitness: {fidelity:?}"
    );
    assert!(html.contains("reference: 80 Hz, 2 solver iterations of 6 PGS iterations, full collision shapes, contact prediction 0.02 m, contact recycling off"), "caption");
    assert!(html.contains("Every stored fitness was reproduced bit for bit"));

    // `--fidelity-sample none` leaves the section out; a reference rate the control rate does
    // not divide is refused, naming it.
    let bare = dir.path().join("bare");
    run_ok(&[
        "report",
        "--db",
        d,
        "--out",
        bare.to_str().unwrap(),
        "--fidelity-sample",
        "none",
    ]);
    assert!(!bare.join("tables/fidelity.csv").exists());
    assert!(!bare.join("figures/fidelity.png").exists());
    assert!(!read(&bare.join("report.html")).contains("<h2>Fidelity</h2>"));
    assert!(html.contains("<h2>Fidelity</h2>"));
    let refused = coevo(&[
        "report",
        "--db",
        d,
        "--out",
        dir.path().join("refused").to_str().unwrap(),
        "--fidelity-physics-hz",
        "241",
    ]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("control_hz"), "{err}");
}

#[test]
fn a_study_with_conditions_missing_gets_a_report_that_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("run.sqlite");
    let out = dir.path().join("report");
    let d = db.to_str().unwrap();
    // One run: BFS Lamarckian with evolving bodies, no control, no other condition.
    run_ok(&[
        "run", "--preset", "smoke", "--seed", "3", "--db", d, "--quiet",
    ]);
    let o = coevo(&[
        "report",
        "--db",
        d,
        "--out",
        out.to_str().unwrap(),
        "--fidelity-physics-hz",
        "80",
        "--fidelity-solver-iterations",
        "1",
        "--fidelity-reference-error-robots",
        "0",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("Random Darwinian has no evolving-body runs"),
        "{stderr}"
    );
    let html = read(&out.join("report.html"));
    assert!(html.contains("Missing from this study"));
    assert!(html.contains("BFS Lamarckian has no frozen-body control runs"));
    let efficacy = csv(&read(&out.join("tables/efficacy.csv")));
    let bfs = efficacy
        .iter()
        .find(|r| r["condition"] == "BFS Lamarckian")
        .unwrap();
    assert_eq!(num(bfs, "runs"), 1.0);
    let random = efficacy
        .iter()
        .find(|r| r["condition"] == "Random Lamarckian")
        .unwrap();
    assert_eq!(
        random["mean"], "",
        "a missing condition has no value, not a made-up one"
    );
    let tests = read(&out.join("tables/efficacy_tests.csv"));
    assert!(tests.contains("a condition has no runs"));
    assert!(out.join("figures/best_random-darwinian.png").exists());

    // A database that does not exist is refused, naming it.
    let missing = dir.path().join("nothing.sqlite");
    let o = coevo(&["report", "--db", missing.to_str().unwrap(), "--out", "x"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nothing.sqlite"));
}

#[test]
fn body_draw_writes_svg_and_png_and_refuses_other_formats() {
    let dir = tempfile::tempdir().unwrap();
    let tree = dir.path().join("tree.json");
    std::fs::write(
        &tree,
        r#"{"type": "core", "rotation": 0, "children": {
            "front": {"type": "hinge", "rotation": 1, "children": {
                "attachment": {"type": "brick", "rotation": 0, "children": {
                    "left": {"type": "hinge", "rotation": 0}}}}},
            "left": {"type": "brick", "rotation": 0}}}"#,
    )
    .unwrap();
    let t = tree.to_str().unwrap();
    let svg = dir.path().join("robot.svg");
    let png = dir.path().join("robot.png");
    run_ok(&[
        "body",
        "draw",
        t,
        "--out",
        svg.to_str().unwrap(),
        "--caption",
        "test",
    ]);
    run_ok(&["body", "draw", t, "--out", png.to_str().unwrap()]);
    let text = read(&svg);
    // 5 modules drawn (plus legend swatches), the caption, and the links.
    assert!(text.matches("<rect").count() >= 5 + 3, "{text}");
    assert!(text.split("<text").skip(1).any(|t| t.contains("test")));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    let o = coevo(&[
        "body",
        "draw",
        t,
        "--out",
        dir.path().join("r.gif").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(".svg or .png"));
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"type": "wheel"}"#).unwrap();
    let o = coevo(&["body", "draw", bad.to_str().unwrap(), "--out", "x.svg"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("wheel"));
}
