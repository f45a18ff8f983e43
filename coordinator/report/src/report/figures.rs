//! The report's figures (docs/science.md section 8), each drawn once onto any plotters backend and
//! written as SVG and PNG: fitness, learning delta, morphological intelligence, diversity,
//! the 8 traits, efficiency, the PCA biplots and the best robots. Colours are fixed per
//! condition ([`Condition::index`]); a panel with no data says so.

use super::analysis::{
    BestRobot, TraitPca, morphological_intelligence, over_runs, run_series, runs_of,
};
use super::fidelity::ConditionCheck;
use super::study::{Condition, GenerationPoint, RunSeries, TRAITS, query_label, system_label};
use super::table;
use crate::body_drawing;
use crate::figure_style::{Figure, FigureError, condition_colour, drawing_error, font};
use crate::stats::{Summary, summary};
use coevo_common::develop::QueryMechanism;
use coevo_common::evolve::{BodyMode, System};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// One series of a line panel.
#[derive(Debug, Clone)]
pub struct Line {
    /// Legend text.
    pub label: String,
    /// Colour.
    pub colour: RGBColor,
    /// (x, summary over runs).
    pub points: Vec<(f64, Summary)>,
    /// Draw the 95% band.
    pub band: bool,
    /// Draw dots instead of a line.
    pub dots: bool,
    /// Lighter, thinner line (controls).
    pub faint: bool,
}

/// A panel of lines over generations (or evaluations).
#[derive(Debug, Clone)]
pub struct Panel {
    /// Title.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// The series.
    pub lines: Vec<Line>,
    /// A horizontal reference line (value, label).
    pub reference: Option<(f64, String)>,
    /// What to say when there is nothing to draw.
    pub empty_note: String,
    /// Draw the legend.
    pub legend: bool,
    /// The x values are integers (generations): label only whole numbers.
    pub integer_x: bool,
}

/// A grid of panels.
#[derive(Debug, Clone)]
pub struct PanelGrid {
    /// Columns.
    pub columns: usize,
    /// The panels, row by row.
    pub panels: Vec<Panel>,
    /// Size of one panel in pixels.
    pub panel_size: (u32, u32),
}

impl Figure for PanelGrid {
    fn size(&self) -> (u32, u32) {
        let rows = self.panels.len().div_ceil(self.columns.max(1)) as u32;
        (
            self.panel_size.0 * self.columns as u32,
            self.panel_size.1 * rows.max(1),
        )
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), FigureError> {
        let rows = self.panels.len().div_ceil(self.columns.max(1));
        let cells = area.split_evenly((rows.max(1), self.columns.max(1)));
        for (panel, cell) in self.panels.iter().zip(cells.iter()) {
            draw_panel(cell, panel)?;
        }
        Ok(())
    }
}

fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return None;
    }
    let pad = if hi > lo {
        (hi - lo) * 0.08
    } else {
        lo.abs().max(1e-3) * 0.1
    };
    Some((lo - pad, hi + pad))
}

