//! A report table and its three renderings: CSV (numbers exact, shortest round-trip, so a
//! check can recompute them), HTML and Markdown (numbers rounded for reading).

use std::fmt::Write as _;

/// One cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// Text.
    Text(String),
    /// A real number (NaN is shown as "n/a").
    Num(f64),
    /// A count.
    Int(u64),
    /// No value (shown empty in CSV, "–" elsewhere).
    Missing,
}

impl From<&str> for Cell {
    fn from(s: &str) -> Cell {
        Cell::Text(s.to_string())
    }
}
impl From<String> for Cell {
    fn from(s: String) -> Cell {
        Cell::Text(s)
    }
}
impl From<f64> for Cell {
    fn from(v: f64) -> Cell {
        Cell::Num(v)
    }
}
impl From<u64> for Cell {
    fn from(v: u64) -> Cell {
        Cell::Int(v)
    }
}
impl From<usize> for Cell {
    fn from(v: usize) -> Cell {
        Cell::Int(v as u64)
    }
}
impl<T: Into<Cell>> From<Option<T>> for Cell {
    fn from(v: Option<T>) -> Cell {
        v.map_or(Cell::Missing, Into::into)
    }
}

impl Cell {
    fn csv(&self) -> String {
        match self {
            Cell::Text(s) if s.contains([',', '"', '\n']) => {
                format!("\"{}\"", s.replace('"', "\"\""))
            }
            Cell::Text(s) => s.clone(),
            Cell::Num(v) if v.is_nan() => "NaN".into(),
            Cell::Num(v) => v.to_string(),
            Cell::Int(v) => v.to_string(),
            Cell::Missing => String::new(),
        }
    }

    fn readable(&self) -> String {
        match self {
            Cell::Text(s) => s.clone(),
            Cell::Num(v) => readable_number(*v),
            Cell::Int(v) => v.to_string(),
            Cell::Missing => "–".into(),
        }
    }
}

/// A number for reading: 4 significant digits, p-values and tiny numbers in exponent form.
pub fn readable_number(v: f64) -> String {
    if v.is_nan() {
        "n/a".into()
    } else if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else {
        let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
        format!("{v:.digits$}")
    }
}

/// A table of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// File stem (`tables/NAME.csv`).
    pub name: String,
    /// Heading.
    pub title: String,
    /// What it shows.
    pub caption: String,
    /// Column names.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<Cell>>,
}

impl Table {
    /// An empty table.
    pub fn new(name: &str, title: &str, caption: &str, header: &[&str]) -> Table {
        Table {
            name: name.into(),
            title: title.into(),
            caption: caption.into(),
            header: header.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row (as many cells as the header).
    pub fn push(&mut self, row: Vec<Cell>) {
        debug_assert_eq!(row.len(), self.header.len(), "table {}", self.name);
        self.rows.push(row);
    }

    /// The CSV text.
    pub fn csv(&self) -> String {
        let mut out = self
            .header
            .iter()
            .map(|h| Cell::Text(h.clone()).csv())
            .collect::<Vec<_>>()
            .join(",");
        out.push('\n');
        for row in &self.rows {
            out.push_str(&row.iter().map(Cell::csv).collect::<Vec<_>>().join(","));
            out.push('\n');
        }
        out
    }

    /// The HTML table (with its caption).
    pub fn html(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "<table id=\"table-{}\">\n<caption>{}</caption>",
            self.name,
            escape(&self.caption)
        );
        out.push_str("<thead><tr>");
        for h in &self.header {
            let _ = write!(out, "<th>{}</th>", escape(h));
        }
        out.push_str("</tr></thead>\n<tbody>\n");
        for row in &self.rows {
            out.push_str("<tr>");
            for c in row {
                let class = if matches!(c, Cell::Num(_) | Cell::Int(_)) {
                    " class=\"num\""
                } else {
                    ""
                };
                let _ = write!(out, "<td{class}>{}</td>", escape(&c.readable()));
            }
            out.push_str("</tr>\n");
        }
        out.push_str("</tbody>\n</table>\n");
        out
    }

    /// The Markdown table (with its caption as a paragraph).
    pub fn markdown(&self) -> String {
        let mut out = format!("{}\n\n", self.caption);
        let cell = |s: String| s.replace('|', "\\|");
        let _ = writeln!(
            out,
            "| {} |",
            self.header
                .iter()
                .map(|h| cell(h.clone()))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(out, "|{}", "---|".repeat(self.header.len()));
        for row in &self.rows {
            let _ = writeln!(
                out,
                "| {} |",
                row.iter()
                    .map(|c| cell(c.readable()))
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
        }
        out
    }
}

/// Escapes text for HTML.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renderings() {
        let mut t = Table::new("t", "T", "a caption", &["name", "value", "n"]);
        t.push(vec!["a,b".into(), 0.1.into(), 3usize.into()]);
        t.push(vec!["<c>".into(), f64::NAN.into(), Cell::Missing]);
        assert_eq!(t.csv(), "name,value,n\n\"a,b\",0.1,3\n<c>,NaN,\n");
        assert!(
            t.html()
                .contains("<td>&lt;c&gt;</td><td class=\"num\">n/a</td><td>–</td>")
        );
        assert!(t.markdown().contains("| a,b | 0.1000 | 3 |"));
    }

    #[test]
    fn readable_numbers() {
        assert_eq!(readable_number(2.5512), "2.551");
        assert_eq!(readable_number(-0.01234), "-0.01234");
        assert_eq!(readable_number(1234.4), "1234");
        assert_eq!(readable_number(0.0000123), "1.230e-5");
        assert_eq!(readable_number(0.0), "0");
    }
}
