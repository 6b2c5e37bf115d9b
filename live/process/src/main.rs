//! `bess-live`: a read-only live view of a running bess-hil run (see
//! [`bess_live_process::run`]).

use anyhow::Context;
use bess_live_process::{LiveOptions, DEFAULT_ADDR, DEFAULT_RATE_HZ};
use bess_run::{code_of, die_with_parent, RunArgs};
use clap::Parser;
use std::net::SocketAddr;
use std::path::PathBuf;

/// Serves a running bess-hil run live, as one more read-only observer of its
/// iceoryx2 services: every channel over the Foxglove WebSocket protocol (open
/// ws://ADDR in Foxglove or Lichtblick; the shipped layout
/// recorder/foxglove-layout.json plots it), and a built-in dashboard page.
/// Samples are downsampled to --rate-hz per series; agent events, supervision and
/// the recorder's status are forwarded whole. The run never waits for it: a slow
/// observer loses samples (counted), never slows the run. Normally started by
/// `bess-hil run --live` or `bess-hil live`.
#[derive(Parser)]
#[command(name = "bess-live", version)]
#[command(mut_args(RunArgs::serving))]
#[command(mut_args(RunArgs::help(
    "scenario",
    "The run's scenario file (which services exist, with which QoS)"
)))]
#[command(mut_args(RunArgs::help(
    "run_id",
    "Run id: the iceoryx2 namespace of the run (printed by `bess-hil run`)"
)))]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// Foxglove WebSocket address. Binding anything but 127.0.0.1 exposes every
    /// sample of the run to whoever reaches that address (no authentication).
    #[arg(long, default_value = DEFAULT_ADDR)]
    addr: SocketAddr,
    /// Dashboard address (HTTP); default: the WebSocket's host, port + 1 (port 0:
    /// any free port, for both).
    #[arg(long)]
    dashboard: Option<SocketAddr>,
    /// Serve no dashboard.
    #[arg(long)]
    no_dashboard: bool,
    /// Forwarded samples per second per series (a channel and one sender); 0: all.
    #[arg(long, default_value_t = DEFAULT_RATE_HZ)]
    rate_hz: f64,
    /// Exit this many seconds after the last sample.
    #[arg(long, default_value_t = 5.0)]
    idle_exit_s: f64,
    /// Write the observer's final counters (per channel: received, forwarded,
    /// downsampled, lost) here as JSON.
    #[arg(long)]
    stats_out: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    die_with_parent();
    let dashboard = (!args.no_dashboard).then(|| {
        args.dashboard
            .unwrap_or(bess_live::dashboard_addr(args.addr))
    });
    let result = bess_config::load(&args.run.scenario)
        .with_context(|| format!("reading {}", args.run.scenario.display()))
        .and_then(|v| {
            bess_live_process::run(LiveOptions {
                scenario: &v,
                run_id: &args.run.run_id,
                addr: args.addr,
                dashboard,
                rate_hz: args.rate_hz,
                idle_exit_s: args.idle_exit_s,
                stats_out: args.stats_out.clone(),
            })
        });
    match result {
        Ok(code) => std::process::ExitCode::from(code),
        Err(e) => {
            eprintln!("bess-live: error: {e:#}");
            std::process::ExitCode::from(code_of(&e))
        }
    }
}
