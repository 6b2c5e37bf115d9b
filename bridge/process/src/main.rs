//! `bess-bridge`: carries a run's samples between hosts (see
//! [`bess_bridge_process::run`]).

use anyhow::Context;
use bess_bridge_process::{host_index, BridgeOptions};
use bess_run::{code_of, die_with_parent, RunArgs};
use clap::Parser;
use std::path::PathBuf;

/// Bridges one host of a bess-hil run that spans hosts: forwards over zenoh
/// exactly the samples the other hosts' processes read (measurements to remote
/// agents, setpoints, edge messages, agent events and telemetry back), and
/// publishes what this host's processes read into its iceoryx2 services, each
/// followed by its wake-up. Listens only on this host's endpoint in the hosts
/// file. Normally started by `bess-hil run --hosts` and `bess-hil host`.
#[derive(Parser)]
#[command(name = "bess-bridge", version)]
#[command(mut_args(RunArgs::serving))]
#[command(mut_args(RunArgs::help("scenario", "The run's scenario file")))]
#[command(mut_args(RunArgs::help(
    "run_id",
    "Run id: the iceoryx2 namespace of the run, the same on every host"
)))]
// Listed (and asked for) after --hosts and --host, as always.
#[command(mut_arg("run_id", |a| a.display_order(4)))]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// The hosts file: which host runs what, and where each bridge listens.
    #[arg(long)]
    hosts: PathBuf,
    /// This host's name in the hosts file.
    #[arg(long)]
    host: String,
    /// Exit this many seconds after the last sample (a run that ended unseen).
    #[arg(long, default_value_t = 30.0)]
    idle_exit_s: f64,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    die_with_parent();
    let result = bess_config::load(&args.run.scenario)
        .with_context(|| format!("reading {}", args.run.scenario.display()))
        .and_then(|v| {
            let text = std::fs::read_to_string(&args.hosts)
                .with_context(|| format!("reading {}", args.hosts.display()))?;
            let placement = bess_config::placement(&text, &args.hosts.display().to_string(), &v)?;
            let host = host_index(&placement, &args.host)?;
            bess_bridge_process::run(BridgeOptions {
                scenario: &v,
                placement: &placement,
                host,
                run_id: &args.run.run_id,
                idle_exit_s: args.idle_exit_s,
            })
        });
    match result {
        Ok(code) => std::process::ExitCode::from(code),
        Err(e) => {
            eprintln!("bess-bridge: error: {e:#}");
            std::process::ExitCode::from(code_of(&e))
        }
    }
}
