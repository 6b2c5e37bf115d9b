//! `bess-hil run`: The main job: play a scenario as separate processes (one bess-plant, one bess-agent per battery) over iceoryx2 shared memory, then print the report. Exits non-zero if a process failed or a claim of the paper was violated.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file or built-in name.
    pub scenario: String,
    /// realtime: the plant ticks at the scenario's tick_rate_hz on absolute
    /// deadlines; lockstep: it waits for every setpoint of a tick, as fast as
    /// possible, bit-identical to `sim`.
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: bess_run::Mode,
    /// After a missed deadline (realtime): skip to the next grid point or catch up.
    #[arg(long, value_enum, default_value = "skip")]
    pub policy: bess_run::OverrunPolicy,
    /// Directory for the run's files (report.json, run.mcap, recording.json,
    /// plant-timing.json). Default: out/RUN_ID, with out/latest pointing at the
    /// newest run. A directory holding an earlier run is refused (see --force);
    /// one in use by a running run always is.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Replace an earlier run's files in --out DIR (without it such a DIR is
    /// refused, so that no log is overwritten silently).
    #[arg(long)]
    pub force: bool,
    /// Also write the report as JSON to this file.
    #[arg(long, value_name = "SUMMARY")]
    pub json: Option<PathBuf>,
    /// Run id (the iceoryx2 namespace, A-Z a-z 0-9); default: scenario name +
    /// pid. One run owns it while it runs: a second run with it is refused.
    #[arg(long)]
    pub run_id: Option<String>,
    #[command(flatten)]
    pub controls: bess_hil::launch::RunControls,
    /// Do not record the run to OUT/run.mcap.
    #[arg(long)]
    pub no_record: bool,
    #[command(flatten)]
    pub segments: bess_recorder::SegmentArgs,
    #[command(flatten)]
    pub supervision: bess_hil::launch::SupervisionArgs,
    /// Override the scenario's plant tick rate (realtime).
    #[arg(long, value_name = "HZ")]
    pub tick_rate_hz: Option<f64>,
    /// Override the scenario's length: play this many ticks.
    #[arg(long, value_name = "N")]
    pub ticks: Option<u64>,
    /// Fail (exit 6) if more than this fraction of ticks missed their deadline.
    #[arg(long, value_name = "FRACTION")]
    pub max_miss_rate: Option<f64>,
    /// Fail (exit 6) if the plant's p99 wake-up lateness exceeds this many µs.
    #[arg(long, value_name = "US")]
    pub max_p99_lateness_us: Option<f64>,
    /// Run battery ID's agent with this program instead of bess-agent (a controller
    /// under test; the command is split on spaces: program, then its arguments; the
    /// contract's arguments follow, see agent/CONTRACT.md). Repeatable; overrides
    /// the scenario's `[[battery]] agent`.
    #[arg(long, value_name = "ID=COMMAND", value_parser = bess_hil::launch::agents::parse_override)]
    pub agent_program: Vec<(u32, bess_config::AgentProgram)>,
    #[command(flatten)]
    pub live: bess_hil::launch::live::LiveArgs,
    /// Run across hosts: this machine is the hosts file's plant host (plant,
    /// recorder, its own agents and its bridge); start each other host with
    /// `bess-hil host NAME --hosts FILE --scenario SCENARIO --run-id ID` (the same
    /// run id). See config/README.md for the file.
    #[arg(long, value_name = "FILE")]
    pub hosts: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let Args {
        scenario,
        mode,
        policy,
        out,
        force,
        json,
        run_id,
        controls,
        no_record,
        segments,
        supervision,
        tick_rate_hz,
        ticks,
        max_miss_rate,
        max_p99_lateness_us,
        agent_program,
        live,
        hosts,
    } = a;
    let (mut v, source) = bess_hil::scenarios::load(&scenario)?;
    // A placement that cannot run is refused before anything is written.
    let hosts = hosts
        .map(|h| bess_hil::launch::hosts::Hosts::load(&h, &v))
        .transpose()?;
    let gates = gates::Gates {
        max_miss_rate,
        max_p99_lateness_us,
    };
    gates.check_values()?;
    gates.check_mode(mode)?;
    // The run's id and folder are this launcher's before anything is written.
    let claim = bess_hil::launch::claim::Claim::take(bess_hil::launch::claim::Request {
        what: "bess-hil run",
        scenario_name: &v.scenario.name,
        scenario: &scenario,
        run_id,
        out,
        force,
    })?;
    if let Some(note) = claim.reclaimed_note() {
        eprintln!("note: {note}");
    }
    let out = claim.out.clone();
    let run_id = claim.run_id.clone();
    let mut path = bess_hil::scenarios::as_file(&source, &out)?;
    if tick_rate_hz.is_some() || ticks.is_some() {
        // The processes read the scenario file: they get the changed one.
        let from = path.display().to_string();
        (v, path) = bess_hil::scenarios::with_time(v, &from, tick_rate_hz, ticks, &out)?;
    }
    // Who the run is and how it ended go to stderr with the processes' progress
    // lines (the report, the run's data, goes to stdout).
    eprintln!(
        "run {run_id}: scenario {} ({} batteries, {} ticks at {} Hz), {mode}{}, files in {}",
        v.scenario.name,
        v.len(),
        v.scenario.time.ticks(),
        v.scenario.time.tick_rate_hz,
        if no_record { ", not recorded" } else { "" },
        out.display()
    );
    let outcome = bess_hil::launch::run(
        &v,
        bess_hil::launch::RunOptions {
            scenario_path: &path,
            scenario_folder: match &source {
                bess_hil::scenarios::Source::File(f) => f.parent(),
                bess_hil::scenarios::Source::Builtin(_) => None,
            },
            mode,
            policy,
            claim,
            controls,
            record: !no_record,
            segments,
            supervision: supervision.over(v.scenario.supervision)?,
            on_recorder_failure: supervision.on_recorder_failure,
            require_space: supervision.require_space,
            agent_programs: agent_program,
            live,
            hosts,
        },
    );
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            // Nothing ran: the first cause, and no report.
            let code = bess_run::code_of(&e);
            eprintln!(
                "{}",
                bess_hil::launch::verdict::before_start(&format!("{e:#}"), code)
            );
            return Err(bess_run::fail(code, String::new()));
        }
    };
    let report = &outcome.report;
    let started =
        report.coverage.ticks_covered > 0 || report.timing.as_ref().is_some_and(|t| t.ticks > 0);
    if started || outcome.code == bess_run::exit::OK {
        println!("{report}");
        if let Some(s) = &report.schedulability {
            println!("{s}");
        }
        if let Some(t) = &report.timing {
            println!("real-time controls in force: {}", t.controls.join("; "));
            for d in &t.agent_deaths {
                println!("unplanned: {d}");
            }
        }
    }
    if let Err(e) = write_json(json, report) {
        eprintln!("warning: {e:#}");
    }
    // The verdict: the launcher's, else the claims' (unless not recorded), else
    // the timing gates'.
    let (code, why) = if outcome.code != bess_run::exit::OK {
        let bad = claims_violated(report);
        let mut why = vec![outcome.message.clone().unwrap_or_default()];
        if !bad.is_empty() {
            why.push(format!(
                "claims violated on what was measured: {}",
                bad.join("; ")
            ));
        }
        (outcome.code, why)
    } else {
        let claims = if no_record { Ok(()) } else { verdict(report) };
        match claims.and_then(|()| gates.check(report.timing.as_ref())) {
            Ok(()) => (bess_run::exit::OK, Vec::new()),
            Err(e) => (bess_run::code_of(&e), vec![format!("{e:#}")]),
        }
    };
    eprint!(
        "{}",
        bess_hil::launch::verdict::after_run(&outcome, &out, !no_record, code, &why, started)
    );
    if code == bess_run::exit::OK {
        Ok(())
    } else {
        // Said in the verdict above: main prints no second line.
        Err(bess_run::fail(code, String::new()))
    }
}
