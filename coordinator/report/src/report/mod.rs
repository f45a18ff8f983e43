//! `coevo report`: the study's analysis (docs/science.md section 8) from its database, as files a
//! researcher can put in a paper and a page they can read.
//!
//! * [`study`]: the runs grouped into conditions, with every per-generation series.
//! * [`analysis`]: the numbers as tables (efficacy and its tests, efficiency, learning delta
//!   and morphological intelligence, diversity, compute, settings, PCA, best robots).
//! * [`figures`]: the figures, SVG and PNG.
//! * [`fidelity`]: the robots selection ranks simulated again under the converged reference.
//! * [`table`]: a table and its CSV, HTML and Markdown forms.
//!
//! Its statistics are [`crate::stats`], shared with `fidelity` and `bench`.
//!
//! [`write`] puts `report.html`, `report.md`, `figures/*.{svg,png}` and `tables/*.csv` in
//! one directory. A study with a condition (or the frozen-body controls) missing still gets
//! its report, which says what is missing.

pub mod analysis;
pub mod fidelity;
pub mod figures;
pub mod study;
pub mod table;

use crate::figure_style::{self, Figure, FigureError};
use analysis::Options;
use coevo_store::{Store, StoreError};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use study::{Condition, RunSeries};
use table::{Table, escape};

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Reading the database failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The database has no runs.
    #[error("{0} holds no runs: run `coevo study` (or `coevo run`) first")]
    Empty(PathBuf),
    /// A best robot's replay page could not be made.
    #[error("the replay page of run {run}, individual {id}: {source}")]
    Replay {
        /// The run.
        run: i64,
        /// The individual.
        id: u64,
        /// Why.
        source: crate::replay_page::PageError,
    },
    /// A robot of the Fidelity section could not be simulated again.
    #[error("the Fidelity section: {0}")]
    Fidelity(#[from] crate::fidelity::FidelityError),
    /// A figure failed.
    #[error("figure {name}: {source}")]
    Figure {
        /// The figure.
        name: String,
        /// Why.
        source: FigureError,
    },
    /// Writing a file failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// What a report contains.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The page.
    pub html: PathBuf,
    /// The Markdown version.
    pub markdown: PathBuf,
    /// Figure names (each as .svg and .png under `figures/`).
    pub figures: Vec<String>,
    /// Table names (each as .csv under `tables/`).
    pub tables: Vec<String>,
    /// What the study lacks (conditions, controls, incomplete runs).
    pub missing: Vec<String>,
}

