//! `coevo`: parses the command line, runs the library, prints the result or a one-line error.

use anyhow::Result;
use clap::Parser;
use coevo_coordinator::cli::{BodyCommand, Cli, Command};
use coevo_coordinator::{body_inspect, json_output};
use std::io::Write;

fn print_json(value: &serde_json::Value) -> Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", json_output::pretty(value))?;
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Body(body) => {
            let value = match body {
                BodyCommand::Measures { tree, limits } => {
                    body_inspect::measures(&tree, limits.max_modules as usize)?
                }
                BodyCommand::Ted { a, b } => body_inspect::ted(&a, &b)?,
                BodyCommand::Random {
                    query,
                    seed,
                    limits,
                } => body_inspect::random(query.into(), seed, limits.max_modules as usize),
                BodyCommand::Develop {
                    genome,
                    query,
                    limits,
                } => {
                    body_inspect::develop_file(&genome, query.into(), limits.max_modules as usize)?
                }
            };
            print_json(&value)
        }
    }
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        // One line: the error and its causes.
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
