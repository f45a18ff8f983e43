//! Schematic drawings of body trees (`coevo body draw`, and the report's best robots).
//!
//! A drawing is a top view of the grid: forward (+x) points up the page and left (+y) to the
//! left, one square per module, coloured by type (core, brick, active hinge), with a line from
//! each module to its parent, each hinge's axis drawn across it (a ring when the axis is
//! vertical), and every module off the core's plane (z != 0) drawn inset with a thick outline
//! and its level written in it. The same code draws onto any plotters backend, so SVG and PNG
//! come out the same.

use crate::figure_style::{self, Figure, FigureError};
use coevo_common::body::BodyTree;
use coevo_common::body::ModuleType;
use coevo_common::body::grid::{Axis, Placed, place};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The fill of each module type.
pub fn module_colour(kind: ModuleType) -> RGBColor {
    match kind {
        ModuleType::Core => RGBColor(0xf2, 0xc1, 0x2e),
        ModuleType::Brick => RGBColor(0x4c, 0x78, 0xa8),
        ModuleType::Hinge => RGBColor(0xe4, 0x57, 0x56),
    }
}

fn cross(a: Axis, b: Axis) -> Axis {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The page position (column, row) of a grid cell: forward up, left to the left.
fn page(cell: [i32; 3]) -> (i32, i32) {
    (-cell[1], -cell[0])
}

/// Draws `tree` into `area`, with `caption` under it (if any) and, with `legend`, a key to
/// the symbols.
pub fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    tree: &BodyTree,
    caption: Option<&str>,
    legend: bool,
) -> Result<(), FigureError> {
    let placed = place(tree.root()).map_err(|e| FigureError::Data(e.to_string()))?;
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let text_h = if caption.is_some() { 22 } else { 0 };
    let legend_h = if legend { 44 } else { 0 };
    let cols: Vec<i32> = placed.iter().map(|p| page(p.cell).0).collect();
    let rows: Vec<i32> = placed.iter().map(|p| page(p.cell).1).collect();
    let (c0, c1) = (min(&cols), max(&cols));
    let (r0, r1) = (min(&rows), max(&rows));
    let (nc, nr) = (c1 - c0 + 1, r1 - r0 + 1);
    let avail_h = h - text_h - legend_h - 8;
    let cell = ((w - 8) / nc).min(avail_h / nr).clamp(4, 60);
    let ox = (w - cell * nc) / 2;
    let oy = 4 + (avail_h - cell * nr) / 2;
    let centre = |p: &Placed| {
        let (c, r) = page(p.cell);
        (
            ox + (c - c0) * cell + cell / 2,
            oy + (r - r0) * cell + cell / 2,
        )
    };
    let err = figure_style::drawing_error;
    // Links first, then modules from the lowest level up, so upper levels are on top.
    for p in &placed {
        if let Some(parent) = p.parent {
            area.draw(&PathElement::new(
                vec![centre(&placed[parent]), centre(p)],
                BLACK.stroke_width(2),
            ))
            .map_err(err)?;
        }
    }
    let mut order: Vec<usize> = (0..placed.len()).collect();
    order.sort_by_key(|&i| (placed[i].cell[2], i));
    let font = figure_style::font(((cell as f64) * 0.26).clamp(7.0, 12.0));
    for i in order {
        let p = &placed[i];
        let (cx, cy) = centre(p);
        let inset = if p.cell[2] == 0 { cell / 10 } else { cell / 4 };
        let half = cell / 2 - inset;
        let rect = [(cx - half, cy - half), (cx + half, cy + half)];
        area.draw(&Rectangle::new(rect, module_colour(p.kind).filled()))
            .map_err(err)?;
        let outline = if p.cell[2] == 0 { 1 } else { 3 };
        area.draw(&Rectangle::new(rect, BLACK.stroke_width(outline)))
            .map_err(err)?;
        if p.kind == ModuleType::Hinge {
            let axis = cross(p.up, p.forward);
            let (ax, ay) = (-axis[1], -axis[0]);
            if ax == 0 && ay == 0 {
                area.draw(&Circle::new(
                    (cx, cy),
                    (half / 2).max(2),
                    WHITE.stroke_width(2),
                ))
                .map_err(err)?;
            } else {
                area.draw(&PathElement::new(
                    vec![
                        (cx - ax * half, cy - ay * half),
                        (cx + ax * half, cy + ay * half),
                    ],
                    WHITE.stroke_width(3),
                ))
                .map_err(err)?;
            }
        }
        if p.cell[2] != 0 {
            area.draw(&Text::new(
                format!("z{:+}", p.cell[2]),
                (cx - half + 2, cy - half + 2),
                font.clone(),
            ))
            .map_err(err)?;
        }
    }
    let mut y = h - legend_h - text_h;
    if let Some(caption) = caption {
        let style = figure_style::font(13.0).pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Top,
        ));
        area.draw(&Text::new(caption.to_string(), (w / 2, y + 3), style))
            .map_err(err)?;
        y += text_h;
    }
    if legend {
        draw_legend(area, y)?;
    }
    Ok(())
}

/// The key to the drawing's symbols, in two lines from height `y` of `area`.
pub fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    y: i32,
) -> Result<(), FigureError> {
    let err = figure_style::drawing_error;
    let mut x = 6;
    for kind in [ModuleType::Core, ModuleType::Brick, ModuleType::Hinge] {
        area.draw(&Rectangle::new(
            [(x, y + 6), (x + 12, y + 18)],
            module_colour(kind).filled(),
        ))
        .map_err(err)?;
        let label = match kind {
            ModuleType::Core => "core",
            ModuleType::Brick => "brick",
            ModuleType::Hinge => "active hinge",
        };
        area.draw(&Text::new(label, (x + 16, y + 6), figure_style::font(12.0)))
            .map_err(err)?;
        x += 16 + 7 * label.len() as i32 + 14;
    }
    area.draw(&Text::new(
        "white bar: hinge axis (ring: vertical); thick, inset, zN: N levels off the core",
        (6, y + 24),
        figure_style::font(11.0),
    ))
    .map_err(err)?;
    Ok(())
}

fn min(v: &[i32]) -> i32 {
    v.iter().copied().min().unwrap_or(0)
}

fn max(v: &[i32]) -> i32 {
    v.iter().copied().max().unwrap_or(0)
}

/// One body as a figure of its own (with its legend).
pub struct BodyFigure<'a> {
    /// The body.
    pub tree: &'a BodyTree,
    /// A caption under it.
    pub caption: Option<String>,
}

impl Figure for BodyFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (600, 560)
    }
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), FigureError> {
        draw(area, self.tree, self.caption.as_deref(), true)
    }
}

/// Writes a drawing of `tree` to `path`: SVG or PNG by the file's extension.
pub fn write(path: &Path, tree: &BodyTree, caption: Option<String>) -> Result<(), FigureError> {
    figure_style::write(path, &BodyFigure { tree, caption })
}