struct FigureEntry {
    name: String,
    title: String,
    caption: String,
    /// For a best-robots figure, each drawing's replay page: (the drawing's place in the
    /// figure, the page under `replays/`, its label).
    replays: Vec<([f64; 4], String, String)>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn figure(
    dir: &Path,
    entries: &mut Vec<FigureEntry>,
    name: &str,
    title: &str,
    caption: &str,
    fig: &impl Figure,
) -> Result<(), ReportError> {
    figure_style::write_both(dir, name, fig).map_err(|source| ReportError::Figure {
        name: name.into(),
        source,
    })?;
    entries.push(FigureEntry {
        name: name.into(),
        title: title.into(),
        caption: caption.into(),
        replays: Vec::new(),
    });
    Ok(())
}

/// Writes the 3-D replay page of each of `best` (a condition's best robots, best first) into
/// `dir` as `best_<condition>-<rank>.html`, each robot simulated again with its learned brain
/// under its run's settings; returns, for each drawn robot, its drawing's place in the
/// best-robots figure, its page (relative to the report) and its label.
fn replay_pages(
    store: &Store,
    runs: &[RunSeries],
    c: Condition,
    best: &[analysis::BestRobot],
    dir: &Path,
) -> Result<Vec<([f64; 4], String, String)>, ReportError> {
    let mut out = Vec::new();
    for (k, b) in best.iter().enumerate() {
        let Some(cell) = figures::best_robot_cell(k) else {
            break;
        };
        let Some(series) = runs.iter().find(|r| r.record.run_id == b.run) else {
            continue;
        };
        let Some(ind) = store.individuals(b.run, &[b.row.id])?.into_iter().next() else {
            continue;
        };
        let name = format!("best_{}-{}.html", c.slug(), k + 1);
        let stored = ind.result.post_fitness;
        let failed = |source| ReportError::Replay {
            run: b.run,
            id: b.row.id,
            source,
        };
        let (mut recording, _) = crate::replay_page::record(
            &ind.result.tree,
            &ind.result.learned_weights,
            &series.record.config.eval(),
            "",
        )
        .map_err(failed)?;
        // A database of another build or science version replays differently: the page and
        // the link say so rather than show another robot's motion as this one's.
        let reproduced = recording.fitness.to_bits() == stored.to_bits();
        let mut label = format!("#{} (run {}, id {})", k + 1, b.run, b.row.id);
        recording.title = format!(
            "{}, best #{}: {}",
            c.label(),
            k + 1,
            crate::replay_page::page_title(b.run, b.row.id, ind.generation, stored)
        );
        if !reproduced {
            let note = format!(
                " (not reproduced: this build replays it to fitness {:.3} m)",
                recording.fitness
            );
            recording.title.push_str(&note);
            label.push_str(" (not reproduced)");
        }
        let path = dir.join(&name);
        std::fs::write(&path, crate::replay_page::html(&recording)).map_err(io(&path))?;
        out.push((cell, format!("replays/{name}"), label));
    }
    Ok(out)
}

/// What the study lacks, in sentences.
pub fn missing(runs: &[RunSeries]) -> Vec<String> {
    let mut out = Vec::new();
    for c in Condition::ALL {
        if analysis::runs_of(runs, c).is_empty() {
            out.push(format!(
                "Condition {} has no evolving-body runs: its rows are empty and the \
                 comparisons that need it are not made.",
                c.label()
            ));
        } else if analysis::controls_of(runs, c).is_empty() {
            out.push(format!(
                "Condition {} has no frozen-body control runs: its morphological \
                 intelligence cannot be computed.",
                c.label()
            ));
        }
    }
    for r in runs.iter().filter(|r| !r.complete()) {
        if r.generations.is_empty() {
            out.push(format!(
                "Run {} ({}, {} bodies, repetition {}) has no completed generation yet: it \
                 is left out of the per-generation figures and tables.",
                r.record.run_id,
                r.condition.label(),
                r.body.name(),
                r.record.repetition,
            ));
            continue;
        }
        out.push(format!(
            "Run {} ({}, {} bodies, repetition {}) completed {} of {} generations; its last \
             completed generation is used as its final one.",
            r.record.run_id,
            r.condition.label(),
            r.body.name(),
            r.record.repetition,
            r.generations.len(),
            r.record.config.generations
        ));
    }
    out
}

/// Writes the report of `store` into `out`.
pub fn write(store: &Store, out: &Path, options: &Options) -> Result<Written, ReportError> {
    let runs = study::load(store)?;
    if runs.is_empty() {
        return Err(ReportError::Empty(store.path().to_path_buf()));
    }
    let figures_dir = out.join("figures");
    let tables_dir = out.join("tables");
    for d in [out, &figures_dir, &tables_dir] {
        std::fs::create_dir_all(d).map_err(io(d))?;
    }
    let threshold = analysis::threshold(&runs, options);
    let threshold_note = match options.efficiency_threshold {
        Some(t) => format!("the given threshold {t} m"),
        None => format!(
            "75% of the highest final-generation best fitness among the conditions (averaged over runs): {} m",
            table::readable_number(threshold)
        ),
    };

    // Tables.
    let mut efficiency = analysis::efficiency(&runs, threshold);
    efficiency
        .caption
        .push_str(&format!(" Threshold: {threshold_note}."));
    let pcas = analysis::trait_pcas(&runs);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let checks = match &options.fidelity {
        Some(plan) => fidelity::checks(store, &runs, plan, threads)?,
        None => Vec::new(),
    };
    let mut tables: Vec<Table> = vec![
        analysis::efficacy(&runs),
        analysis::comparisons(&runs),
        efficiency,
        analysis::morphological_intelligence_table(&runs),
        analysis::diversity(&runs),
        analysis::compute(&runs),
        analysis::runs_table(&runs),
        analysis::settings(&runs),
        analysis::pca_table(&pcas),
        analysis::best_table(&runs, options.best),
        analysis::per_generation(&runs),
        analysis::parent_distance_table(&runs),
    ];
    if let Some(plan) = &options.fidelity {
        tables.push(fidelity::summary_table(&checks));
        tables.push(fidelity::table(&checks, plan));
    }
    for t in &tables {
        let path = tables_dir.join(format!("{}.csv", t.name));
        std::fs::write(&path, t.csv()).map_err(io(&path))?;
    }

    // Figures.
    let mut entries = Vec::new();
    let d = &figures_dir;
    figure(
        d,
        &mut entries,
        "fitness",
        "Fitness",
        "Mean (line, 95% band over runs) and best (dots, mean over runs) post-learning fitness \
         of the population per generation, Lamarckian against Darwinian, one panel per query \
         mechanism.",
        &figures::fitness(&runs),
    )?;
    figure(
        d,
        &mut entries,
        "learning_delta",
        "Learning delta",
        "Mean learning delta (post- minus pre-learning fitness) of the population per \
         generation, evolving bodies against the frozen-body controls, per condition.",
        &figures::learning_delta(&runs),
    )?;
    figure(
        d,
        &mut entries,
        "morphological_intelligence",
        "Morphological intelligence",
        "Morphological intelligence per generation: the mean learning delta of an \
         evolving-body run minus that of its frozen-body control (same condition and seed), \
         mean over runs with 95% bands.",
        &figures::morphological_intelligence_figure(&runs),
    )?;
    figure(
        d,
        &mut entries,
        "diversity",
        "Diversity",
        "Diversity per generation: the mean tree-edit distance over all pairs of the \
         population, mean over runs with 95% bands.",
        &figures::diversity(&runs),
    )?;
    figure(
        d,
        &mut entries,
        "traits",
        "Morphological traits",
        "The population mean of each of the 8 morphological traits per generation, mean over \
         runs with 95% bands.",
        &figures::traits(&runs),
    )?;
    figure(
        d,
        &mut entries,
        "efficiency",
        "Efficiency",
        &format!(
            "The population's best post-learning fitness against the evaluations spent (both \
             means over runs), with the efficiency threshold ({threshold_note})."
        ),
        &figures::efficiency(&runs, threshold),
    )?;
    for query in coevo_common::develop::QueryMechanism::ALL {
        let p = pcas.iter().find(|p| p.query == query);
        let q = study::query_label(query);
        figure(
            d,
            &mut entries,
            &format!("pca_{}", query.name()),
            &format!("PCA, {q} query"),
            &format!(
                "Biplot of the first two principal components of the 8 standardised traits of \
                 every individual of the {q} runs (Lamarckian and Darwinian together, coloured \
                 by system); arrows are the trait loadings."
            ),
            &figures::Biplot { query, pca: p },
        )?;
    }
    if let Some(plan) = &options.fidelity {
        figure(
            d,
            &mut entries,
            "fidelity",
            "Fidelity",
            &format!(
                "Post-learning fitness as stored (the run's own physics) against the same robots \
                 with the same learned brains under the converged reference ({}), for {}; on \
                 the grey line the reference changes nothing. {}",
                plan.reference.describe(),
                plan.describe_sample(),
                fidelity::overall(&checks)
            ),
            &figures::fidelity(&checks),
        )?;
    }
    let replays_dir = out.join("replays");
    std::fs::create_dir_all(&replays_dir).map_err(io(&replays_dir))?;
    for c in Condition::ALL {
        let best = analysis::best_robots(&runs, c, options.best);
        let replays = replay_pages(store, &runs, c, &best, &replays_dir)?;
        figure(
            d,
            &mut entries,
            &format!("best_{}", c.slug()),
            &format!("Best robots, {}", c.label()),
            &format!(
                "The {} best robots of {} over all its runs, drawn from above (forward is up), \
                 with their post-learning fitness.",
                best.len(),
                c.label()
            ),
            &figures::BestRobots {
                condition: c,
                robots: &best,
            },
        )?;
        if let Some(entry) = entries.last_mut() {
            entry.replays = replays;
        }
    }

    let missing = missing(&runs);
    let title = format!(
        "coevo study report: {}",
        store
            .path()
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    );
    let html = out.join("report.html");
    std::fs::write(&html, page_html(&title, &runs, &tables, &entries, &missing))
        .map_err(io(&html))?;
    let markdown = out.join("report.md");
    std::fs::write(
        &markdown,
        page_markdown(&title, &runs, &tables, &entries, &missing),
    )
    .map_err(io(&markdown))?;
    Ok(Written {
        html,
        markdown,
        figures: entries.into_iter().map(|e| e.name).collect(),
        tables: tables.into_iter().map(|t| t.name).collect(),
        missing,
    })
}

/// The sections of the page: (heading, the tables it shows, the figures it shows, text).
fn sections() -> Vec<(
    &'static str,
    &'static [&'static str],
    &'static [&'static str],
    &'static str,
)> {
    vec![
        (
            "Efficacy",
            &["efficacy", "efficacy_tests"],
            &["fitness"],
            "Efficacy is the mean post-learning fitness of the final generation of each run.",
        ),
        (
            "Efficiency",
            &["efficiency"],
            &["efficiency"],
            "Efficiency is the number of evaluations until the population's best \
             post-learning fitness first reaches a threshold.",
        ),
        (
            "Learning delta and morphological intelligence",
            &["morphological_intelligence"],
            &["learning_delta", "morphological_intelligence"],
            "The learning delta is post- minus pre-learning fitness; morphological \
             intelligence is the learning delta of evolving bodies minus that of frozen \
             bodies.",
        ),
        (
            "Diversity",
            &["diversity"],
            &["diversity"],
            "Diversity is the mean tree-edit distance over all pairs of a population.",
        ),
        (
            "Morphological traits and PCA",
            &["pca"],
            &["traits", "pca_bfs", "pca_random"],
            "The 8 traits of docs/science.md section 9 per generation, and a PCA of them per query \
             mechanism.",
        ),
        (
            "Best robots",
            &["best_robots"],
            &[
                "best_bfs-lamarckian",
                "best_bfs-darwinian",
                "best_random-lamarckian",
                "best_random-darwinian",
            ],
            "The best robots of each condition.",
        ),
        (
            "Fidelity",
            &["fidelity_summary", "fidelity"],
            &["fidelity"],
            "How much the stored fitness owes to the simulation's numerical settings, in \
             fitness units: the robots selection ranks simulated again with their learned \
             brains under their run's own physics (which must give the stored fitness bit for \
             bit), nudged by 1 µm (the chaos floor) and under a converged reference \
             (docs/science.md section 11). `coevo fidelity` does the same for any run.",
        ),
        (
            "Settings and compute",
            &["runs", "settings", "compute"],
            &[],
            "The configuration of the runs and the compute they took.",
        ),
    ]
}