/// An axis label: 4 significant digits without trailing zeros (and a tick that is zero up
/// to rounding in the axis arithmetic shown as 0).
fn axis_number(v: f64) -> String {
    if v.abs() < 1e-10 {
        return "0".into();
    }
    let s = table::readable_number(v);
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &Panel,
) -> Result<(), FigureError> {
    let err = drawing_error;
    let ys = p.lines.iter().flat_map(|l| {
        l.points.iter().flat_map(move |(_, s)| {
            let band = if l.band {
                vec![s.ci_low, s.ci_high]
            } else {
                vec![]
            };
            std::iter::once(s.mean).chain(band)
        })
    });
    let y_range = finite_range(ys.chain(p.reference.iter().map(|r| r.0)));
    let x_range = finite_range(p.lines.iter().flat_map(|l| l.points.iter().map(|q| q.0)));
    let (Some((y0, y1)), Some((x0, x1))) = (y_range, x_range) else {
        let (w, h) = area.dim_in_pixel();
        area.draw(&Text::new(
            p.title.clone(),
            (w as i32 / 2, 14),
            font(16.0).pos(Pos::new(HPos::Center, VPos::Top)),
        ))
        .map_err(err)?;
        area.draw(&Text::new(
            p.empty_note.clone(),
            (w as i32 / 2, h as i32 / 2),
            font(14.0).pos(Pos::new(HPos::Center, VPos::Center)),
        ))
        .map_err(err)?;
        return Ok(());
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, font(16.0))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(62)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    let whole = |x: &f64| {
        if (x - x.round()).abs() < 1e-9 {
            format!("{}", x.round())
        } else {
            String::new()
        }
    };
    let plain = |x: &f64| axis_number(*x);
    let x_format: &dyn Fn(&f64) -> String = if p.integer_x { &whole } else { &plain };
    let x_labels = if p.integer_x {
        ((x1 - x0).ceil() as usize + 1).clamp(2, 12)
    } else {
        8
    };
    chart
        .configure_mesh()
        .x_labels(x_labels)
        .x_label_formatter(x_format)
        .y_label_formatter(&plain)
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style(font(12.0))
        .axis_desc_style(font(13.0))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for l in &p.lines {
        let colour = l.colour;
        let pts: Vec<(f64, f64)> = l
            .points
            .iter()
            .filter(|(_, s)| s.mean.is_finite())
            .map(|(x, s)| (*x, s.mean))
            .collect();
        if l.band && pts.len() > 1 {
            let upper = l.points.iter().map(|(x, s)| (*x, s.ci_high));
            let lower = l.points.iter().rev().map(|(x, s)| (*x, s.ci_low));
            let poly: Vec<(f64, f64)> = upper.chain(lower).filter(|(_, y)| y.is_finite()).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    poly,
                    colour.mix(0.18).filled(),
                )))
                .map_err(err)?;
        }
        let series = if l.dots {
            chart
                .draw_series(pts.iter().map(|&q| Circle::new(q, 3, colour.filled())))
                .map_err(err)?
        } else {
            let style = if l.faint {
                colour.mix(0.55).stroke_width(2)
            } else {
                colour.stroke_width(2)
            };
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(err)?
        };
        let dots = l.dots;
        let faint = l.faint;
        series.label(l.label.clone()).legend(move |(x, y)| {
            if dots {
                Circle::new((x + 8, y), 3, colour.filled()).into_dyn()
            } else if faint {
                PathElement::new(vec![(x, y), (x + 16, y)], colour.mix(0.55).stroke_width(2))
                    .into_dyn()
            } else {
                PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2)).into_dyn()
            }
        });
    }
    if let Some((v, label)) = &p.reference {
        chart
            .draw_series(LineSeries::new(vec![(x0, *v), (x1, *v)], BLACK.mix(0.6)))
            .map_err(err)?
            .label(label.clone())
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.mix(0.6)));
    }
    if p.legend {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(font(11.0))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

fn gen_points(
    runs: &[&RunSeries],
    f: impl Fn(&GenerationPoint) -> f64 + Copy,
) -> Vec<(f64, Summary)> {
    let series: Vec<Vec<(u32, f64)>> = runs.iter().map(|r| run_series(r, f)).collect();
    over_runs(&series)
        .into_iter()
        .map(|(g, s)| (f64::from(g), s))
        .collect()
}

fn line(label: String, colour: RGBColor, points: Vec<(f64, Summary)>) -> Line {
    Line {
        label,
        colour,
        points,
        band: true,
        dots: false,
        faint: false,
    }
}

fn panel(title: String, y_label: &str, lines: Vec<Line>, empty: &str) -> Panel {
    Panel {
        title,
        x_label: "generation".into(),
        y_label: y_label.into(),
        lines: lines.into_iter().filter(|l| !l.points.is_empty()).collect(),
        reference: None,
        empty_note: empty.into(),
        legend: true,
        integer_x: true,
    }
}

const NO_RUNS: &str = "no runs of this condition in the study";

/// Mean (line, 95% band) and max (dots) post-learning fitness per generation, Lamarckian vs
/// Darwinian, one panel per query mechanism.
pub fn fitness(runs: &[RunSeries]) -> PanelGrid {
    let panels = QueryMechanism::ALL
        .into_iter()
        .map(|q| {
            let mut lines = Vec::new();
            for s in [System::Lamarckian, System::Darwinian] {
                let c = Condition {
                    query: q,
                    system: s,
                };
                let rs = runs_of(runs, c);
                let colour = condition_colour(c.index());
                lines.push(line(
                    format!("{} mean", system_label(s)),
                    colour,
                    gen_points(&rs, |g| g.mean_fitness),
                ));
                let mut max = line(
                    format!("{} max", system_label(s)),
                    colour,
                    gen_points(&rs, |g| g.max_fitness),
                );
                max.band = false;
                max.dots = true;
                lines.push(max);
            }
            panel(
                format!("Fitness, {} query", query_label(q)),
                "post-learning fitness (m)",
                lines,
                NO_RUNS,
            )
        })
        .collect();
    PanelGrid {
        columns: 2,
        panels,
        panel_size: (620, 440),
    }
}

/// Learning delta per generation, evolving vs frozen bodies, one panel per condition.
pub fn learning_delta(runs: &[RunSeries]) -> PanelGrid {
    let panels = Condition::ALL
        .into_iter()
        .map(|c| {
            let colour = condition_colour(c.index());
            let frozen: Vec<&RunSeries> = runs
                .iter()
                .filter(|r| r.condition == c && r.body == BodyMode::Frozen)
                .collect();
            let mut f = line(
                "frozen bodies".into(),
                RGBColor(110, 110, 110),
                gen_points(&frozen, |g| g.learning_delta),
            );
            f.faint = true;
            panel(
                format!("Learning delta, {}", c.label()),
                "learning delta (m)",
                vec![
                    line(
                        "evolving bodies".into(),
                        colour,
                        gen_points(&runs_of(runs, c), |g| g.learning_delta),
                    ),
                    f,
                ],
                NO_RUNS,
            )
        })
        .collect();
    PanelGrid {
        columns: 2,
        panels,
        panel_size: (560, 400),
    }
}

/// Morphological intelligence per generation, every condition in one panel.
pub fn morphological_intelligence_figure(runs: &[RunSeries]) -> PanelGrid {
    let lines = Condition::ALL
        .into_iter()
        .map(|c| {
            let series: Vec<Vec<(u32, f64)>> = runs_of(runs, c)
                .into_iter()
                .filter_map(|r| morphological_intelligence(runs, r))
                .collect();
            line(
                c.label(),
                condition_colour(c.index()),
                over_runs(&series)
                    .into_iter()
                    .map(|(g, s)| (f64::from(g), s))
                    .collect(),
            )
        })
        .collect();
    PanelGrid {
        columns: 1,
        panels: vec![panel(
            "Morphological intelligence (learning delta, evolving minus frozen bodies)".into(),
            "morphological intelligence (m)",
            lines,
            "no evolving-body run has its frozen-body control in the study",
        )],
        panel_size: (820, 480),
    }
}

/// One quantity per generation for every condition in one panel.
pub fn per_condition(
    runs: &[RunSeries],
    title: &str,
    y_label: &str,
    f: impl Fn(&GenerationPoint) -> f64 + Copy,
) -> Panel {
    let lines = Condition::ALL
        .into_iter()
        .map(|c| {
            line(
                c.label(),
                condition_colour(c.index()),
                gen_points(&runs_of(runs, c), f),
            )
        })
        .collect();
    panel(title.into(), y_label, lines, "no runs in the study")
}

/// Stored against fine fitness of the best robots of each condition (the report's Fidelity
/// section), one panel per condition, with the line where the finer setting changes nothing.
pub fn fidelity(checks: &[ConditionCheck]) -> PanelGrid {
    let panels = Condition::ALL
        .into_iter()
        .map(|c| {
            let points: Vec<(f64, Summary)> = checks
                .iter()
                .filter(|k| k.condition == c)
                .map(|k| {
                    (
                        k.check.stored_fitness,
                        summary(&[k.check.reference_fitness]),
                    )
                })
                .collect();
            // The diagonal over the range of both axes.
            let values = points.iter().flat_map(|(x, s)| [*x, s.mean]);
            let diagonal = finite_range(values).map_or_else(Vec::new, |(lo, hi)| {
                vec![(lo, summary(&[lo])), (hi, summary(&[hi]))]
            });
            let lines = vec![
                Line {
                    label: "reference = stored".into(),
                    colour: RGBColor(120, 120, 120),
                    points: if points.is_empty() {
                        Vec::new()
                    } else {
                        diagonal
                    },
                    band: false,
                    dots: false,
                    faint: true,
                },
                Line {
                    label: "robots checked".into(),
                    colour: condition_colour(c.index()),
                    points,
                    band: false,
                    dots: true,
                    faint: false,
                },
            ];
            Panel {
                title: c.label(),
                x_label: "stored fitness (m)".into(),
                y_label: "reference fitness (m)".into(),
                lines: lines.into_iter().filter(|l| !l.points.is_empty()).collect(),
                reference: None,
                empty_note: "no robots of this condition checked".into(),
                legend: true,
                integer_x: false,
            }
        })
        .collect();
    PanelGrid {
        columns: 2,
        panels,
        panel_size: (560, 420),
    }
}

/// Diversity per generation.
pub fn diversity(runs: &[RunSeries]) -> PanelGrid {
    PanelGrid {
        columns: 1,
        panels: vec![per_condition(
            runs,
            "Diversity (mean pairwise tree-edit distance)",
            "tree-edit distance (edits)",
            |g| g.diversity,
        )],
        panel_size: (820, 480),
    }
}

/// The 8 traits per generation, one small panel each.
pub fn traits(runs: &[RunSeries]) -> PanelGrid {
    let panels = TRAITS
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let mut p = per_condition(runs, name, "population mean (ratio)", move |g| g.traits[k]);
            // One legend for the grid, on its first panel.
            p.legend = k == 0;
            p
        })
        .collect();
    PanelGrid {
        columns: 4,
        panels,
        panel_size: (420, 330),
    }
}

