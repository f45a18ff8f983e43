//! `coevo export individuals`: every individual of a database as CSV or JSON lines, in a
//! fixed order (run, then id) with floats printed exactly (shortest round-trip), so two
//! databases with the same results export byte-identical files.

use coevo_store::{ExportRow, Store, StoreError};
use serde_json::json;
use std::io::Write;

/// The export formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Comma-separated values with a header.
    Csv,
    /// One JSON object per line.
    Jsonl,
}

coevo_common::named_enum!(Format, "export format", { Csv => "csv", Jsonl => "jsonl" });

const COLUMNS: [&str; 15] = [
    "run",
    "query",
    "system",
    "body",
    "repetition",
    "seed",
    "generation",
    "id",
    "parent1",
    "parent2",
    "pre_fitness",
    "post_fitness",
    "invalid",
    "simulations",
    "m",
];

const MEASURES: [&str; 16] = [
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
];

fn fields(r: &ExportRow) -> Vec<String> {
    let opt = |v: Option<u64>| v.map_or(String::new(), |v| v.to_string());
    let mut f = vec![
        r.run.to_string(),
        r.query.name().to_string(),
        r.system.name().to_string(),
        r.body.name().to_string(),
        r.repetition.to_string(),
        r.seed.to_string(),
        r.generation.to_string(),
        r.id.to_string(),
        opt(r.parent1),
        opt(r.parent2),
        r.pre_fitness.to_string(),
        r.post_fitness.to_string(),
        u8::from(r.invalid).to_string(),
        r.simulations.to_string(),
    ];
    let m = serde_json::to_value(&r.measures).unwrap_or_default();
    f.push(m["m"].to_string());
    for k in MEASURES {
        f.push(m[k].to_string());
    }
    f
}

/// Writes every individual of `store` to `out`.
pub fn individuals(store: &Store, format: Format, out: &mut dyn Write) -> Result<(), ExportError> {
    let rows = store.export_rows()?;
    match format {
        Format::Csv => {
            let header: Vec<&str> = COLUMNS.iter().chain(MEASURES.iter()).copied().collect();
            writeln!(out, "{}", header.join(","))?;
            for r in &rows {
                writeln!(out, "{}", fields(r).join(","))?;
            }
        }
        Format::Jsonl => {
            for r in &rows {
                let line = json!({
                    "run": r.run, "query": r.query.name(), "system": r.system.name(), "body": r.body.name(),
                    "repetition": r.repetition, "seed": r.seed, "generation": r.generation,
                    "id": r.id, "parent1": r.parent1, "parent2": r.parent2,
                    "pre_fitness": r.pre_fitness, "post_fitness": r.post_fitness,
                    "invalid": r.invalid, "simulations": r.simulations, "measures": r.measures,
                });
                writeln!(out, "{line}")?;
            }
        }
    }
    out.flush()?;
    Ok(())
}

/// Writes the population of every completed generation of every run as CSV: run,
/// generation, rank (0 = best), id.
pub fn populations(store: &Store, out: &mut dyn Write) -> Result<(), ExportError> {
    writeln!(out, "run,generation,rank,id")?;
    for run in store.runs()? {
        for (g, ids) in store.populations(run.run_id)? {
            for (rank, id) in ids.iter().enumerate() {
                writeln!(out, "{},{g},{rank},{id}", run.run_id)?;
            }
        }
    }
    out.flush()?;
    Ok(())
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Reading the database failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Writing failed.
    #[error("cannot write the export: {0}")]
    Io(#[from] std::io::Error),
}
