//! `bess-agent`: one battery agent process (see [`bess_agent_process::run`]).

use bess_agent_process::AgentOptions;
use bess_run::process::controls::{ControlArgs, Controls};
use bess_run::{code_of, die_with_parent, exit, RunArgs};
use clap::Parser;
use std::time::Duration;

/// One battery agent of a bess-hil run, talking to the plant and its neighbours
/// over iceoryx2 shared memory. Normally started by `bess-hil run`; to run by hand,
/// start `bess-plant` and one `bess-agent` per battery with the same --run-id.
#[derive(Parser)]
#[command(name = "bess-agent", version)]
#[command(mut_args(RunArgs::help("scenario", "Scenario file (the same one the plant uses)")))]
#[command(mut_args(RunArgs::help(
    "mode",
    "realtime: act on the newest measurement only; lockstep: on every one, in order"
)))]
struct Args {
    #[command(flatten)]
    run: RunArgs,
    /// This agent's battery id.
    // Listed right after --scenario, as before the run's flags were shared.
    #[arg(long, display_order = 1)]
    id: u32,
    /// Stop (exit code 3) when the plant sends nothing for this many seconds. It must
    /// exceed the plant's agent deadline (5 s): in lockstep a hung neighbour holds the
    /// plant that long before it counts as dead, and the live agents must outlast it.
    #[arg(long, default_value_t = 10.0)]
    plant_deadline_s: f64,
    #[command(flatten)]
    controls: ControlArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    if !die_with_parent() {
        eprintln!("bess-agent {}: parent already gone", args.id);
        return std::process::ExitCode::from(exit::ERROR);
    }
    let result = bess_config::load(&args.run.scenario)
        .map_err(anyhow::Error::from)
        .and_then(|v| {
            bess_agent_process::run(AgentOptions {
                scenario: &v,
                id: args.id,
                run_id: &args.run.run_id,
                mode: args.run.mode,
                plant_deadline: Duration::from_secs_f64(args.plant_deadline_s.max(0.01)),
                controls: args.controls.over(Controls::agent(
                    &v.scenario.realtime,
                    v.index_of(args.id).unwrap_or(0),
                )),
            })
        });
    match result {
        Ok(code) => std::process::ExitCode::from(code),
        Err(e) => {
            eprintln!("bess-agent {}: error: {e:#}", args.id);
            std::process::ExitCode::from(code_of(&e))
        }
    }
}