/// The population's best fitness against evaluations spent, with the efficiency threshold.
pub fn efficiency(runs: &[RunSeries], threshold: f64) -> PanelGrid {
    let lines = Condition::ALL
        .into_iter()
        .map(|c| {
            let rs = runs_of(runs, c);
            let best = gen_points(&rs, |g| g.max_fitness);
            let evals = gen_points(&rs, |g| g.evaluations as f64);
            let mut l = line(
                c.label(),
                condition_colour(c.index()),
                best.iter()
                    .zip(evals.iter())
                    .map(|((_, s), (_, e))| (e.mean, *s))
                    .collect(),
            );
            l.band = true;
            l
        })
        .collect();
    let mut p = panel(
        "Efficiency: best fitness against evaluations".into(),
        "best post-learning fitness (m)",
        lines,
        "no runs in the study",
    );
    p.x_label = "evaluations (simulations, mean over runs)".into();
    p.integer_x = false;
    if threshold.is_finite() {
        p.reference = Some((threshold, format!("threshold {threshold:.3} m")));
    }
    PanelGrid {
        columns: 1,
        panels: vec![p],
        panel_size: (820, 480),
    }
}

/// A PCA biplot: individuals coloured by system, trait loadings as arrows.
pub struct Biplot<'a> {
    /// The query mechanism.
    pub query: QueryMechanism,
    /// The analysis (None: too few individuals of this query mechanism).
    pub pca: Option<&'a TraitPca>,
}

