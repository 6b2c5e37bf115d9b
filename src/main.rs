//! `bess-hil`: the command-line front end. Thin: parses arguments, loads and
//! validates scenarios, calls the library, prints.

use anyhow::{Context, Result};
use bess_config::ValidScenario;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "bess-hil",
    version,
    about = "Hardware-in-the-loop runtime for distributed BESS power allocation with prescribed performance",
    long_about = "Hardware-in-the-loop runtime for distributed BESS power allocation.\n\n\
Each battery agent runs two distributed average-tracking estimators with prescribed \
performance (PPC funnel, eq. 9a-9d), allocates its power by eq. (Pcal) and talks to \
its neighbours only when an event or self trigger fires.\n\n\
SCENARIO is a TOML file (see config/README.md) or the name of a built-in scenario \
from config/scenarios/ (default, case1-event, case2-baseline, case3-plug-and-play, \
case4-12-bess, case5-self-trigger)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a scenario and print a summary (n, edges, diameter, λmax, step limit).
    Check {
        /// Scenario file or built-in name.
        scenario: String,
    },
    /// Play a scenario deterministically in one process and print its report.
    Sim {
        /// Scenario file or built-in name.
        scenario: String,
        /// Also write the report as JSON to this file.
        #[arg(long, value_name = "OUT")]
        json: Option<PathBuf>,
        /// Also write every message sent (tick, time, directed edge, estimator, kind) as CSV.
        #[arg(long, value_name = "CSV")]
        messages: Option<PathBuf>,
        /// Hide the progress bar.
        #[arg(long)]
        quiet: bool,
    },
}

/// Where the built-in scenarios live (the repository's config/scenarios).
fn builtin_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join("scenarios")
}

/// Resolves a file path or a built-in scenario name and loads it.
fn load(scenario: &str) -> Result<ValidScenario> {
    let direct = PathBuf::from(scenario);
    let path = if direct.exists() {
        direct
    } else {
        let named = builtin_dir().join(format!("{scenario}.toml"));
        if named.exists() {
            named
        } else {
            anyhow::bail!(
                "no scenario file {scenario:?} and no built-in scenario of that name (built-ins are in {})",
                builtin_dir().display()
            );
        }
    };
    Ok(bess_config::load(&path)?)
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Check { scenario } => {
            let v = load(&scenario)?;
            let s = &v.scenario;
            println!("{}: valid", s.name);
            println!("  batteries        {}", v.len());
            println!(
                "  edges            {} {:?}",
                s.graph.edges.len(),
                s.graph.edges
            );
            println!("  diameter         {}", v.diameter);
            println!("  λmax(L)          {:.6}", v.laplacian_max_eigenvalue);
            println!(
                "  step             {} h (limit {:.3e} h), {} ticks",
                s.time.step,
                v.step_limit,
                s.time.ticks()
            );
            println!(
                "  real time        {} Hz → real-time factor {:.1}× ({} s of sim time per wall second)",
                s.time.tick_rate_hz,
                s.time.step * 3600.0 * s.time.tick_rate_hz,
                s.time.step * 3600.0 * s.time.tick_rate_hz
            );
            println!(
                "  trigger          {:?}, allocation {:?}",
                s.trigger.mode, s.allocation.rule
            );
        }
        Command::Sim {
            scenario,
            json,
            messages,
            quiet,
        } => {
            let v = load(&scenario)?;
            let bar = if quiet {
                indicatif::ProgressBar::hidden()
            } else {
                indicatif::ProgressBar::new(v.scenario.time.ticks()).with_style(
                    indicatif::ProgressStyle::with_template(
                        "{spinner} sim {bar:40} {pos}/{len} ticks ({eta})",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                )
            };
            let (report, log) =
                bess_hil::simulate_logged(&v, messages.is_some(), |done, _| bar.set_position(done));
            bar.finish_and_clear();
            if let Some(out) = messages {
                std::fs::write(&out, bess_hil::messages_csv(&log, v.scenario.time.step))
                    .with_context(|| format!("writing {}", out.display()))?;
            }
            println!("{report}");
            if let Some(out) = json {
                let text = serde_json::to_string_pretty(&report)?;
                std::fs::write(&out, text).with_context(|| format!("writing {}", out.display()))?;
            }
        }
    }
    Ok(())
}
