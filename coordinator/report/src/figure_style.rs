//! What every figure shares: the embedded font (DejaVu Sans, so no system font library is
//! needed), the colours of the study's conditions, and writing one drawing as SVG and PNG.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use std::path::{Path, PathBuf};
use std::sync::Once;

/// DejaVu Sans (see `assets/fonts/LICENSE-DejaVu.txt`).
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// Drawing failed (the backend's message).
    #[error("cannot draw: {0}")]
    Draw(String),
    /// The data cannot be drawn (for example an invalid body tree).
    #[error("cannot draw: {0}")]
    Data(String),
    /// An output format other than .svg or .png.
    #[error("{0}: the figure's file name must end in .svg or .png")]
    Format(PathBuf),
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// A plotters drawing error as a [`FigureError`].
pub fn drawing_error<E: std::error::Error + Send + Sync>(
    e: DrawingAreaErrorKind<E>,
) -> FigureError {
    FigureError::Draw(e.to_string())
}

fn ensure_font() {
    static REGISTER: Once = Once::new();
    REGISTER.call_once(|| {
        // The bytes are a valid TrueType font compiled into the binary; a failure here would
        // be a build defect, and text would then fail to draw with a clear error.
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// The figures' text style at `size` pixels.
pub fn font(size: f64) -> TextStyle<'static> {
    TextStyle::from(FontDesc::new(
        FontFamily::SansSerif,
        size,
        FontStyle::Normal,
    ))
}

/// A drawing that can go onto any backend.
pub trait Figure {
    /// Its size in pixels.
    fn size(&self) -> (u32, u32);
    /// Draws onto `area` (already white).
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<(), FigureError>;
}

/// Writes `figure` to `path`, SVG or PNG by its extension.
pub fn write(path: &Path, figure: &impl Figure) -> Result<(), FigureError> {
    ensure_font();
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| FigureError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let size = figure.size();
    match path.extension().and_then(|e| e.to_str()) {
        Some("svg") => {
            let area = SVGBackend::new(path, size).into_drawing_area();
            area.fill(&WHITE).map_err(drawing_error)?;
            figure.draw(&area)?;
            area.present().map_err(drawing_error)
        }
        Some("png") => {
            let area = BitMapBackend::new(path, size).into_drawing_area();
            area.fill(&WHITE).map_err(drawing_error)?;
            figure.draw(&area)?;
            area.present().map_err(drawing_error)
        }
        _ => Err(FigureError::Format(path.to_path_buf())),
    }
}

/// Writes `figure` as `dir/name.svg` and `dir/name.png`.
pub fn write_both(dir: &Path, name: &str, figure: &impl Figure) -> Result<(), FigureError> {
    write(&dir.join(format!("{name}.svg")), figure)?;
    write(&dir.join(format!("{name}.png")), figure)
}

/// The colour of condition `index` (a colour-blind-safe palette, Okabe and Ito).
pub fn condition_colour(index: usize) -> RGBColor {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(0x00, 0x72, 0xb2),
        RGBColor(0xd5, 0x5e, 0x00),
        RGBColor(0x00, 0x9e, 0x73),
        RGBColor(0xcc, 0x79, 0xa7),
        RGBColor(0x56, 0xb4, 0xe9),
        RGBColor(0xe6, 0x9f, 0x00),
        RGBColor(0x00, 0x00, 0x00),
        RGBColor(0xf0, 0xe4, 0x42),
    ];
    PALETTE[index % PALETTE.len()]
}