/// The sections of which at least one table or figure was made (the Fidelity section is left
/// out with `--fidelity-sample none`).
fn made_sections(
    tables: &[Table],
    figures: &[FigureEntry],
) -> Vec<(
    &'static str,
    &'static [&'static str],
    &'static [&'static str],
    &'static str,
)> {
    sections()
        .into_iter()
        .filter(|(_, ts, fs, _)| {
            ts.iter().any(|n| tables.iter().any(|t| t.name == *n))
                || fs.iter().any(|n| figures.iter().any(|f| f.name == *n))
        })
        .collect()
}

fn page_html(
    title: &str,
    runs: &[RunSeries],
    tables: &[Table],
    figures: &[FigureEntry],
    missing: &[String],
) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>{t}</title>\n<style>\n\
         body {{ font-family: 'DejaVu Sans', sans-serif; max-width: 1240px; margin: 2em auto; \
         padding: 0 1em; color: #222; }}\n\
         table {{ border-collapse: collapse; margin: 1em 0 2em; font-size: 0.9em; }}\n\
         caption {{ caption-side: top; text-align: left; padding: 0.4em 0; max-width: 1000px; }}\n\
         th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; }}\n\
         th {{ background: #f3f3f3; }} td.num {{ text-align: right; font-variant-numeric: tabular-nums; }}\n\
         figure {{ margin: 1em 0 2em; }} figure img {{ max-width: 100%; border: 1px solid #eee; }}\n\
         .replays {{ position: relative; display: inline-block; max-width: 100%; }} \
         .replays img {{ display: block; }} a.replay {{ position: absolute; }} \
         a.replay:hover {{ outline: 2px solid #e45756; }}\n\
         figcaption {{ max-width: 1000px; }} .missing {{ background: #fff4e0; padding: 0.5em 1em; }}\n\
         </style>\n</head>\n<body>\n<h1>{t}</h1>\n",
        t = escape(title)
    );
    let evolving = runs
        .iter()
        .filter(|r| r.body == coevo_common::evolve::BodyMode::Evolving)
        .count();
    let _ = writeln!(
        h,
        "<p>{} runs ({} with evolving bodies, {} frozen-body controls). Every number is \
         computed from the database; the tables are also in <code>tables/</code> as CSV with \
         exact values, the figures in <code>figures/</code> as SVG and PNG. Intervals are \
         95% (+-1.96 standard errors over runs); fitness is in metres.</p>",
        runs.len(),
        evolving,
        runs.len() - evolving
    );
    if !missing.is_empty() {
        h.push_str("<div class=\"missing\"><h2>Missing from this study</h2><ul>\n");
        for m in missing {
            let _ = writeln!(h, "<li>{}</li>", escape(m));
        }
        h.push_str("</ul></div>\n");
    }
    for (heading, ts, fs, text) in made_sections(tables, figures) {
        let _ = writeln!(h, "<h2>{}</h2>\n<p>{}</p>", escape(heading), escape(text));
        for name in fs {
            if let Some(f) = figures.iter().find(|f| f.name == *name) {
                // The image links to its SVG; a best-robots figure's drawings instead each
                // link to their robot's 3-D replay page, listed in the caption too.
                let (n, t) = (&f.name, escape(&f.title));
                let mut image = format!("<img src=\"figures/{n}.png\" alt=\"{t}\">");
                let mut replays = String::new();
                if f.replays.is_empty() {
                    image = format!("<a href=\"figures/{n}.svg\">{image}</a>");
                } else {
                    replays.push_str(" Each drawing opens the robot's 3-D replay:");
                    for ([x, y, w, hh], href, label) in &f.replays {
                        let l = escape(label);
                        let _ = write!(
                            image,
                            "<a class=\"replay\" href=\"{href}\" title=\"3-D replay of {l}\" \
                             style=\"left:{:.3}%;top:{:.3}%;width:{:.3}%;height:{:.3}%\"></a>",
                            x * 100.0,
                            y * 100.0,
                            w * 100.0,
                            hh * 100.0,
                        );
                        let _ = write!(replays, " <a href=\"{href}\">{l}</a>");
                    }
                    image = format!("<div class=\"replays\">{image}</div>");
                }
                let _ = writeln!(
                    h,
                    "<figure id=\"figure-{n}\">{image}<figcaption><b>{t}.</b> {c} \
                     (<a href=\"figures/{n}.svg\">SVG</a>){replays}</figcaption></figure>",
                    c = escape(&f.caption)
                );
            }
        }
        for name in ts {
            if let Some(t) = tables.iter().find(|t| t.name == *name) {
                let _ = writeln!(h, "<h3>{}</h3>", escape(&t.title));
                h.push_str(&t.html());
                let _ = writeln!(
                    h,
                    "<p><a href=\"tables/{}.csv\">{}.csv</a></p>",
                    t.name, t.name
                );
            }
        }
    }
    h.push_str(
        "<h2>Data</h2><p>Also in <code>tables/</code>: <a href=\"tables/per_generation.csv\">\
         per_generation.csv</a> (every series behind the figures) and \
         <a href=\"tables/parent_distance.csv\">parent_distance.csv</a> (each offspring's \
         tree-edit distance to its fitter parent).</p>\n</body>\n</html>\n",
    );
    h
}

fn page_markdown(
    title: &str,
    runs: &[RunSeries],
    tables: &[Table],
    figures: &[FigureEntry],
    missing: &[String],
) -> String {
    let mut m = format!("# {title}\n\n");
    let _ = writeln!(
        m,
        "{} runs. Every number is computed from the database; exact values are in `tables/` \
         (CSV), figures in `figures/` (SVG and PNG). Intervals are 95% (+-1.96 standard errors \
         over runs); fitness is in metres.\n",
        runs.len()
    );
    if !missing.is_empty() {
        m.push_str("## Missing from this study\n\n");
        for x in missing {
            let _ = writeln!(m, "* {x}");
        }
        m.push('\n');
    }
    for (heading, ts, fs, text) in made_sections(tables, figures) {
        let _ = writeln!(m, "## {heading}\n\n{text}\n");
        for name in fs {
            if let Some(f) = figures.iter().find(|f| f.name == *name) {
                let _ = writeln!(
                    m,
                    "![{t}](figures/{n}.png)\n\n**{t}.** {c} ([SVG](figures/{n}.svg))\n",
                    n = f.name,
                    t = f.title,
                    c = f.caption
                );
                if !f.replays.is_empty() {
                    let links: Vec<String> = f
                        .replays
                        .iter()
                        .map(|(_, href, label)| format!("[{label}]({href})"))
                        .collect();
                    let _ = writeln!(m, "3-D replays: {}.\n", links.join(", "));
                }
            }
        }
        for name in ts {
            if let Some(t) = tables.iter().find(|t| t.name == *name) {
                let _ = writeln!(
                    m,
                    "### {}\n\n{}\n[{}.csv](tables/{}.csv)\n",
                    t.title,
                    t.markdown(),
                    t.name,
                    t.name
                );
            }
        }
    }
    m
}