impl Figure for Biplot<'_> {
    fn size(&self) -> (u32, u32) {
        (760, 700)
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), FigureError> {
        let err = drawing_error;
        let Some(analysis) = self.pca else {
            let (w, h) = area.dim_in_pixel();
            area.draw(&Text::new(
                format!(
                    "PCA, {} query: fewer than 3 individuals in the study",
                    query_label(self.query)
                ),
                (w as i32 / 2, h as i32 / 2),
                font(15.0).pos(Pos::new(HPos::Center, VPos::Center)),
            ))
            .map_err(err)?;
            return Ok(());
        };
        let p = &analysis.pca;
        let pts: Vec<(f64, f64)> = p.scores.iter().map(|s| (s[0], s[1])).collect();
        let lim = pts
            .iter()
            .flat_map(|q| [q.0.abs(), q.1.abs()])
            .filter(|v| v.is_finite())
            .fold(1.0f64, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "PCA of the 8 traits, {} query ({} individuals)",
                    query_label(analysis.query),
                    pts.len()
                ),
                font(16.0),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(-lim..lim, -lim..lim)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(format!("PC1 ({:.1}% of variance)", 100.0 * p.explained[0]))
            .y_desc(format!("PC2 ({:.1}% of variance)", 100.0 * p.explained[1]))
            .label_style(font(12.0))
            .axis_desc_style(font(13.0))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(err)?;
        for s in [System::Lamarckian, System::Darwinian] {
            let c = Condition {
                query: analysis.query,
                system: s,
            };
            let colour = condition_colour(c.index());
            let mine: Vec<(f64, f64)> = pts
                .iter()
                .zip(&analysis.systems)
                .filter(|(_, sys)| **sys == s)
                .map(|(q, _)| *q)
                .collect();
            if mine.is_empty() {
                continue;
            }
            chart
                .draw_series(
                    mine.iter()
                        .map(|&q| Circle::new(q, 3, colour.mix(0.5).filled())),
                )
                .map_err(err)?
                .label(format!("{} ({})", system_label(s), mine.len()))
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
        }
        // Arrows: loadings scaled to 90% of the axis.
        let scale = lim * 0.9;
        for (j, name) in TRAITS.iter().enumerate() {
            let (lx, ly) = (p.loadings[0][j] * scale, p.loadings[1][j] * scale);
            if !(lx.is_finite() && ly.is_finite()) || (lx.abs() + ly.abs()) < 1e-9 {
                continue;
            }
            let head = 0.06 * lim;
            let angle = ly.atan2(lx);
            let wing = |d: f64| (lx - head * (angle + d).cos(), ly - head * (angle + d).sin());
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, 0.0), (lx, ly)],
                    BLACK.stroke_width(2),
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![wing(0.4), (lx, ly), wing(-0.4)],
                    BLACK.stroke_width(2),
                )))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    name.to_string(),
                    (lx * 1.04, ly * 1.04),
                    font(12.0),
                )))
                .map_err(err)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(font(12.0))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

