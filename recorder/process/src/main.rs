//! `bess-recorder`: writes every sample of a run to MCAP (see [`bess_recorder_process::run`]).

use anyhow::Context;
use bess_bus::{code_of, die_with_parent, Mode};
use bess_recorder_process::{load_files, RecorderOptions, SegmentArgs};
use clap::Parser;
use std::path::PathBuf;

/// Records every iceoryx2 sample of a bess-hil run into one MCAP file (ros2msg
/// schemas, CDR messages, zstd chunks, flushed every 100 ms). Stops and finishes
/// the file on SIGINT/SIGTERM. Normally started by `bess-hil run`.
#[derive(Parser)]
#[command(name = "bess-recorder", version)]
struct Args {
    /// Scenario file (attached to the log).
    #[arg(long)]
    scenario: PathBuf,
    /// Run id: the iceoryx2 namespace of the run.
    #[arg(long, default_value = "manual")]
    run_id: String,
    /// The run's mode, for the run_info record.
    #[arg(long, value_enum, default_value = "realtime")]
    mode: Mode,
    /// The MCAP file to write (with segments: the base name, run.mcap → run-0000.mcap, …).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    segments: SegmentArgs,
    /// The run directory: the plant's timing is read from it at the end (stored in
    /// the log); recording.json is written there.
    #[arg(long)]
    report_dir: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    die_with_parent();
    let result = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("reading {}", args.scenario.display()))
        .and_then(|text| Ok((bess_config::load(&args.scenario)?, text)))
        .and_then(|(v, text)| {
            bess_recorder_process::run(RecorderOptions {
                load_files: load_files(&v, &args.scenario)?,
                scenario: &v,
                scenario_text: text,
                run_id: &args.run_id,
                mode: args.mode,
                out: args.out.clone(),
                segments: args.segments.policy(),
                report_dir: args.report_dir.clone(),
            })
        });
    match result {
        Ok(code) => std::process::ExitCode::from(code),
        Err(e) => {
            eprintln!("bess-recorder: error: {e:#}");
            std::process::ExitCode::from(code_of(&e))
        }
    }
}
