//! `coevo`: parses the command line, runs the library, prints the result or a one-line error.

use anyhow::Result;
use clap::Parser;
use coevo_common::scene::CollisionShapes;
use coevo_coordinator::cli::{BodyCommand, Cli, CollisionArg, Command};
use coevo_coordinator::{bench, body_inspect, json_output, robot_eval};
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
                BodyCommand::Mjcf { tree, collision } => {
                    let tree = body_inspect::read_tree(&tree)?;
                    let shapes = match collision {
                        CollisionArg::Full => CollisionShapes::Full,
                        CollisionArg::Plate => CollisionShapes::Plate,
                    };
                    print!(
                        "{}",
                        coevo_common::mjcf::to_mjcf(
                            &tree,
                            shapes,
                            &coevo_common::config::PhysicsConfig::default()
                        )?
                    );
                    return Ok(());
                }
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
        Command::Eval(args) => {
            let report = robot_eval::run(&robot_eval::EvalOptions {
                tree: args.tree,
                brain: args.brain,
                seed: args.seed,
                learn: args.learn,
                trajectory: args.trajectory,
                config: args.physics.to_config(),
            })?;
            if args.json {
                print_json(&report)
            } else {
                print_eval(&report);
                Ok(())
            }
        }
        Command::Bench(args) => {
            let report = bench::run(&bench::BenchOptions {
                robots: args.robots,
                runs: args.runs,
                learning_job: !args.no_learning_job,
                config: args.physics.to_config(),
            })?;
            if args.json {
                print_json(&report)
            } else {
                print_bench(&report);
                Ok(())
            }
        }
    }
}

fn print_eval(r: &serde_json::Value) {
    let s = &r["sanity"];
    println!("fitness          {}", r["fitness"]);
    if r["learned"] == true {
        println!("pre-learning     {}", r["pre_fitness"]);
    }
    println!("final position   {} m", r["final_position"]);
    println!("invalid          {}", r["invalid"]);
    println!(
        "sanity           joint gap {:.2e} m, penetration {:.2e} m, speed {:.3} m/s",
        s["max_joint_gap_m"].as_f64().unwrap_or(f64::NAN),
        s["max_penetration_m"].as_f64().unwrap_or(f64::NAN),
        s["max_body_speed_mps"].as_f64().unwrap_or(f64::NAN)
    );
    println!("simulations      {}", r["simulations"]);
    println!("physics steps    {}", r["steps"]);
    println!(
        "CPU seconds      {:.3}",
        r["cpu_seconds"].as_f64().unwrap_or(f64::NAN)
    );
}

fn print_bench(r: &serde_json::Value) {
    println!(
        "{:<10} {:>4} {:>6} {:>10} {:>10} {:>9} {:>10} {:>10} {:>8}",
        "robot", "hng", "model", "cpu s/run", "realtime", "us/step", "gap mm", "pen mm", "v m/s"
    );
    for b in r["bodies"].as_array().into_iter().flatten() {
        let s = &b["sanity"];
        let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        println!(
            "{:<10} {:>4} {:>6} {:>10.4} {:>9.0}x {:>9.1} {:>10.4} {:>10.3} {:>8.3}",
            b["robot"].as_str().unwrap_or("?"),
            b["hinges"],
            b["collision_shapes"].as_str().unwrap_or("?"),
            f(&b["cpu_seconds_median"]),
            f(&b["realtime_factor_median"]),
            f(&b["us_per_step_median"]),
            f(&s["max_joint_gap_m"]) * 1e3,
            f(&s["max_penetration_m"]) * 1e3,
            f(&s["max_body_speed_mps"]),
        );
    }
    let l = &r["learning_job"];
    if !l.is_null() {
        println!(
            "learning job ({}): {} simulations in {:.2} CPU s, {:.0}x real time",
            l["robot"].as_str().unwrap_or("?"),
            l["simulations"],
            l["cpu_seconds"].as_f64().unwrap_or(f64::NAN),
            l["realtime_factor"].as_f64().unwrap_or(f64::NAN)
        );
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