/// The best robots of a condition, drawn in a grid with their fitness.
pub struct BestRobots<'a> {
    /// The condition.
    pub condition: Condition,
    /// The robots, best first.
    pub robots: &'a [BestRobot],
}

/// The size of a best-robots figure (px).
const BEST_SIZE: (u32, u32) = (1200, 580);
/// Its margins around the grid of drawings: top, bottom, left, right (px).
const BEST_MARGIN: (u32, u32, u32, u32) = (34, 46, 4, 4);
/// Its grid of drawings: rows, columns.
const BEST_GRID: (usize, usize) = (2, 5);

/// Where the drawing of the `k`-th best robot (0 the best) lies in a best-robots figure, as
/// fractions of its width and height: left, top, width, height (the report links each
/// drawing to the robot's replay page there). None past the grid.
pub fn best_robot_cell(k: usize) -> Option<[f64; 4]> {
    let (rows, cols) = BEST_GRID;
    if k >= rows * cols {
        return None;
    }
    let (w, h) = (f64::from(BEST_SIZE.0), f64::from(BEST_SIZE.1));
    let (top, bottom, left, right) = BEST_MARGIN;
    let cell_w = (w - f64::from(left + right)) / cols as f64;
    let cell_h = (h - f64::from(top + bottom)) / rows as f64;
    Some([
        (f64::from(left) + (k % cols) as f64 * cell_w) / w,
        (f64::from(top) + (k / cols) as f64 * cell_h) / h,
        cell_w / w,
        cell_h / h,
    ])
}

impl Figure for BestRobots<'_> {
    fn size(&self) -> (u32, u32) {
        BEST_SIZE
    }

    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), FigureError> {
        let err = drawing_error;
        let (w, _) = area.dim_in_pixel();
        area.draw(&Text::new(
            format!(
                "The {} best robots, {} (post-learning fitness)",
                self.robots.len(),
                self.condition.label()
            ),
            (w as i32 / 2, 8),
            font(17.0).pos(Pos::new(HPos::Center, VPos::Top)),
        ))
        .map_err(err)?;
        let (top, bottom, left, right) = BEST_MARGIN;
        let body = area.margin(top, bottom, left, right);
        if self.robots.is_empty() {
            let (bw, bh) = body.dim_in_pixel();
            body.draw(&Text::new(
                NO_RUNS,
                (bw as i32 / 2, bh as i32 / 2),
                font(14.0).pos(Pos::new(HPos::Center, VPos::Center)),
            ))
            .map_err(err)?;
        } else {
            let cells = body.split_evenly(BEST_GRID);
            for (k, (robot, cell)) in self.robots.iter().zip(cells.iter()).enumerate() {
                let caption = format!(
                    "#{} {:.3} m (run {}, id {})",
                    k + 1,
                    robot.row.post_fitness,
                    robot.run,
                    robot.row.id
                );
                body_drawing::draw(cell, &robot.row.tree, Some(&caption), false)?;
            }
        }
        // One legend for the grid.
        let (_, h) = area.dim_in_pixel();
        let legend = area.margin(h.saturating_sub(44), 0, 6, 6);
        body_drawing::draw_legend(&legend, 2)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_links_each_best_robot_where_the_figure_draws_it() {
        let mut svg = String::new();
        let area = SVGBackend::with_string(&mut svg, BEST_SIZE).into_drawing_area();
        let (top, bottom, left, right) = BEST_MARGIN;
        let cells = area
            .margin(top, bottom, left, right)
            .split_evenly(BEST_GRID);
        let (w, h) = (f64::from(BEST_SIZE.0), f64::from(BEST_SIZE.1));
        for (k, cell) in cells.iter().enumerate() {
            let (xs, ys) = cell.get_pixel_range();
            let [x, y, cw, ch] = best_robot_cell(k).unwrap();
            for (got, drawn) in [
                (x * w, xs.start),
                ((x + cw) * w, xs.end),
                (y * h, ys.start),
                ((y + ch) * h, ys.end),
            ] {
                assert!(
                    (got - f64::from(drawn)).abs() <= 2.0,
                    "cell {k}: {got} vs {drawn}"
                );
            }
        }
        assert_eq!(cells.len(), 10);
        assert!(best_robot_cell(10).is_none());
    }
}
