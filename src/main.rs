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
    /// The main job: play a scenario as separate processes (one bess-plant, one
    /// bess-agent per battery) over iceoryx2 shared memory, then print the report.
    /// Exits non-zero if a process failed or a claim of the paper was violated.
    Run {
        /// Scenario file or built-in name.
        scenario: String,
        /// realtime: the plant ticks at the scenario's tick_rate_hz on absolute
        /// deadlines; lockstep: it waits for every setpoint of a tick, as fast as
        /// possible, bit-identical to `sim`.
        #[arg(long, value_enum, default_value = "realtime")]
        mode: bess_hil::runtime::Mode,
        /// After a missed deadline (realtime): skip to the next grid point or catch up.
        #[arg(long, value_enum, default_value = "skip")]
        policy: bess_hil::runtime::plant::OverrunPolicy,
        /// Directory for the run's files (report.json, setpoints.csv).
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Also write the report as JSON to this file.
        #[arg(long, value_name = "SUMMARY")]
        json: Option<PathBuf>,
        /// Run id (iceoryx2 namespace); default: scenario name + pid.
        #[arg(long)]
        run_id: Option<String>,
        #[command(flatten)]
        controls: bess_hil::runtime::launcher::RunControls,
        /// Do not record the run to OUT/run.mcap.
        #[arg(long)]
        no_record: bool,
    },
    /// Offline tools on a recorded run's MCAP log.
    Replay {
        #[command(subcommand)]
        what: ReplayCommand,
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

#[derive(Subcommand)]
enum ReplayCommand {
    /// Recompute the run's report from the log alone (the scenario is attached to it).
    Report {
        /// The run's .mcap file (a killed, unfinished file is read up to its last chunk).
        file: PathBuf,
        /// Also write the report as JSON to this file.
        #[arg(long, value_name = "OUT")]
        json: Option<PathBuf>,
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
    Ok(bess_config::load(&resolve(scenario)?)?)
}

/// A scenario file path, or the built-in scenario of that name.
fn resolve(scenario: &str) -> Result<PathBuf> {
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
    Ok(path)
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(bess_hil::runtime::code_of(&e))
        }
    }
}

/// The paper's claims a run must meet (the report says which one failed).
fn claims_violated(r: &bess_hil::Report) -> Vec<String> {
    let mut bad = Vec::new();
    if r.non_finite_values > 0 {
        bad.push(format!("{} non-finite values", r.non_finite_values));
    }
    for e in &r.estimators {
        if e.funnel_reached_one {
            bad.push(format!(
                "{} funnel left (max |δ|/ρ = {:.3})",
                e.estimator, e.funnel_ratio_max
            ));
        }
    }
    bad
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
        Command::Run {
            scenario,
            mode,
            policy,
            out,
            json,
            run_id,
            controls,
            no_record,
        } => {
            let path = resolve(&scenario)?;
            let v = bess_config::load(&path)?;
            let (report, _) = bess_hil::runtime::launcher::run(
                &v,
                bess_hil::runtime::launcher::RunOptions {
                    scenario_path: &path,
                    mode,
                    policy,
                    out,
                    run_id,
                    controls,
                    record: !no_record,
                },
            )?;
            println!("{report}");
            if let Some(t) = &report.timing {
                println!(
                    "timing ({}): {} ticks in {:.2} s; lateness p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; {} misses, {} overruns; late setpoints {:?}",
                    t.mode, t.ticks, t.wall_s, t.lateness_p50_us, t.lateness_p99_us, t.lateness_max_us, t.deadline_misses, t.overruns, t.late_setpoints
                );
                println!("real-time controls in force: {}", t.controls.join("; "));
                for d in &t.agent_deaths {
                    println!("unplanned: {d}");
                }
            }
            if let Some(out) = json {
                std::fs::write(&out, serde_json::to_string_pretty(&report)?)
                    .with_context(|| format!("writing {}", out.display()))?;
            }
            let bad = claims_violated(&report);
            if !bad.is_empty() {
                anyhow::bail!("claims violated: {}", bad.join("; "));
            }
        }
        Command::Replay {
            what: ReplayCommand::Report { file, json },
        } => {
            let bytes =
                std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
            let log = bess_recorder::Log::read(&bytes)
                .with_context(|| format!("reading {} as MCAP", file.display()))?;
            if !log.complete {
                eprintln!("note: {} has no summary (its writer was killed); read up to its last complete chunk", file.display());
            }
            let report = bess_hil::replay::report(&log)?;
            println!("{report}");
            if let Some(out) = json {
                std::fs::write(&out, serde_json::to_string_pretty(&report)?)
                    .with_context(|| format!("writing {}", out.display()))?;
            }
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
